"""Benchmark: what the snapshot compression saves on a real run, and what writing costs.

    python benchmarks/output_size.py [--scene zhao1996] [--dx 0.03] [--span 0.01]
                                     [--interval 0.003] [--out /tmp/output_size]

Runs the scene from its t0 for `span` seconds twice, with compression="gzip" and "none",
one Taichi thread, and prints per run: snapshot files' bytes, the snapshot datasets' stored
bytes against their raw bytes, run.h5's bytes, wall time.  Figures, not tests
(docs/output.md).
"""
import argparse
import os
import time

import taichi_sph as ts
from taichi_sph.io.hdf5 import open_run, snapshot_keys
from taichi_sph.scenes import library as scenes


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="zhao1996")
    ap.add_argument("--dx", type=float, default=0.03)
    ap.add_argument("--span", type=float, default=0.01)
    ap.add_argument("--interval", type=float, default=0.003)
    ap.add_argument("--out", default="/tmp/output_size")
    a = ap.parse_args()
    ts.init("cpu", threads=1)
    res = {}
    for comp in ("gzip", "none"):
        sc = scenes.build(a.scene, dx=a.dx)
        sc.output_interval, sc.t_end = a.interval, sc.info.get("t0", 0.0) + a.span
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


if __name__ == "__main__":
    main()
