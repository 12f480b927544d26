"""The validation report: every validation case run at a chosen level, one Markdown page.

    taichi-sph validate --level quick --out report      # report/validation.md + figures
    from taichi_sph.lab.validate import run_validation
    run_validation(level="quick", out="report")

Levels: `smoke` (seconds: the machinery only, resolutions far too coarse for the tolerances
to mean anything), `quick` (every case at the resolution of the test suite, where the
tolerances come from: about two minutes on 2 CPU cores once the kernels are compiled),
`full` (finer resolutions, the paper's case through air, convergence studies: about ten
minutes).  Each case writes a figure (PNG), a table of its numbers with
their tolerances and a pass/fail; the tolerances are those of docs/theory.md section 14 and of
the tests (tests/test_hydrostatic.py, test_dam_break.py, test_body.py, test_biphasic.py).
A case that goes unstable fails with the solver's message.
"""
import datetime
import math
import os
import platform
import subprocess
import time
import traceback

import numpy as np

from ..version import __version__
from ..scenes import library as scenes
from ..analysis import impact, theory
from ..analysis.checks import PeakSpeed
from ..core.errors import SceneError, SimulationError
from ..data import load as load_reference
from ..analysis.metrics import dam_break_front_error, hydrostatic_error, smooth, wedge_drop_peak
from .figures import Panel, save_figure
from .study import run_study

LEVELS = ("smoke", "quick", "full")

# per case and level: the settings
SETTINGS = {
    "hydrostatic_tank": {"smoke": dict(dx=0.15, t_end=0.5, gravity_ramp=0.2),
                         "quick": dict(dx=0.05, t_end=1.2),
                         "full": dict(dx=0.025, t_end=1.5)},
    "dam_break": {"smoke": dict(dx=0.1, T_end=1.0), "quick": dict(dx=0.025, T_end=2.5),
                  "full": dict(dx=1 / 60, T_end=2.5)},
    "wedge_entry": {"smoke": dict(dx=0.025), "quick": dict(dx=0.01), "full": dict(dx=0.005)},
    "zhao1996": {"smoke": dict(dx=0.03, t_after=0.022), "quick": dict(dx=0.01, t_after=0.03),
                 "full": dict(dx=0.0075, t_after=0.03)},
    "oger2005": {"smoke": dict(dx=0.04, air=False, t_end=0.375),
                 "quick": dict(dx=0.0125, air=False, t_end=0.39),  # the coarse preset
                 "full": dict(dx=0.01, air=True, t_end=0.39)},
    "air_water_tank": {"smoke": dict(dx=0.05, t_end=0.05), "quick": dict(dx=0.025, t_end=0.3),
                       "full": dict(dx=0.025, t_end=1.0)},
    "convergence": {"full": dict(zhao=[0.02, 0.015, 0.01, 0.0075],
                                 dam_break=[0.05, 1 / 30, 0.025])},
    "oger2005_convergence": {"full": dict(runs=os.environ.get("TAICHI_SPH_RUNS", "runs"),
                                          resolutions=["coarse", "medium", "fine"])},
}


class Check:
    def __init__(self, name, value, tolerance, passed, unit=""):
        self.name, self.value, self.tolerance = name, value, tolerance
        self.passed, self.unit = (None if passed is None else bool(passed)), unit


def _fmt(v):
    if isinstance(v, (float, np.floating)):
        if not np.isfinite(v):
            return str(v)
        return f"{v:.4g}"
    return str(v)


