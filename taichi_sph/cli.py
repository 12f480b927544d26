"""Command line: taichi-sph scenes|run|render|status|export|study|validate|convergence.

    taichi-sph scenes [SCENE]
    taichi-sph run SCENE [--set key=value ...] --out DIR [--overwrite] [--arch cpu] [--quiet]
    taichi-sph run --restart DIR [--set t_end=T] [--out DIR2]     (continue a run)
    taichi-sph render DIR [--field pressure] [--roi x0 y0 x1 y1] [--size W H] [--every K]
                          [--range VMIN VMAX | --range PHASE=VMIN:VMAX ...] [--scale log ...]
    taichi-sph status DIR                     (where a run stands, running or not)
    taichi-sph export DIR --csv [--out FOLDER]   (body series and sensors as CSV)
    taichi-sph study SCENE --sweep KEY=V1,V2,... [--set KEY=VALUE] --out DIR  (error vs cost)
    taichi-sph validate [--level smoke|quick|full] [--case NAME] --out DIR  (the report)
    taichi-sph convergence --runs RUNS --out DIR [--run-missing]   (oger2005's headline table)
    taichi-sph --version

Bad input (unknown scene or key, wrong type, value out of range, an --out that cannot be
written or already holds a run, a resolution too fine for the memory, a t_end at or before
the scene's start) exits with code 2, one line naming the parameter, and writes nothing.
The keys `--set` accepts, their units, ranges and help come from scenes/model.py's field
specs and scenes/library.py's PARAMS (the same table `taichi-sph scenes SCENE` prints).
"""
import argparse
import os
import sys
import warnings

from .core.errors import SceneError, SimulationError


def parse_settings(scene_name, pairs):
    """{key: value} from --set key=value pairs, each value converted to the type of the
    key's default; SceneError for a key scene_name does not take (scenes.library.
    parameter_table: the builder's parameters, the settable Scene fields, <phase>.attr)."""
    from .scenes.library import parameter_table, parse_value
    known = {r["key"]: r["type_default"] for r in parameter_table(scene_name)}
    out = {}
    for pair in pairs or []:
        if "=" not in pair:
            raise SceneError("--set", pair, "key=value")
        k, v = pair.split("=", 1)
        k = k.strip()
        if k not in known:
            raise SceneError(k, v, f"a parameter of scene {scene_name}: {sorted(known)} "
                             f"(taichi-sph scenes {scene_name} describes them)")
        out[k] = parse_value(k, v.strip(), known[k])
    return out


def cmd_scenes(args):
    """All scenes with their parameters, or one scene (args.name) with each parameter's
    default, unit, allowed values and meaning."""
    from .scenes.library import SCENES, parameter_table, scene_builder, scenes_markdown
    if args.markdown:
        if args.name is not None:  # it would print every scene, ignoring the name
            raise SceneError("--markdown", args.name, "no scene name with it (it prints every "
                             "scene: docs/scenes.md; `taichi-sph scenes NAME` prints one)")
        print(scenes_markdown(), end="")
        return 0
    if args.name is not None:
        doc = (scene_builder(args.name).__doc__ or "").strip()
        print(f"{args.name}: {doc}\n")
        for r in parameter_table(args.name):
            print(f"    {r['key']:<22} {str(r['default']):<24} [{r['unit']}]  ({r['where']})")
            print(f"        {r['help']}; allowed: {r['allowed']}" if r["help"] else
                  f"        allowed: {r['allowed']}")
        return 0
    for name in SCENES:
        doc = (SCENES[name].__doc__ or "").strip().splitlines()[0]
        print(f"{name}: {doc}")
        for r in parameter_table(name):
            print(f"    {r['key']:<22} {str(r['default']):<24} [{r['unit']}]  ({r['where']})")
        print()
    return 0


RESTART_SETTINGS = {"t_end": 0.0, "output_interval": 0.0}


def check_compression(value):
    from .io.hdf5 import check_compression as check
    return check(value)


