#!/usr/bin/env python3
"""How much of a run's change of total energy its sinks' accretion makes, between log rows.

Accreting a particle takes its binding energy to the sink out of the budget that
evolution.ev's etot sums: the pair potential G M m / r goes (G = 1), and so does the kinetic
energy that merging loses, mu |dv|^2 / 2 with mu = M m / (M + m) (momentum is kept). The
sink-gas potential is taken as a point mass's (sinks.h_soft = 0); the accreted particle's
potential with the rest of the gas stays with the sink, moved by at most r_acc, and is not
counted. For each
pair of consecutive rows of RUN/evolution.ev after the first accretion this prints the mass
accreted, the number of events, that accretion term, the change of etot, and the rest (what
the gas and the sinks did otherwise: gravity, shocks, the isothermal EOS's loss of heat).
The sink's mass at an event is interpolated in time from RUN/sinks.ev (a run with one sink;
with several, the accretion term uses their total). Code units.

    python3 scripts/accretion_energy.py RUN [more runs]

Needs numpy; reads the logs only.
"""
import sys

import numpy as np


def budget(run):
    acc = np.loadtxt(f"{run}/accretion.ev", comments="#", ndmin=2)
    log = np.loadtxt(f"{run}/evolution.ev", comments="#", ndmin=2)
    sinks = np.loadtxt(f"{run}/sinks.ev", comments="#", ndmin=2)
    if len(acc) == 0:
        print(f"{run}: no accretion")
        return
    t, m = acc[:, 0], acc[:, 3]
    r = np.sqrt((acc[:, 4:7] ** 2).sum(axis=1))
    dv2 = (acc[:, 7:10] ** 2).sum(axis=1)
    times = np.unique(sinks[:, 0])
    total = np.array([sinks[sinks[:, 0] == s, 2].sum() for s in times])
    sink_mass = np.interp(t, times, total)
    reduced = m * sink_mass / (sink_mass + m)
    removed = sink_mass * m / r - 0.5 * reduced * dv2
    print(f"{run}")
    print("  t0 -> t1 [code]           accreted   events   accretion    d(etot)       rest")
    rows = log[log[:, 0] >= t[0] - (log[1, 0] - log[0, 0])]
    for (t0, e0), (t1, e1) in zip(rows[:-1, [0, 6]], rows[1:, [0, 6]]):
        sel = (t >= t0) & (t < t1)
        de = e1 - e0
        print(
            f"  {t0:.6f} -> {t1:.6f}  {m[sel].sum():9.3e}  {sel.sum():7d}  "
            f"{removed[sel].sum():+10.4f}  {de:+10.4f}  {de - removed[sel].sum():+10.4f}"
        )


for run in sys.argv[1:] or sys.exit(__doc__):
    budget(run)
