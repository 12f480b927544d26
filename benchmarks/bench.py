"""Benchmark: the whole time step of the dam break at ~10k, 50k and 230k particles.

    python benchmarks/bench.py [--sizes 10000 50000 230000] [--steps 40] [--precisions f32 f64]
                               [--integrators symplectic predictor_corrector] [--arch cpu]
                               [--scene dam_break|air_water_tank] [--threads N]
                               [--neighbour-skin S] [--warm 5] [--repeats 1]

For each case: particles, steps, wall seconds, particle-steps/s and neighbour interactions/s
(pairs within the kernel support evaluated per step: two fluid passes for the symplectic
scheme (density, forces), one for the predictor-corrector, plus the wall extrapolation),
excluding the first steps (compilation and warm-up), the neighbour-list builds among the
timed steps (with the scene's neighbour skin, or --neighbour-skin), and the cost per
particle-step in ns; at the end, per integrator and precision, the spread of that cost over
the sizes (largest / smallest, and the extremes against their mean: the scaling).  With
--repeats N each case runs N times, in turn over the cases, and its row gives the median
wall time of the N runs (statistics.median: with an even N the mean of the two middle runs)
and the rates and cost from it, then the range of the cost over all N, fastest-slowest.
Figures, not tests.

Bad arguments (a size, --steps or --repeats below 1, --threads below 1, --warm below 0, an
unknown scene, precision, integrator or arch, a skin out of range, an arch this machine
lacks) stop the script before any case runs: one line naming the option, its value and what
is allowed, exit code 2 (the package's SceneError, as taichi-sph's own bad input).
"""
import math
import os
import platform
import statistics
import sys
import time

import taichi_sph as ts
from taichi_sph.cli import OneLineParser as Parser  # noqa: F401  (the other scripts')
from taichi_sph.core import runtime
from taichi_sph.core.errors import SceneError
from taichi_sph.preflight import check_memory
from taichi_sph.scenes import library as scenes
from taichi_sph.scenes.model import SPECS


def refused(prog, main, argv=None):
    """main(argv), with a SceneError printed as one line on stderr and exit code 2."""
    try:
        return main(argv)
    except SceneError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2


def check_count(option, value, low=1):
    """SceneError(option) unless value is None or an integer >= low."""
    if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                              or value < low):
        raise SceneError(option, value, f"an integer >= {low}")


def check_positive(option, value, unit=""):
    """SceneError(option) unless value is a finite number > 0."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
            math.isfinite(value) and value > 0):
        raise SceneError(option, value, f"a finite number > 0{' ' + unit if unit else ''}")


def check_arch(option, arch):
    """The package's arch names (core/runtime.ARCHS); whether this machine has it is
    runtime.init's check, before the first case."""
    if arch not in runtime.ARCHS:
        raise SceneError(option, arch, f"one of {sorted(runtime.ARCHS)}")


def init(arch, threads):
    """Taichi on `arch` (runtime.init: SceneError naming --arch where this machine lacks it,
    before any case runs)."""
    try:
        runtime.init(arch, threads=threads)
    except SceneError as e:
        raise as_option(e, {"arch": "--arch"}) from None


def as_option(e, options):
    """A SceneError of a Scene field renamed to the script's option for it (cfl -> --cfl),
    its field's range said with the option's name too ('0 < --cfl <= 1', not '0 < cfl <=
    1')."""
    if e.parameter in options:
        option, allowed = options[e.parameter], e.allowed
        spec = SPECS.get(e.parameter)
        if spec is not None and allowed == spec.allowed(e.parameter):
            allowed = spec.allowed(option)
        return SceneError(option, e.value, allowed)
    return e


def build(scene_name, n_target):
    if scene_name == "dam_break":
        dx = math.sqrt(2.0 / n_target)  # column 1 x 2
        return scenes.dam_break(dx=dx)
    if scene_name == "hydrostatic_tank":
        dx = math.sqrt(2.0 * 0.9 / n_target)
        return scenes.hydrostatic_tank(dx=dx)
    if scene_name in scenes.SCENES:
        builder = scenes.SCENES[scene_name]
        probe = builder()
        # area of fluid in the probe scene -> dx for the target count
        area = sum((b.hi[0] - b.lo[0]) * (b.hi[1] - b.lo[1]) for b in probe.blocks)
        return builder(dx=math.sqrt(area / n_target))
    raise SceneError("--scene", scene_name, f"one of {sorted(scenes.SCENES)}")