def check_progress_every(value):
    """--progress-every: finite seconds > 0 (checked before anything runs, --quiet or not:
    sim.run would refuse it only after the solver is built, naming its own `progress`)."""
    import math
    if not (value > 0 and math.isfinite(value)):
        raise SceneError("--progress-every", value, "seconds > 0 between progress lines "
                         "(finite)")
    return value


def cmd_status(args):
    """Where the run in DIR stands (io/status.py), from its files, running or not."""
    from .io.status import describe
    print("\n".join(describe(args.dir)))
    return 0


def cmd_export(args):
    """The body series (and hull pressure sensors) of DIR's run as CSV (io/export.py)."""
    if not args.csv:
        raise SceneError("format", None, "--csv (the export format there is)")
    from .io.export import export_csv
    if args.out is not None:  # a file, under a file, a link to nothing: before anything
        from .preflight import check_out_folder
        check_out_folder(args.out, overwrite=True, name="--out")
    paths = export_csv(args.dir, out=args.out, overwrite=args.overwrite)
    if not args.quiet:
        print("wrote " + ", ".join(paths))
    return 0


def version_text():
    """taichi-sph's version and those of the libraries its files depend on (read from
    the installed packages' metadata: nothing is imported)."""
    from importlib import metadata
    from .version import __version__
    libs = []
    for name in ("taichi", "numpy", "h5py"):
        try:
            libs.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            libs.append(f"{name} not installed")
    return f"taichi-sph {__version__} ({', '.join(libs)})"


def add_io_commands(sub):
    """The status and export subcommands (issue 18, issue 16)."""
    s = sub.add_parser("status", help="where a run stands (time, steps, speed, bodies, "
                       "error), from its files, running or not")
    s.add_argument("dir", metavar="DIR", help="run folder (holding status.json / run.h5)")
    e = sub.add_parser("export", help="write a run's body series (and sensors) as CSV")
    e.add_argument("dir", metavar="DIR", help="run folder holding run.h5")
    e.add_argument("--csv", action="store_true", help="CSV files, one per body")
    e.add_argument("--out", metavar="FOLDER", help="output folder (default DIR/export)")
    e.add_argument("--overwrite", action="store_true", help="replace files of the same names "
                   "in --out (those of an earlier export in DIR/export are replaced anyway)")
    e.add_argument("--quiet", action="store_true")


def cmd_restart(args):
    """Continue DIR's run from the last snapshot of DIR/run.h5, appending to it (or, with
    --out, into a new run.h5 there); only t_end and output_interval may be changed."""
    if args.scene is not None:
        raise SceneError("scene", args.scene, "no scene with --restart (the run's scene is "
                         "read from DIR/run.h5)")
    from .scenes.library import parse_value
    from .io.runfile import run_file, same_file
    over = {}
    for pair in args.set or []:
        if "=" not in pair:
            raise SceneError("--set", pair, "key=value")
        k, v = (t.strip() for t in pair.split("=", 1))
        if k not in RESTART_SETTINGS:
            raise SceneError(k, v, f"one of {sorted(RESTART_SETTINGS)} (a continued run keeps "
                             f"its scene)")
        over[k] = parse_value(k, v, RESTART_SETTINGS[k])
    check_compression(args.compression)
    check_progress_every(args.progress_every)
    # --out before the run is loaded (loading builds the solver); a --restart without a
    # run.h5 is left to from_snapshot, which names --restart
    src = os.path.abspath(run_file(args.restart))
    out = args.out or os.path.dirname(src)
    if os.path.isfile(src):
        from .preflight import check_out_folder
        check_out_folder(out, overwrite=args.overwrite, name="--out",
                         append=same_file(os.path.join(out, "run.h5"), src))
    from .simulation import Simulation
    sim = Simulation.from_snapshot(args.restart, arch=args.arch, **over)
    sim.scene.validate()
    t_end, src = sim.scene.t_end, sim.restarted["path"]
    if sim.time >= t_end - 1e-12:  # (into another --out too: a copy that ran no step,
        if not args.quiet:          # its status 't = 0.40 of t_end = 0.3', is no continuation)
            print(f"{src} is already at t = {sim.time:.4f} s >= t_end = {t_end:.4f} s: "
                  f"nothing to do, nothing written (--set t_end=... continues it further)")
        return 0
    t_start, steps0, k = sim.time, sim.steps, sim.restarted["index"]
    sim.run(out=out, progress=_progress(args), overwrite=args.overwrite,
            compression=args.compression)
    if not args.quiet:
        n = sim.steps - steps0
        print(f"continued {src} from snapshot {k} (t = {t_start:.4f} s, step {steps0}) to "
              f"t = {sim.time:.4f} s: {n} steps, {sim.solver.n} particles, "
              f"{sim.wall_seconds:.1f} s wall, "
              f"{n * sim.solver.n / max(sim.wall_seconds, 1e-9) / 1e6:.2f} M particle-steps/s; "
              f"wrote {os.path.join(out, 'run.h5')}")
    return 0


