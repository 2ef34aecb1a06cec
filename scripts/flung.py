#!/usr/bin/env python3
"""Gas flung away from the sink of a collapse run, snapshot by snapshot.

The paper (Lewis, Bate & Price 2015, section 2.2) traces the standard formalism's instability
to particles whose neighbours have far smaller smoothing lengths. For every snapshot of each
run directory that has a sink this prints: the time in t_ff, the sink mass [M_sun], how many
gas particles move away from the most massive sink faster than THRESHOLD km/s, and for the
one moving away fastest its radial speed [km/s], distance [au], plasma beta (2P/B^2 with
P = (2/3) rho u, the snapshot's u), neighbour count (r < 2 max(h_a, h_b), the pairs the force
loop sums) and h over the smallest neighbour h; and the smallest plasma beta of any gas
particle. Used in docs/validation.md (P2) to compare the formalisms and the sink radii.

    python3 scripts/flung.py RUN [RUN ...] [--threshold 5] [--every 1] [--tff-yr 24442]

Needs h5py and numpy. Distances are plain, not to the nearest periodic image: the collapse's
sink sits far from the box's edges. The default t_ff is the one `lodestar setup collapse`
prints for the paper's cloud (24 442 yr).
"""
import numpy as np

from sink_snapshots import AU_CM, YR_S, parser, print_tables, with_sink


def neighbours_of(i, x, h):
    r = np.linalg.norm(x - x[i], axis=1)
    near = (r < 2.0 * np.maximum(h, h[i])) & (np.arange(len(h)) != i)
    return np.nonzero(near)[0]


def rows(run, threshold_kms, every, tff_yr):
    for snap in with_sink(run, ("itype", "xyz", "vxyz", "h", "rho", "u", "Bxyz"), every):
        p = snap.particles
        gas = p["itype"] > 0
        x, v, h = p["xyz"][gas], p["vxyz"][gas], p["h"][gas]
        rho, u = p["rho"][gas], p["u"][gas]
        b2 = np.sum(p["Bxyz"][gas] ** 2, axis=1)
        xs, vs, udist, utime = snap.sink_xyz, snap.sink_vxyz, snap.udist, snap.utime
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
            snap.name,
            snap.time * utime / YR_S / tff_yr,
            snap.sink_m,
            int(fast.sum()),
            v_r[i] * kms,
            r[i] * udist / AU_CM,
            beta[i],
            len(nb),
            h_ratio,
            beta.min(),
        )


def main():
    ap = parser(__doc__)
    ap.add_argument("--threshold", type=float, default=5.0, help="km/s (default 5)")
    ap.add_argument("--tff-yr", type=float, default=24442.0, help="free-fall time [yr]")
    a = ap.parse_args()
    print_tables(
        a.runs,
        f"{{run}}: gas moving away from the sink faster than {a.threshold:g} km/s",
        "snapshot        t/t_ff  M_sink   n_fast  v_fastest  r [au]   beta   n_neigh  h/h_min  beta_min",
        lambda run: rows(run, a.threshold, a.every, a.tff_yr),
        "{}  {:6.3f}  {:6.3f}  {:6d}  {:8.2f}  {:7.0f}  {:7.3g}  {:6d}  {:7.1f}  {:8.2g}",
    )


if __name__ == "__main__":
    main()
