"""Speed against accuracy, measured: sweeps of one scene's settings, every run timed and
scored against that scene's reference (issue 7).

    from taichi_sph.lab.study import run_study
    res = run_study("zhao1996", {"dx": [0.03, 0.02, 0.015, 0.01], "precision": ["f32", "f64"]},
                    out="study/zhao")
    res.rows          # one dict per run: settings, wall time, particles, steps, error, ...
    res.convergence   # observed orders of convergence with dx (>= 3 resolutions)

    taichi-sph study zhao1996 --sweep dx=0.03,0.02,0.015,0.01 --sweep precision=f32,f64 \
        --out study/zhao

Sweeps combine as a Cartesian product (`combine="product"`, default) or one at a time
around the base settings (`combine="each"`: the first value of every other sweep).  Any
scene parameter, solver field (dx, h_factor, precision, cfl, integrator, delta, viscosity,
...) or phase constant (water.c0) can be swept, plus `zones` (variable h on/off, below).
`delta` also takes on/off (off = 0, on = the scene's default delta, or 0.1 if that is 0).

The error of each run is scored by its scene's Metric (lab/scoring.py, METRICS): against
the scene's reference for the hydrostatic tank and the dam break; for the body scenes
(zhao1996, wedge_entry, oger2005) against the study's converged value
(`judge_against_converged`: the quantity Richardson-extrapolated from the three finest
spacings of the base group where they are monotone, else the finest run's value), so that
the Pareto plot ranks runs by how far they are from the converged answer (the distance
outside the theory band, 0 anywhere inside a band 1.6x wide, is kept as `theory_error`).
Observed orders with resolution are reported when `dx` (or oger2005's `resolution`) is
swept over >= 3 values (analysis/convergence.py).

Timings: `step_s` is the time loop alone (sim.wall_seconds, from the second step on: the
first step compiles the step kernel and is timed as `first_step_s`); `setup_s` is seeding and
loading; `psps` = particles x steps / step_s.  A run that goes unstable is recorded with its
status and message (error = inf) and the study goes on.

Variable h (`zones`): a builder with its own `zones` parameter (oger2005: the paper's
refinement zones, on by default, with `resolution` presets coarse .. paper and dx the finest
spacing) takes it as it is.  Elsewhere `zones=true` on a scene with a body puts the body and
the impact area in one refinement zone at spacing dx and the far field at 2 dx (`refine`),
so the resolution where it matters is that of `dx`; scenes without a body: SceneError
(variable h does not apply).  `dx_fine` in the results is the finest spacing of a run.

Bad input (SceneError before any run starts): an unknown parameter, an empty range, a value
of the wrong type or out of range for any combination, a scene without a reference.

Where the runs go (`scheduler`, lab/parallel.py): in this process one after the other
("none", the default in Python), or side by side on dask.distributed ("local": a
LocalCluster of one-thread workers; "auto": local where dask is installed, the CLI's
default; or a scheduler's ADDRESS), with the same rows in the same order.
"""
import csv
import inspect
import itertools
import json
import math
import os
from dataclasses import dataclass, field

import numpy as np

from ..analysis.convergence import convergence, reference_value, relative_distance
from ..core.errors import SceneError
from ..scenes import library as _scenes
from .cases import _fmt, build_case, refine, run_case, run_row  # noqa: F401 (public here too)
from .figures import plot_study
from .scoring import METRICS

STUDY_KEYS = ("zones",)
RESOLUTION_KEYS = ("dx", "resolution")  # sweeps whose runs differ in resolution


# ------------------------------------------------------------------------------ sweeps
def _known_parameters(scene_name):
    sig = inspect.signature(_scenes.SCENES[scene_name]).parameters
    known = {p: (sig[p].default if p in sig else d)
             for p, d, _, _ in _scenes.scene_parameters(scene_name)}
    return known


def _parse(key, value, default, scene_name):
    from ..scenes.library import parse_value
    if key == "zones":
        if isinstance(value, bool):
            return value
        return parse_value(key, str(value), False)
    if key == "delta" and isinstance(value, str) and value.lower() in ("on", "off"):
        return value.lower()
    if isinstance(value, str):
        return parse_value(key, value.strip(), default)
    if isinstance(default, bool) and not isinstance(value, bool):
        raise SceneError(key, value, "true or false")
    if isinstance(default, (int, float)) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(key, value, f"a number (default {default!r})")
    return value


