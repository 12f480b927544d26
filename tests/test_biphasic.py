"""Biphasic air-water SPH: the default formulation (acoustic_interface: eqs. 16-17 within a
phase, the acoustic interface state across phases) and the paper's multiphase one (eqs. 16-17
for every pair) hold a still air-water tank at 775:1 where the standard one (eqs. 11-12) does
not; density-ratio sweep; air-water dam break against the same geometry without air; bad
input; run-time stops.

Still tank (coarse): 0.25 m wide, water 0.5 m under 0.5 m of air, dx = 0.025 (20 rows of water),
0.5 s of physical time.  Bounds (issue 3), checked at the end of the run and, for the velocity
and the phase bounds, during it:
  - interface height rms deviation < 0.5 dx (per column of width dx: midway between the top
    water particle and the bottom air particle);
  - no air particle more than 2h below the interface, no water particle more than 2h above
    it (a run-time PhaseBound stops the run if either happens);
  - pressure within 5 % of hydrostatic in both phases: |P - P_hyd| per particle over the
    tank's hydrostatic pressure scale rho_w g H_w + rho_a g H_a (the same absolute bound in
    both phases);
  - the air also against its own column rho_a g H_a (6.3 Pa at 775:1): the worst air
    particle's |P - P_hyd| under half of it with the default formulation
    (test_still_air_holds_its_own_hydrostatic_column, at 775:1 and 1000:1);
  - peak speed over the run < 1 % of the water sound speed (0.8 m/s), and with the default
    formulation below 0.1 m/s (issue 13; measured 0.010 m/s at 775:1 and 1000:1, where eqs.
    16-17 for every pair give 0.58 and 0.68 m/s: the water's acoustic noise, felt by the
    air over its own density).
"""
import contextlib
import math

import numpy as np
import pytest

import taichi_sph
from taichi_sph import SceneError, SimulationError
from taichi_sph.scenes import library as scenes
from taichi_sph.analysis.checks import PeakSpeed, PhaseBound, all_of
from taichi_sph.lab import validate

G = 9.81
DX = 0.025
WIDTH = 0.25
T_STILL = 0.5
RATIOS = (1, 10, 100, 775, 1000)


SPURIOUS_SPEED = 0.1  # m/s, the default formulation's bound in a still tank (issue 13)


def still_tank(ratio=775, formulation="acoustic_interface", t_end=T_STILL):
    air_density = 1.29 if ratio == 775 else 1000.0 / ratio
    sc = scenes.air_water_tank(dx=DX, width=WIDTH, water_depth=0.5, tank_height=1.0,
                               air_density=air_density, t_end=t_end)
    sc.formulation = formulation
    return sc


def still_metrics(sim):
    sc = sim.scene
    P = sim.particles()
    fl = P["kind"] == 0
    x, v, p, ph = P["position"][fl], P["velocity"][fl], P["pressure"][fl], P["phase"][fl]
    dx, h = sc.dx, sc.h
    Hi, H, W = sc.info["interface"], sc.tank.height, sc.tank.width
    rw, ra = sc.phases[0].rho0, sc.phases[1].rho0
    wa, ai = ph == 0, ph == 1
    n_cols = int(round(W / dx))
    cols = np.clip((x[:, 0] / dx).astype(int), 0, n_cols - 1)
    heights = [0.5 * (x[wa & (cols == c), 1].max() + x[ai & (cols == c), 1].min())
               for c in range(n_cols)
               if (wa & (cols == c)).any() and (ai & (cols == c)).any()]
    p_hyd = sc.background_pressure + np.where(
        wa, ra * G * (H - Hi) + rw * G * (Hi - x[:, 1]), ra * G * (H - x[:, 1]))
    scale = rw * G * Hi + ra * G * (H - Hi)
    err = np.abs(p - p_hyd)
    return {
        "interface_rms_dx": float(np.sqrt(np.mean((np.array(heights) - Hi) ** 2)) / dx)
        if heights else math.inf,
        "columns_without_both_phases": n_cols - len(heights),  # left out of the rms
        "air_below_h": float((Hi - x[ai, 1]).max() / h),
        "water_above_h": float((x[wa, 1] - Hi).max() / h),
        "p_err_water": float(err[wa].max() / scale),
        "p_err_air": float(err[ai].max() / scale),
        "p_err_air_own_column": float(err[ai].max() / (ra * G * (H - Hi))),
        # validate's air_water_tank criterion (rows of dx), which the README's table quotes
        "p_err_air_rows": validate.air_row_error(x[ai], p[ai], sc) / (ra * G * (H - Hi)),
        "speed_end": float(np.sqrt((v**2).sum(1)).max()),
    }


_RUNS = {}


