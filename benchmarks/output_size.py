"""Benchmark: what the snapshot compression saves on a real run, and what writing costs.

    python benchmarks/output_size.py [--scene zhao1996] [--dx 0.03] [--span 0.01]
                                     [--interval 0.003] [--out /tmp/output_size]
                                     [--write-particles 100000] [--body-rows 2000]

Runs the scene from its t0 for `span` seconds twice, with compression="gzip" and "none",
one Taichi thread, and prints per run: snapshot files' bytes, the snapshot datasets' stored
bytes against their raw bytes, run.h5's bytes, wall time.  Then times
RunWriter.write_snapshot alone for 5 snapshots of --write-particles particles (the run's
last snapshot, all restart arrays included, tiled to that count and jittered) with
--body-rows new body rows each, gzip and none.  Figures, not tests (docs/output.md).

Bad arguments (an unknown scene, --dx, --span or --interval not above 0, a --dx the scene
cannot be built with, --write-particles or --body-rows below 1, an --out that is a file)
stop the script before Taichi starts or anything is written: one line naming the option,
its value and what is allowed, exit code 2 (benchmarks/bench.py's Parser and refused).
"""
import glob
import os
import shutil
import sys
import time

import h5py
import numpy as np

import taichi_sph as ts
from taichi_sph.core.errors import SceneError
from taichi_sph.io.hdf5 import BODY_SERIES, RunWriter, open_run, snapshot_keys
from taichi_sph.render import prepare_folder
from taichi_sph.scenes import library as scenes

from bench import Parser, as_option, check_count, check_positive, refused  # benchmarks/


def scene(name, dx, interval, span):
    """The scene of the two runs, checked (SceneError naming the option)."""
    if name not in scenes.SCENES:
        raise SceneError("--scene", name, f"one of {sorted(scenes.SCENES)}")
    check_positive("--dx", dx, "(m)")
    check_positive("--span", span, "(s)")
    check_positive("--interval", interval, "(s)")
    try:
        sc = scenes.build(name, dx=dx)
        sc.output_interval, sc.t_end = interval, sc.info.get("t0", 0.0) + span
        sc.validate()
    except SceneError as e:
        if e.parameter in ("dx", "output_interval"):
            raise as_option(e, {"dx": "--dx", "output_interval": "--interval"}) from None
        raise SceneError("--dx", dx, f"a spacing the {name} scene can be built with (here: "
                         f"{e})") from None
    return sc


def main(argv=None):
    ap = Parser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--scene", default="zhao1996")
    ap.add_argument("--dx", type=float, default=0.03)
    ap.add_argument("--span", type=float, default=0.01)
    ap.add_argument("--interval", type=float, default=0.003)
    ap.add_argument("--out", default="/tmp/output_size")
    ap.add_argument("--write-particles", type=int, default=100000)
    ap.add_argument("--body-rows", type=int, default=2000)
    a = ap.parse_args(argv)
    # every argument before Taichi starts or anything is written
    scene(a.scene, a.dx, a.interval, a.span)
    check_count("--write-particles", a.write_particles)
    check_count("--body-rows", a.body_rows)
    prepare_folder(a.out, "--out")  # the last check: creates it (removed again if refused)
    ts.init("cpu", threads=1)
    res = {}
    for comp in ("gzip", "none"):
        sc = scene(a.scene, a.dx, a.interval, a.span)
        d = os.path.join(a.out, comp)
        t = time.perf_counter()
        sim = ts.Simulation(sc).run(out=d, progress=False, compression=comp)
        wall = time.perf_counter() - t
        snaps = os.path.join(d, "snapshots")
        files = sum(os.path.getsize(os.path.join(snaps, n)) for n in os.listdir(snaps))
        stored = raw = 0
        with open_run(d) as f:
            keys = snapshot_keys(f)
            for k in keys:
                for ds in f["particles"][k].values():
                    stored += ds.id.get_storage_size()
                    raw += ds.nbytes
        res[comp] = (files, stored, raw)
        print(f"{comp}: {len(keys)} snapshots of {sim.solver.n} particles, {sim.steps} steps; "
              f"snapshot files {files} B, datasets stored {stored} B of {raw} B raw; run.h5 "
              f"{os.path.getsize(os.path.join(d, 'run.h5'))} B; wall {wall:.1f} s")
    print(f"snapshot files gzip/none {res['gzip'][0] / res['none'][0]:.3f}; "
          f"datasets stored/raw with gzip {res['gzip'][1] / res['gzip'][2]:.3f}")
    write_cost(a.out, a.write_particles, a.body_rows)


def write_cost(out, n, rows):
    """Seconds per RunWriter.write_snapshot at n particles and `rows` body rows each."""
    last = sorted(glob.glob(os.path.join(out, "gzip", "snapshots", "*.h5")))[-1]
    with h5py.File(last, "r") as f:
        base = {k: f[k][()] for k in f}
        attrs = {k: v for k, v in f.attrs.items() if k not in ("time", "step", "snapshot")}
    reps = n // len(base["position"]) + 1
    data = {k: np.concatenate([a] * reps)[:n] for k, a in base.items()}
    rng = np.random.default_rng(0)
    data["position"] = data["position"] + rng.normal(0, 1e-3, data["position"].shape).astype(
        data["position"].dtype)
    for comp in ("gzip", "none"):
        d = os.path.join(out, f"write_{comp}")
        shutil.rmtree(d, ignore_errors=True)
        os.makedirs(d)
        w = RunWriter(os.path.join(d, "run.h5"), {"name": "bench"}, ["body"], compression=comp)
        secs = []
        for k in range(5):
            w.append_bodies("body", {key: np.full((rows,) + tail, float(k)) if key != "time"
                                     else k + np.arange(rows) / rows for key, tail in
                                     BODY_SERIES})
            t = time.perf_counter()
            w.write_snapshot(0.1 * k, k, data, attrs)
            secs.append(time.perf_counter() - t)
        w.close()
        size = sum(os.path.getsize(p) for p in glob.glob(os.path.join(d, "**", "*.h5"),
                                                          recursive=True))
        print(f"write_snapshot, {n} particles, {rows} body rows each, {comp}: "
              f"{', '.join(f'{x:.3f}' for x in secs)} s; 5 snapshots {size} B")


if __name__ == "__main__":
    sys.exit(refused("output_size.py", main))
