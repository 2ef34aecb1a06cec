#!/usr/bin/env python3
"""Reads Lodestar's files with the tools astronomers use and checks them against the values
given on the command line: a Phantom dump with sarracen, a SWIFT-style file with yt, and
Lodestar's own snapshot (Phantom's HDF5 layout) with plonk.

usage: check-export.py DUMP SWIFT N_GAS TOTAL_MASS_CODE B0_GAUSS [SNAPSHOT]
Each tool that is not installed is skipped. Exits 0 when every installed tool read its file
and agrees, 1 on a mismatch, 2 when none of the tools is installed.
"""
import importlib
import sys

dump, swift = sys.argv[1], sys.argv[2]
n_gas, mass, b0 = int(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5])
snapshot = sys.argv[6] if len(sys.argv) > 6 else None
failures = []


def tool(name):
    """The module, or None (with a line saying so) where it is not installed."""
    try:
        return importlib.import_module(name)
    except ImportError as e:
        print(f"{name}: skipped ({e})")
        return None


def expect_b0(who, b_gauss):
    if abs(b_gauss / b0 - 1) > 1e-6:
        failures.append(f"{who}: median |B| {b_gauss} G, expected {b0}")


np = tool("numpy")
sarracen = tool("sarracen") if np else None
yt = tool("yt") if np else None
plonk = tool("plonk") if np and snapshot else None

if sarracen:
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
    expect_b0("sarracen", np.median(b))

if yt:
    ds = yt.load(swift)
    ad = ds.all_data()
    m = float(ad["PartType0", "Mass"].sum().in_units("code_mass"))
    print(f"yt: {len(ad['PartType0', 'Mass'])} gas particles, mass {m:.6g} code units, "
          f"box {ds.domain_width.in_units('cm')}")
    if len(ad["PartType0", "Mass"]) != n_gas or abs(m / mass - 1) > 1e-12:
        failures.append("yt's particle count or mass differs")

if plonk:
    snap = plonk.load_snap(snapshot)
    # plonk gives B in tesla (1 T = 1e4 G) and the masses in grams
    b = np.linalg.norm(snap["magnetic_field"].to("tesla").magnitude, axis=1) * 1e4
    print(f"plonk: {len(snap)} particles, median |B| {np.median(b):.6g} G")
    if len(snap) != n_gas:
        failures.append(f"plonk read {len(snap)} particles, expected {n_gas}")
    expect_b0("plonk", np.median(b))

for f in failures:
    print("FAIL:", f)
if not (sarracen or yt or plonk):
    sys.exit(2)
sys.exit(1 if failures else 0)