def parse_sweeps(scene_name, sweeps):
    """{key: [values]} from a dict {key: values or 'v1,v2'} or a list of 'key=v1,v2,...'
    strings; SceneError on an unknown key, an empty range or a value of the wrong type."""
    _scenes.scene_builder(scene_name)
    if scene_name not in METRICS:
        raise SceneError("scene", scene_name, f"a scene with a reference to measure the error "
                         f"against: one of {sorted(METRICS)}")
    known = _known_parameters(scene_name)
    items = []
    if isinstance(sweeps, dict):
        items = list(sweeps.items())
    else:
        for s in sweeps or []:
            if not isinstance(s, str) or "=" not in s:
                raise SceneError("--sweep", s, "key=v1,v2,...")
            k, v = s.split("=", 1)
            items.append((k.strip(), v))
    if not items:
        raise SceneError("--sweep", None, "at least one sweep key=v1,v2,...")
    out = {}
    for k, vals in items:
        if k not in known and k not in STUDY_KEYS:
            raise SceneError(k, vals, f"a parameter of scene {scene_name}: "
                             f"{sorted(set(known) | set(STUDY_KEYS))}")
        if k in out:
            raise SceneError(k, vals, "swept once (this key is given twice)")
        if isinstance(vals, str):
            vals = [v for v in (t.strip() for t in vals.split(",")) if v != ""]
        elif not isinstance(vals, (list, tuple)):
            vals = [vals]
        if len(vals) == 0:
            raise SceneError(k, vals, "a range of at least one value (key=v1,v2,...)")
        parsed = [_parse(k, v, known.get(k), scene_name) for v in vals]
        if len(set(map(repr, parsed))) != len(parsed):
            raise SceneError(k, vals, "distinct values")
        out[k] = parsed
    return out


def combinations(sweeps, combine="product"):
    keys = list(sweeps)
    if combine == "product":
        return [dict(zip(keys, vals)) for vals in itertools.product(*sweeps.values())]
    if combine == "each":
        base = {k: v[0] for k, v in sweeps.items()}
        out, seen = [], set()
        for k in keys:
            for v in sweeps[k]:
                c = dict(base, **{k: v})
                r = repr(sorted(c.items()))
                if r not in seen:
                    seen.add(r)
                    out.append(c)
        return out
    raise SceneError("combine", combine, "product or each")


# ------------------------------------------------------------------------------ study
@dataclass
class StudyResult:
    scene: str
    sweeps: dict
    rows: list = field(default_factory=list)
    convergence: list = field(default_factory=list)
    files: dict = field(default_factory=dict)
    band: tuple = None
    reference: tuple = None  # (converged value, "extrapolated" | "finest") for body scenes

    def table(self):
        return format_table(self)


