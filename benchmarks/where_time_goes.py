"""Benchmark: where a symplectic step of the dam break spends its time, per parallel loop
(offloaded task) of the step kernel, from Taichi's kernel profiler.

    python benchmarks/where_time_goes.py [--dx 0.01] [--threads 2] [--steps 200] [--warm 200]

Prints the wall time per step, each task of the step kernel in the order the step runs them
(ms per step; the serial tasks between the loops are a few microseconds and are summed
apart), and, timed on their own through the solver's kernels, the density pass, the force
pass and the wall pressure, which name the largest tasks.  The rest of the wall time is
outside the loops (the launch, the host's reads, Python).  Figures, not tests; the
profiler's own cost is in them.  docs/performance.md, "Where the time goes".

Bad arguments (--dx not above 0 or too wide for the dam break's column, --threads or --steps
below 1, --warm below 0) stop the script before Taichi starts: one line naming the option,
its value and what is allowed, exit code 2 (benchmarks/bench.py's Parser and refused).
"""
import contextlib
import io
import re
import sys
import time

import taichi_sph as ts  # before taichi: it keeps Taichi's banner off stdout
import taichi as ti  # noqa: E402
from taichi_sph.core.errors import SceneError
from taichi_sph.scenes import library as scenes

from bench import Parser, as_option, check_count, check_positive, refused  # benchmarks/


def scene(dx):
    """The dam break at spacing dx, checked (SceneError naming --dx)."""
    check_positive("--dx", dx, "(m; the column is 1 x 2 m)")
    try:
        sc = scenes.dam_break(dx=dx)
        sc.t_end = 1e9
        sc.validate()
    except SceneError as e:
        if e.parameter == "dx":
            raise as_option(e, {"dx": "--dx"}) from None
        raise SceneError("--dx", dx, f"a spacing the dam break can be built with (here: "
                         f"{e})") from None
    return sc


def main(argv=None):
    ap = Parser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--dx", type=float, default=0.01)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--warm", type=int, default=200)
    a = ap.parse_args(argv)
    check_count("--threads", a.threads)  # every argument before Taichi starts
    check_count("--steps", a.steps)
    check_count("--warm", a.warm, low=0)
    sc = scene(a.dx)
    ts.init("cpu", threads=a.threads, kernel_profiler=True)
    sim = ts.Simulation(sc)
    s, n = sim.solver, sim.solver.n
    for _ in range(a.warm):
        sim.step()
    b0 = s.list_builds
    ti.profiler.clear_kernel_profiler_info()
    t = time.perf_counter()
    for _ in range(a.steps):
        sim.step()
    s.dt.to_numpy()
    wall = (time.perf_counter() - t) / a.steps * 1e3
    builds = s.list_builds - b0
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        ti.profiler.print_kernel_profiler_info("count")
    tasks = []
    for line in buf.getvalue().splitlines():
        m = re.search(r"([\d.]+)\s*s\s+(\d+)x\s*\|.*\]\s+(step_\w+?_kernel_(\d+)_(\w+))", line)
        if m:
            tasks.append((int(m.group(4)), m.group(5), float(m.group(1)) / a.steps * 1e3))
    tasks.sort()
    loops = [(k, ms) for k, kind, ms in tasks if kind != "serial"]
    serial = sum(ms for _, kind, ms in tasks if kind == "serial")
    inside = sum(ms for _, _, ms in tasks)
    print(f"# dam break dx = {a.dx}: {n} particles, {a.threads} threads, {a.steps} steps after "
          f"{a.warm} ({builds} list builds among them)")
    print(f"wall {wall:.3f} ms per step; the step kernel's tasks {inside:.3f} ms "
          f"({len(loops)} loops, {len(tasks) - len(loops)} serial tasks {serial:.3f} ms); "
          f"outside them {wall - inside:.3f} ms")
    for k, ms in loops:
        print(f"   task {k:>3}  {ms:8.3f} ms")

    def alone(fn, reps=50):
        fn()
        s.dt.to_numpy()
        t = time.perf_counter()
        for _ in range(reps):
            fn()
        s.dt.to_numpy()
        return (time.perf_counter() - t) / reps * 1e3
    print(f"alone: density pass {alone(lambda: s.fluid_rates(n, False, True)):.3f} ms, force pass "
          f"{alone(lambda: s.fluid_rates(n, True, False)):.3f} ms, wall pressure "
          f"{alone(lambda: s.wall_pressure(n)):.3f} ms (each a launch of its own)")


if __name__ == "__main__":
    sys.exit(refused("where_time_goes.py", main))