# ------------------------------------------------------------------------------ cases
def case_hydrostatic(lv, out, arch):
    from ..simulation import Simulation
    sc = scenes.hydrostatic_tank(dx=lv["dx"], t_end=lv["t_end"])
    if "gravity_ramp" in lv:
        sc.gravity_ramp = lv["gravity_ramp"]
    sim = Simulation(sc, arch=arch)
    H, rho0, g = sc.info["depth"], sc.phases[0].rho0, abs(sc.gravity[1])
    t_s, ke, errs, last = [], [], [], None
    W, Ht = sc.tank.width, sc.tank.height
    crossed = 0
    for t in np.arange(0.02, sc.t_end + 1e-9, 0.02):
        sim.advance_to(t)
        p = sim.particles()
        f = p["kind"] == 0
        x = p["position"][f].astype(float)
        v = p["velocity"][f].astype(float)
        t_s.append(sim.time)
        ke.append(0.5 * float((p["mass"][f] * (v * v).sum(1)).sum()))
        crossed = max(crossed, int(((x[:, 0] < 0) | (x[:, 0] > W) | (x[:, 1] < 0)
                                    | (x[:, 1] > Ht)).sum()))
        if sim.time >= sc.gravity_ramp + 0.1:
            errs.append(hydrostatic_error(x, p["pressure"][f].astype(float), H, rho0, g,
                                          sc.dx, sc.h))
        last = (x, p["pressure"][f].astype(float))
    t_s, ke = np.array(t_s), np.array(ke)
    late = t_s >= sc.t_end - 0.4 * (sc.t_end - sc.gravity_ramp)
    mid = (t_s > sc.gravity_ramp) & ~late
    ke_ok = ke[late].mean() < ke[mid].mean() if mid.any() and late.any() else None
    x, pr = last
    p1 = Panel("pressure at the end against rho g (H - y)", "depth H - y [m]", "P [Pa]")
    p1.line(H - x[:, 1], pr, "particles", "o")
    yy = np.linspace(0, H, 20)
    p1.line(H - yy, rho0 * g * (H - yy), "rho g (H - y)", "-", colour="k")
    p2 = Panel("kinetic energy", "t [s]", "KE [J/m]", logy=True)
    p2.line(t_s, ke, "fluid", "-")
    p2.hline(sc.gravity_ramp, None)
    fig = save_figure([p1, p2], os.path.join(out, "hydrostatic_tank.png"))
    err = max(errs) if errs else math.inf
    return {"title": "Hydrostatic tank (Adami et al. 2012)", "figure": fig,
            "note": "A growing kinetic energy late in the run is the square lattice "
                    "rearranging under pressure (it starts earlier the finer dx is; README, "
                    "validation section: stability at the extremes).",
            "setup": f"dx = {sc.dx} m, depth {H} m, width {W} m, c0 = {sc.phases[0].c0} m/s, "
                     f"gravity ramped over {sc.gravity_ramp} s, to t = {sc.t_end} s; "
                     f"{sim.solver.n} particles, {sim.steps} steps",
            "checks": [Check("depth-binned pressure error (>= 3 h below the surface, every "
                             "0.02 s from ramp + 0.1 s)", err, "< 0.03 of rho g H", err < 0.03),
                       Check("kinetic energy, last 40 % of the run / middle", 
                             ke[late].mean() / max(ke[mid].mean(), 1e-300) if mid.any() else
                             math.nan, "< 1 (decays)", ke_ok),
                       Check("fluid particles outside the tank", crossed, "0", crossed == 0)],
            "wall": sim.wall_seconds}


def case_dam_break(lv, out, arch):
    from ..simulation import Simulation
    sc = scenes.dam_break(dx=lv["dx"])
    a, tau = sc.info["column_width"], sc.info["time_scale"]
    sc.t_end = lv["T_end"] * tau
    sim = Simulation(sc, arch=arch)
    T, Z, Hc = [], [], []
    for Ts in np.arange(0.0, lv["T_end"] + 1e-9, 0.05):
        sim.advance_to(Ts * tau)
        s = sim.solver
        fl = s.phase.to_numpy()[:s.n] >= 0
        x = s.x.to_numpy()[:s.n][fl].astype(float)
        T.append(sim.time / tau)
        Z.append(x[:, 0].max() / a)
        wall = x[:, 0] < 2 * sc.dx
        Hc.append(x[wall, 1].max() / a if wall.any() else 0.0)
    T, Z, Hc = np.array(T), np.array(Z), np.array(Hc)
    ref = load_reference("dam_break")
    hi = min(2.5, lv["T_end"])
    mps = dam_break_front_error(T, Z, 0.5, hi)
    py = ref["pysph_deltasph_dx0.015"]
    win = (T >= 0.5) & (T <= hi + 1e-9)
    dev_py = float(np.abs(Z[win] - np.interp(T[win], py["T"], py["Z"])).max())
    hw = T <= hi + 1e-9
    Href = py["column_height_at_left_wall_H"]
    dev_h = float(np.abs(Hc[hw] - np.interp(T[hw], Href["T"], Href["H"])).max())
    exp = ref["koshizuka_oka_1996"]
    ew = T <= max(exp["T"])
    behind = float((np.interp(T[ew], exp["T"], exp["Z"]) / Z[ew]).max() - 1.0)
    p1 = Panel("surge front", "T = t sqrt(2 g / a)", "Z = front / a")
    p1.line(T, Z, f"taichi-sph dx = a/{a / sc.dx:.0f}", "-")
    p1.line(ref["koshizuka_oka_1996_mps"]["T"], ref["koshizuka_oka_1996_mps"]["Z"],
            "Koshizuka & Oka MPS", "--", colour="k")
    p1.line(py["T"], py["Z"], "PySPH (dx = 0.015)", "s", colour="grey")
    p1.line(exp["T"], exp["Z"], "experiment", "o", colour="tab:red")
    p2 = Panel("column height at the left wall", "T", "H / a")
    p2.line(T, Hc, "taichi-sph", "-")
    p2.line(Href["T"], Href["H"], "PySPH (dx = 0.015)", "s", colour="grey")
    fig = save_figure([p1, p2], os.path.join(out, "dam_break.png"))
    return {"title": "Dam break (Koshizuka & Oka 1996 geometry)", "figure": fig,
            "setup": f"column a = {a} m x 2a in a 4a x 4a tank, dx = a/{a / sc.dx:.0f}, "
                     f"c0 = {sc.phases[0].c0:.1f} m/s, delta = {sc.delta}, to T = "
                     f"{lv['T_end']}; {sim.solver.n} particles, {sim.steps} steps",
            "checks": [Check(f"front vs MPS, max |dZ| over 0.5 <= T <= {hi}", mps["error"],
                             "<= 0.07", mps["error"] <= 0.07),
                       Check(f"front vs PySPH, max |dZ| over 0.5 <= T <= {hi}", dev_py,
                             "<= 0.07", dev_py <= 0.07),
                       Check(f"column height vs PySPH, max |dH| for T <= {hi}", dev_h,
                             "<= 0.05", dev_h <= 0.05),
                       Check("front behind the experiment (slower: gate, friction), worst",
                             behind, "<= 0.05 (5 %)", behind <= 0.05)],
            "wall": sim.wall_seconds}