def pairs_per_step(sim):
    """Pairs within the kernel support evaluated per step (see the module docstring), and
    the fluid-fluid pairs and candidates scanned behind it."""
    fluid_pairs, bnd_pairs, cand = sim.solver.count_pairs(sim.solver.n)
    passes = 2 if sim.scene.integrator == "symplectic" else 1
    return passes * int(fluid_pairs) + int(bnd_pairs), int(fluid_pairs), int(cand)


def case_scene(scene_name, n_target, precision, integrator, skin=None):
    """The scene of one case, checked (Scene.validate; SceneError naming the option)."""
    scene = build(scene_name, n_target)
    scene.precision = precision
    scene.integrator = integrator
    if skin is not None:
        scene.neighbour_skin = skin
    scene.t_end = 1e9
    try:
        scene.validate()
        check_memory(scene)     # a size the memory does not hold: before Taichi starts
    except SceneError as e:
        if e.parameter in ("dx", "tank"):
            raise SceneError("--sizes", n_target, f"a size this machine holds ({e.parameter} "
                             f"= {e.value!r}: {e.allowed})") from None
        raise as_option(e, {"precision": "--precisions", "integrator": "--integrators",
                            "neighbour_skin": "--neighbour-skin"}) from None
    return scene


def check_args(a):
    """Every argument, and every case's scene, before Taichi starts (SceneError)."""
    for n in a.sizes:
        check_count("--sizes", n)
    check_count("--steps", a.steps)
    check_count("--repeats", a.repeats)
    check_count("--threads", a.threads)
    check_count("--warm", a.warm, low=0)
    check_arch("--arch", a.arch)
    if a.scene not in scenes.SCENES:
        raise SceneError("--scene", a.scene, f"one of {sorted(scenes.SCENES)}")
    for prec in a.precisions:
        SPECS["precision"].check("--precisions", prec)
    for integ in a.integrators:
        SPECS["integrator"].check("--integrators", integ)
    if a.neighbour_skin is not None:
        SPECS["neighbour_skin"].check("--neighbour-skin", a.neighbour_skin)
    for n in a.sizes:
        for prec in a.precisions:
            for integ in a.integrators:
                try:
                    case_scene(a.scene, n, prec, integ, a.neighbour_skin)
                except SceneError as e:
                    if str(e.parameter).startswith("--"):
                        raise
                    if e.parameter == "cfl":  # the scene's own cfl, refused for this integrator
                        raise SceneError("--integrators", integ, f"an integrator the "
                                         f"{a.scene} scene's cfl allows (here: {e})") from None
                    raise SceneError("--sizes", n, f"a particle count the {a.scene} scene "
                                     f"can be built with (here: {e})") from None


def run_case(scene_name, n_target, precision, integrator, steps, arch, warm=5, skin=None):
    scene = case_scene(scene_name, n_target, precision, integrator, skin)
    sim = ts.Simulation(scene, arch=arch)
    for _ in range(warm):
        sim.step()
    pairs, fluid_pairs, cand = pairs_per_step(sim)
    sim.solver.dt.to_numpy()
    b0 = sim.solver.list_builds
    t = time.perf_counter()
    for _ in range(steps):
        sim.step()
    sim.solver.dt.to_numpy()  # wait for the last kernel
    el = time.perf_counter() - t
    n = sim.solver.n
    return {"scene": scene_name, "precision": precision, "integrator": integrator,
            "particles": n, "fluid": sim.info["n_fluid"], "steps": steps, "wall_s": el,
            "pairs": pairs,
            "psps": n * steps / el, "nips": pairs * steps / el,
            "builds": sim.solver.list_builds - b0, "skin": scene.neighbour_skin,
            "neighbours": fluid_pairs / max(sim.info["n_fluid"], 1),
            "candidates_per_neighbour": cand / max(fluid_pairs, 1)}


