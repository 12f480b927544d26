"""taichi-sph against PySPH, side by side: the 2D dam break at matched particle counts.

    python benchmarks/pysph_compare.py [--dx 0.02 0.01] [--steps 200] [--repeats 3]
                                       [--threads 2] [--pysph-venv /tmp/pysph-venv]

Not part of the test suite.  Installs PySPH 1.0b2 into its own virtual environment the first
time (`python3 -m venv /tmp/pysph-venv && /tmp/pysph-venv/bin/pip install pysph==1.0b2`, a
build from source of ~2 min; /tmp/pysph-venv is a scratch folder the script creates, reused
when it holds that version), then, for each dx, runs alternately (PySPH, ours
with predictor_corrector, ours with symplectic, PySPH, ...; each run a fresh process) and
prints particle-steps per second of each and the ratios.

The two runs:
  PySPH 1.0b2  pysph.examples.dam_break_2d, scheme wcsph (Tait EOS, Monaghan viscosity
               alpha = 0.1, WendlandQuintic kernel, h = 1.3 dx, PECIntegrator: one force
               evaluation per step, adaptive dt), column 1 x 2 in a 4 x 4 tank, 4 layers of
               boundary particles.  The example's --dx changes the spacing but keeps the
               module-level h and mass of dx = 0.03 for the particles; here a subclass sets
               h = hdx dx and m = rho0 dx^2 for the run's dx (the scheme's h0 already follows).
  taichi-sph   scenes.dam_break (the same column and tank), both integrators:
               predictor_corrector (PEC, one fused neighbour pass per step, as PySPH's) and
               symplectic (the default: a density and a force pass per step), cubic spline
               h = 1.33 dx, f32, delta-SPH 0.1, ceil(2 h / dx) = 3 wall layers, the
               scene's default neighbour skin.
Both: --threads CPU threads.  PySPH runs its OpenMP code when --threads > 1: its
Application.setup resets compyle's use_openmp unless `--openmp` is among its arguments, so
the driver passes `--openmp` (and OMP_NUM_THREADS).  Each run reports the process CPU time
of the timed steps against their wall time: a code on T threads should show CPU / wall near
T; the table prints it, and a PySPH run with CPU / wall below 0.75 T is flagged as not
running as configured, and its round left out of the ratios.  The first `--warm` steps
(compilation, start-up) are not timed; wall time of the next --steps steps.  Reported: total particles (fluid + boundary), fluid
particles, particle-steps/s counted both ways, our neighbour interactions/s (pairs within
the kernel support evaluated per step, bench.pairs_per_step); the ratios use fluid
particle-steps/s (the boundary treatments differ: 4 layers against 3) and are taken within a
round (our run / the PySPH run of the same round; round k starts with the k-th of PySPH,
predictor_corrector, symplectic, so over three rounds each code runs first, second and third
once): the median of the rounds' ratios and
their range, each round's ratio listed.  The table's M/s and CPU/wall columns are medians
over the rounds kept for the ratios (all rounds where PySPH ran off its threads in every
one; the table says which); its seconds per run lists every round, a round left out
marked *.

Bad arguments (a --dx not above 0, one the dam break cannot be built with or one whose
particles this machine's memory does not hold, --steps or
--repeats below 1, --warm below 0, --threads below 1, a --pysph-venv that is a file or a
folder with other things in it than a virtual environment, a --json in a folder that does
not exist) stop the script before anything is installed or run: one line naming the
option, its value and what is allowed, exit code 2 (benchmarks/bench.py's Parser and
refused).
"""
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import textwrap

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from bench import Parser, check_count, refused  # noqa: E402  (benchmarks/bench.py)