def run_study(scene_name, sweeps, fixed=None, out=None, combine="product", arch="cpu",
              progress=print, plot=True, repeat=1, scheduler="none", workers=None):
    """Run every combination of `sweeps` for scene `scene_name` and score each against the
    scene's reference.  sweeps: {key: [values]} (or 'key=v1,v2' strings); fixed: settings
    applied to every run ({key: value}, as --set).  Writes out/study.csv, out/study.png,
    out/convergence.csv and out/study.json when `out` is given.  Every combination is built
    and validated before the first run (SceneError on bad input).  repeat > 1: every run
    that succeeds is run again (repeat times in all) and timed by its fastest run (the
    results are those of the first; on a shared machine timings vary by tens of %).
    scheduler: where the cases run (lab/parallel.py): "none" (in this process, the default
    here), "local" (a dask LocalCluster of `workers` processes, one per core by default),
    "auto" (local where dask.distributed is installed, the arch is cpu and there are two
    cases or more; the CLI's default) or the ADDRESS of a dask scheduler; the rows are the
    same, in the same order."""
    from . import parallel
    if not (isinstance(repeat, int) and repeat >= 1):
        raise SceneError("repeat", repeat, "an integer >= 1")
    parallel.plan(scheduler, workers, arch)  # a bad value is refused before anything else
    sweeps = parse_sweeps(scene_name, sweeps)
    known = _known_parameters(scene_name)
    fixed_parsed = {}
    for k, v in (fixed or {}).items():
        if k not in known and k not in STUDY_KEYS:
            raise SceneError(k, v, f"a parameter of scene {scene_name}: "
                             f"{sorted(set(known) | set(STUDY_KEYS))}")
        if k in sweeps:  # the sweep's values would silently replace it in every run
            raise SceneError(k, v, f"a setting that is not also swept (--sweep {k}=... "
                             "gives its values; drop one of the two)")
        fixed_parsed[k] = _parse(k, v, known.get(k), scene_name)
    combos = combinations(sweeps, combine)
    cases = []
    for c in combos:  # all validated before any run
        try:
            cases.append((c, *build_case(scene_name, c, fixed_parsed)))
        except SceneError as e:
            raise SceneError(e.parameter, e.value,
                             f"{e.allowed} (in the sweep combination {_label(c)})") from None
    if out is not None:
        _check_out(out)
    where = parallel.plan(scheduler, workers, arch, len(cases))
    res = StudyResult(scene_name, sweeps)
    try:
        with parallel.engine(where) as client:  # connected (or refused) before any run
            if client is None:
                _run_cases(res, cases, arch, repeat, progress, out)
            else:
                if progress:
                    progress(f"  {len(cases)} runs on {where.describe()}")
                _run_cases_on(client, res, cases, fixed_parsed, arch, repeat, progress, out)
    finally:  # what ran is kept, also when a run raises something else than SimulationError
        res.band = next((c[2].band for c in cases if c[2].band), None)
        if METRICS[scene_name].converged:
            res.reference = judge_against_converged(res.rows, list(sweeps))
        res.convergence = convergence(res.rows, list(sweeps),
                                      METRICS[scene_name].convergence_keys)
        if out is not None and res.rows:
            write_outputs(res, out, plot=plot and len(res.rows) == len(cases))
    return res


def judge_against_converged(rows, keys):
    """Body scenes: every ok run's `error` becomes |quantity - q_ref| / |q_ref|, q_ref the
    converged value of the base group (the runs sharing the first run's settings other than
    the resolution): Richardson-extrapolated from its three finest spacings where they are
    monotone, else its finest run's value (analysis/convergence.reference_value).  The band
    distance the metric computed stays as `theory_error`.  Returns (q_ref, how)."""
    others = [k for k in keys if k not in RESOLUTION_KEYS]
    ok = [r for r in rows if r["status"] == "ok"]
    if not ok:
        return math.nan, "none"
    base = [r for r in ok if all(r.get(k) == ok[0].get(k) for k in others)]
    q_ref, how = reference_value([float(r["dx_fine"]) for r in base],
                                 [float(r["quantity"]) for r in base])
    for r in rows:
        r["error"] = relative_distance(float(r["quantity"]), q_ref) if r["status"] == "ok" \
            else math.inf
        r["reference"] = q_ref
    return q_ref, how


def _run_cases(res, cases, arch, repeat, progress, out):
    for i, (c, scene, metric, msgs) in enumerate(cases):
        row = run_row(i, c, scene, metric, msgs, arch, repeat)
        res.rows.append(row)
        if progress:
            progress(_progress_line(row, len(cases), list(res.sweeps)))
        if out is not None and i + 1 < len(cases):  # the CSV so far: a killed study keeps it
            write_outputs(res, out, plot=False)


def _run_cases_on(client, res, cases, fixed, arch, repeat, progress, out):
    """The cases on a dask cluster (lab/parallel.py): the rows kept in run order whatever
    order they finish in; the CSV so far rewritten after each, as in-process."""
    from .parallel import run_cases  # a dask cluster only when asked for

    def done(i, row, band):
        if band is not None:
            cases[i][2].band = band
        res.rows.append(row)
        res.rows.sort(key=lambda r: r["run"])
        if progress:
            progress(_progress_line(row, len(cases), list(res.sweeps)))
        if out is not None and len(res.rows) < len(cases):
            write_outputs(res, out, plot=False)
    run_cases(client, res.scene, cases, fixed, arch, repeat, done)


