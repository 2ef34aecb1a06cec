#!/usr/bin/env python3
"""How far the smoothing lengths of neighbours differ around the sink of a collapse snapshot.

The paper (Lewis, Bate & Price 2015, section 2.2) traces the standard formalism's instability
to neighbours whose smoothing lengths differ greatly, where the sink leaves steep density
gradients. For every gas particle within 20 au of the most massive sink this finds its
neighbours (r < 2 max(h_a, h_b), the pairs the force loop sums) and the largest h_b/h_a
among them, and prints the median, 99th percentile and maximum of that ratio in shells.

    python3 scripts/neighbour_h_ratio.py RUN/snap_00204.h5 [more snapshots]

Needs h5py and numpy; the brute-force search is fine for the few thousand particles there.
Distances are plain, not to the nearest periodic image: the collapse's sink sits far from
the box's edges.
"""
import sys

import h5py
import numpy as np

AU_CM = 1.496e13
SHELLS_AU = [(0, 2), (2, 5), (5, 10), (10, 20)]


def shells(path):
    with h5py.File(path, "r") as f:
        x = f["particles/xyz"][:]
        h = f["particles/h"][:]
        au = AU_CM / float(f["header/udist"][()])
        if "sinks" not in f or len(f["sinks/m"]) == 0:
            print(f"{path}: no sink")
            return
        sink = f["sinks/xyz"][:][np.argmax(f["sinks/m"][:])]
    r_sink = np.linalg.norm(x - sink, axis=1)
    r_max = SHELLS_AU[-1][1] * au
    # neighbours of a particle within r_max can reach 2 h_b; take every particle close enough
    reach = r_sink < r_max + 2.0 * h[r_sink < r_max].max()
    xn, hn = x[reach], h[reach]
    rows = []
    for i in np.where(r_sink < r_max)[0]:
        r = np.linalg.norm(xn - x[i], axis=1)
        pair = (r < 2.0 * np.maximum(h[i], hn)) & (r > 0.0)
        rows.append((r_sink[i] / au, h[i] / au, (hn[pair] / h[i]).max(), pair.sum()))
    rows = np.array(rows)
    print(path)
    for lo, hi in SHELLS_AU:
        k = (rows[:, 0] >= lo) & (rows[:, 0] < hi)
        if not k.any():
            continue
        ratio = rows[k, 2]
        print(
            f"  {lo:>2}-{hi:<2} au: {k.sum():5d} particles, h median {np.median(rows[k, 1]):.3f} au,"
            f" largest h_b/h_a: median {np.median(ratio):.2f}, 99% {np.percentile(ratio, 99):.2f},"
            f" max {ratio.max():.2f}; neighbours median {np.median(rows[k, 3]):.0f}"
        )


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    for p in sys.argv[1:]:
        shells(p)