PYSPH_DRIVER = textwrap.dedent(r'''
    import json, os, sys, time
    dx, steps, warm, out = float(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    from compyle.config import get_config
    # one thread: PySPH's serial Cython code; more: its OpenMP code on OMP_NUM_THREADS
    openmp = int(os.environ.get("OMP_NUM_THREADS", "1")) > 1
    get_config().use_openmp = openmp
    import pysph.examples.dam_break_2d as db

    class Matched(db.DamBreak2D):
        """The example with h and the particle mass following --dx (the example keeps the
        module-level values of dx = 0.03 for its particles)."""
        def create_particles(self):
            db.h = self.hdx * self.dx
            db.m = self.dx ** 2 * db.ro
            return super().create_particles()

    app = Matched(fname="db", output_dir=out)
    app.setup(["--dx", str(dx), "--tf", "100", "--max-steps", str(warm + steps),
               "--disable-output", "--quiet", "--pfreq", "1000000000"]
              + (["--openmp"] if openmp else []))
    mark = {}

    def pre(solver):
        if solver.count == warm:
            mark["t0"] = time.perf_counter()
            mark["c0"] = time.process_time()

    def post(solver):
        if solver.count + 1 == warm + steps:
            mark["t1"] = time.perf_counter()
            mark["c1"] = time.process_time()
    app.solver.add_pre_step_callback(pre)
    app.solver.add_post_step_callback(post)
    app.solve()
    fluid = app.particles[0].get_number_of_particles()
    total = sum(pa.get_number_of_particles() for pa in app.particles)
    print("RESULT " + json.dumps({"code": "pysph", "dx": dx, "particles": total,
                                  "fluid": fluid, "steps": steps,
                                  "seconds": mark["t1"] - mark["t0"],
                                  "cpu": mark["c1"] - mark["c0"],
                                  "openmp": get_config().use_openmp,
                                  "h": db.h, "mass": db.m}))
''')

OURS_DRIVER = textwrap.dedent(r'''
    import json, sys, time
    dx, steps, warm, threads = float(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    integrator, here = sys.argv[5], sys.argv[6]
    sys.path.insert(0, here)
    import taichi_sph as ts
    from bench import pairs_per_step
    ts.init("cpu", threads=threads)
    sc = ts.dam_break(dx=dx)
    sc.integrator = integrator
    sc.t_end = 1e9
    sim = ts.Simulation(sc)
    for _ in range(warm):
        sim.step()
    pairs = pairs_per_step(sim)[0]
    sim.solver.dt.to_numpy()
    b0 = sim.solver.list_builds
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        sim.step()
    sim.solver.dt.to_numpy()
    t1, c1 = time.perf_counter(), time.process_time()
    print("RESULT " + json.dumps({"code": "taichi-sph " + integrator, "dx": dx,
                                  "particles": sim.solver.n, "fluid": sim.info["n_fluid"],
                                  "steps": steps, "seconds": t1 - t0, "cpu": c1 - c0,
                                  "pairs": pairs, "skin": sc.neighbour_skin,
                                  "builds": sim.solver.list_builds - b0}))
''')


PYSPH_VERSION = "1.0b2"  # the version the comparison in docs/performance.md was made with


def ensure_pysph(venv):
    py = os.path.join(venv, "bin", "python")
    ok = os.path.exists(py) and subprocess.run(
        [py, "-c", "import importlib.metadata as m, pysph.examples.dam_break_2d; "
         f"assert m.version('pysph') == {PYSPH_VERSION!r}"],
        capture_output=True).returncode == 0
    if ok:
        return py
    print(f"installing PySPH {PYSPH_VERSION} into {venv} (a build from source, a few "
          f"minutes) ...", flush=True)
    subprocess.run(["python3", "-m", "venv", venv], check=True)
    subprocess.run([os.path.join(venv, "bin", "pip"), "install", "-q",
                    f"pysph=={PYSPH_VERSION}"], check=True)
    return py


def _run(cmd, env):
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    for line in p.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"{cmd[0]} failed (exit {p.returncode}):\n{p.stdout[-2000:]}\n"
                       f"{p.stderr[-3000:]}")


OURS = ("taichi-sph predictor_corrector", "taichi-sph symplectic")


def run_round(pysph_py, dx, steps, warm, threads, workdir, first=0):
    """One PySPH run and one of each of our integrators (fresh processes), returned in that
    order; run in it rotated by `first` (round k starts with code k mod 3, so that over three
    rounds each code runs first, second and third once)."""
    env = dict(os.environ, OMP_NUM_THREADS=str(threads))
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False, dir=workdir) as f:
        f.write(PYSPH_DRIVER)
        pysph_script = f.name
    jobs = [[pysph_py, pysph_script, str(dx), str(steps), str(warm),
             os.path.join(workdir, f"pysph_{dx}")]]
    jobs += [[sys.executable, "-c", OURS_DRIVER, str(dx), str(steps), str(warm),
              str(threads), code.split()[1], HERE] for code in OURS]
    out = [None] * len(jobs)
    for k in range(len(jobs)):
        i = (k + first) % len(jobs)
        out[i] = _run(jobs[i], env)
    return out


def fluid_rate(r):
    """Fluid particle-steps per second of one run."""
    return r["fluid"] * r["steps"] / r["seconds"]