def case_wedge_entry(lv, out, arch):
    from ..simulation import Simulation
    dx, V = lv["dx"], 5.0
    t_knuckle = 0.25 / float(theory.wetted_half_width(1.0, V, 30.0, "wagner"))
    sc = scenes.wedge_entry(dx=dx, velocity=V, t_end=t_knuckle + 0.001)
    sim = Simulation(sc, arch=arch)
    sim.advance_to(sc.t_end)
    h = sim.bodies()["wedge"]
    t, F = h["time"], h["force"][:, 1]
    Fs = smooth(t, F)
    win = (V * t >= 3 * dx) & (t <= t_knuckle - 0.5e-3)
    lo = 0.85 * theory.von_karman_force(t[win], V, 30.0)
    hi = 1.15 * theory.wagner_force(t[win], V, 30.0)
    below = float((Fs[win] / lo).min()) if win.any() else math.nan
    above = float((Fs[win] / hi).max()) if win.any() else math.nan
    p = Panel("30 deg wedge at 5 m/s: vertical force", "t after contact [ms]", "F [N/m]")
    p.line(t * 1e3, F, "SPH (raw)", "-", colour="grey")
    p.line(t * 1e3, Fs, "SPH (1 ms average)", "-")
    tt = np.linspace(0, t_knuckle, 50)
    p.line(tt * 1e3, theory.wagner_force(tt, V, 30.0), "Wagner", "--", colour="tab:red")
    p.line(tt * 1e3, theory.von_karman_force(tt, V, 30.0), "von Karman", "--", colour="k")
    fig = save_figure([p], os.path.join(out, "wedge_entry.png"))
    return {"title": "Constant-velocity wedge entry (von Karman / Wagner)", "figure": fig,
            "setup": f"breadth 0.5 m, deadrise 30 deg, V = {V} m/s, dx = {dx} m; window "
                     f"3 dx <= V t <= knuckle wetting (Wagner) - 0.5 ms, {int(win.sum())} "
                     f"steps; {sim.solver.n} particles",
            "checks": [Check("min F / (0.85 F_von_Karman) over the window", below, ">= 1",
                             win.sum() > 10 and below >= 1.0),
                       Check("max F / (1.15 F_Wagner) over the window", above, "<= 1",
                             win.sum() > 10 and above <= 1.0)],
            "wall": sim.wall_seconds}


