"""One case of a study: its scene built from the settings (build_case; refine for variable
h), run, timed and scored (run_case, run_row).  The same code runs in the study's process
(study.py) and on a dask worker (parallel.py), which both import it from here."""
import copy
import inspect
import math
import time
import warnings

import numpy as np

from ..core.errors import SceneError, SimulationError
from ..scenes import library as _scenes
from ..scenes.zones import finest
from .scoring import METRICS


def refine(scene, ratio=2):
    """The scene with variable h: its body and the impact area in a refinement zone at the
    scene's dx, the far field at ratio * dx (a Zone; docs/theory.md section 12).  The tank is
    made taller to a whole number of far-field spacings (more air, or a higher lid); the
    tank width and the water depth must already be whole multiples of ratio * dx."""
    from ..scenes.zones import Zone, snap_box
    if not scene.bodies:
        raise SceneError("zones", True, f"a scene with a body (variable h refines the impact "
                         f"area; scene {scene.name} has none)")
    if scene.zones:
        return scene
    d = scene.dx
    far = ratio * d
    W = scene.tank.width
    level = scene.info.get("water_level", scene.blocks[0].hi[1])

    def whole(v):
        return abs(v / far - round(v / far)) < 1e-6 * max(1.0, v / far)
    for name, v in (("tank width", W), ("water depth", level)):
        if not whole(v):
            raise SceneError("dx", d, f"such that the {name} {v:.6g} m is a whole multiple "
                             f"of the far-field spacing {ratio} dx = {far:.6g} m (zones=true)")
    H = far * math.ceil(scene.tank.height / far - 1e-9)
    for b in scene.blocks:
        if abs(b.hi[1] - scene.tank.height) < 1e-12:
            b.hi = (b.hi[0], H)
    scene.tank.height = H
    body = scene.bodies[0]
    wv = body.world_vertices()
    xlo, xhi = wv[:, 0].min(), wv[:, 0].max()
    span = xhi - xlo
    lo = (xlo - 0.5 * span, level - 0.5 * span)
    hi = (xhi + 0.5 * span, wv[:, 1].max() + 4.0 * scene.h_factor * d)
    lo, hi = snap_box(lo, hi, (0.0, 0.0), far, bounds=((0.0, 0.0), (W, H)))
    scene.zones = [Zone("impact", lo, hi, d)]
    scene.dx = far
    scene.info["zone_dx"] = d
    return scene


def build_case(scene_name, settings, fixed=None):
    """(scene, metric, warning messages) for one combination: the builder, the settings,
    variable h and the metric's preparation; scene.validate() run (SceneError on bad
    input; its warnings -- Mach, formulation, cfl -- are returned and recorded per run)."""
    fixed = dict(fixed or {})
    allset = dict(fixed, **settings)
    own = inspect.signature(_scenes.SCENES[scene_name]).parameters
    # a builder with its own `zones` (oger2005: the paper's zones, `resolution` presets)
    # takes it; elsewhere zones=true is `refine`
    zones_on = False if "zones" in own else bool(allset.pop("zones", False))
    delta = allset.pop("delta", None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        scene = _scenes.build(scene_name, **allset)
        if delta is not None:
            if delta == "off":
                scene.delta = 0.0
            elif delta == "on":
                scene.delta = scene.delta if scene.delta > 0 else 0.1
            else:
                scene.delta = float(delta)
        metric = METRICS[scene_name]()
        metric.prepare(scene, "t_end" in allset)
        if zones_on:
            refine(scene)
        scene.validate()
    msgs = sorted({str(w.message) for w in caught})
    return scene, metric, msgs


def run_row(i, c, scene, metric, msgs, arch="cpu", repeat=1):
    """The row of run i (settings c): the prepared scene run (repeat times where it is ok)
    and scored; the same in this process and on a dask worker (lab/parallel.py)."""
    row = {"run": i, **{k: _fmt(v) for k, v in c.items()}}
    row.update(run_case(copy.deepcopy(scene), metric, arch))
    if repeat > 1 and row["status"] == "ok":  # timings: the fastest of `repeat` runs
        times = [row["step_s"]] + [run_case(copy.deepcopy(scene), metric, arch)["step_s"]
                                   for _ in range(repeat - 1)]
        row["step_s_runs"] = " ".join(f"{t:.3f}" for t in times)
        row["step_s"] = min(times)
        row["psps"] = row["particles"] * max(row["steps"] - 1, 0) / row["step_s"]
    row["warnings"] = " | ".join(msgs)
    return row


def run_case(scene, metric, arch="cpu"):
    """One run of a prepared scene, timed and scored: a dict of the row's results."""
    from ..simulation import Simulation
    row, got, sim = {}, {}, None
    t_all = time.perf_counter()
    try:
        with warnings.catch_warnings():  # already recorded by build_case
            warnings.simplefilter("ignore")
            sim = Simulation(scene, arch=arch)
        row["setup_s"] = time.perf_counter() - t_all
        row["particles"] = sim.solver.n
        row["fluid"] = sim.info["n_fluid"]
        t1 = time.perf_counter()
        sim.step()  # compiles the step kernel: timed apart
        row["first_step_s"] = time.perf_counter() - t1
        got = metric.measure(sim)
        row["status"] = "ok"
    except SimulationError as e:
        got = {"error": math.inf, "quantity": math.nan}
        row["status"] = "unstable"
        row["message"] = str(e)
    steps = sim.steps if sim is not None else 0
    row["particles"] = sim.solver.n if sim is not None else 0
    row["steps"] = steps
    row["t_end"] = scene.t_end
    row["step_s"] = sim.wall_seconds if sim is not None else math.nan
    row["wall_s"] = time.perf_counter() - t_all
    row["psps"] = (row["particles"] * max(steps - 1, 0) / row["step_s"]
                   if row["step_s"] and np.isfinite(row["step_s"]) else math.nan)
    row["dx_fine"] = finest(scene)
    row["dx_far"] = scene.dx
    row["error"] = got.get("error", math.nan)
    row["quantity"] = got.get("quantity", math.nan)
    for k, v in got.items():
        if k not in ("error", "quantity") and np.isscalar(v):
            row[k] = v
    if "band" in got:
        metric.band = tuple(got["band"])
    return row


def _fmt(v):
    return v if isinstance(v, (int, float, str, bool)) else repr(v)
