"""Benchmark: time to solution of the paper's case, `oger2005` from release to t = 0.40 s
(issue 17), at each resolution preset, with and without air.

    python benchmarks/oger2005.py [--resolution coarse,medium,fine,paper] [--air both|yes|no]
                                  [--threads N] [--arch cpu] [--t-end 0.40]
                                  [--cfl C] [--neighbour-skin S]

For each case, one line: particles (fluid, of which air, boundary), steps from the scene's
start (the wedge released in free fall, scene.info['t0']) to t_end, the wall time of those
steps (setup and the first compilation excluded, reported apart), particle-steps/s, neighbour
interactions/s (pairs within the kernel support evaluated per step, bench.pairs_per_step,
the mean of the counts at the start and at the end), the neighbour-list builds, the particles
put back out of the hull, and the peak vertical acceleration of the wedge (1 ms mean,
analysis.impact.impact_metrics, as the tests judge it).
--cfl and --neighbour-skin override the scene's values: the levers of issue 17, measured
one at a time.  Figures, not tests.  A run that stops (SimulationError) prints where and when
it stopped, and the figures up to there (exit code 1).  Bad arguments (a preset not among
coarse, medium, fine, paper anywhere in the list, --cfl or --neighbour-skin out of the scene
field's range, --t-end not a finite time after the release, --threads below 1, an arch
that is unknown or that this machine lacks) stop the script before any case runs: one line
naming the option, its value and what is allowed in the option's terms, exit code 2 (the
package's own checks: scenes.parameters, Scene.validate, runtime.init).
"""
import math
import os
import platform
import time

import numpy as np

import taichi_sph as ts
from taichi_sph.analysis import impact
from taichi_sph.core.errors import SceneError
from taichi_sph.preflight import check_memory
from taichi_sph.scenes import library as scenes
from taichi_sph.scenes.model import SPECS
from taichi_sph.scenes.parameters import PARAMS

# benchmarks/bench.py (this script's folder is on sys.path)
from bench import Parser, as_option, check_arch, check_count, init, pairs_per_step, refused

OPTIONS = {"cfl": "--cfl", "t_end": "--t-end", "neighbour_skin": "--neighbour-skin",
           "resolution": "--resolution", "dx": "--resolution", "tank": "--resolution"}


def case_scene(resolution, air, t_end, cfl=None, skin=None):
    """The scene of one case, checked (Scene.validate; SceneError naming the option)."""
    try:
        sc = scenes.oger2005(resolution=resolution, air=air)
        t0 = sc.start_time
        if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end > t0):
            raise SceneError("--t-end", t_end, f"a finite time after the release, t0 = "
                             f"{t0:.4f} s (the scene's start; the default is 0.40 s)")
        sc.t_end = t_end
        if cfl is not None:
            sc.cfl = cfl
        if skin is not None:
            sc.neighbour_skin = skin
        sc.validate()
        check_memory(sc)
    except SceneError as e:
        raise as_option(e, OPTIONS) from None
    return sc


def presets(text):
    """The comma-separated presets of --resolution, each checked (SceneError)."""
    names = [r.strip() for r in text.split(",")]
    allowed = PARAMS["resolution"].choices
    bad = [r for r in names if r not in allowed]
    if bad:
        raise SceneError("--resolution", text, f"comma-separated presets, each one of "
                         f"{allowed} ({bad[0]!r} is not)")
    return names


def run_case(resolution, air, t_end, cfl=None, skin=None):
    sc = case_scene(resolution, air, t_end, cfl, skin)
    t0 = time.perf_counter()
    sim = ts.Simulation(sc)
    sim.step()  # the first step compiles the step kernels: setup, not stepping
    setup = time.perf_counter() - t0
    pairs = [pairs_per_step(sim)[0]]
    s0, b0 = sim.steps, sim.solver.list_builds
    stopped = None
    t_wall = time.perf_counter()
    try:
        sim.advance_to(t_end)
    except ts.SimulationError as e:
        stopped = e
    wall = time.perf_counter() - t_wall
    pairs.append(pairs_per_step(sim)[0])
    steps = sim.steps - s0
    n = sim.solver.n
    info = sim.info
    h = sim.bodies()["wedge"]
    m = impact.impact_metrics(h, sc.bodies[0], sc.info)  # as tests/test_body.py judges it
    peak, t_peak = m["peak"], m["peak_time"]
    kept = sim.corrections["kept_out"]
    return dict(resolution=resolution, air=air, n=n, n_fluid=info["n_fluid"],
                n_air=info["per_phase"].get("air", 0), cfl=sc.cfl, skin=sc.neighbour_skin,
                t_start=float(sc.info.get("t0", 0.0)), t_reached=sim.time, steps=steps,
                wall=wall, setup=setup, builds=sim.solver.list_builds - b0,
                pairs=float(np.mean(pairs)), kept=kept, peak=peak, t_peak=t_peak,
                stopped=None if stopped is None else str(stopped))


