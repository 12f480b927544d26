"""Convergence of the headline case (issue 13 item 6): oger2005 with air and without, at the
resolutions coarse, medium and fine, from run folders (re-using what exists, running what is
missing only when asked).

    taichi-sph convergence --runs runs --out runs/convergence
    taichi-sph convergence --runs runs --out conv --resolutions coarse,medium --run-missing

A run folder is RUNS/oger2005_<resolution>_<air|water>/ holding run.h5 (what
`taichi-sph run oger2005 --set resolution=<r> --set air=<true|false> --out ...` writes).
For each run (analysis/impact.impact_metrics on /bodies/wedge and, where the run has them,
the hull sensors /bodies/wedge/sensors/pressure, T x S, keel sensor first):
    peak         peak of the 1 ms mean F_y / M after keel contact [m/s^2]
    peak_time    its time [s]
    half_peak_time   first time the 1 ms mean reaches half the peak [s]
    load_at_contact  the 1 ms mean F_y / M at keel contact [m/s^2]
    keel_overpressure_3ms, _2ms, _1ms   the keel sensor's pressure 3, 2, 1 ms before contact
                 less the still air's hydrostatic pressure there [Pa] (with air only)
    cushion_delay    half_peak_time with air - without, at the same resolution [s]
and for each quantity the observed order with the finest spacing dx (Richardson on the three
resolutions, analysis/convergence.richardson_order) where the sequence is monotone, with
the extrapolated value; "not monotone" otherwise.  Writes OUT/convergence.md (the table),
convergence.csv, convergence.json and convergence.png.
"""
import csv
import json
import math
import os

import numpy as np

from ..analysis import impact
from ..analysis.convergence import richardson_order
from ..core.errors import SceneError
from ..scenes.library import OGER2005_RESOLUTIONS
from ..scenes.zones import finest
from .figures import Panel, save_figure

RESOLUTIONS = ("coarse", "medium", "fine")
QUANTITIES = (  # key, label, unit, scale for the table
    ("peak", "peak F_y/M (1 ms mean)", "m/s^2", 1.0),
    ("peak_time", "time of the peak", "s", 1.0),
    ("half_peak_time", "time to half the peak", "s", 1.0),
    ("load_at_contact", "F_y/M at keel contact", "m/s^2", 1.0),
    ("keel_overpressure_3ms", "keel overpressure 3 ms before contact", "Pa", 1.0),
    ("keel_overpressure_2ms", "keel overpressure 2 ms before contact", "Pa", 1.0),
    ("keel_overpressure_1ms", "keel overpressure 1 ms before contact", "Pa", 1.0),
    ("cushion_delay", "air-cushion delay (half-peak time, air - water)", "ms", 1e3),
)


def run_folder(runs, resolution, air):
    return os.path.join(runs, f"oger2005_{resolution}_{'air' if air else 'water'}")


def read_run(folder):
    """(series, sensors, scene) of folder/run.h5: the wedge's body series (as
    Simulation.bodies()['wedge']), its sensors {'pressure': T x S, 'position': S x 2} or None,
    and the Scene of the run's configuration.  SceneError naming the file if it is not a
    taichi-sph run with a body named wedge."""
    from ..io.hdf5 import BODY_SERIES, open_run, scene_from_config
    path = os.path.join(folder, "run.h5")
    try:
        with open_run(path) as f:
            scene = scene_from_config(json.loads(f.attrs["config"]))
            g = f["bodies"]["wedge"]
            h = {k: g[k][()] for k, _ in BODY_SERIES}
            sensors = None
            if "sensors" in g and "pressure" in g["sensors"]:
                sensors = {k: g["sensors"][k][()] for k in ("pressure", "position")
                           if k in g["sensors"]}
    except (OSError, KeyError) as e:
        raise SceneError("run", path, f"a taichi-sph run.h5 with a body 'wedge' ({e})") from None
    return h, sensors, scene


def _ambient(scene, h, sensors, t_contact):
    """The still air's pressure at the keel sensor at contact: P_b + rho_air g (H - y), with
    H the tank top; nan without an air phase or sensors."""
    names = [p.name for p in scene.phases]
    if "air" not in names or sensors is None or "position" not in sensors \
            or not np.isfinite(t_contact):
        return math.nan
    k = int(np.clip(np.searchsorted(h["time"], t_contact), 0, len(h["time"]) - 1))
    a = h["angle"][k]
    c, s = math.cos(a), math.sin(a)
    local = np.asarray(sensors["position"], float)[0]
    y = h["position"][k][1] + s * local[0] + c * local[1]
    rho_a = scene.phases[names.index("air")].rho0
    return scene.background_pressure + rho_a * abs(scene.gravity[1]) * (scene.tank.height - y)