def case_zhao(lv, out, arch):
    from ..simulation import Simulation
    sc = scenes.zhao1996(dx=lv["dx"])
    sc.t_end = sc.info["contact_time"] + lv["t_after"]
    sim = Simulation(sc, arch=arch)
    sim.advance_to(sc.t_end)
    h = sim.bodies()["wedge"]
    r = wedge_drop_peak(h["time"], h["force"][:, 1], sc.info, sc.info["deadrise_deg"])
    (alo, ahi), (tlo, thi) = r["band"], r["time_band_ms"]  # theory.py, as the test uses it
    a_ok = 0.85 * alo <= r["peak_deceleration"] <= 1.15 * ahi
    t_ok = 0.7 * tlo <= r["peak_time_ms"] <= 1.3 * thi
    t = (h["time"] - sc.info["contact_time"]) * 1e3
    p = Panel("Zhao et al. (1996) drop: deceleration", "t after contact [ms]", "F_y / M [m/s^2]")
    M, v0, beta = sc.info["mass"], sc.info["entry_velocity"], sc.info["deadrise_deg"]
    p.line(t, h["force"][:, 1] / M, "SPH (raw)", "-", colour="grey")
    p.vline(r["peak_time_ms"], None, ":", "grey")
    p.line(t, smooth(h["time"], h["force"][:, 1]) / M, "SPH (1 ms average)", "-")
    for name, col in (("von_karman", "k"), ("wagner", "tab:red")):
        y = np.linspace(0, 0.15, 200)
        tt = theory.drop_time(y, v0, M, beta, theory=name) * 1e3
        p.line(tt, theory.drop_deceleration(y, v0, M, beta, theory=name),
               name.replace("_", " ") + " (momentum theory)", "--", colour=col)
    fig = save_figure([p], os.path.join(out, "zhao1996.png"))
    return {"title": "Zhao, Faltinsen & Aarsnes (1996) free drop", "figure": fig,
            "setup": f"{beta:g} deg, {M:g} kg/m, {v0:g} m/s at contact, guided vertical, "
                     f"dx = {sc.dx} m; "
                     f"{sim.solver.n} particles, {sim.steps} steps",
            "checks": [Check("peak deceleration (1 ms average)", r["peak_deceleration"],
                             f"in [0.85 x {alo:.1f}, 1.15 x {ahi:.1f}] m/s^2", a_ok, "m/s^2"),
                       Check("peak deceleration (raw)", r["peak_deceleration_raw"],
                             "reported", None, "m/s^2"),
                       Check("time of the peak after contact", r["peak_time_ms"],
                             f"in [0.7 x {tlo:.1f}, 1.3 x {thi:.1f}] ms", t_ok, "ms")],
            "wall": sim.wall_seconds}


def case_oger(lv, out, arch):
    """The paper's heeled wedge, judged against momentum theory for the section simulated
    (analysis/impact.py: per side at deadrise 10 -/+ 5 deg); keel contact (set here by the
    free-fall start 0.04 m above the water; judged after an integrated 0.3 m fall by
    tests/test_body.py, docs/validation-cases.md) and the paper's 0.365 s are reported."""
    from ..simulation import Simulation
    sc = scenes.oger2005(dx=lv["dx"], air=lv["air"], t_end=lv["t_end"])
    sim = Simulation(sc, arch=arch)
    sim.advance_to(sc.t_end)
    h = sim.bodies()["wedge"]
    m = impact.impact_metrics(h, sc.bodies[0], sc.info)
    th = impact.section_theory(sc.info, 0.5 * sc.info["breadth"])
    (alo, ahi), (tlo, thi) = impact.peak_bounds(th)
    tc = m["contact_time"]
    t = h["time"]
    M = sc.info["mass"]
    p1 = Panel("heeled wedge: vertical deceleration", "t [s]", "F_y / M [m/s^2]")
    p1.line(t, h["force"][:, 1] / M, "SPH (raw)", "-", colour="grey")
    p1.line(t, smooth(t, h["force"][:, 1]) / M, "SPH (1 ms average)", "-")
    p1.hline(0.0, None, "-", "grey")
    for name, col in (("wagner", "tab:red"), ("von_karman", "k")):
        r = th[name]
        keep = r["t"] <= t[-1] - tc
        p1.line(tc + r["t"][keep], r["a"][keep], name.replace("_", " ") + " (per side)", "--",
                colour=col)
    p2 = Panel("angular acceleration", "t [s]", "rad/s^2")
    p2.line(t, h["angular_acceleration"], "SPH", "-")
    for p in (p1, p2):
        p.vline(tc, f"keel contact {tc:.4f} s", ":", "grey")
        p.vline(impact.PAPER_PEAK_TIME, "paper's load peak 0.365 s (not judged)", "--", "grey")
    fig = save_figure([p1, p2], os.path.join(out, "oger2005.png"))
    after_ms = m["peak_after_contact"] * 1e3
    return {"title": "Oger et al. (2005): the paper's heeled wedge" +
                     (" through air" if lv["air"] else " (water only)"),
            "figure": fig,
            "setup": f"0.61 m drop, 5 deg heel, finest dx = {lv['dx']} m, air = {lv['air']}, "
                     f"gap 0.04 m; {sim.solver.n} particles, {sim.steps} steps",
            "note": "The section's breadth, deadrise, mass and inertia are not in the paper "
                    "(data/oger2005_wedge.json): the load is judged against momentum theory "
                    "for the section simulated, per side at its own deadrise under the heel "
                    "(theory.heeled_drop: 5 and 15 deg; the low side's chine wets first, at "
                    f"{th['wagner']['chine_wetting_times'][0] * 1e3:.1f} ms (Wagner) .. "
                    f"{th['von_karman']['chine_wetting_times'][0] * 1e3:.1f} ms (von Karman) "
                    "after contact).  The paper's 0.365 s is shown for reference.",
            "checks": [Check("peak F_y / M (1 ms mean) after keel contact", m["peak"],
                             f"in [0.85 x {th['von_karman']['peak_deceleration']:.1f}, 1.15 x "
                             f"{th['wagner']['peak_deceleration']:.1f}] (von Karman .. Wagner, "
                             "per side)", alo <= m["peak"] <= ahi, "m/s^2"),
                       Check("time of the peak after keel contact", after_ms,
                             f"in [0.7 x {th['wagner']['peak_time'] * 1e3:.2f}, 1.3 x "
                             f"{th['von_karman']['peak_time'] * 1e3:.2f}] ms (Wagner .. von "
                             "Karman, per side)", tlo * 1e3 <= after_ms <= thi * 1e3, "ms"),
                       Check("the fluid rights the wedge (angular impulse, angular velocity "
                             "and heel from contact to the end)", m["rights"], "true",
                             m["rights"]),
                       Check("keel contact time (set by the free-fall start)", tc,
                             f"reported (free fall: {sc.info['contact_time']:.4f} s; judged "
                             "after an integrated 0.3 m fall in tests/test_body.py)", None,
                             "s"),
                       Check(f"peak time - the paper's {impact.PAPER_PEAK_TIME} s",
                             (m["peak_time"] - impact.PAPER_PEAK_TIME) * 1e3,
                             "reported (the paper's section is not the one simulated)", None,
                             "ms"),
                       Check("time to half the peak", m["half_peak_time"], "reported", None,
                             "s")],
            "wall": sim.wall_seconds}


