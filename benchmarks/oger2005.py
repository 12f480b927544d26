"""Benchmark: the `oger2005` step at a resolution preset, and the wall time to simulate from
keel contact to t = 0.40 s (issue 4).

    python benchmarks/oger2005.py [--resolution coarse] [--no-air] [--threads N] [--arch cpu]
                                  [--t-end 0.40]

The scene starts at its default gap above the water; the run goes to the keel contact time
(scene.info['contact_time']), then is timed to --t-end.  Printed: particles (fluid, of which
air, boundary), steps from contact to t_end, wall seconds, particle-steps/s, the peak
vertical acceleration of the wedge and its time, and neighbour interactions/s (pairs
within the kernel support per step, bench.pairs_per_step, the mean of the counts at contact
and at the end).  Figures, not tests.  A run that stops (SimulationError) prints where and
when it stopped, and the figures up to there.
"""
import argparse
import os
import platform
import time

import numpy as np

import taichi_sph as ts
from taichi_sph.core import runtime
from taichi_sph.scenes import library as scenes

from bench import pairs_per_step  # benchmarks/bench.py (this script's folder is on sys.path)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--resolution", default="coarse")
    ap.add_argument("--no-air", action="store_true")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--t-end", type=float, default=0.40)
    a = ap.parse_args(argv)
    runtime.init(a.arch, threads=a.threads)
    sc = scenes.oger2005(resolution=a.resolution, air=not a.no_air)
    sc.t_end = a.t_end
    t0 = time.perf_counter()
    sim = ts.Simulation(sc)
    setup = time.perf_counter() - t0
    tc = sc.info["contact_time"]
    print(f"# oger2005 resolution={a.resolution} air={not a.no_air}, arch={a.arch}, "
          f"threads={a.threads or os.cpu_count()}, {platform.machine()}, "
          f"{os.cpu_count()} CPUs; setup (seeding, first kernels) {setup:.1f} s")
    stopped = None
    pairs = []
    try:
        sim.advance_to(tc)
        s0, w0 = sim.steps, sim.wall_seconds
        pairs.append(pairs_per_step(sim)[0])
        sim.advance_to(a.t_end)
    except ts.SimulationError as e:
        stopped = e
        s0, w0 = locals().get("s0", 0), locals().get("w0", 0.0)
    steps, wall = sim.steps - s0, sim.wall_seconds - w0
    pairs.append(pairs_per_step(sim)[0])
    n = sim.solver.n
    info = sim.info
    h = sim.bodies()["wedge"]
    ay = h["acceleration"][:, 1]
    k = int(np.argmax(ay)) if len(ay) else 0
    print(f"particles {n} (fluid {info['n_fluid']}, air {info['per_phase'].get('air', 0)}, "
          f"boundary {n - info['n_fluid']}); contact {tc:.4f} s -> {sim.time:.4f} s: "
          f"{steps} steps, {wall:.1f} s wall, {n * steps / max(wall, 1e-9) / 1e6:.2f} M "
          f"particle-steps/s, {np.mean(pairs) * steps / max(wall, 1e-9) / 1e6:.1f} M neighbour "
          f"interactions/s")
    if len(ay):
        print(f"peak vertical acceleration {ay[k]:.1f} m/s^2 at t = {h['time'][k]:.4f} s")
    if stopped is not None:
        print(f"STOPPED: {stopped}")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