def cmd_run(args):
    from .scenes.library import build, scene_builder
    if args.restart is not None:
        return cmd_restart(args)
    if args.scene is None:
        raise SceneError("scene", None, "a scene name (taichi-sph scenes lists them), or "
                         "--restart DIR")
    scene_builder(args.scene)  # before --out: the first thing wrong is the scene
    if args.out is None:
        raise SceneError("--out", None, "an output folder: --out DIR")
    settings = parse_settings(args.scene, args.set)
    scene = build(args.scene, **settings)
    scene.validate()
    from .preflight import check_memory, check_out_folder
    check_memory(scene)  # (validate is cheap at any spacing: nothing in it scans at dx)
    out = args.out
    check_out_folder(out, overwrite=args.overwrite, name="--out")
    from .simulation import Simulation
    check_compression(args.compression)
    check_progress_every(args.progress_every)
    sim = Simulation(scene, arch=args.arch)
    sim.run(out=out, progress=_progress(args), overwrite=args.overwrite,
            compression=args.compression)
    if not args.quiet:
        print(f"wrote {os.path.join(out, 'run.h5')}: {sim.steps} steps, "
              f"t = {sim.time:.4f} s, {sim.solver.n} particles, {sim.wall_seconds:.1f} s wall, "
              f"{sim.steps * sim.solver.n / max(sim.wall_seconds, 1e-9) / 1e6:.2f} M "
              f"particle-steps/s")
        c = sim.corrections
        if any(c["kept_out"].values()):
            kept = ", ".join(f"{k} {v}" for k, v in c["kept_out"].items())
            print(f"corrections: particles put back out of bodies: {kept}")
    return 0


def _progress(args):
    """--quiet: none; a bar on a terminal; otherwise (a log file, a pipe) a plain line every
    --progress-every seconds."""
    if args.quiet:
        return False
    from .progress import choose_mode
    return "bar" if choose_mode(True) == "bar" else args.progress_every


def cmd_render(args):
    from .render import check_movie, render_run
    movie = check_movie(args.movie)
    view = render_view_options(args)
    try:
        paths = render_run(args.dir, field=args.field, roi=args.roi, size=tuple(args.size),
                           every=args.every, movie=movie, fps=args.fps, out=args.out, **view)
    except SceneError as e:
        if e.parameter == "vrange":  # render_run's name for what --range gave
            raise SceneError("range", e.value, e.allowed) from None
        raise
    if not args.quiet:
        folder = os.path.dirname(paths[0]) if paths else args.out
        movie = "" if movie == "none" else f" and movie.{movie}"
        print(f"wrote {len(paths)} frames{movie} to {folder}")
    return 0


RANGE_FORMS = ("VMIN VMAX (every colour bar) or PHASE=VMIN:VMAX (one phase's bar, "
               "repeatable; PHASE a phase name such as water or air, or its index), "
               "finite numbers with VMIN < VMAX")


def _number(name, text, allowed):
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise SceneError(name, text, allowed) from None
    if v != v or v in (float("inf"), float("-inf")):
        raise SceneError(name, text, allowed)
    return v


def _pair(name, shown, lo, hi):
    """(lo, hi) of two numbers with lo < hi; SceneError naming `shown` (what was given)."""
    try:
        lo, hi = _number(name, lo, RANGE_FORMS), _number(name, hi, RANGE_FORMS)
    except SceneError:
        raise SceneError(name, shown, RANGE_FORMS) from None
    if not hi > lo:
        raise SceneError(name, shown, RANGE_FORMS)
    return lo, hi


