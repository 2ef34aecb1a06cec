#!/usr/bin/env python3
"""Reads Lodestar's exports with the tools astronomers use: a Phantom dump with sarracen and
a SWIFT-style file with yt, and checks them against the values given on the command line.

usage: check-export.py DUMP SWIFT N_GAS TOTAL_MASS_CODE B0_GAUSS
Exits 0 when both read and agree, 2 when sarracen or yt is not installed, 1 on a mismatch.
"""
import sys

try:
    import numpy as np
    import sarracen
    import yt
except ImportError as e:
    print(f"skipped: {e}")
    sys.exit(2)

dump, swift = sys.argv[1], sys.argv[2]
n_gas, mass, b0 = int(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5])
failures = []

sdf = sarracen.read_phantom(dump)
if isinstance(sdf, list):
    sdf = sdf[0]
b = np.sqrt(sdf["Bx"] ** 2 + sdf["By"] ** 2 + sdf["Bz"] ** 2) * sdf.params["umagfd"]
print(f"sarracen: {len(sdf)} gas particles, mass {sdf.params['massoftype'] * len(sdf):.6g}, "
      f"median |B| {np.median(b):.6g} G")
if len(sdf) != n_gas:
    failures.append(f"sarracen read {len(sdf)} particles, expected {n_gas}")
if abs(sdf.params["massoftype"] * len(sdf) / mass - 1) > 1e-12:
    failures.append("sarracen mass differs")
if abs(np.median(b) / b0 - 1) > 1e-6:
    failures.append(f"sarracen B0 {np.median(b)} G, expected {b0}")

ds = yt.load(swift)
ad = ds.all_data()
m = float(ad["PartType0", "Mass"].sum().in_units("code_mass"))
print(f"yt: {len(ad['PartType0', 'Mass'])} gas particles, mass {m:.6g} code units, "
      f"box {ds.domain_width.in_units('cm')}")
if len(ad["PartType0", "Mass"]) != n_gas or abs(m / mass - 1) > 1e-12:
    failures.append("yt's particle count or mass differs")

for f in failures:
    print("FAIL:", f)
sys.exit(1 if failures else 0)