def _check_out(out):
    """--out: a folder that can be made and written (preflight.check_out_folder: not a file,
    not under a file or a link to nothing), checked before the first run; a study writes
    its CSV after the first run, where os.makedirs raised a traceback for these."""
    from ..preflight import check_out_folder
    check_out_folder(out, overwrite=True, name="--out")


def _label(c):
    return ", ".join(f"{k}={v}" for k, v in c.items())


def _progress_line(r, total, keys):
    what = " ".join(f"{k}={r[k]}" for k in keys)
    msg = f"  [{r['run'] + 1}/{total}] {what}: {r['status']}, {r.get('particles')} particles, " \
          f"{r['steps']} steps, {r['step_s']:.1f} s, {r['psps'] / 1e6:.2f} M p-steps/s, " \
          f"{'theory error' if 'theory_error' in r else 'error'} {r['error']:.4g}, " \
          f"quantity {r['quantity']:.5g}"
    if r["status"] != "ok":
        msg += f" ({r.get('message', '')})"
    return msg


# ------------------------------------------------------------------------------ analysis
def format_table(res):
    keys = list(res.sweeps)
    cols = keys + ["status", "particles", "steps", "step_s", "psps", "error", "quantity"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in res.rows:
        vals = []
        for c in cols:
            v = r.get(c, "")
            if c == "psps":
                v = f"{v / 1e6:.3f} M" if isinstance(v, float) and np.isfinite(v) else v
            elif isinstance(v, float):
                v = f"{v:.4g}"
            vals.append(str(v))
        lines.append("| " + " | ".join(vals) + " |")
    for c in res.convergence:
        g = _label(c["group"]) or "all"
        orders = ", ".join(f"{t['order']:.2f}" for t in c["richardson"])
        lines.append(f"\nconvergence of {c['key']} ({g}): dx "
                     f"{[round(v, 6) for v in c['dx']]} -> "
                     f"{[round(v, 5) for v in c['quantity']]}; Richardson order(s) {orders}"
                     f" (finest three: {c['order_richardson_finest']:.2f}, extrapolated "
                     f"{c['extrapolated']:.5g}); fit of |q - q_extrapolated|: "
                     f"{c['order_fit_quantity']:.2f}; fit of |q - q_finest|: "
                     f"{c['order_fit_finest']:.2f}; fit of the error vs the reference: "
                     f"{c['order_fit_error']:.2f}")
    return "\n".join(lines)


# ------------------------------------------------------------------------------ output
def write_outputs(res, out, plot=True):
    os.makedirs(out, exist_ok=True)
    cols = []
    for r in res.rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    path = os.path.join(out, "study.csv")
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for r in res.rows:
            w.writerow(r)
    res.files["csv"] = path
    cpath = os.path.join(out, "convergence.csv")
    with open(cpath, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["group", "key", "dx", "quantity", "error", "order_richardson_successive",
                    "order_richardson_finest", "extrapolated", "order_fit_quantity",
                    "order_fit_finest", "order_fit_error"])
        for c in res.convergence:
            w.writerow([_label(c["group"]), c["key"], " ".join(f"{v:.6g}" for v in c["dx"]),
                        " ".join(f"{v:.6g}" for v in c["quantity"]),
                        " ".join(f"{v:.6g}" for v in c["error"]),
                        " ".join(f"{t['order']:.3f}" for t in c["richardson"]),
                        f"{c['order_richardson_finest']:.3f}", f"{c['extrapolated']:.6g}",
                        f"{c['order_fit_quantity']:.3f}", f"{c['order_fit_finest']:.3f}",
                        f"{c['order_fit_error']:.3f}"])
    res.files["convergence"] = cpath
    jpath = os.path.join(out, "study.json")
    with open(jpath, "w") as f:
        json.dump({"scene": res.scene, "sweeps": {k: [_fmt(v) for v in vs]
                                                  for k, vs in res.sweeps.items()},
                   "error": METRICS[res.scene].error_label,
                   "quantity": METRICS[res.scene].quantity_label,
                   "reference": res.reference,
                   "rows": res.rows, "convergence": res.convergence}, f, indent=1,
                  default=str)
    res.files["json"] = jpath
    if plot:
        res.files["png"] = plot_study(res, os.path.join(out, "study.png"), METRICS[res.scene])
    return res.files