def parse_ranges(groups):
    """--range as given (a list per use of the flag) -> render's vrange: None, (vmin, vmax)
    for every colour bar, or {phase name or index: (vmin, vmax)}; SceneError('range')."""
    if not groups:
        return None
    tokens = [t for g in groups for t in g]
    if not any("=" in t for t in tokens):
        if len(groups) != 1 or len(tokens) != 2:
            raise SceneError("range", " ".join(tokens), RANGE_FORMS)
        return _pair("range", " ".join(tokens), *tokens)
    out = {}
    for t in tokens:
        key, _, value = t.partition("=")
        key = key.strip()
        if not key or ":" not in value:
            raise SceneError("range", t, RANGE_FORMS)
        lo, _, hi = value.partition(":")
        key = int(key) if key.isdigit() else key
        if key in out:  # which one would be drawn? (as a phase named and indexed: refused)
            raise SceneError("range", t, f"one range for each phase ({key} is given two)")
        out[key] = _pair("range", t, lo, hi)
    return out


def add_render_view_options(d):
    """The render command's colour-scale and interface options (render.Canvas); their
    values are checked by render_view_options and Canvas (one line, exit code 2)."""
    d.add_argument("--range", nargs="+", action="append", metavar="RANGE",
                   help="colour range, fixed over the frames: VMIN VMAX for every bar, or "
                        "PHASE=VMIN:VMAX for one phase's bar (repeatable, e.g. --range "
                        "water=-2e5:3e5 --range air=-3000:3000; PHASE a phase name or index; "
                        "the other bars stay automatic); automatic: per bar, the widest over "
                        "the frames of the range each frame would take alone (--clip of "
                        "the phase's visible pixels outside it, the fluid a body covers not "
                        "counted; symmetric for pressure)")
    d.add_argument("--scale", metavar="linear|symmetric|log",
                   help="colour scale (default: symmetric about the background pressure for "
                        "pressure, else linear)")
    d.add_argument("--linthresh", metavar="VALUE",
                   help="with --scale log: the width of its linear part about the centre, in "
                        "the field's unit (default: 1/100 of the range)")
    d.add_argument("--clip", metavar="FRACTION",
                   help="the fraction of a phase's visible pixels an automatic range "
                        "leaves beyond its bar, per frame (0 <= FRACTION < 0.5; "
                        "default 0.01)")
    d.add_argument("--phases", default="auto", metavar="auto|separate|together",
                   help="a colour bar per fluid phase (separate; auto: for pressure with "
                        "several phases) or one for all")
    d.add_argument("--interface", default="line", metavar="line|particles|none",
                   help="free surface / interface: a thin line, the particles, or nothing")


def render_view_options(args):
    """render_run keywords from the render options; SceneError naming the option."""
    view = {"vrange": parse_ranges(args.range), "scale": args.scale, "phases": args.phases,
            "interface": args.interface}
    if args.clip is not None:
        view["clip"] = _number("clip", args.clip, "a fraction in [0, 0.5) of the visible "
                               "pixels allowed outside an automatic colour range")
    if args.linthresh is not None:
        v = _number("linthresh", args.linthresh, "a value > 0 (the log scale's linear part)")
        if args.scale != "log":
            raise SceneError("linthresh", v, "a value with --scale log (the log scale's "
                             "linear part; the other scales have none)")
        view["linthresh"] = v
    return view


def cmd_study(args):
    from .lab.study import run_study
    fixed = parse_settings(args.scene, [p for p in args.set if not p.startswith("zones=")])
    for p in args.set:
        if p.startswith("zones="):
            fixed["zones"] = p.split("=", 1)[1]
    res = run_study(args.scene, args.sweep, fixed=fixed, out=args.out, combine=args.combine,
                    arch=args.arch, progress=None if args.quiet else print,
                    repeat=args.repeat, scheduler=args.scheduler, workers=args.workers)
    if not args.quiet:
        print(res.table())
        print("wrote " + ", ".join(res.files.values()))
    return 0


