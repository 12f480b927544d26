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

The error of each run against its scene's reference (METRICS):
  hydrostatic_tank  max over samples (every 0.05 s from gravity_ramp + 0.1 s on) and depth
                    bins (rows of height dx, at least 3 h below the surface) of
                    |mean P - rho g (H - y)| / (rho g H)
  dam_break         max |Z - Z_MPS(T)| for 0.5 <= T <= 2.5 (Z: surge front / column width,
                    against Koshizuka & Oka's MPS curve; koshizuka_oka variant)
  zhao1996          distance of the peak deceleration (F_y / M, 1 ms moving average) outside
                    the momentum-theory band [von Karman, Wagner], relative to the bound it
                    passes (0 inside the band)
  wedge_entry       max over the window 3 dx <= V t <= (Wagner knuckle wetting - 2.5 mm) of
                    the distance of F_y (1 ms average) outside [F_von_Karman, F_Wagner],
                    relative (0 inside)
  oger2005          max(|keel contact time - 0.3527 s|, |peak-load time - 0.365 s|) [s]
Each metric also reports the quantity whose convergence with dx is measured (`quantity`):
peak deceleration (zhao1996), mean F / F_Wagner over the window (wedge_entry), mean front
position over the window (dam_break), peak-load time (oger2005), the pressure error itself
(hydrostatic_tank).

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
"""
import copy
import csv
import inspect
import itertools
import json
import math
import os
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..scenes import library as _scenes
from ..analysis import theory
from ..data import load as load_reference
from ..core.errors import SceneError, SimulationError
from ..scenes.zones import finest

SAMPLE_T = 0.05      # dam break sampling interval in units of T
SMOOTH_S = 1e-3      # moving average of body loads [s] (acoustic noise)
OGER_CONTACT, OGER_PEAK = 0.3527, 0.365
STUDY_KEYS = ("zones",)


# ------------------------------------------------------------------------------ helpers
def smooth(t, y, width=SMOOTH_S):
    """Centred moving average of y over `width` seconds (time series with ~uniform steps)."""
    y = np.asarray(y, float)
    if len(t) < 3:
        return y
    w = max(1, int(round(width / max(float(np.median(np.diff(t))), 1e-15))))
    if w <= 1:
        return y
    k = np.ones(w) / w
    num = np.convolve(y, k, mode="same")
    den = np.convolve(np.ones_like(y), k, mode="same")
    return num / den


def _integral(t, y):
    t, y = np.asarray(t, float), np.asarray(y, float)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))) if len(t) > 1 else 0.0


def band_distance(value, lo, hi):
    """0 inside [lo, hi]; else the distance to the bound passed, relative to that bound."""
    if not np.isfinite(value):
        return math.inf
    if value < lo:
        return (lo - value) / abs(lo)
    if value > hi:
        return (value - hi) / abs(hi)
    return 0.0


def _fluid_x(sim):
    s = sim.solver
    n = s.n
    fl = s.phase.to_numpy()[:n] >= 0
    return s.x.to_numpy()[:n][fl].astype(np.float64)


# ------------------------------------------------------------------------------ metrics
class Metric:
    """How a scene is scored: `prepare` fixes what the comparison needs (t_end, checks),
    `measure` drives the run and returns {'error': ..., 'quantity': ..., ...}."""
    scene = ""
    error_label = ""
    quantity_label = ""
    band = None  # (lo, hi) of the quantity, if the reference is a band (for plots)
    convergence_keys = ("quantity",)  # row keys whose observed order with dx is reported

    def required_t_end(self, scene):
        return scene.t_end

    def prepare(self, scene, t_end_given):
        need = self.required_t_end(scene)
        if t_end_given:
            if scene.t_end < need - 1e-12:
                raise SceneError("t_end", scene.t_end,
                                 f">= {need:.6g} s for scene {self.scene}'s reference window")
        else:
            scene.t_end = need
        scene.output_interval = 0.0

    def measure(self, sim):
        raise NotImplementedError


class HydrostaticMetric(Metric):
    scene = "hydrostatic_tank"
    error_label = "max |P - rho g (H - y)| / (rho g H), depth-binned"
    quantity_label = "pressure error"

    def prepare(self, scene, t_end_given):
        super().prepare(scene, t_end_given)
        if scene.t_end < scene.gravity_ramp + 0.1 + SAMPLE_T - 1e-12:
            raise SceneError("t_end", scene.t_end, f">= gravity_ramp + 0.15 s = "
                             f"{scene.gravity_ramp + 0.15:.4g} s (the error is measured "
                             f"from 0.1 s after the ramp)")

    def measure(self, sim):
        sc = sim.scene
        H = sc.info["depth"]
        rho0 = sc.phases[0].rho0
        g = abs(sc.gravity[1])
        t0 = sc.gravity_ramp + 0.1
        worst, n_samples, ke = 0.0, 0, 0.0
        for t in np.arange(t0, sc.t_end + 1e-9, 0.05):
            sim.advance_to(t)
            p = sim.particles()
            f = p["kind"] == 0
            x = p["position"][f].astype(np.float64)
            pr = p["pressure"][f].astype(np.float64)
            worst = max(worst, hydrostatic_error(x, pr, H, rho0, g, sc.dx, sc.h))
            v = p["velocity"][f].astype(np.float64)
            ke = 0.5 * float((p["mass"][f] * (v * v).sum(1)).sum())
            n_samples += 1
        return {"error": worst, "quantity": worst, "kinetic_energy_end": ke,
                "samples": n_samples}


def hydrostatic_rows(x, p, depth, rho0, g, dx, h):
    """Rows of height dx at least 3 h below the free surface: (mean y, (mean P - rho g
    (H - y)) / (rho g H)) for each, bottom first."""
    y_surface = x[:, 1].max()
    rows = np.floor(x[:, 1] / dx).astype(int)
    out = []
    for r in np.unique(rows):
        sel = rows == r
        y = x[sel, 1].mean()
        if y <= y_surface - 3.0 * h:
            out.append((y, (p[sel].mean() - rho0 * g * (depth - y)) / (rho0 * g * depth)))
    return out


def hydrostatic_error(x, p, depth, rho0, g, dx, h):
    """Depth-binned |mean P - rho g (H - y)| / (rho g H), rows >= 3 h below the surface
    (`hydrostatic_rows`), the worst row."""
    return max((abs(e) for _, e in hydrostatic_rows(x, p, depth, rho0, g, dx, h)), default=0.0)


class DamBreakMetric(Metric):
    scene = "dam_break"
    error_label = "max |Z - Z_MPS| over 0.5 <= T <= 2.5 [column widths]"
    quantity_label = "mean front Z over 0.5 <= T <= 2.5"
    convergence_keys = ("quantity", "front_T2")
    T_LO, T_HI = 0.5, 2.5

    def required_t_end(self, scene):
        return self.T_HI * scene.info["time_scale"]

    def prepare(self, scene, t_end_given):
        if scene.info.get("variant") != "koshizuka_oka":
            raise SceneError("variant", scene.info.get("variant"),
                             "koshizuka_oka (the variant with the MPS reference)")
        super().prepare(scene, t_end_given)

    def measure(self, sim):
        sc = sim.scene
        a, tau = sc.info["column_width"], sc.info["time_scale"]
        T, Z = [], []
        for Ts in np.arange(0.0, self.T_HI + 1e-9, SAMPLE_T):
            sim.advance_to(Ts * tau)
            x = _fluid_x(sim)
            T.append(sim.time / tau)
            Z.append(x[:, 0].max() / a)
        return dict(dam_break_front_error(np.array(T), np.array(Z), self.T_LO, self.T_HI),
                    T=T, Z=Z)


def dam_break_front_error(T, Z, lo=0.5, hi=2.5):
    ref = load_reference("dam_break")["koshizuka_oka_1996_mps"]
    win = (T >= lo - 1e-9) & (T <= hi + 1e-9)
    dev = Z[win] - np.interp(T[win], ref["T"], ref["Z"])
    k = int(np.abs(dev).argmax())
    return {"error": float(np.abs(dev).max()), "quantity": float(Z[win].mean()),
            "front_T2": float(np.interp(2.0, T, Z)), "worst_T": float(T[win][k])}


class _BodyMetric(Metric):
    def _series(self, sim):
        return sim.bodies()[sim.scene.bodies[0].name]


class ZhaoMetric(_BodyMetric):
    scene = "zhao1996"
    error_label = "peak deceleration outside [von Karman, Wagner], relative (0 inside)"
    quantity_label = "peak deceleration [m/s^2]"
    convergence_keys = ("quantity", "velocity_drop")

    @staticmethod
    def bands(info, deadrise=30.0):
        v0, M = info["entry_velocity"], info["mass"]
        acc = (theory.peak_deceleration(v0, M, deadrise, theory="von_karman"),
               theory.peak_deceleration(v0, M, deadrise, theory="wagner"))
        tim = (theory.peak_time(v0, M, deadrise, theory="wagner"),
               theory.peak_time(v0, M, deadrise, theory="von_karman"))
        return acc, tim

    def prepare(self, scene, t_end_given):
        super().prepare(scene, t_end_given)
        self.band = self.bands(scene.info, scene.info["deadrise_deg"])[0]

    def measure(self, sim):
        sc = sim.scene
        sim.advance_to(sc.t_end)
        h = self._series(sim)
        return wedge_drop_peak(h["time"], h["force"][:, 1], sc.info, sc.info["deadrise_deg"])


def wedge_drop_peak(t, fy, info, deadrise):
    (alo, ahi), (tlo, thi) = ZhaoMetric.bands(info, deadrise)
    t = np.asarray(t) - info["contact_time"]
    a_raw = np.asarray(fy) / info["mass"]
    a = smooth(t, a_raw)
    after = t >= 0
    k = int(np.argmax(np.where(after, a, -np.inf)))
    return {"error": band_distance(a[k], alo, ahi), "quantity": float(a[k]),
            "peak_deceleration": float(a[k]),
            "peak_deceleration_raw": float(np.max(np.where(after, a_raw, -np.inf))),
            "peak_time_ms": float(t[k] * 1e3),
            # speed lost to the fluid in the first 20 ms (a smooth, convergent integral)
            "velocity_drop": _integral(t, np.where((t >= 0) & (t <= 0.02), a_raw, 0.0)),
            "peak_time_error": band_distance(t[k], tlo, thi),
            "band": (alo, ahi), "time_band_ms": (tlo * 1e3, thi * 1e3)}


class WedgeEntryMetric(_BodyMetric):
    scene = "wedge_entry"
    error_label = "max distance of F outside [F_von_Karman, F_Wagner] over the window, relative"
    quantity_label = "mean F / F_Wagner over the window"
    band = (4.0 / math.pi**2, 1.0)

    @staticmethod
    def window(scene):
        V = scene.info["velocity"]
        half = 0.5 * scene.info["breadth"]
        t_knuckle = half / float(theory.wetted_half_width(1.0, V, scene.info["deadrise_deg"],
                                                          "wagner"))
        # penetration from 3 dx to 2.5 mm before the knuckles wet (0.5 ms at 5 m/s)
        return 3.0 * scene.dx / V, t_knuckle - 2.5e-3 / V, t_knuckle

    def required_t_end(self, scene):
        return self.window(scene)[2] + 5e-3 / scene.info["velocity"]

    def prepare(self, scene, t_end_given):
        lo, hi, _ = self.window(scene)
        V = scene.info["velocity"]
        if (hi - lo) * V < 0.5 * scene.dx:
            raise SceneError("dx", scene.dx, f"fine enough that the comparison window "
                             f"(penetration 3 dx = {3 * scene.dx:.4g} m .. "
                             f"{hi * V:.4g} m, 2.5 mm before the knuckles wet) is at least "
                             f"dx / 2 long (dx <= {hi * V / 3.5:.4g} m)")
        super().prepare(scene, t_end_given)

    def measure(self, sim):
        sc = sim.scene
        sim.advance_to(sc.t_end)
        h = self._series(sim)
        lo, hi, _ = self.window(sc)
        return wedge_entry_band(h["time"], h["force"][:, 1], sc.info["velocity"],
                                sc.info["deadrise_deg"], lo, hi)


def wedge_entry_band(t, fy, V, deadrise, lo, hi):
    t = np.asarray(t)
    F = smooth(t, fy)
    win = (t >= lo) & (t <= hi)
    if win.sum() < 5:
        return {"error": math.inf, "quantity": math.nan, "note": "empty window"}
    fk = theory.von_karman_force(t[win], V, deadrise)
    fw = theory.wagner_force(t[win], V, deadrise)
    d = np.maximum(np.maximum((fk - F[win]) / fk, (F[win] - fw) / fw), 0.0)
    return {"error": float(d.max()), "quantity": float(np.mean(F[win] / fw)),
            "peak_force": float(F[win].max()),
            "ratio_min": float((F[win] / fw).min()), "ratio_max": float((F[win] / fw).max())}


class OgerMetric(_BodyMetric):
    scene = "oger2005"
    error_label = "max(|t_contact - 0.3527 s|, |t_peak - 0.365 s|) [s]"
    quantity_label = "peak-load time [s]"
    band = None

    def required_t_end(self, scene):
        return 0.39

    def measure(self, sim):
        sc = sim.scene
        sim.advance_to(sc.t_end)
        h = self._series(sim)
        return oger_times(h, sc.bodies[0], sc.info)


def oger_times(h, body, info):
    t = h["time"]
    low = np.array([body.lowest_point(p, a) for p, a in zip(h["position"], h["angle"])])
    touched = low <= info["water_level"]
    tc = float(t[int(np.argmax(touched))]) if touched.any() else math.nan
    a = smooth(t, h["force"][:, 1]) / info["mass"]
    k = int(np.argmax(a))
    tp = float(t[k])
    ec, ep = tc - OGER_CONTACT, tp - OGER_PEAK
    err = max(abs(ec), abs(ep)) if np.isfinite(tc) else math.inf
    return {"error": err, "quantity": tp, "contact_time": tc, "peak_time": tp,
            "contact_error_ms": ec * 1e3, "peak_error_ms": ep * 1e3,
            "peak_deceleration": float(a[k])}


def rights_the_wedge(h):
    """Does the first angular acceleration of the heeled wedge reduce the heel?  The first
    sample where |alpha| exceeds 5 % of its maximum has alpha > 0 while the angle is < 0
    (heeled clockwise, turned back).  h: a body's series (Simulation.bodies()[name])."""
    al, angle = h["angular_acceleration"], h["angle"]
    if not len(al) or np.abs(al).max() == 0:
        return False
    first = int(np.argmax(np.abs(al) > 0.05 * np.abs(al).max()))
    return bool(al[first] > 0 and angle[first] < 0)


METRICS = {m.scene: m for m in (HydrostaticMetric, DamBreakMetric, ZhaoMetric,
                                WedgeEntryMetric, OgerMetric)}


# ------------------------------------------------------------------------------ variable h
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
    if scene_name not in _scenes.SCENES:
        raise SceneError("scene", scene_name, f"one of {sorted(_scenes.SCENES)}")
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


# ------------------------------------------------------------------------------ study
@dataclass
class StudyResult:
    scene: str
    sweeps: dict
    rows: list = field(default_factory=list)
    convergence: list = field(default_factory=list)
    files: dict = field(default_factory=dict)
    band: tuple = None

    def table(self):
        return format_table(self)


def run_study(scene_name, sweeps, fixed=None, out=None, combine="product", arch="cpu",
              progress=print, plot=True, repeat=1):
    """Run every combination of `sweeps` for scene `scene_name` and score each against the
    scene's reference.  sweeps: {key: [values]} (or 'key=v1,v2' strings); fixed: settings
    applied to every run ({key: value}, as --set).  Writes out/study.csv, out/study.png,
    out/convergence.csv and out/study.json when `out` is given.  Every combination is built
    and validated before the first run (SceneError on bad input).  repeat > 1: every run
    that succeeds is run again (repeat times in all) and timed by its fastest run (the
    results are those of the first; on a shared machine timings vary by tens of %)."""
    if not (isinstance(repeat, int) and repeat >= 1):
        raise SceneError("repeat", repeat, "an integer >= 1")
    sweeps = parse_sweeps(scene_name, sweeps)
    known = _known_parameters(scene_name)
    fixed_parsed = {}
    for k, v in (fixed or {}).items():
        if k not in known and k not in STUDY_KEYS:
            raise SceneError(k, v, f"a parameter of scene {scene_name}: "
                             f"{sorted(set(known) | set(STUDY_KEYS))}")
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
    res = StudyResult(scene_name, sweeps)
    try:
        _run_cases(res, cases, arch, repeat, progress, out)
    finally:  # what ran is kept, also when a run raises something else than SimulationError
        res.band = next((c[2].band for c in cases if c[2].band), None)
        res.convergence = convergence(res.rows, list(sweeps),
                                      METRICS[scene_name].convergence_keys)
        if out is not None and res.rows:
            write_outputs(res, out, plot=plot and len(res.rows) == len(cases))
    return res


def _run_cases(res, cases, arch, repeat, progress, out):
    for i, (c, scene, metric, msgs) in enumerate(cases):
        row = {"run": i, **{k: _fmt(v) for k, v in c.items()}}
        row.update(run_case(copy.deepcopy(scene), metric, arch))
        if repeat > 1 and row["status"] == "ok":  # timings: the fastest of `repeat` runs
            times = [row["step_s"]] + [run_case(copy.deepcopy(scene), metric, arch)["step_s"]
                                       for _ in range(repeat - 1)]
            row["step_s_runs"] = " ".join(f"{t:.3f}" for t in times)
            row["step_s"] = min(times)
            row["psps"] = row["particles"] * max(row["steps"] - 1, 0) / row["step_s"]
        row["warnings"] = " | ".join(msgs)
        res.rows.append(row)
        if progress:
            progress(_progress_line(row, len(cases), list(res.sweeps)))
        if out is not None and i + 1 < len(cases):  # the CSV so far: a killed study keeps it
            write_outputs(res, out, plot=False)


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


def _check_out(out):
    if os.path.exists(out) and not os.path.isdir(out):
        raise SceneError("--out", out, "a folder (this is a file)")
    parent = os.path.abspath(os.path.join(out, os.pardir))
    if not os.access(out if os.path.exists(out) else parent, os.W_OK):
        raise SceneError("--out", out, "a folder that can be written")


def _fmt(v):
    return v if isinstance(v, (int, float, str, bool)) else repr(v)


def _label(c):
    return ", ".join(f"{k}={v}" for k, v in c.items())


def _progress_line(r, total, keys):
    what = " ".join(f"{k}={r[k]}" for k in keys)
    msg = f"  [{r['run'] + 1}/{total}] {what}: {r['status']}, {r.get('particles')} particles, " \
          f"{r['steps']} steps, {r['step_s']:.1f} s, {r['psps'] / 1e6:.2f} M p-steps/s, " \
          f"error {r['error']:.4g}, quantity {r['quantity']:.5g}"
    if r["status"] != "ok":
        msg += f" ({r.get('message', '')})"
    return msg


# ------------------------------------------------------------------------------ analysis
def pareto_front(cost, error):
    """Indices of the runs no other run beats on both cost and error (finite only), by
    increasing cost."""
    idx = [i for i in range(len(cost)) if np.isfinite(cost[i]) and np.isfinite(error[i])]
    idx.sort(key=lambda i: (cost[i], error[i]))
    front, best = [], math.inf
    for i in idx:
        if error[i] < best:
            front.append(i)
            best = error[i]
    return front


def richardson_order(d, q):
    """Observed order p from three resolutions d1 > d2 > d3 (any ratios) and values q:
    (q1 - q2) / (q2 - q3) = (d1^p - d2^p) / (d2^p - d3^p).  Returns (p, q extrapolated to
    d = 0), (nan, nan) when the differences change sign (oscillatory, not in the asymptotic
    range) or vanish."""
    d = np.asarray(d, float)
    q = np.asarray(q, float)
    o = np.argsort(-d)
    d, q = d[o], q[o]
    e12, e23 = q[0] - q[1], q[1] - q[2]
    if not (np.all(np.isfinite(q)) and e12 * e23 > 0):
        return math.nan, math.nan
    ratio = e12 / e23

    def f(p):
        return (d[0]**p - d[1]**p) / (d[1]**p - d[2]**p) - ratio
    lo, hi = 1e-3, 12.0
    flo, fhi = f(lo), f(hi)
    if flo * fhi > 0:
        return math.nan, math.nan
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        fm = f(mid)
        if flo * fm <= 0:
            hi = mid
        else:
            lo, flo = mid, fm
    p = 0.5 * (lo + hi)
    c = e23 / (d[1]**p - d[2]**p)
    return p, q[2] - c * d[2]**p


def fit_order(d, e):
    """Slope of log e against log d (least squares), e > 0; nan with fewer than 2 points."""
    d, e = np.asarray(d, float), np.asarray(e, float)
    ok = np.isfinite(e) & (e > 0) & np.isfinite(d) & (d > 0)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(d[ok]), np.log(e[ok]), 1)[0])