def analyse_run(folder):
    """The headline numbers of one run folder (module docstring), with dx_fine (the finest
    spacing), t_last (the last time in the series: a run that stopped early) and air."""
    h, sensors, scene = read_run(folder)
    body = scene.bodies[0]
    low = impact.lowest_points(body, h["position"], h["angle"])
    tc = impact.keel_contact_time(h["time"], low, scene.info["water_level"]) \
        if len(low) else math.nan
    air = any(p.name == "air" for p in scene.phases)
    ambient = _ambient(scene, h, sensors, tc) if air else math.nan
    sp = sensors["pressure"] if (sensors is not None and air) else None
    m = impact.impact_metrics(h, body, scene.info, sensor_pressure=sp,
                              ambient=0.0 if not np.isfinite(ambient) else ambient)
    m.update(dx_fine=finest(scene), t_last=float(h["time"][-1]) if len(h["time"]) else math.nan,
             air=air, folder=folder)
    return m


def _run(folder, resolution, air, arch, progress):
    from .. import scenes
    from ..simulation import Simulation
    scene = scenes.library.oger2005(resolution=resolution, air=air)
    if progress:
        progress(f"running oger2005 {resolution} {'with' if air else 'without'} air into "
                 f"{folder} ...")
    sim = Simulation(scene, arch=arch)
    try:
        sim.run(out=folder)
    except Exception as e:  # what ran is in run.h5: analyse it (t_last tells)
        if progress:
            progress(f"  stopped: {e}")


def check_arguments(runs, resolutions, out, run_missing):
    if isinstance(resolutions, str):
        resolutions = [r.strip() for r in resolutions.split(",") if r.strip()]
    if not resolutions:
        raise SceneError("--resolutions", resolutions, "at least one of "
                         f"{sorted(OGER2005_RESOLUTIONS)}")
    for r in resolutions:
        if r not in OGER2005_RESOLUTIONS:
            raise SceneError("--resolutions", r, f"one of {sorted(OGER2005_RESOLUTIONS)}")
    if len(set(resolutions)) != len(resolutions):
        raise SceneError("--resolutions", ",".join(resolutions), "distinct resolutions")
    if not run_missing and not os.path.isdir(runs):
        raise SceneError("--runs", runs, "a folder holding oger2005_<resolution>_<air|water> "
                         "run folders (or --run-missing to run them)")
    from ..preflight import check_out_folder
    if out is not None:  # a file, under a file, a link to nothing: before anything is read
        check_out_folder(out, overwrite=True, name="--out")
    if run_missing:  # the runs are written under RUNS
        check_out_folder(runs, overwrite=True, name="--runs")
    return list(resolutions)


def headline_convergence(runs, resolutions=RESOLUTIONS, out=None, run_missing=False,
                         arch="cpu", progress=print):
    """The convergence table of oger2005 (module docstring) from RUNS; runs that are missing
    are run first when run_missing (else left out, and said so).  Returns {'rows': {(res,
    air): metrics}, 'table': [...], 'missing': [...], 'files': {...}}."""
    resolutions = check_arguments(runs, resolutions, out, run_missing)
    there = {(r, air): os.path.exists(os.path.join(run_folder(runs, r, air), "run.h5"))
             for r in resolutions for air in (True, False)}
    if not run_missing and not any(there.values()):  # a table of nothing: refused
        raise SceneError("--runs", runs, f"a folder holding run folders "
                         f"oger2005_<resolution>_<air|water>/run.h5 of {resolutions} (it "
                         f"holds none of them; --run-missing runs them)")
    rows, missing = {}, []
    for r in resolutions:
        for air in (True, False):
            folder = run_folder(runs, r, air)
            if not there[(r, air)]:
                if not run_missing:
                    missing.append(folder)
                    continue
                _run(folder, r, air, arch, progress)
            rows[(r, air)] = analyse_run(folder)
    for r in resolutions:
        a, w = rows.get((r, True)), rows.get((r, False))
        if a is not None:
            a["cushion_delay"] = (a["half_peak_time"] - w["half_peak_time"]) if w else math.nan
        if w is not None:
            w["cushion_delay"] = math.nan
    table = convergence_table(rows, resolutions)
    res = {"rows": rows, "table": table, "missing": missing, "files": {}}
    if out is not None:
        res["files"] = write_outputs(res, resolutions, out)
    return res