def cmd_validate(args):
    from .lab.validate import run_validation
    report = run_validation(level=args.level, out=args.out, arch=args.arch,
                            cases=args.case or None, progress=None if args.quiet else print)
    if not args.quiet:
        print(f"wrote {report['path']}: {report['passed']}/{report['total']} cases pass")
    return 0 if report["passed"] == report["total"] else 1


def cmd_convergence(args):
    """taichi-sph convergence: the headline case's convergence table (lab/headline.py)."""
    from .lab.headline import headline_convergence
    res = headline_convergence(args.runs, args.resolutions, out=args.out,
                               run_missing=args.run_missing, arch=args.arch,
                               progress=None if args.quiet else print)
    if not args.quiet:
        from .lab.headline import markdown
        print(markdown(res, [r for r in args.resolutions.split(",") if r]))
        print("wrote " + ", ".join(res["files"].values()))
    return 0


def add_convergence_parser(sub):
    cv = sub.add_parser("convergence", help="oger2005 with and without air at coarse, medium, "
                        "fine: peak load, times, keel overpressure, observed orders, from run "
                        "folders RUNS/oger2005_<resolution>_<air|water>")
    cv.add_argument("--runs", metavar="DIR", required=True,
                    help="folder of the run folders (analysed as they are; not re-run)")
    cv.add_argument("--resolutions", default="coarse,medium,fine", metavar="R1,R2,...")
    cv.add_argument("--run-missing", action="store_true",
                    help="run the missing runs first (fine takes hours on a CPU)")
    cv.add_argument("--out", metavar="DIR", required=True,
                    help="writes DIR/convergence.md, .csv, .json, .png")
    cv.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "vulkan"])
    cv.add_argument("--quiet", action="store_true")