def run_still(ratio=775, formulation="acoustic_interface", t_end=T_STILL):
    """(metrics, peak speed, error or None, wall seconds, time reached, scene) of the still
    tank run to t_end under the phase bounds; cached (one run per case)."""
    key = (ratio, formulation, t_end)
    if key not in _RUNS:
        sc = still_tank(ratio, formulation, t_end)
        Hi, h = sc.info["interface"], sc.h
        peak = PeakSpeed()
        watch = all_of(peak,
                       PhaseBound(sc, "water", y_max=Hi + 2 * h, every=50,
                                  label="2h above the interface"),
                       PhaseBound(sc, "air", y_min=Hi - 2 * h, every=50,
                                  label="2h below the interface"))
        err, metrics = None, None
        warns = formulation == "standard" and ratio > 10  # validate() warns about it
        with pytest.warns(UserWarning) if warns else contextlib.nullcontext():
            sim = taichi_sph.Simulation(sc)
        try:
            sim.advance_to(sc.t_end, on_step=watch)
            peak(sim)
        except SimulationError as e:
            err = e
        if err is None:
            metrics = still_metrics(sim)
            peak.peak = max(peak.peak, metrics["speed_end"])
        _RUNS[key] = (metrics, peak.peak, err, sim.wall_seconds, sim.time, sc)
    return _RUNS[key]


def holds(metrics, peak, sc):
    """The issue's bounds, as {name: (value, bound)}."""
    c_w = sc.phases[0].c0
    return {
        "interface_rms_dx": (metrics["interface_rms_dx"], 0.5),
        "air_below_h": (metrics["air_below_h"], 2.0),
        "water_above_h": (metrics["water_above_h"], 2.0),
        "p_err_water": (metrics["p_err_water"], 0.05),
        "p_err_air": (metrics["p_err_air"], 0.05),
        "peak_speed_over_c_water": (peak / c_w, 0.01),
    }


def _report(tag, metrics, peak, err, wall, t):
    print(f"\n{tag}: t = {t:.3f} s, wall {wall:.1f} s, peak speed {peak:.4g} m/s, error {err}")
    if metrics:
        print("   " + ", ".join(f"{k} = {v:.4g}" for k, v in metrics.items()))


def test_still_air_water_tank_multiphase():
    """The paper's formulation (eqs. 15-17 for every pair) holds the 775:1 tank."""
    metrics, peak, err, wall, t, sc = run_still(775, "multiphase")
    _report("multiphase 775:1", metrics, peak, err, wall, t)
    assert err is None, f"still tank stopped: {err}"
    assert t >= 0.5 - 1e-9
    for name, (value, bound) in holds(metrics, peak, sc).items():
        assert value < bound, f"{name} = {value:.4g} >= {bound}"


def test_still_air_water_tank_standard_fails():
    """The paper's claim: eqs. 11-12 break down at 775:1 where eqs. 16-17 hold.  Failing means
    a SimulationError (NaN, escape, supersonic speed, a phase bound crossed) or at least one of
    the still-tank bounds exceeded by a factor of two."""
    metrics, peak, err, wall, t, sc = run_still(775, "standard")
    _report("standard 775:1", metrics, peak, err, wall, t)
    if err is None:
        broken = {k: (v, b) for k, (v, b) in holds(metrics, peak, sc).items() if v > 2 * b}
        assert broken, f"standard formulation held the 775:1 tank: {holds(metrics, peak, sc)}"
    mp_metrics, mp_peak, mp_err, *_ , mp_sc = run_still(775, "multiphase")
    assert mp_err is None and all(v < b for v, b in holds(mp_metrics, mp_peak, mp_sc).values())


@pytest.mark.slow
@pytest.mark.parametrize("ratio", RATIOS)
def test_density_ratio_sweep(ratio):
    """The default formulation at every density ratio: the issue-3 bounds, and a spurious
    peak speed below SPURIOUS_SPEED (the tank of `validate`'s air_water_tank case at 775:1)."""
    metrics, peak, err, wall, t, sc = run_still(ratio)
    _report(f"acoustic_interface {ratio}:1", metrics, peak, err, wall, t)
    assert err is None, f"ratio {ratio}: {err}"
    for name, (value, bound) in holds(metrics, peak, sc).items():
        assert value < bound, f"ratio {ratio}: {name} = {value:.4g} >= {bound}"
    assert peak < SPURIOUS_SPEED, f"ratio {ratio}: peak speed {peak:.4g} m/s"