def line(r):
    ps = r["n"] * r["steps"] / max(r["wall"], 1e-9)
    ni = r["pairs"] * r["steps"] / max(r["wall"], 1e-9)
    kept = "/".join(str(v) for v in r["kept"].values())
    return (f"{r['resolution']:>6} air={'yes' if r['air'] else 'no ':3} particles {r['n']:>7} "
            f"(fluid {r['n_fluid']}, air {r['n_air']}, boundary {r['n'] - r['n_fluid']}) "
            f"cfl {r['cfl']:.2f} skin {r['skin']:.2f}: {r['t_start']:.4f} -> "
            f"{r['t_reached']:.4f} s in {r['steps']} steps, {r['wall']:.1f} s wall "
            f"({r['wall'] / 60:.1f} min; setup {r['setup']:.1f} s), {ps / 1e6:.2f} M "
            f"particle-steps/s, {ni / 1e6:.1f} M neighbour interactions/s, "
            f"{r['builds']} list builds, put back {kept}, "
            + (f"peak a_y {r['peak']:.1f} m/s^2 at {r['t_peak']:.4f} s"
               if math.isfinite(r["peak"]) else "no impact peak yet")
            + (f"  STOPPED: {r['stopped']}" if r["stopped"] else ""))


# issue 17's targets for `paper` with air, release -> 0.40 s: (minutes, where)
TARGET_MINUTES = {"cpu": (20.0, "on 2 cores"), "cuda": (2.0, "on an H100")}


def target_line(r, arch, threads, t_end, overrides=()):
    """The issue's verdict on a `paper` run with air to 0.40 s (None for any other case):
    'met' or 'NOT met' and the minutes of the stepping (setup apart), with what differs
    from the target's setting: the threads, the options given that change the scene
    (overrides: e.g. ['--cfl 0.5'])."""
    if not (r["resolution"] == "paper" and r["air"]):
        return None
    minutes, where = TARGET_MINUTES.get(arch, TARGET_MINUTES["cpu"])
    done = r["stopped"] is None and t_end >= 0.40
    verdict = ("not judged (stopped or t_end < 0.40 s)" if not done else
               "met" if r["wall"] / 60 <= minutes else "NOT met")
    differs = [f"{threads} threads"] if arch == "cpu" and threads != 2 else []
    differs = ", ".join(differs + list(overrides))
    differs = f" (this run: {differs}; the target: the scene as built)" if differs else ""
    return (f"  target: paper with air to 0.40 s in <= {minutes:g} min {where}: {verdict} "
            f"({r['wall'] / 60:.1f} min){differs}")


def main(argv=None):
    ap = Parser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--resolution", default="coarse,medium,fine,paper",
                    help="comma-separated presets (default: all four)")
    ap.add_argument("--air", choices=("both", "yes", "no"), default="both")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--t-end", type=float, default=0.40)
    ap.add_argument("--cfl", type=float, default=None)
    ap.add_argument("--neighbour-skin", type=float, default=None)
    a = ap.parse_args(argv)
    # every argument and every case's scene checked before Taichi starts
    check_count("--threads", a.threads)
    check_arch("--arch", a.arch)
    if a.cfl is not None:
        SPECS["cfl"].check("--cfl", a.cfl)
    if a.neighbour_skin is not None:
        SPECS["neighbour_skin"].check("--neighbour-skin", a.neighbour_skin)
    resolutions = presets(a.resolution)
    airs = {"both": (True, False), "yes": (True,), "no": (False,)}[a.air]
    for res in resolutions:
        for air in airs:
            case_scene(res, air, a.t_end, a.cfl, a.neighbour_skin)
    init(a.arch, a.threads)  # an arch this machine lacks: refused here, before any case
    print(f"# oger2005 release -> {a.t_end} s; arch={a.arch}, threads="
          f"{a.threads or os.cpu_count()}, {platform.machine()}, {os.cpu_count()} CPUs, "
          f"{platform.processor() or platform.platform()}", flush=True)
    failed = 0
    for res in resolutions:
        for air in airs:
            r = run_case(res, air, a.t_end, a.cfl, a.neighbour_skin)
            print(line(r), flush=True)
            verdict = target_line(r, a.arch, a.threads or os.cpu_count(), a.t_end,
                                  [f"{o} {v:g}" for o, v in (("--cfl", a.cfl), (
                                      "--neighbour-skin", a.neighbour_skin)) if v is not None])
            if verdict:
                print(verdict, flush=True)
            failed += r["stopped"] is not None
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(refused("oger2005.py", main))