AIR_COLUMN_BOUND = 0.4   # air_water_tank: worst row error / the air's own column rho_a g H_a


def air_row_error(x, p, scene):
    """Worst |mean P - (P_b + rho_a g (H - y))| [Pa] over rows of height dx of the air
    particles (positions x, pressures p) of a still air-water tank (the row mean averages
    the particle noise out, as metrics.hydrostatic_rows does for water)."""
    ra, g, H = scene.phases[1].rho0, abs(scene.gravity[1]), scene.tank.height
    rows = np.floor(x[:, 1] / scene.dx).astype(int)
    worst = 0.0
    for r in np.unique(rows):
        sel = rows == r
        y = x[sel, 1].mean()
        worst = max(worst, abs(p[sel].mean() - scene.background_pressure - ra * g * (H - y)))
    return float(worst)


def case_air_water_tank(lv, out, arch):
    from ..simulation import Simulation
    sc = scenes.air_water_tank(dx=lv["dx"], width=0.25, water_depth=0.5, tank_height=1.0,
                               t_end=lv["t_end"])
    sim = Simulation(sc, arch=arch)
    peak = PeakSpeed()
    sim.advance_to(sc.t_end, on_step=peak)
    P = sim.particles()
    fl = P["kind"] == 0
    x, p, ph = P["position"][fl], P["pressure"][fl], P["phase"][fl]
    Hi, H = sc.info["interface"], sc.tank.height
    rw, ra, g = sc.phases[0].rho0, sc.phases[1].rho0, 9.81
    wa, ai = ph == 0, ph == 1
    phyd = sc.background_pressure + np.where(wa, ra * g * (H - Hi) + rw * g * (Hi - x[:, 1]),
                                             ra * g * (H - x[:, 1]))
    scale = rw * g * Hi + ra * g * (H - Hi)
    perr = float(np.abs(p - phyd)[wa].max() / scale)
    air_col = ra * g * (H - Hi)
    air_err = air_row_error(x[ai], p[ai], sc) / air_col
    mix = float(max((Hi - x[ai, 1]).max(), (x[wa, 1] - Hi).max()) / sc.h)
    p1 = Panel("still air-water tank: pressure", "y [m]", "P [Pa]")
    p1.line(x[wa, 1], p[wa], "water", "o")
    p1.line(x[ai, 1], p[ai], "air", "o")
    yy = np.linspace(0, H, 50)
    p1.line(yy, sc.background_pressure + np.where(yy < Hi, ra * g * (H - Hi) + rw * g * (Hi - yy),
                                                  ra * g * (H - yy)), "hydrostatic", "-", "k")
    fig = save_figure([p1], os.path.join(out, "air_water_tank.png"))
    return {"title": "Still air-water tank, density ratio 775 (acoustic_interface formulation)",
            "figure": fig,
            "setup": f"0.25 m wide, 0.5 m water under 0.5 m air, dx = {sc.dx} m, to t = "
                     f"{sc.t_end} s; {sim.solver.n} particles, {sim.steps} steps",
            "checks": [Check("water pressure error / (rho_w g H_w + rho_a g H_a)", perr,
                             "< 0.05", perr < 0.05),
                       Check("air pressure, depth-binned (rows of dx): worst |mean P - (P_b + "
                             "rho_a g (H - y))| / (rho_a g H_a) (the air's own column, "
                             f"{air_col:.2f} Pa)", air_err,
                             f"< {AIR_COLUMN_BOUND} (air at one pressure, the column's mean, "
                             "scores 0.48 and at zero gauge 0.98; 5 % of the water's scale "
                             "would be 39 columns)", air_err < AIR_COLUMN_BOUND),
                       Check("deepest phase crossing of the interface", mix, "< 2 h", mix < 2),
                       Check("peak speed", peak.peak, "< 0.8 m/s (1 % of c_water)",
                             peak.peak < 0.8, "m/s")],
            "wall": sim.wall_seconds}