@pytest.mark.parametrize("ratio", (775, 1000))
def test_still_air_holds_its_own_hydrostatic_column(ratio):
    """The air's pressure error against its own column rho_a g H_a (6.3 Pa at 775:1), not
    the water's scale (245 Pa, which any air error passes): under the default formulation
    within half a column; under eqs. 16-17 for every pair the water's noise puts it at
    4.5-4.8 columns, so the bound separates the two (the measured errors: docs/design.md,
    the cfl choice).  validate's form of the check, the worst row mean (rows of dx) under
    validate.AIR_COLUMN_BOUND, holds on the same run."""
    metrics, peak, err, wall, t, sc = run_still(ratio)
    assert err is None
    assert metrics["p_err_air_own_column"] < 0.5, metrics["p_err_air_own_column"]
    # and validate's depth-binned form of it (its air_water_tank case), on a run
    assert metrics["p_err_air_rows"] < validate.AIR_COLUMN_BOUND, metrics["p_err_air_rows"]


# ----------------------------------------------------------------------------- dam break
DAM_DX = 0.06
FRONT_T = (0.5, 0.75, 1.0, 1.25, 1.5)


def _front(sim):
    P = sim.particles()
    wa = (P["kind"] == 0) & (P["phase"] == 0)
    return float(P["position"][wa, 0].max())


def _run_dam(air):
    sc = scenes.air_water_dam_break(dx=DAM_DX, air=air)
    ts = sc.info["time_scale"]
    sim = taichi_sph.Simulation(sc)
    fronts = []
    for T in FRONT_T:
        sim.advance_to(T * ts)
        fronts.append(_front(sim))
    return sim, sc, np.array(fronts)


@pytest.mark.slow
def test_air_water_dam_break():
    """Coarse (dx = 0.06: 10 rows of water).  Runs to T = t sqrt(g/H) = 5 without NaN or
    escape (a SimulationError would fail the test); early surge front (T <= 1.5, the furthest
    water particle) within 10 % of the same geometry without air: the front position x / a,
    and its advance x - a from T = 1 on."""
    sim, sc, fb = _run_dam(True)
    sim.advance_to(sc.t_end)
    P = sim.particles()
    fl = P["kind"] == 0
    x = P["position"][fl]
    assert np.isfinite(x).all() and np.isfinite(P["pressure"][fl]).all()
    tol = 0.5 * sc.dx
    assert (x[:, 0] > -tol).all() and (x[:, 0] < sc.tank.width + tol).all()
    assert (x[:, 1] > -tol).all() and (x[:, 1] < sc.tank.height + tol).all()
    assert sim.time * math.sqrt(G / sc.info["column_height"]) >= 5.0 - 1e-6
    wall_air = sim.wall_seconds
    sim1, sc1, f1 = _run_dam(False)
    a = sc.info["column_width"]
    print(f"\ndam break dx = {sc.dx}: air run {wall_air:.1f} s wall ({sim.steps} steps), "
          f"single-phase to T = 1.5 {sim1.wall_seconds:.1f} s")
    for T, xb, x1 in zip(FRONT_T, fb, f1):
        print(f"   T = {T:.2f}: front with air {xb / a:.4f} a, without {x1 / a:.4f} a, "
              f"advance ratio {(xb - a) / (x1 - a):.4f}")
        assert abs(xb - x1) <= 0.1 * x1, f"T = {T}: front {xb:.4f} vs {x1:.4f} without air"
        if T >= 1.0:
            assert abs((xb - a) - (x1 - a)) <= 0.1 * (x1 - a), \
                f"T = {T}: advance {xb - a:.4f} vs {x1 - a:.4f} without air"


# ----------------------------------------------------------------------------- bad input
def _raises(make, parameter):
    """make() (a builder call, or Simulation of a scene) raises SceneError naming parameter."""
    with pytest.raises(SceneError) as e:
        make()
    assert e.value.parameter == parameter, (e.value.parameter, str(e.value))
    assert parameter in str(e.value)


def test_bad_phase_constants(no_kernels):
    for attr, value in (("gamma", 0.0), ("gamma", -1.4), ("c0", 0.0), ("c0", -150.0)):
        for phase in ("water", "air"):
            sc = scenes.air_water_tank(dx=0.05)
            setattr(sc.phase(phase), attr, value)
            _raises(lambda: taichi_sph.Simulation(sc), f"{phase}.{attr}")
    _raises(lambda: taichi_sph.Simulation(scenes.build("air_water_tank", **{"air.gamma": 0.0})),
            "air.gamma")
    _raises(lambda: scenes.air_water_tank(air_sound_speed=0.0), "air_sound_speed")
    _raises(lambda: scenes.air_water_dam_break(water_sound_speed=-80.0), "water_sound_speed")