def off_threads(r, threads):
    """Whether a PySPH run did not run on its `threads` (CPU/wall below 0.75 threads)."""
    return threads > 1 and r["cpu"] / r["seconds"] < 0.75 * threads


def check_args(a):
    """Every argument before anything is installed or run (SceneError naming the option)."""
    import taichi_sph as ts
    from taichi_sph.core.errors import SceneError
    from taichi_sph.preflight import check_memory
    for dx in a.dx:
        if not (math.isfinite(dx) and dx > 0):
            raise SceneError("--dx", dx, "finite spacings > 0 (m; the column is 1 x 2 m)")
        try:
            sc = ts.dam_break(dx=dx)
            sc.t_end = 1e9
            sc.validate()
            check_memory(sc)  # a spacing the memory does not hold: before PySPH runs
        except SceneError as e:
            raise SceneError("--dx", dx, f"a spacing the dam break can be built with "
                             f"(here: {e})") from None
    check_count("--steps", a.steps)
    check_count("--repeats", a.repeats)
    check_count("--warm", a.warm, low=0)
    check_count("--threads", a.threads)
    venv = a.pysph_venv
    if os.path.exists(venv):
        if not os.path.isdir(venv):
            raise SceneError("--pysph-venv", venv, "a virtual environment's folder, or a "
                             "path where none exists yet (this is a file)")
        if os.listdir(venv) and not os.path.exists(os.path.join(venv, "pyvenv.cfg")):
            raise SceneError("--pysph-venv", venv, "a virtual environment's folder (with "
                             "pyvenv.cfg), an empty folder or a path where none exists yet "
                             "(this folder holds other things: PySPH is not installed "
                             "into it)")
    if a.json is not None:
        folder = os.path.dirname(os.path.abspath(a.json))
        if not os.path.isdir(folder) or os.path.isdir(a.json):
            raise SceneError("--json", a.json, "a file name in an existing folder")


def kept_rounds(runs_pysph, threads):
    """The round indices kept for the ratios (PySPH on its threads), and whether any is."""
    kept = [k for k, r in enumerate(runs_pysph) if not off_threads(r, threads)]
    return (kept, True) if kept else (list(range(len(runs_pysph))), False)