def case_convergence(lv, out, arch):
    """zhao1996 and dam_break over dx: judged checks that fail if the runs do not converge
    (the change between the two finest runs smaller than between the two coarsest) or do
    not approach the reference (the finest run's error no larger than the coarsest's; the
    Zhao peak in the momentum-theory band's tolerance); observed orders reported."""
    from ..analysis.metrics import drop_bands
    checks, figs, wall = [], [], 0.0
    for scene, dxs, label in (("zhao1996", lv["zhao"], "peak deceleration"),
                              ("dam_break", lv["dam_break"], "mean front 0.5 <= T <= 2.5")):
        sub = os.path.join(out, f"convergence_{scene}")
        res = run_study(scene, {"dx": dxs}, out=sub, progress=None)
        wall += sum(float(r["step_s"]) for r in res.rows)
        ok = [r for r in sorted(res.rows, key=lambda r: -float(r["dx_fine"]))
              if r["status"] == "ok"]
        if len(ok) < len(res.rows):
            checks.append(Check(f"{scene}: runs that finished", f"{len(ok)} of {len(res.rows)}",
                                "all", False))
        q = [float(r["quantity"]) for r in ok]
        if len(q) >= 3:
            ratio = change_ratio([float(r["dx_fine"]) for r in ok], q)
            checks.append(Check(f"{scene}: {label}, change per e-fold of dx between the two "
                                f"finest / the two coarsest runs "
                                f"({', '.join(f'{v:.4g}' for v in q)})", ratio,
                                f"< {CONVERGING_BELOW} (converging: a drift like ln dx scores "
                                "1, first order 0.70 on the dam break's steps)",
                                ratio < CONVERGING_BELOW))
        if scene == "dam_break" and len(ok) >= 2:
            e0, e1 = float(ok[0]["error"]), float(ok[-1]["error"])
            checks.append(Check("dam_break: front error vs MPS, finest / coarsest run",
                                e1 / max(e0, 1e-300), "<= 1 (approaching the reference)",
                                e1 <= e0))
        if scene == "zhao1996" and ok:
            info = scenes.zhao1996().info
            (alo, ahi), _ = drop_bands(info, info["deadrise_deg"])
            checks.append(Check("zhao1996: finest run's peak deceleration", q[-1],
                                f"in [0.85 x {alo:.1f}, 1.15 x {ahi:.1f}] m/s^2",
                                0.85 * alo <= q[-1] <= 1.15 * ahi, "m/s^2"))
        for c in res.convergence:
            what = {"quantity": label, "velocity_drop": "speed lost in the first 20 ms",
                    "front_T2": "front at T = 2"}.get(c["key"], c["key"])
            checks.append(Check(f"{scene}: observed order of the {what} (Richardson on the "
                                f"finest three of dx {', '.join(f'{d:.4g}' for d in c['dx'])}; "
                                f"nan: not monotone)", c["order_richardson_finest"],
                                "reported", None))
        figs.append(os.path.relpath(res.files["png"], out))
    return {"title": "Convergence with resolution", "figure": figs,
            "setup": "taichi_sph.lab.study.run_study over dx; Richardson extrapolation on the "
                     "three finest", "checks": checks, "wall": wall}


CONVERGING_BELOW = 0.9   # change_ratio under this: converging (ln dx: 1; order 1: ~0.7)