def main(argv=None):
    ap = Parser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--scene", default="dam_break")
    ap.add_argument("--sizes", type=int, nargs="+", default=[10000, 50000, 230000])
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--precisions", nargs="+", default=["f32", "f64"])
    ap.add_argument("--integrators", nargs="+", default=["symplectic", "predictor_corrector"])
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--neighbour-skin", type=float, default=None)
    ap.add_argument("--warm", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=1,
                    help="runs of each case (fresh simulations, in turn over the cases); the "
                         "row is their median wall time (an even N: the mean of the two "
                         "middle runs), with the range of the cost over all N")
    a = ap.parse_args(argv)
    check_args(a)  # all of them before Taichi starts
    init(a.arch, a.threads)
    print(f"# taichi-sph {ts.__version__} benchmark: {a.scene}, arch={a.arch}, "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
          f"python {platform.python_version()}, threads {a.threads or os.cpu_count()}")
    print(f"{'particles':>9} {'fluid':>7} {'prec':>4} {'integrator':>19} {'steps':>5} "
          f"{'wall s':>7} {'M p-steps/s':>11} {'M nbr-int/s':>11} {'nbrs':>5} {'cand/nbr':>8} "
          f"{'builds':>6} {'ns/p-step':>9}")
    cases = [(n_target, prec, integ) for n_target in a.sizes for prec in a.precisions
             for integ in a.integrators]
    runs = {c: [] for c in cases}
    for _ in range(a.repeats):  # in turn over the cases, so that a slow spell hits them all
        for c in cases:
            runs[c].append(run_case(a.scene, c[0], c[1], c[2], a.steps, a.arch, a.warm,
                                    a.neighbour_skin))
    cost = {}
    for (n_target, prec, integ) in cases:
        rs = sorted(runs[(n_target, prec, integ)], key=lambda r: r["wall_s"])
        # the median wall time (with an even count the mean of the two middle runs) and the
        # figures from it; the counts (particles, neighbours, builds) of the middle run
        r = dict(rs[len(rs) // 2])
        wall = statistics.median(q["wall_s"] for q in rs)
        r.update(wall_s=wall, psps=r["particles"] * r["steps"] / wall,
                 nips=r["pairs"] * r["steps"] / wall)
        ns = 1e9 / r["psps"]
        cost.setdefault((prec, integ), []).append(ns)
        spread = (f"  ({1e9 / rs[0]['psps']:.1f}-{1e9 / rs[-1]['psps']:.1f} ns over "
                  f"{len(rs)} runs, fastest-slowest)" if len(rs) > 1 else "")
        print(f"{r['particles']:>9} {r['fluid']:>7} {prec:>4} {integ:>19} "
              f"{r['steps']:>5} {r['wall_s']:>7.2f} {r['psps'] / 1e6:>11.2f} "
              f"{r['nips'] / 1e6:>11.1f} {r['neighbours']:>5.1f} "
              f"{r['candidates_per_neighbour']:>8.2f} {r['builds']:>6} {ns:>9.1f}{spread}")
        sys.stdout.flush()
    for (prec, integ), c in cost.items():
        if len(c) > 1:
            mean = sum(c) / len(c)
            print(f"# {prec} {integ}: cost per particle-step {min(c):.1f}-{max(c):.1f} ns over "
                  f"the sizes, largest / smallest {max(c) / min(c):.2f}, "
                  f"{min(c) / mean - 1:+.0%} .. {max(c) / mean - 1:+.0%} of their mean; "
                  + scaling_verdict(c, a.sizes))
    if a.arch == "cuda":
        for (n_target, prec, integ) in cases:
            r = runs[(n_target, prec, integ)][0]
            if r["particles"] >= 1_000_000:
                rate = statistics.median(q["particles"] * q["steps"] / q["wall_s"]
                                         for q in runs[(n_target, prec, integ)])
                print(f"# target >= {GPU_TARGET:.0e} particle-steps/s at >= 1M particles "
                      f"(issue 17): {r['particles']} {prec} {integ}: "
                      f"{'met' if rate >= GPU_TARGET else 'NOT met'} ({rate:.3g}, the median "
                      f"run, as its row)")


SCALING_TARGET = 0.20  # issue 17: cost per particle-step within +-20 % from 10k to 1M
GPU_TARGET = 1e8       # issue 17: particle-steps/s at >= 1M particles on a GPU


def scaling_verdict(costs, sizes):
    """Issue 17's scaling target on the cost per particle-step of one precision and
    integrator over the sizes: every size within SCALING_TARGET of their mean."""
    mean = sum(costs) / len(costs)
    ok = all(abs(c / mean - 1) <= SCALING_TARGET for c in costs)
    span = "" if min(sizes) <= 10000 and max(sizes) >= 1_000_000 else (
        " (these sizes do not span the target's 10k to 1M)")
    return (f"target within +-{SCALING_TARGET:.0%} of the mean: "
            f"{'met' if ok else 'NOT met'}{span}")


if __name__ == "__main__":
    sys.exit(refused("bench.py", main))
