"""`taichi-sph export DIR --csv`: the body series of a run (and its hull pressure sensors)
as CSV files anyone can open, one per body, written atomically.

    DIR/export/<body>.csv          one row per time step (run.h5 /bodies/<body>), columns
        time [s], x [m], y [m], angle [rad], vx [m/s], vy [m/s], omega [rad/s],
        ax [m/s^2], ay [m/s^2], alpha [rad/s^2], fx [N/m], fy [N/m], torque [N],
        then, for a body with S sensors, p0 [Pa] ... p<S-1> [Pa]
    DIR/export/<body>_sensors.csv  (bodies with sensors) sensor, x [m], y [m]: the sensor
        positions in the body frame

The header row names each column with its unit in brackets; numbers are written with
repr() precision (a float64 reads back to the bit).  Works during a run (what run.h5 holds
so far) and after it.
"""
import csv
import io
import os

import numpy as np

from ..core.errors import SceneError
from .files import write_atomic
from .hdf5 import open_run, run_file

BODY_COLUMNS = (("time", ("time [s]",)), ("position", ("x [m]", "y [m]")),
                ("angle", ("angle [rad]",)), ("velocity", ("vx [m/s]", "vy [m/s]")),
                ("angular_velocity", ("omega [rad/s]",)),
                ("acceleration", ("ax [m/s^2]", "ay [m/s^2]")),
                ("angular_acceleration", ("alpha [rad/s^2]",)),
                ("force", ("fx [N/m]", "fy [N/m]")), ("torque", ("torque [N]",)))


def _csv_text(header, columns):
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in zip(*columns):
        w.writerow([repr(v.item()) for v in row])
    return buf.getvalue()


def body_table(g):
    """(header, list of column arrays) of one /bodies/<name> group."""
    header, cols = [], []
    for key, names in BODY_COLUMNS:
        a = np.asarray(g[key][()], dtype=np.float64).reshape(g[key].shape[0], -1)
        header += names
        cols += [a[:, c] for c in range(a.shape[1])]
    if "sensors" in g:
        p = np.asarray(g["sensors/pressure"][()], dtype=np.float64)
        if p.shape[0] != len(cols[0]):
            raise SceneError("sensors", f"{p.shape[0]} rows", f"{len(cols[0])} rows (one per "
                             f"body row) in {g.name}/sensors/pressure")
        header += [f"p{s} [Pa]" for s in range(p.shape[1])]
        cols += [p[:, s] for s in range(p.shape[1])]
    return header, cols


def export_csv(run_dir, out=None, overwrite=False):
    """Write the CSV files of run_dir's bodies into out (default run_dir/export, where an
    earlier export's files are replaced); returns their paths.  SceneError (nothing
    written) if run_dir holds no readable run.h5, the run has no body, or a folder `out`
    given holds files of those names (replaced only with overwrite: they may be a user's)."""
    run_dir = os.fspath(run_dir)
    h5 = run_file(run_dir)
    if not os.path.isfile(h5):
        raise SceneError("DIR", run_dir, "a run folder containing run.h5")
    given = out is not None  # (the default folder is export's own)
    out = os.fspath(out) if given else os.path.join(os.path.dirname(h5), "export")
    if os.path.exists(out) and not os.path.isdir(out):
        raise SceneError("--out", out, "a folder (this is a file)")
    try:
        f = open_run(h5)
    except OSError as e:
        raise SceneError("DIR", run_dir, f"a run folder with a readable run.h5 ({e})") from None
    files = {}
    with f:
        bodies = f["bodies"] if "bodies" in f else {}
        if not len(bodies):
            raise SceneError("DIR", run_dir, "a run with at least one body (this one has "
                             "none: nothing to export)")
        for name, g in bodies.items():
            header, cols = body_table(g)
            files[f"{name}.csv"] = _csv_text(header, cols)
            if "sensors" in g:
                pos = g["sensors/position"][()]
                files[f"{name}_sensors.csv"] = _csv_text(
                    ["sensor", "x [m]", "y [m]"],
                    [np.arange(len(pos)), pos[:, 0].astype(np.float64),
                     pos[:, 1].astype(np.float64)])
    there = sorted(fn for fn in files if os.path.lexists(os.path.join(out, fn)))
    if there and given and not overwrite:
        raise SceneError("--out", out, f"a folder without {', '.join(there)} (they would be "
                         f"replaced: --overwrite replaces them)")
    try:
        os.makedirs(out, exist_ok=True)
        return [write_atomic(os.path.join(out, fn), text) for fn, text in files.items()]
    except OSError as e:
        raise SceneError("--out", out, f"a folder that can be written ({e.strerror})") from None
