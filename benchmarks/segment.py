"""Benchmark: a saved run continued for a short span, to compare codes or settings on the
same state (issue 17).  Runs hours apart on a shared machine differ by tens of %; two codes
compared on one state, alternating within minutes, do not.

    python benchmarks/segment.py RUN_DIR [--span 0.002] [--cfl C] [--neighbour-skin S]
                                 [--threads 2] [--snapshot K]

RUN_DIR: a run folder with restart data (`taichi-sph run oger2005 --set resolution=paper
--set t_end=0.3575 --set output_interval=0.004 --out runs/state_paper` makes the one of
docs/performance.md).  Prints the span, steps, wall time, ms per step, CPU/wall and list
builds.  --snapshot: the K-th snapshot of the run (default: its last one with restart
data; every snapshot of a run holds it).  --cfl and --neighbour-skin override the run's values (a new skin re-sizes the
cells as a fresh run would).  To compare with an older code: `git worktree add ../old REV`
and run this script with PYTHONPATH=../old.

Bad arguments (a RUN_DIR without a snapshot with restart data, a --snapshot it does not
have, --span not above 0, --cfl or --neighbour-skin out of the scene field's range,
--threads below 1) stop the script before Taichi starts: one line naming the argument, its
value and what is allowed, exit code 2 (benchmarks/bench.py's Parser and refused).
"""
import sys
import time

import numpy as np

from taichi_sph import simulation
from taichi_sph.core import grid, runtime
from taichi_sph.core.errors import SceneError
from taichi_sph.io.restart import read_snapshot
from taichi_sph.scenes.model import SPECS

from bench import Parser, as_option, check_count, check_positive, refused  # benchmarks/


def main(argv=None):
    ap = Parser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("run_dir")
    ap.add_argument("--span", type=float, default=0.002, help="simulated seconds")
    ap.add_argument("--cfl", type=float)
    ap.add_argument("--neighbour-skin", type=float)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--snapshot", type=int, help="snapshot index (default: the last)")
    a = ap.parse_args(argv)
    # every argument, and the snapshot (read from the file only), before Taichi starts
    check_positive("--span", a.span, "(simulated seconds)")
    if a.cfl is not None:
        SPECS["cfl"].check("--cfl", a.cfl)
    if a.neighbour_skin is not None:
        SPECS["neighbour_skin"].check("--neighbour-skin", a.neighbour_skin)
    check_count("--threads", a.threads)
    try:
        state = read_snapshot(a.run_dir, a.snapshot)
    except SceneError as e:
        raise as_option(e, {"restart": "RUN_DIR", "snapshot": "--snapshot"}) from None
    runtime.init("cpu", threads=a.threads)
    scene = state["scene"]
    scene.t_end = state["time"] + a.span + 1.0
    if a.cfl is not None:
        scene.cfl = a.cfl
    if a.neighbour_skin is not None:
        scene.neighbour_skin = a.neighbour_skin
        h = np.asarray(state["arrays"]["h"], np.float64)
        state["grid_cell"] = grid.cell_side(h.min(), h.max(), a.neighbour_skin * 2.0 * h.min(),
                                            np.ptp(h) > 0)
    sim = simulation.Simulation(scene, state=state)
    sim.step()  # compiles the step kernel
    s = sim.solver
    n0, b0 = sim.steps, s.list_builds
    t0, c0 = time.perf_counter(), time.process_time()
    sim.advance_to(state["time"] + a.span)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    steps = sim.steps - n0
    print(f"cfl {scene.cfl} skin {scene.neighbour_skin}: {state['time']:.4f} -> "
          f"{sim.time:.4f} s, {steps} steps, {wall:.1f} s wall "
          f"({wall / max(steps, 1) * 1e3:.1f} ms/step), cpu/wall {cpu / max(wall, 1e-9):.2f}, "
          f"{s.list_builds - b0} list builds, {s.n} particles")


if __name__ == "__main__":
    sys.exit(refused("segment.py", main))