def convergence(rows, keys, quantities=("quantity",)):
    """Observed orders with dx, for every group of runs that differ only in dx (>= 3 ok
    runs) and every convergence quantity (a row key): Richardson on each successive triple
    (`richardson`) and on the finest three (`order_richardson_finest`, with the
    extrapolated value), the fit of log |q - q_extrapolated| against log dx
    (`order_fit_quantity`), the fit of log |q - q_finest| over the coarser runs
    (`order_fit_finest`: a self-convergence order that exists even when Richardson finds
    the convergence oscillatory) and the fit of the error against the reference
    (`order_fit_error`, errors > 0 only)."""
    if "dx" not in keys:
        return []
    others = [k for k in keys if k != "dx"]
    groups = {}
    for r in rows:
        groups.setdefault(tuple(r.get(k) for k in others), []).append(r)
    out = []
    for gk, rs0 in groups.items():
        for key in quantities:
            rs = [r for r in rs0 if r["status"] == "ok"
                  and np.isfinite(float(r.get(key, math.nan)))]
            rs.sort(key=lambda r: -float(r["dx_fine"]))
            if len(rs) < 3:
                continue
            d = np.array([float(r["dx_fine"]) for r in rs])
            q = np.array([float(r[key]) for r in rs])
            e = np.array([float(r["error"]) for r in rs])
            triples = []
            for k in range(len(rs) - 2):
                p, qinf = richardson_order(d[k:k + 3], q[k:k + 3])
                triples.append({"dx": d[k:k + 3].tolist(), "order": p, "extrapolated": qinf})
            p3, q3 = richardson_order(d[-3:], q[-3:])
            out.append({"group": dict(zip(others, gk)), "key": key, "dx": d.tolist(),
                        "quantity": q.tolist(), "error": e.tolist(), "richardson": triples,
                        "order_richardson_finest": p3, "extrapolated": q3,
                        "order_fit_quantity": fit_order(d, np.abs(q - q3))
                        if np.isfinite(q3) else math.nan,
                        "order_fit_finest": fit_order(d[:-1], np.abs(q[:-1] - q[-1])),
                        "order_fit_error": fit_order(d, e)})
    return out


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
                   "rows": res.rows, "convergence": res.convergence}, f, indent=1,
                  default=str)
    res.files["json"] = jpath
    if plot:
        res.files["png"] = plot_study(res, os.path.join(out, "study.png"))
    return res.files