class OneLineParser(argparse.ArgumentParser):
    """argparse whose own errors (a value of the wrong type, a choice not offered, an
    unknown option) are one line and exit code 2, like a SceneError, instead of the usage
    block (its subcommands' parsers are of this class too)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def _one_line_warning(seen):
    """warnings.showwarning for the command line: 'taichi-sph: warning: <text>' on stderr,
    each text once (no source line: the user did not write it)."""
    def show(message, category, filename, lineno, file=None, line=None):
        text = str(message)
        if text not in seen:
            seen.add(text)
            print(f"taichi-sph: warning: {text}", file=sys.stderr)
    return show


def main(argv=None):
    ap = OneLineParser(prog="taichi-sph", description=__doc__.splitlines()[0])
    ap.add_argument("--version", action="version", version=version_text())
    sub = ap.add_subparsers(dest="cmd", required=True)
    sc = sub.add_parser("scenes", help="list scenes with their parameters, defaults and "
                        "units; with SCENE: that scene's parameters with allowed values and "
                        "meaning")
    sc.add_argument("name", nargs="?", metavar="SCENE")
    sc.add_argument("--markdown", action="store_true", help="print docs/scenes.md (every "
                    "scene's parameters as Markdown tables)")
    r = sub.add_parser("run", help="run a scene, write DIR/run.h5 (or continue one: "
                       "--restart DIR)")
    r.add_argument("scene", nargs="?")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", default=[],
                   help="override a scene parameter (repeatable; with --restart only t_end "
                        "and output_interval)")
    r.add_argument("--out", metavar="DIR", help="output folder (with --restart: default DIR "
                   "itself, appending to its run.h5)")
    r.add_argument("--restart", metavar="DIR", help="continue the run in DIR from the last "
                   "snapshot of DIR/run.h5")
    r.add_argument("--overwrite", action="store_true", help="replace the run.h5 already "
                   "in --out (without it a folder holding a run is refused)")
    r.add_argument("--progress-every", type=float, default=10.0, metavar="SECONDS",
                   help="seconds between progress lines when stderr is not a terminal")
    r.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "vulkan"])
    r.add_argument("--compression", default="gzip", metavar="gzip|none",
                   help="snapshot compression: gzip (+ shuffle, the default) or none")
    r.add_argument("--quiet", action="store_true")
    d = sub.add_parser("render", help="draw PNG frames (and an MP4) of a saved run's snapshots")
    d.add_argument("dir", metavar="DIR", help="run folder holding run.h5")
    d.add_argument("--field", default="pressure",
                   help="colour by: pressure, density, speed, velocity_x, phase, ...")
    d.add_argument("--roi", type=float, nargs=4, metavar=("X0", "Y0", "X1", "Y1"),
                   help="region of interest [m] (default: all particles)")
    d.add_argument("--size", type=int, nargs=2, metavar=("W", "H"), default=[1280, 720])
    d.add_argument("--every", type=int, default=1, metavar="K", help="every K-th snapshot")
    d.add_argument("--movie", default="auto", choices=["auto", "gif", "mp4", "none"],
                   help="movie of the frames (auto, the default: mp4 with imageio-ffmpeg, "
                        "else gif)")
    add_render_view_options(d)
    d.add_argument("--fps", type=float, default=10.0,
                   help="frames per second of the movie (0.01 to 100; default 10)")
    d.add_argument("--out", metavar="FOLDER", help="frames folder (default DIR/frames)")
    d.add_argument("--quiet", action="store_true")
    st = sub.add_parser("study", help="speed against accuracy: sweep settings of a scene, "
                        "time each run and score it against the scene's reference")
    st.add_argument("scene")
    st.add_argument("--sweep", action="append", metavar="KEY=V1,V2,...", default=[],
                    help="values of one setting (repeatable; combined as a product)")
    st.add_argument("--set", action="append", metavar="KEY=VALUE", default=[],
                    help="a setting for every run (as for run)")
    st.add_argument("--combine", default="product", choices=["product", "each"],
                    help="product: every combination; each: one sweep at a time")
    st.add_argument("--repeat", type=int, default=1, metavar="N",
                    help="time every run by the fastest of N runs (default 1)")
    st.add_argument("--scheduler", default="auto", metavar="auto|local|none|ADDRESS",
                    help="where the runs go: auto (a local dask cluster when dask is "
                         "installed and there are 2+ runs on the CPU, else this process), "
                         "local, none (this process, one run at a time) or a dask "
                         "scheduler's address [tcp:// or ws://]host:port")
    st.add_argument("--workers", type=int, metavar="N",
                    help="worker processes of the local cluster (default one per core, "
                         "each with Taichi on one thread)")
    st.add_argument("--out", metavar="DIR", required=True,
                    help="writes DIR/study.csv, study.png, convergence.csv, study.json")
    st.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "vulkan"])
    st.add_argument("--quiet", action="store_true")
    va = sub.add_parser("validate", help="run the validation cases, write DIR/validation.md "
                        "with figures, numbers, tolerances and pass/fail")
    va.add_argument("--level", default="quick", choices=["smoke", "quick", "full"])
    va.add_argument("--case", action="append", metavar="NAME",
                    help="only this case (repeatable)")
    va.add_argument("--out", metavar="DIR", required=True)
    va.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "vulkan"])
    va.add_argument("--quiet", action="store_true")
    add_convergence_parser(sub)
    add_io_commands(sub)
    args = ap.parse_args(argv)
    commands = {"scenes": cmd_scenes, "run": cmd_run, "render": cmd_render,
                "study": cmd_study, "validate": cmd_validate,
                "convergence": cmd_convergence, "status": cmd_status, "export": cmd_export}
    try:
        with warnings.catch_warnings():  # a warning as one line, once (the scene is validated
            warnings.showwarning = _one_line_warning(set())  # by the CLI, then the run)
            if args.cmd in commands:
                return commands[args.cmd](args)
    except SceneError as e:
        print(f"taichi-sph: error: {e}", file=sys.stderr)
        return 2
    except SimulationError as e:
        print(f"taichi-sph: simulation stopped: {e}", file=sys.stderr)
        return 3
    except BrokenPipeError:
        if args.cmd not in ("scenes", "status"):  # a run, study or export cut off: not
            raise                                    # a success
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # `scenes | head`,
        return 0                                         # `status DIR | head`: the reader is done
    return 0


if __name__ == "__main__":
    sys.exit(main())