def convergence_table(rows, resolutions):
    """One entry per (quantity, air): values by resolution, dx, and the observed order
    where monotone (Richardson on the three finest)."""
    table = []
    for key, label, unit, scale in QUANTITIES:
        for air in (True, False):
            if key == "cushion_delay" and not air:
                continue
            if key.startswith("keel_overpressure") and not air:
                continue
            have = [(r, rows[(r, air)]) for r in resolutions if (r, air) in rows]
            d = np.array([m["dx_fine"] for _, m in have], float)
            q = np.array([float(m.get(key, math.nan)) for _, m in have], float)
            entry = {"key": key, "label": label, "unit": unit, "scale": scale, "air": air,
                     "resolutions": [r for r, _ in have], "dx": d.tolist(),
                     "values": q.tolist(), "order": math.nan, "extrapolated": math.nan,
                     "monotone": False}
            if len(q) >= 3 and np.all(np.isfinite(q[-3:])):
                p, q_inf = richardson_order(d[-3:], q[-3:])
                entry.update(order=p, extrapolated=q_inf, monotone=bool(np.isfinite(p)))
            table.append(entry)
    return table


def _cell(v, scale=1.0):
    if not np.isfinite(v):
        return "—"
    return f"{v * scale:.4g}"


def markdown(res, resolutions):
    lines = ["| quantity | run | " + " | ".join(resolutions) + " | observed order | "
             "extrapolated |", "|---|---|" + "---|" * len(resolutions) + "---|---|"]
    for e in res["table"]:
        vals = dict(zip(e["resolutions"], e["values"]))
        finite = int(np.isfinite(e["values"]).sum())
        order = f"{e['order']:.2f}" if e["monotone"] else (
            "not monotone" if finite >= 3 else "—")
        lines.append(f"| {e['label']} [{e['unit']}] | {'air' if e['air'] else 'water'} | " +
                     " | ".join(_cell(vals.get(r, math.nan), e["scale"]) for r in resolutions)
                     + f" | {order} | {_cell(e['extrapolated'], e['scale'])} |")
    dx = {r: m["dx_fine"] for (r, _), m in res["rows"].items()}
    last = {f"{r} {'air' if a else 'water'}": m["t_last"] for (r, a), m in res["rows"].items()}
    lines += ["", "finest dx [m]: " + ", ".join(f"{r} {dx[r]:.5g}" for r in resolutions
                                                 if r in dx),
              "last time in each run [s]: " + ", ".join(f"{k} {v:.4f}" for k, v in last.items())]
    if res["missing"]:
        lines += ["", "missing (not run): " + ", ".join(res["missing"])]
    return "\n".join(lines) + "\n"


def write_outputs(res, resolutions, out):
    os.makedirs(out, exist_ok=True)
    files = {}
    files["md"] = os.path.join(out, "convergence.md")
    with open(files["md"], "w") as f:
        f.write(markdown(res, resolutions))
    files["csv"] = os.path.join(out, "convergence.csv")
    with open(files["csv"], "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["quantity", "unit", "run", *[f"{r}" for r in resolutions], "dx",
                    "observed_order", "extrapolated"])
        for e in res["table"]:
            vals = dict(zip(e["resolutions"], e["values"]))
            w.writerow([e["key"], e["unit"], "air" if e["air"] else "water",
                        *[f"{vals.get(r, math.nan):.6g}" for r in resolutions],
                        " ".join(f"{d:.6g}" for d in e["dx"]), f"{e['order']:.4g}",
                        f"{e['extrapolated']:.6g}"])
    files["json"] = os.path.join(out, "convergence.json")
    with open(files["json"], "w") as f:
        json.dump({"table": res["table"], "missing": res["missing"],
                   "runs": {f"{r}_{'air' if a else 'water'}": m
                            for (r, a), m in res["rows"].items()}}, f, indent=1, default=str)
    files["png"] = plot(res, os.path.join(out, "convergence.png"))
    return files


def plot(res, path):
    """Peak load, times and keel overpressure against the finest dx, air and water."""
    panels = [Panel("peak F_y/M (1 ms mean)", "finest dx [m]", "m/s^2", logx=True,
                    invert_x=True),
              Panel("times", "finest dx [m]", "t [s]", logx=True, invert_x=True),
              Panel("keel sensor overpressure before contact (air)", "finest dx [m]", "Pa",
                    logx=True, invert_x=True)]
    by = {(e["key"], e["air"]): e for e in res["table"]}
    for air, style in ((True, "o-"), (False, "s--")):
        run = "air" if air else "water"
        if ("peak", air) in by:
            e = by[("peak", air)]
            panels[0].line(e["dx"], e["values"], run, style)
        for key in ("peak_time", "half_peak_time"):
            if (key, air) in by:
                e = by[(key, air)]
                panels[1].line(e["dx"], e["values"], f"{key.replace('_', ' ')} ({run})", style)
    for key in ("keel_overpressure_3ms", "keel_overpressure_2ms", "keel_overpressure_1ms"):
        if (key, True) in by:
            e = by[(key, True)]
            panels[2].line(e["dx"], e["values"], key.split("_")[-1] + " before", "o-")
    panels[1].hline(impact.PAPER_PEAK_TIME, "paper's peak 0.365 s (other section)")
    return save_figure(panels, path)