def _group_key(r, keys, base=None):
    """Label of r's group (its settings other than dx): only those that differ from the
    base run's (the first), so that labels stay short."""
    diff = [k for k in keys if k != "dx" and (base is None or r.get(k) != base.get(k))]
    return ", ".join(f"{k}={r[k]}" for k in diff)


# ------------------------------------------------------------------------------ figures
class Panel:
    """One plot panel, drawn by matplotlib when it is installed, else by `_raster` (the
    package's PNG encoder and bitmap font: CI installs no matplotlib).
        p = Panel("title", "x label", "y label", logx=True)
        p.line(x, y, "label", "o-"); p.band(lo, hi, "theory"); p.hline(y, "ref")"""

    def __init__(self, title="", xlabel="", ylabel="", logx=False, logy=False,
                 invert_x=False):
        self.title, self.xlabel, self.ylabel = title, xlabel, ylabel
        self.logx, self.logy, self.invert_x = logx, logy, invert_x
        self.items, self.notes = [], []

    def line(self, x, y, label=None, style="-", colour=None, annotate=None):
        self.items.append(("line", np.asarray(x, float), np.asarray(y, float), label, style,
                           colour, annotate))
        return self

    def band(self, lo, hi, label=None, colour="tab:green"):
        self.items.append(("band", lo, hi, label, None, colour, None))
        return self

    def hline(self, y, label=None, style="--", colour="k"):
        self.items.append(("hline", y, None, label, style, colour, None))
        return self

    def vline(self, x, label=None, style="--", colour="k"):
        self.items.append(("vline", x, None, label, style, colour, None))
        return self

    def note(self, text):
        self.notes.append(text)
        return self