def main(argv=None):
    ap = Parser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--dx", type=float, nargs="+", default=[0.02, 0.01])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--warm", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--pysph-venv", default="/tmp/pysph-venv", metavar="DIR",
                    help="virtual environment for PySPH (default /tmp/pysph-venv: a scratch "
                         f"folder this script creates and installs pysph=={PYSPH_VERSION} "
                         "into if it does not hold that version)")
    ap.add_argument("--json", metavar="FILE", help="also write the results as JSON")
    a = ap.parse_args(argv)
    check_args(a)  # all of them before PySPH is installed or anything runs
    pysph_py = ensure_pysph(a.pysph_venv)
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",)
    print(f"# taichi-sph vs PySPH, 2D dam break; {platform.machine()} "
          f"{platform.processor() or ''}, {os.cpu_count()} CPUs, load average "
          f"{load[0]:.2f}, threads {a.threads}, {a.steps} timed steps after {a.warm}, "
          f"{a.repeats} alternating repeats")
    results = []
    codes = ("pysph",) + OURS
    with tempfile.TemporaryDirectory() as work:
        # compile all once (PySPH's Cython, Taichi's kernels) before anything is timed
        run_round(pysph_py, max(a.dx), 2, 1, a.threads, work)
        for dx in a.dx:
            runs = {c: [] for c in codes}
            for k in range(a.repeats):
                for code, r in zip(codes, run_round(pysph_py, dx, a.steps, a.warm, a.threads,
                                                    work, first=k)):
                    runs[code].append(r)
            row = {"dx": dx}
            # the table's medians: over the rounds kept for the ratios (all where none is)
            keep, row["medians over kept rounds"] = kept_rounds(runs["pysph"], a.threads)
            for code, all_rs in runs.items():
                rs = [all_rs[k] for k in keep]
                row[code] = {
                    "particles": rs[0]["particles"], "fluid": rs[0]["fluid"],
                    "psps": statistics.median(r["particles"] * r["steps"] / r["seconds"]
                                              for r in rs),
                    "fluid_psps": statistics.median(fluid_rate(r) for r in rs),
                    "cpu_per_wall": statistics.median(r["cpu"] / r["seconds"] for r in rs),
                    "interactions": statistics.median(r["pairs"] * r["steps"] / r["seconds"]
                                                      for r in rs) if "pairs" in rs[0] else None,
                    "seconds": [round(r["seconds"], 3) for r in all_rs]}
            # the ratio within each round (ours / PySPH of the same round: the machine's speed
            # drifts between rounds for both codes); a round whose PySPH run did not run on
            # its threads is left out of the ratios
            row["pysph off its threads"] = [k + 1 for k, r in enumerate(runs["pysph"])
                                            if off_threads(r, a.threads)]
            for code in OURS:
                per = [fluid_rate(o) / fluid_rate(p) for o, p in zip(runs[code], runs["pysph"])]
                kept = [q for k, q in enumerate(per) if k + 1 not in row["pysph off its threads"]]
                row["round ratios " + code] = [round(q, 4) for q in per]
                row["ratio " + code] = statistics.median(kept) if kept else None
                row["ratio range " + code] = (min(kept), max(kept)) if kept else None
                row["target met " + code] = (row["ratio " + code] >= TARGET_RATIO
                                             if kept else None)
            results.append(row)
    print(f"{'dx':>6} {'code':>33} {'particles':>9} {'fluid':>7} {'M p-steps/s':>11} "
          f"{'M fluid p-steps/s':>17} {'M interactions/s':>16} {'CPU/wall':>8} "
          f"{'seconds per run':>24}")
    for r in results:
        left = r["pysph off its threads"]
        n = len(r["pysph"]["seconds"])
        if left:
            print(f"{'':>6} {'(medians over':>33} "
                  + (f"the {n - len(left)} of {n} rounds kept for the ratios; seconds per "
                     f"run: every round, * left out)" if r["medians over kept rounds"] else
                     f"all {n} rounds: none was kept for the ratios)"))
        for code in codes:
            c = r[code]
            inter = f"{c['interactions'] / 1e6:.1f}" if c["interactions"] else "-"
            flag = ""
            if code == "pysph" and r["pysph off its threads"]:
                flag = (f"  <- PySPH did not run on its threads in round(s) "
                        f"{', '.join(map(str, r['pysph off its threads']))} (CPU/wall "
                        f"< {0.75 * a.threads:g}): left out of the ratios")
            print(f"{r['dx']:>6} {code:>33} {c['particles']:>9} {c['fluid']:>7} "
                  f"{c['psps'] / 1e6:>11.3f} {c['fluid_psps'] / 1e6:>17.3f} {inter:>16} "
                  f"{c['cpu_per_wall']:>8.2f} {seconds(c['seconds'], left):>24}{flag}")
        for code in OURS:
            per = " ".join(f"{q:.2f}{'*' if k + 1 in left else ''}"
                           for k, q in enumerate(r["round ratios " + code]))
            if r["ratio " + code] is None:
                what = "none: PySPH ran off its threads in every round"
            else:
                lo, hi = r["ratio range " + code]
                what = (f"{r['ratio ' + code]:.2f} (median of {n - len(left)} round ratios, "
                        f"range {lo:.2f}-{hi:.2f})")
            print(f"{'':>6} {'ratio':>33} {code} / PySPH of the same round: {what}; fluid "
                  f"particle-steps/s; per round: {per}"
                  + ("  (* PySPH off its threads, left out)" if left else ""))
            print(f"{'':>6} {'target':>33} {target_verdict(r['ratio ' + code], a.threads)}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f, indent=1)
    return results


TARGET_RATIO = 3.0  # issue 17: at least 3x PySPH's particle-steps/s on 2 threads, each integrator


def target_verdict(ratio, threads):
    """The issue's target judged on a median round ratio: 'met' or 'NOT met', and what the
    run was if it is not the target's (2 threads)."""
    if ratio is None:
        return f">= {TARGET_RATIO:g}x PySPH: not judged (no round kept)"
    verdict = "met" if ratio >= TARGET_RATIO else "NOT met"
    where = "" if threads == 2 else f" (this run on {threads} threads; the target is on 2)"
    return f">= {TARGET_RATIO:g}x PySPH on 2 threads: {verdict} ({ratio:.2f}x){where}"


def seconds(values, left):
    """The seconds of each round's run, a round left out of the ratios marked *."""
    return "[" + ", ".join(f"{v:g}{'*' if k + 1 in left else ''}"
                           for k, v in enumerate(values)) + "]"


def _script(argv=None):
    main(argv)
    return 0


if __name__ == "__main__":
    sys.exit(refused("pysph_compare.py", _script))