def test_interface_above_tank_top(no_kernels):
    _raises(lambda: scenes.air_water_tank(water_depth=1.2, tank_height=1.0), "water_depth")
    _raises(lambda: scenes.air_water_tank(water_depth=1.0, tank_height=1.0), "water_depth")
    _raises(lambda: scenes.air_water_dam_break(column_height=2.0), "column_height")
    sc = scenes.air_water_tank(dx=0.05)  # a block outside the tank, built by hand
    sc.blocks[0].hi = (sc.tank.width, sc.tank.height + 0.2)
    sc.blocks[1].lo = (0.0, sc.tank.height + 0.2)
    sc.blocks[1].hi = (sc.tank.width, sc.tank.height + 0.4)
    _raises(lambda: taichi_sph.Simulation(sc), "blocks[0]")


def test_touching_phases_need_one_background_pressure(no_kernels):
    sc = scenes.air_water_tank(dx=0.05)
    sc.phase("air").background_pressure = 1000.0
    _raises(lambda: taichi_sph.Simulation(sc), "air.background_pressure")
    sc.phase("air").background_pressure = sc.background_pressure  # the same value: fine
    sc.validate()
    sc = scenes.air_water_tank(dx=0.05)
    sc.phase("water").background_pressure = float("nan")
    _raises(lambda: taichi_sph.Simulation(sc), "water.background_pressure")
    _raises(lambda: taichi_sph.Simulation(scenes.air_water_tank(background_pressure=-1.0)),
            "background_pressure")  # the Scene field's range (>= 0), as for every scene
    sc = scenes.dam_break(dx=0.05)  # one water phase: the same range
    sc.background_pressure = -1.0
    _raises(lambda: taichi_sph.Simulation(sc), "background_pressure")


def test_separate_phases_keep_their_own_background_pressure():
    """Phases that do not touch may differ: each one's EOS uses its own P_b."""
    sc = scenes.air_water_tank(dx=0.05)
    sc.blocks[1].lo = (0.0, 0.8)  # air block 0.3 m above the water: no contact
    sc.phase("air").background_pressure = 500.0
    sim = taichi_sph.Simulation(sc)
    P = sim.particles()
    fl = P["kind"] == 0
    y, p, ph = P["position"][fl, 1], P["pressure"][fl], P["phase"][fl]
    ra = sc.phase("air").rho0
    np.testing.assert_allclose(p[ph == 1], 500.0 + ra * G * (sc.tank.height - y[ph == 1]),
                               atol=0.05)
    assert p[ph == 0].min() >= sc.background_pressure - 1.0
    assert p[ph == 0].max() < 1000.0 * G * 0.5 * 1.01 + ra * G * 0.2 + 1.0


# ----------------------------------------------------------------------------- run-time stops
def test_air_escaping_through_a_wall_stops_the_run():
    sc = still_tank(t_end=0.01)
    sim = taichi_sph.Simulation(sc)
    s = sim.solver
    ph = s.phase.to_numpy()[:s.n]
    x = s.x.to_numpy()[:s.n]
    air = np.nonzero(ph == 1)[0]
    k = int(air[np.argmax(x[air, 0])])   # the air particle nearest the right wall ...
    s.x[k] = (sc.tank.width + 1.5 * sc.h, float(x[k, 1]))  # ... pushed through it
    with pytest.raises(SimulationError, match=r"air particle \d+ left the domain.*at x = .*"
                       r"at step \d+, t = ") as e:
        sim.advance_to(0.01)
    assert e.value.time is not None and e.value.particle is not None


def test_water_driven_into_the_air_stops_the_run():
    """The whole water body thrown up at 4 m/s (its block given that initial velocity, as a
    FluidRegion over the same lattice): the run-time PhaseBound 2h above the interface
    stops the run, naming a water particle, before t = 0.05 s."""
    sc = still_tank(t_end=0.05)
    (x0, y0), (x1, y1) = sc.blocks[0].lo, sc.blocks[0].hi
    assert sc.blocks[0].phase == "water"
    sc.regions = [taichi_sph.FluidRegion(
        "water", taichi_sph.Polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)]),
        velocity=(0.0, 4.0))]
    sim = taichi_sph.Simulation(sc)
    P = sim.particles()
    water = (P["kind"] == 0) & (P["phase"] == 0)
    assert water.sum() == round((x1 - x0) / sc.dx) * round((y1 - y0) / sc.dx)
    np.testing.assert_array_equal(P["velocity"][water], [[0.0, 4.0]] * int(water.sum()))
    Hi, h = sc.info["interface"], sc.h
    bound = PhaseBound(sc, "water", y_max=Hi + 2 * h, every=5, label="2h above the interface")
    with pytest.raises(SimulationError, match=r"water particle \d+ at x = .* is above y = .*"
                       r"2h above the interface.*at step \d+, t = ") as e:
        sim.advance_to(0.05, on_step=bound)
    assert 0.0 < e.value.time < 0.05
