#!/usr/bin/env python3
"""Gas flung away from the sink of a collapse run, snapshot by snapshot.

The paper (Lewis, Bate & Price 2015, section 2.2) traces the standard formalism's instability
to particles whose neighbours have far smaller smoothing lengths. For every snapshot of each
run directory that has a sink this prints: the time in t_ff, the sink mass [M_sun], how many
gas particles move away from the most massive sink faster than THRESHOLD km/s, and for the
fastest of them its radial speed [km/s], distance [au], plasma beta (2P/B^2 with
P = (2/3) rho u, the snapshot's u), neighbour count (r < 2 max(h_a, h_b), the pairs the force
loop sums) and h over the smallest neighbour h; and the smallest plasma beta of any gas
particle. Used in docs/validation.md (P2) to compare the formalisms and the sink radii.

    python3 scripts/flung.py RUN [RUN ...] [--threshold 5] [--every 1] [--tff-yr 24442]

Needs h5py and numpy. Distances are plain, not to the nearest periodic image: the collapse's
sink sits far from the box's edges. The default t_ff is the one `lodestar setup collapse`
prints for the paper's cloud (24 442 yr).
"""
import argparse
import glob
import os

import h5py
import numpy as np

AU_CM = 1.496e13
YR_S = 3.15576e7


def neighbours_of(i, x, h):
    r = np.linalg.norm(x - x[i], axis=1)
    near = (r < 2.0 * np.maximum(h, h[i])) & (np.arange(len(h)) != i)
    return np.nonzero(near)[0]


def rows(run, threshold_kms, every, tff_yr):
    snaps = sorted(glob.glob(os.path.join(run, "snap_*.h5")))[::every]
    for path in snaps:
        with h5py.File(path, "r") as f:
            header = f["header"]
            if int(header["nptmass"][()]) == 0:
                continue
            udist, utime = header["udist"][()], header["utime"][()]
            time_yr = header["time"][()] * utime / YR_S
            sinks = f["sinks"]
            k = int(np.argmax(sinks["m"][:]))
            xs, vs, ms = sinks["xyz"][k], sinks["vxyz"][k], sinks["m"][k]
            p = f["particles"]
            gas = p["itype"][:] > 0
            x = p["xyz"][:][gas]
            v = p["vxyz"][:][gas]
            h = p["h"][:][gas]
            rho = p["rho"][:][gas]
            u = p["u"][:][gas]
            b2 = np.sum(p["Bxyz"][:][gas] ** 2, axis=1)
        dx = x - xs
        r = np.linalg.norm(dx, axis=1)
        v_r = np.einsum("ij,ij->i", dx, v - vs) / np.where(r > 0, r, 1.0)
        kms = udist / utime / 1e5
        # B in code units has mu0 = 1, so the magnetic pressure is B^2/2 there
        beta = np.where(b2 > 0, 2.0 * (2.0 / 3.0) * rho * u / np.where(b2 > 0, b2, 1.0), np.inf)
        fast = v_r * kms > threshold_kms
        i = int(np.argmax(v_r))
        nb = neighbours_of(i, x, h)
        h_ratio = h[i] / h[nb].min() if len(nb) else float("nan")
        yield (
            os.path.basename(path),
            time_yr / tff_yr,
            ms,
            int(fast.sum()),
            v_r[i] * kms,
            r[i] * udist / AU_CM,
            beta[i],
            len(nb),
            h_ratio,
            beta.min(),
        )


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--threshold", type=float, default=5.0, help="km/s (default 5)")
    ap.add_argument("--every", type=int, default=1, help="take every n-th snapshot")
    ap.add_argument("--tff-yr", type=float, default=24442.0, help="free-fall time [yr]")
    a = ap.parse_args()
    for run in a.runs:
        print(f"{run}: gas moving away from the sink faster than {a.threshold:g} km/s")
        print("  snapshot        t/t_ff  M_sink   n_fast  v_fastest  r [au]   beta   n_neigh  h/h_min  beta_min")
        for row in rows(run, a.threshold, a.every, a.tff_yr):
            print("  {}  {:6.3f}  {:6.3f}  {:6d}  {:8.2f}  {:7.0f}  {:7.3g}  {:6d}  {:7.1f}  {:8.2g}".format(*row))


if __name__ == "__main__":
    main()