def save_figure(panels, path, width=6.0, height=4.6):
    """Panels side by side into one PNG at `path`; returns path."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return _raster(panels, path)
    fig, axes = plt.subplots(1, len(panels), figsize=(width * len(panels), height),
                             squeeze=False)
    for ax, p in zip(axes[0], panels):
        for kind, a, b, label, style, colour, ann in p.items:
            if kind == "line":
                ok = np.isfinite(a) & np.isfinite(b)
                kw = {"label": label}
                if colour:
                    kw["color"] = colour
                ax.plot(a[ok], b[ok], style, ms=5 if "o" in style else 7,
                        mfc="none" if style.startswith("s") else None, **kw)
                for xa, ya, t in zip(a, b, ann or []):
                    if np.isfinite(xa) and np.isfinite(ya):
                        ax.annotate(str(t), (xa, ya), fontsize=7, xytext=(3, 3),
                                    textcoords="offset points")
            elif kind == "band":
                ax.axhspan(a, b, color=colour, alpha=0.15, label=label)
            elif kind == "hline":
                ax.axhline(a, ls=style, color=colour, lw=0.9, label=label)
            elif kind == "vline":
                ax.axvline(a, ls=style, color=colour, lw=0.9, label=label)
        if p.logx:
            ax.set_xscale("log")
        if p.logy:
            ax.set_yscale("log")
        if p.invert_x:
            ax.invert_xaxis()
        ax.set_xlabel(p.xlabel)
        ax.set_ylabel(p.ylabel, fontsize=8)
        ax.set_title("\n".join([p.title] + p.notes), fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        if any(it[3] for it in p.items):
            ax.legend(fontsize=6, framealpha=0.7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


_RGB = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
        (140, 86, 75), (227, 119, 194), (127, 127, 127)]
_NAMED = {"k": (0, 0, 0), "tab:green": (44, 160, 44), "tab:red": (214, 39, 40),
          "tab:blue": (31, 119, 180), "tab:orange": (255, 127, 14), "grey": (127, 127, 127)}


def _raster(panels, path, size=(640, 460)):
    from ..render.frames import draw_text, format_value, save_png
    W, H = size
    img = np.full((H, W * len(panels), 3), 255, np.uint8)
    for n, p in enumerate(panels):
        _raster_panel(img[:, n * W:(n + 1) * W], p, draw_text, format_value)
    save_png(img, path)
    return path


def _raster_panel(img, p, draw_text, fmt):
    H, W = img.shape[:2]
    L, R, T, B = 70, 20, 40 + 10 * len(p.notes), 50

    def tx(v, log):
        v = np.asarray(v, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(v > 0, np.log10(np.where(v > 0, v, 1)), np.nan) if log else v
    xs, ys = [], []
    for kind, a, b, *_ in p.items:
        if kind == "line":
            xa, yb = tx(a, p.logx), tx(b, p.logy)
            ok = np.isfinite(xa) & np.isfinite(yb)
            xs.append(xa[ok])
            ys.append(yb[ok])
        elif kind == "vline":
            xs.append(tx([a], p.logx))
        elif kind in ("band", "hline"):
            ys.append(tx([a] + ([b] if b is not None else []), p.logy))
    xs = np.concatenate(xs) if xs else np.zeros(0)
    ys = np.concatenate(ys) if ys else np.zeros(0)
    ys = ys[np.isfinite(ys)]
    x0, x1 = (xs.min(), xs.max()) if xs.size else (0.0, 1.0)
    y0, y1 = (ys.min(), ys.max()) if ys.size else (0.0, 1.0)
    if x1 - x0 < 1e-12:
        x0, x1 = x0 - 0.5, x1 + 0.5
    if y1 - y0 < 1e-12:
        y0, y1 = y0 - 0.5, y1 + 0.5
    padx, pady = 0.05 * (x1 - x0), 0.08 * (y1 - y0)
    x0, x1, y0, y1 = x0 - padx, x1 + padx, y0 - pady, y1 + pady
    if p.invert_x:
        x0, x1 = x1, x0

    def px(xv, yv):
        return (L + (xv - x0) / (x1 - x0) * (W - L - R), H - B - (yv - y0) / (y1 - y0) * (H - T - B))

    def put(cx, cy, colour, r=0):
        cx, cy = int(round(cx)), int(round(cy))
        img[max(cy - r, 0):max(min(cy + r + 1, H), 0), max(cx - r, 0):max(min(cx + r + 1, W), 0)] = colour

    def seg(a, b, colour, dashed=False):
        n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1]), 1))
        for k in range(n + 1):
            if dashed and (k // 4) % 2:
                continue
            s = k / n
            put(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), colour)
    img[T:H - B, L] = 0
    img[H - B, L:W - R] = 0
    for k in range(5):
        xv = x0 + k / 4 * (x1 - x0)
        yv = y0 + k / 4 * (y1 - y0)
        cx, _ = px(xv, y0)
        _, cy = px(x0, yv)
        img[H - B:H - B + 4, int(cx)] = 0
        img[int(cy), L - 4:L] = 0
        draw_text(img, fmt(10**xv if p.logx else xv), cx - 15, H - B + 6)
        draw_text(img, fmt(10**yv if p.logy else yv), L - 6, cy - 4, anchor="right")
    ci, legend = 0, []
    for kind, a, b, label, style, colour, ann in p.items:
        col = _NAMED.get(colour, None) if isinstance(colour, str) else colour
        if kind == "band":
            col = col or _RGB[2]
            lo_, hi_ = float(tx([a], p.logy)[0]), float(tx([b], p.logy)[0])
            ya, yb = px(x0, hi_)[1], px(x0, lo_)[1]
            sub = img[int(max(min(ya, yb), T)):int(min(max(ya, yb), H - B)), L + 1:W - R]
            sub[:] = (0.85 * sub + 0.15 * np.array(col)).astype(np.uint8)
        elif kind == "hline":
            col = col or (0, 0, 0)
            yv = float(tx([a], p.logy)[0])
            seg(px(x0, yv), px(x1, yv), col, dashed=True)
        elif kind == "vline":
            col = col or (0, 0, 0)
            xv = float(tx([a], p.logx)[0])
            seg(px(xv, y0), px(xv, y1), col, dashed=True)
        else:
            if col is None:
                col = _RGB[ci % len(_RGB)]
                ci += 1
            xa, yb = tx(a, p.logx), tx(b, p.logy)
            pts = [px(u, v) for u, v in zip(xa, yb) if np.isfinite(u) and np.isfinite(v)]
            if "-" in style:
                for q0, q1 in zip(pts, pts[1:]):
                    seg(q0, q1, col, dashed="--" in style)
            if any(m in style for m in "osx^"):
                for q in pts:
                    put(q[0], q[1], col, 2)
        if label:
            legend.append((label, col))
    for k, (label, col) in enumerate(legend):
        y = T + 4 + 11 * k
        img[y + 1:y + 7, W - R - 10:W - R - 4] = col
        draw_text(img, label[:60], W - R - 14, y, anchor="right")
    draw_text(img, p.title[:100], L, 6)
    for k, t in enumerate(p.notes):
        draw_text(img, t[:100], L, 18 + 10 * k)
    draw_text(img, p.xlabel[:90], L, H - 18)
    draw_text(img, p.ylabel[:60], 4, T - 12)


def plot_study(res, path):
    """Error against wall time (time loop) with the Pareto front marked, and the
    convergence quantity against dx (the theory band where the reference is one)."""
    rows = res.rows
    keys = list(res.sweeps)
    cost = np.array([float(r["step_s"]) if r["status"] == "ok" else math.nan for r in rows])
    err = np.array([float(r["error"]) for r in rows])
    front = pareto_front(cost, err)
    metric = METRICS[res.scene]
    finite = err[np.isfinite(err)]
    logy = finite.size > 0 and bool(np.all(finite > 0))
    p1 = Panel(f"{res.scene}: error against cost (Pareto front: squares)",
               "wall time of the time loop [s]", "error: " + metric.error_label,
               logx=True, logy=logy)
    groups = {}
    base = rows[0] if rows else {}
    for i, r in enumerate(rows):
        groups.setdefault(_group_key(r, keys, base), []).append(i)
    for gname, idx in groups.items():
        ok = [i for i in idx if np.isfinite(cost[i]) and np.isfinite(err[i])]
        p1.line(cost[ok], err[ok], gname or "base", "o",
                annotate=[f"dx={rows[i]['dx']}" if "dx" in rows[i] else "" for i in ok])
    if front:
        p1.line(cost[front], err[front], "Pareto front", "s-", colour="k")
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        p1.note(f"{len(bad)} run(s) unstable (not shown): " + "; ".join(
            f"run {r['run']}" for r in bad)[:90])
    panels = [p1]
    if "dx" in keys:
        p2 = Panel("convergence with dx", "dx [m] (fine spacing)", metric.quantity_label,
                   logx=True, invert_x=True)
        for gname, idx in groups.items():
            ok = sorted((i for i in idx if rows[i]["status"] == "ok"),
                        key=lambda i: -float(rows[i]["dx_fine"]))
            p2.line([float(rows[i]["dx_fine"]) for i in ok],
                    [float(rows[i]["quantity"]) for i in ok], gname or "base", "o-")
        if res.band:
            p2.band(res.band[0], res.band[1], "theory band (von Karman .. Wagner)")
        if res.scene == "oger2005":
            p2.hline(OGER_PEAK, "paper: 0.365 s")
        for c in res.convergence:
            if c["key"] == "quantity":
                g = _group_key(c["group"], list(c["group"]), base) or "base"
                p2.note(f"{g}: observed order {c['order_richardson_finest']:.2f} "
                        f"(Richardson, finest 3), {c['order_fit_finest']:.2f} (fit to finest)")
        panels.append(p2)
    return save_figure(panels, path)
