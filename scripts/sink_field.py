#!/usr/bin/env python3
"""The magnetic field near the sink of a collapse run, snapshot by snapshot.

For every snapshot of each run directory that has a sink, the gas within RADIUS au of the
most massive sink: its particle count, the median |B| [G], the median plasma beta
(2P/B^2, with P = (2/3) rho u as the snapshot's u gives it), the magnetic energy
sum m B^2 / (2 rho) [code units], the mean divergence error h|div B|/|B|, and the largest
speed relative to the sink within 10 RADIUS [km/s]. Used in docs/validation.md (P2) to compare the
standard and average-h formalisms after the sink forms.

    python3 scripts/sink_field.py RUN [RUN ...] [--radius 20] [--every 2]

Needs h5py and numpy. Distances are plain, not to the nearest periodic image: the collapse's
sink sits far from the box's edges.
"""
import numpy as np

from sink_snapshots import AU_CM, parser, print_tables, with_sink


def rows(run, radius_au, every):
    for snap in with_sink(run, ("xyz", "vxyz", "Bxyz", "rho", "u", "mass", "h", "divB"), every):
        au = AU_CM / snap.udist
        kms = snap.udist / snap.utime / 1e5
        p = snap.particles
        x, v = p["xyz"], p["vxyz"]
        bfield, rho, u = p["Bxyz"], p["rho"], p["u"]
        m, h, divb = p["mass"], p["h"], p["divB"]
        xs, vs = snap.sink_xyz, snap.sink_vxyz
        r = np.linalg.norm(x - xs, axis=1) / au
        b2 = (bfield**2).sum(axis=1)
        b = np.sqrt(b2)
        near = r < radius_au
        if not near.any():
            continue
        beta = 2.0 * (2.0 / 3.0) * rho[near] * u[near] / np.maximum(b2[near], 1e-300)
        emag = (0.5 * m[near] * b2[near] / rho[near]).sum()
        err = h[near] * np.abs(divb[near]) / np.maximum(b[near], 1e-300)
        around = r < 10.0 * radius_au
        vmax = np.linalg.norm(v[around] - vs, axis=1).max() * kms
        yield (
            snap.name,
            snap.time,
            near.sum(),
            np.median(b[near]) * snap.umagfd,
            np.median(beta),
            emag,
            err.mean(),
            vmax,
        )


def main():
    ap = parser(__doc__)
    ap.add_argument("--radius", type=float, default=20.0, help="radius about the sink [au]")
    a = ap.parse_args()
    print_tables(
        a.runs,
        f"{{run}}: gas within {a.radius:g} au of the sink",
        "snapshot        time       n   |B| [G]     beta    E_mag   h|divB|/|B|  v_max [km/s]",
        lambda run: rows(run, a.radius, a.every),
        "{}  {:.4e}  {:5d}  {:8.3f}  {:7.3g}  {:.2e}  {:11.3f}  {:12.1f}",
    )


if __name__ == "__main__":
    main()
