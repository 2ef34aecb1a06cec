"""The snapshots of a collapse run that hold a sink, read for the analysis scripts.

    from sink_snapshots import with_sink
    for snap in with_sink(run, ("xyz", "vxyz"), every): ...

Each item has the file name, the header's time, udist, utime and umagfd (code units,
cgs), the most massive sink's position, velocity and mass, and the particle arrays
named in `fields` (`snap.particles["xyz"]` etc., whole, not only the gas). Needs h5py and numpy.
"""
import argparse
import glob
import os
from types import SimpleNamespace

import h5py
import numpy as np

AU_CM = 1.496e13
YR_S = 3.15576e7


def with_sink(run, fields, every=1):
    for path in sorted(glob.glob(os.path.join(run, "snap_*.h5")))[::every]:
        with h5py.File(path, "r") as f:
            header = f["header"]
            if int(header["nptmass"][()]) == 0:
                continue
            sinks = f["sinks"]
            k = int(np.argmax(sinks["m"][:]))
            yield SimpleNamespace(
                name=os.path.basename(path),
                **{key: float(header[key][()]) for key in ("time", "udist", "utime", "umagfd")},
                sink_xyz=sinks["xyz"][k],
                sink_vxyz=sinks["vxyz"][k],
                sink_m=float(sinks["m"][k]),
                particles={key: f["particles"][key][:] for key in fields},
            )


def parser(doc):
    """An argument parser for RUN [RUN ...] and --every, described by the script's `doc`."""
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("runs", nargs="+")
    ap.add_argument("--every", type=int, default=1, help="take every n-th snapshot")
    return ap


def print_tables(runs, title, columns, rows, line):
    """For each run: `title` (formatted with `run`), the `columns` line, and `line` formatted
    with each of `rows(run)`."""
    for run in runs:
        print(title.format(run=run))
        print("  " + columns)
        for row in rows(run):
            print("  " + line.format(*row))