def change_ratio(dx, q):
    """|q change| per e-fold of dx between the two finest runs over the same between the two
    coarsest (dx from coarse to fine): < 1 where q converges.  Dividing each change by
    ln(dx_a / dx_b) makes unequal refinement steps comparable: a quantity drifting like
    ln dx, which never converges, scores 1 (on dx 0.05, 1/30, 0.025 the raw changes give it
    0.71), one converging at order p > 0 less than 1 (order 1 on those steps: 0.70); the
    check asks for less than CONVERGING_BELOW, so that round-off and noise about a drift
    do not pass."""
    d_coarse = abs(q[1] - q[0]) / math.log(dx[0] / dx[1])
    d_fine = abs(q[-1] - q[-2]) / math.log(dx[-2] / dx[-1])
    return d_fine / max(d_coarse, 1e-300)


def case_oger_convergence(lv, out, arch):
    """The headline case's convergence (lab/headline.py) from the run folders in lv['runs']
    (TAICHI_SPH_RUNS, default runs/; `taichi-sph convergence --run-missing` makes them),
    judged on the finest air run: its peak and peak time against the section's theory,
    the air-cushion delay > 0 and the keel overpressure rising before contact."""
    from .headline import headline_convergence, markdown
    res = headline_convergence(lv["runs"], lv["resolutions"], out=os.path.join(
        out, "oger2005_convergence"), progress=None)
    checks = []
    if res["missing"]:
        checks.append(Check("run folders missing", ", ".join(res["missing"]),
                            "none (taichi-sph convergence --runs DIR --run-missing)", False))
    airs = [(r, m) for (r, a), m in res["rows"].items() if a]
    if airs:
        r, m = airs[-1]
        sc = scenes.oger2005(resolution=r)
        th = impact.section_theory(sc.info, 0.5 * sc.info["breadth"])
        (alo, ahi), (tlo, thi) = impact.peak_bounds(th)
        checks += [
            Check(f"{r} air: peak F_y / M (1 ms mean)", m["peak"],
                  f"in [{alo:.1f}, {ahi:.1f}] (0.85 von Karman .. 1.15 Wagner, per side)",
                  alo <= m["peak"] <= ahi, "m/s^2"),
            Check(f"{r} air: peak after keel contact", m["peak_after_contact"] * 1e3,
                  f"in [{tlo * 1e3:.2f}, {thi * 1e3:.2f}] ms", tlo <= m["peak_after_contact"]
                  <= thi, "ms"),
            Check(f"{r}: air-cushion delay of the half-peak time", m["cushion_delay"] * 1e3,
                  "> 0 (the air delays the load, docs/theory.md section 14)",
                  m["cushion_delay"] > 0, "ms"),
            Check(f"{r} air: keel overpressure 1 ms / 3 ms before contact",
                  f"{m['keel_overpressure_1ms']:.4g} / {m['keel_overpressure_3ms']:.4g}",
                  "1 ms > 3 ms > 0 (a cushion building)",
                  m["keel_overpressure_1ms"] > m["keel_overpressure_3ms"] > 0, "Pa")]
    for e in res["table"]:
        checks.append(Check(f"{e['label']} ({'air' if e['air'] else 'water'}): "
                            + ", ".join(f"{v * e['scale']:.4g}" for v in e["values"]),
                            e["order"], "observed order, reported (nan: not monotone)", None))
    return {"title": "oger2005 with and without air, coarse .. fine (issue 13)",
            "figure": [os.path.relpath(res["files"]["png"], out)] if res["files"] else None,
            "setup": f"run folders {lv['runs']}/oger2005_<resolution>_<air|water>",
            "note": markdown(res, lv["resolutions"]), "checks": checks, "wall": math.nan}


CASES = {"hydrostatic_tank": case_hydrostatic, "dam_break": case_dam_break,
         "wedge_entry": case_wedge_entry, "zhao1996": case_zhao, "oger2005": case_oger,
         "air_water_tank": case_air_water_tank, "convergence": case_convergence,
         "oger2005_convergence": case_oger_convergence}


# ------------------------------------------------------------------------------ report
def _cell(text):
    return str(text).replace("|", "\\|")


def _git_revision():
    try:
        here = os.path.dirname(os.path.abspath(__file__))
        rev = subprocess.run(["git", "-C", here, "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "-C", here, "status", "--porcelain"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
        return rev + (" (with uncommitted changes)" if dirty else "") if rev else "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def run_validation(level="quick", out="validation", arch="cpu", cases=None, progress=print):
    """Run the cases of `level` (all that have settings at that level, or those named in
    `cases`) and write out/validation.md.  Returns {'path', 'passed', 'total', 'cases'}."""
    if level not in LEVELS:
        raise SceneError("level", level, f"one of {LEVELS}")
    names = [n for n in CASES if level in SETTINGS[n]]
    if cases:
        bad = [c for c in cases if c not in CASES]
        if bad:
            raise SceneError("case", bad[0], f"one of {list(CASES)}")
        missing = [c for c in cases if level not in SETTINGS[c]]
        if missing:
            raise SceneError("case", missing[0], f"a case run at level {level!r} "
                             f"(it has {sorted(SETTINGS[missing[0]])})")
        names = [n for n in names if n in cases]
    from ..preflight import check_out_folder
    check_out_folder(out, overwrite=True, name="--out")  # a file, under a file, a dead link
    os.makedirs(out, exist_ok=True)
    t0 = time.perf_counter()
    results = []
    for name in names:
        if progress:
            progress(f"validate [{level}] {name} ...")
        ts = time.perf_counter()
        try:
            r = CASES[name](SETTINGS[name][level], out, arch)
            r["error"] = None
        except SimulationError as e:
            r = {"title": name, "figure": None, "setup": "", "checks": [], "wall": math.nan,
                 "error": f"the run went unstable: {e}"}
        except Exception as e:  # report it, go on with the other cases
            r = {"title": name, "figure": None, "setup": "", "checks": [], "wall": math.nan,
                 "error": f"{type(e).__name__}: {e}\n\n```\n{traceback.format_exc()}```"}
        r["name"] = name
        r["elapsed"] = time.perf_counter() - ts
        judged = [c.passed for c in r["checks"] if c.passed is not None]
        if r["error"] is None and not judged:
            # a case passes on what it judges: one whose rows are all "reported" (or that
            # has none) has shown nothing, and fails instead of passing by construction
            r["checks"].append(Check("judged checks", 0, "at least one (a case of reported "
                                     "rows only cannot fail)", False))
            judged = [False]
        r["passed"] = r["error"] is None and all(judged)
        results.append(r)
        if progress:
            progress(f"  {'PASS' if r['passed'] else 'FAIL'} ({r['elapsed']:.0f} s)")
    path = os.path.join(out, "validation.md")
    with open(path, "w") as f:
        f.write(_markdown(results, level, time.perf_counter() - t0))
    passed = sum(r["passed"] for r in results)
    return {"path": path, "passed": passed, "total": len(results), "cases": results}


def _anchor(heading):
    """The id GitHub (and Python-Markdown's toc) gives a heading: lower case, characters
    other than letters, digits, `_`, `-` and spaces dropped, spaces made `-` -- underscores
    kept, so `## hydrostatic_tank` is #hydrostatic_tank, not #hydrostatic-tank."""
    import re
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _markdown(results, level, elapsed):
    passed = sum(r["passed"] for r in results)
    lines = [f"# taichi-sph validation report ({level})", "",
             f"taichi-sph {__version__}, revision {_git_revision()}; "
             f"{datetime.datetime.now().strftime('%Y-%m-%d %H:%M')}; "
             f"{platform.machine()} {platform.processor() or ''}, {os.cpu_count()} CPUs, "
             f"python {platform.python_version()}; {elapsed:.0f} s in all.", ""]
    if level == "smoke":
        lines += ["**Level smoke**: resolutions far too coarse for the tolerances to mean "
                  "anything; this checks that the machinery runs. Use `--level quick` or "
                  "`full` for a verdict.", ""]
    lines += [f"**{passed} of {len(results)} cases pass.**", "",
              "| case | result | time loop [s] | case total [s] |", "|---|---|---|---|"]
    for r in results:
        lines.append(f"| [{r['name']}](#{_anchor(r['name'])}) | "
                     f"{'PASS' if r['passed'] else 'FAIL'} | {_fmt(r['wall'])} | "
                     f"{r['elapsed']:.0f} |")
    for r in results:
        lines += ["", f"## {r['name']}", "", f"**{r['title']}** — "
                  f"{'PASS' if r['passed'] else 'FAIL'}", ""]
        if r["setup"]:
            lines += [r["setup"], ""]
        if r["error"]:
            lines += [f"Stopped: {r['error']}", ""]
        if r.get("note"):
            lines += [r["note"], ""]
        if r["checks"]:
            lines += ["| quantity | value | tolerance | result |", "|---|---|---|---|"]
            for c in r["checks"]:
                res = "—" if c.passed is None else ("pass" if c.passed else "**FAIL**")
                val = _fmt(c.value) + (f" {c.unit}" if c.unit else "")
                lines.append(f"| {_cell(c.name)} | {_cell(val)} | {_cell(c.tolerance)} | "
                             f"{res} |")
            lines.append("")
        figs = r["figure"] if isinstance(r["figure"], list) else [r["figure"]]
        for fig in figs:
            if fig:
                rel = os.path.basename(fig) if not isinstance(r["figure"], list) else fig
                lines += [f"![{r['name']}]({rel})", ""]
    return "\n".join(lines) + "\n"
