"""Stability at the extremes (issue 7): each case either runs within the bounds stated here or
stops with a clear message (SimulationError saying what, where and when, or a SceneError /
warning before any run naming the parameter and the reason) -- never silent garbage.

Coarse and short on purpose (the whole file is a couple of minutes on 2 loaded cores):
  - density ratio 1 and 1000 (the extremes of test_biphasic's sweep): a still air-water tank,
    the default formulation, 0.2 s: interface rms < 0.5 dx, no phase more than 2 h across the
    interface, water pressure within 5 % of hydrostatic, peak speed < 1 % of c_water;
  - Mach > 0.1 (a sound speed too low for the scene's speed scale `info['max_speed']`, which
    every scene sets): a UserWarning naming the phase and the Mach number, for every scene
    and phase; none at the defaults;
  - CFL 0.1 .. 1.0, both integrators, dam break at dx = a/10 to T = 2.5: the front error
    against Koshizuka & Oka's MPS within 0.01 of the cfl = 0.1 run, or a SimulationError;
    predictor_corrector above cfl 0.25 is refused (SceneError: it is unstable in long
    still-water runs without a fault the solver can see, measured in
    test_pc_above_stable_cfl_refused); an unstable run (a sound speed too low for the flow)
    leaves run.h5 with an `error` attribute and finite snapshots only;
  - impact velocity 1, 5 and 15 m/s (wedge_entry, c0 raised to 10 x 1.2 V at 15 m/s; at the
    default c0 = 80 a Mach warning): the mean force over the comparison window between
    0.85 x von Karman and 1.15 x Wagner, and F / (rho V^3 t) within 20 % of its mean over
    the three speeds (the V^3 scaling of the theory);
  - h / dx = 1.0, 1.33, 1.5, 2.0 (hydrostatic tank, dx = 0.075): depth-binned pressure error
    < 6 % of rho g H (1.0: < 8 %, a kernel support of 2 dx); outside [1, 2]: SceneError;
  - a still tank for 10 s of physical time: drift reported and bounded (see the test);
  - formulation `standard` at density ratio 775: warned with the reason (Scene.validate).
"""
import math
import warnings

import h5py
import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph.scenes import library as scenes
from taichi_sph.scenes import model
from taichi_sph.analysis import metrics
from taichi_sph.lab import study

from test_biphasic import run_still  # the still tank, its phase bounds and metrics

G = 9.81


# ------------------------------------------------------------------------------ density ratio
@pytest.mark.slow
@pytest.mark.parametrize("ratio", [1, 1000])
def test_density_ratio_extremes(ratio):
    """test_biphasic's still tank and metrics (run_still, still_metrics) at 0.2 s."""
    metrics, peak, err, wall, t, sc = run_still(ratio, t_end=0.2)
    assert err is None, f"still tank stopped: {err}"
    rms, perr = metrics["interface_rms_dx"], metrics["p_err_water"]
    print(f"ratio {ratio}: interface rms {rms:.3f} dx, water pressure error {perr:.4f}, "
          f"peak speed {peak:.4g} m/s, t = {t:.3f} s, {wall:.1f} s")
    assert metrics["columns_without_both_phases"] == 0  # every column in the rms
    assert rms < 0.5 and perr < 0.05 and peak < 0.01 * sc.phases[0].c0


# ------------------------------------------------------------------------------ Mach number
def _mach_warnings(scene):
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        scene.validate()
    return [str(x.message) for x in w if "Mach" in str(x.message)]


@pytest.mark.parametrize("name", sorted(scenes.SCENES))
def test_low_sound_speed_warns_with_phase_and_mach(name):
    """Every scene's defaults make a valid scene (Scene.validate; wedge_drop's put the wedge
    within 2 h of the lid until its air_height followed the start height) without a Mach
    warning; a phase's sound speed at 5x the scene's speed scale (Mach 0.2) warns once,
    naming the phase."""
    base = scenes.SCENES[name]()
    vmax = base.info.get("max_speed", 0.0)
    assert vmax > 0, f"scene {name} sets no info['max_speed']"
    assert _mach_warnings(base) == [], "a default scene is weakly compressible"
    for k, ph in enumerate(base.phases):
        sc = scenes.SCENES[name]()
        sc.phases[k].c0 = vmax / 0.2  # Mach 0.2 in this phase
        msgs = _mach_warnings(sc)
        assert len(msgs) == 1, msgs
        assert f"phase {ph.name}: Mach number 0.20 > 0.1" in msgs[0], msgs[0]


@pytest.mark.parametrize("kw", [dict(dx=0.04), dict(dx=0.05, air=True), dict(heel_deg=30.0),
                                dict(heel_deg=-25.0, dx=0.03)])
def test_released_wedge_fits_its_tank(kw):
    """wedge_drop released from its full 0.61 m (gap 0) with a coarse dx or a large heel is
    a valid scene: the auto air_height leaves room for the heeled wedge's top plus 0.1 m and
    4 dx (a fixed 0.1 m refused dx = 0.04, where 2h = 0.106 m, and heels of 25 deg)."""
    sc = scenes.wedge_drop(**kw)
    sc.validate()
    assert sc.tank.height - sc.info["water_level"] == pytest.approx(sc.info["auto"]["air_height"])
    assert sc.info["auto"]["air_height"] > 0.9


@pytest.mark.parametrize("kw", [dict(gap=0.0), dict(gap=0.61), dict(gap=0.45),
                                dict(heel_deg=60.0), dict(gap=0.0, zones=False),
                                dict(gap=0.0, resolution="paper")])
def test_oger2005_whole_drop_fits_its_tank(kw):
    """oger2005 with gap 0 (the whole 0.61 m drop, docs/theory.md section 13), a gap near
    the drop height or a large heel: documented values, so valid scenes (the file's fixed
    0.9 m of air refused them, naming bodies[wedge].position or zones[impact].dx, which the
    user never set): the air layer grows for them alone; the default tank is unchanged."""
    sc = scenes.oger2005(**kw)
    sc.validate()
    assert sc.tank.height - sc.info["water_level"] > 0.9
    assert sc.info["auto"]["air_height"] == pytest.approx(sc.tank.height - sc.info["water_level"])
    assert scenes.oger2005().tank.height == pytest.approx(1.9)  # depth 1 + the file's 0.9


def test_free_drop_speed_scale_is_the_entry_speed():
    """A drop from rest (gap = 0) starts at zero speed: the speed scale is the entry speed."""
    for gap in (0.0, 0.04):
        sc = scenes.wedge_drop(gap=gap)
        assert sc.info["max_speed"] == pytest.approx(1.2 * math.sqrt(2 * G * 0.61))


# ------------------------------------------------------------------------------ CFL
CFLS = (0.1, 0.25, 0.5, 0.75, 1.0)


@pytest.mark.slow
@pytest.mark.parametrize("integrator", ["symplectic", "predictor_corrector"])
def test_cfl_range(integrator):
    rows = {}
    for cfl in CFLS:
        if integrator == "predictor_corrector" and cfl > scenes.PC_CFL_STABLE:
            with pytest.raises(ts.SceneError) as e:  # refused before any kernel runs
                study.build_case("dam_break", {"dx": 0.1, "cfl": cfl, "integrator": integrator})
            assert e.value.parameter == "cfl" and e.value.value == cfl
            assert "predictor_corrector" in str(e.value), str(e.value)
            continue
        scene, metric, msgs = study.build_case("dam_break", {"dx": 0.1, "cfl": cfl,
                                                            "integrator": integrator})
        rows[cfl] = study.run_case(scene, metric)
    ref = rows[0.1]
    assert ref["status"] == "ok" and ref["error"] < 0.25
    for cfl, r in rows.items():
        print(f"{integrator} cfl {cfl}: {r['status']}, {r['steps']} steps, front error "
              f"{r['error']:.4f} {r.get('message', '')}")
        if r["status"] == "ok":
            assert abs(r["error"] - ref["error"]) < 0.01, (cfl, r["error"], ref["error"])
        else:  # stopped, saying what, where and when
            assert r["status"] == "unstable"
            assert "at step" in r["message"] and "t = " in r["message"], r["message"]
    if integrator == "symplectic":
        assert all(r["status"] == "ok" for r in rows.values())


def test_unstable_run_leaves_no_nan_on_disk(tmp_path):
    """A sound speed far too low for the flow (water c0 = 5 m/s in the dam break, Mach ~1:
    warned) goes unstable: SimulationError; what run.h5 holds is readable, marked with the
    error, and every snapshot is finite."""
    sc = scenes.dam_break(dx=0.1)
    sc.phases[0].c0 = 5.0
    sc.output_interval = 0.02
    with pytest.warns(UserWarning, match="Mach"):
        sim = ts.Simulation(sc)
    with pytest.raises(ts.SimulationError, match=r"at step \d+, t = ") as e:
        sim.run(out=str(tmp_path))
    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert str(e.value) in f.attrs["error"]
        keys = sorted(f["particles"].keys(), key=int)
        assert len(keys) >= 2
        for k in keys:
            g = f["particles"][k]
            for name in ("position", "velocity", "density", "pressure"):
                assert np.all(np.isfinite(g[name][()])), (k, name)
        assert f["particles"][keys[-1]].attrs["time"] <= e.value.time


def test_pc_above_stable_cfl_refused(monkeypatch):
    """Why predictor_corrector above cfl 0.25 is refused (SceneError naming cfl): with the
    limit lifted, at cfl 0.5 in a still tank (dx = 0.1) it produces garbage -- pressure tens
    of rho g H off -- with no NaN, no escape and no supersonic particle, so no fault check
    could stop it; at cfl 0.25 it holds."""
    sc = scenes.hydrostatic_tank(dx=0.1)
    sc.cfl, sc.integrator = 0.5, "predictor_corrector"
    with pytest.raises(ts.SceneError, match="cfl"):
        sc.validate()
    monkeypatch.setattr(model, "PC_CFL_STABLE", 1.0)  # the limit lives with the Scene
    out = {}
    for cfl in (0.25, 0.5):
        scene, metric, msgs = study.build_case(
            "hydrostatic_tank", {"dx": 0.1, "cfl": cfl, "integrator": "predictor_corrector",
                                 "t_end": 0.8, "gravity_ramp": 0.2})
        out[cfl] = study.run_case(scene, metric)
    good, bad = out[0.25], out[0.5]
    print(f"PC still tank: cfl 0.25 error {good['error']:.4f}, cfl 0.5 {bad['status']} "
          f"error {bad['error']:.4g}")
    assert good["status"] == "ok" and good["error"] < 0.03
    assert bad["status"] == "unstable" or bad["error"] > 1.0


# ------------------------------------------------------------------------------ impact speed
@pytest.mark.slow
def test_impact_velocity_1_to_15():
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        scenes.wedge_entry(dx=0.025, velocity=15.0).validate()
    assert any("phase water: Mach number 0.23" in str(x.message) for x in w)
    norm = {}
    for V in (1.0, 5.0, 15.0):
        fixed = {"dx": 0.025, "velocity": V}
        if V > 80.0 / 12:
            fixed["water.c0"] = 10 * 1.2 * V  # Mach 0.1 at the scene's speed scale
        scene, metric, msgs = study.build_case("wedge_entry", fixed)
        assert not any("Mach" in m for m in msgs), msgs
        r = study.run_case(scene, metric)
        assert r["status"] == "ok", r.get("message")
        lo, hi = 0.85 * 4 / math.pi ** 2, 1.15  # 0.85 x von Karman .. 1.15 x Wagner
        print(f"V = {V}: mean F / F_Wagner {r['quantity']:.3f} (min {r['ratio_min']:.3f}, "
              f"max {r['ratio_max']:.3f}), {r['steps']} steps")
        assert lo <= r["quantity"] <= hi, (V, r["quantity"])
        norm[V] = r["quantity"]
    mean = np.mean(list(norm.values()))
    assert all(abs(v / mean - 1) < 0.2 for v in norm.values()), norm


# ------------------------------------------------------------------------------ h / dx
@pytest.mark.slow
def test_h_over_dx_range():
    for hf in (0.9, 2.1):
        with pytest.raises(ts.SceneError, match="h_factor"):
            study.build_case("hydrostatic_tank", {"dx": 0.075, "h_factor": hf})
    for hf in (1.0, 1.33, 1.5, 2.0):
        scene, metric, _ = study.build_case("hydrostatic_tank", {
            "dx": 0.075, "h_factor": hf, "t_end": 0.8, "gravity_ramp": 0.2})
        r = study.run_case(scene, metric)
        print(f"h/dx {hf}: {r['status']}, pressure error {r['error']:.4f}, "
              f"{r['particles']} particles, {r['steps']} steps")
        assert r["status"] == "ok", r.get("message")
        assert r["error"] < (0.08 if hf == 1.0 else 0.06), (hf, r["error"])


# ------------------------------------------------------------------------------ long still tank
@pytest.mark.slow
def test_still_tank_10_seconds():
    """10 s of still water (the scene's defaults: alpha = 0.05, no delta-SPH), a 0.45 m deep,
    0.9 m wide tank at dx = 0.05, c0 = 40 m/s (Mach 0.074 at sqrt(2 g H)).  The square
    lattice is not a stable equilibrium under pressure: from ~1.5 s it rearranges locally
    (diagonal buckling where the pressure is highest, a burst of kinetic energy that the
    viscosity then damps; docs/theory.md section 6, Colagrossi et al. 2012).  Drift, reported
    and bounded over the run: depth-binned pressure error < 3.5 % of rho g H, peak speed
    < 2 % of sqrt(2 g H), kinetic energy < 1e-4 of the potential energy rho g H^2 W / 2,
    free-surface height within dx / 4 of its start, and the last second quieter than the
    peak.  (Measured at depth 0.9, dx = 0.05, c0 = 80: the same bursts, at 2-5 s and 8-9 s,
    peak speed 0.08 m/s, pressure error <= 3.3 %; delta = 0.1 with delta_hydrostatic holds
    the pressure to 0.6 % and ends 500 times quieter; alpha = 0.2 keeps the peak speed
    < 0.011 m/s.)"""
    sc = scenes.hydrostatic_tank(dx=0.05, depth=0.45, width=0.9, sound_speed=40.0, t_end=10.0)
    H, W = sc.info["depth"], sc.info["width"]
    sim = ts.Simulation(sc)
    rows = []
    for t in np.arange(0.5, 10.0 + 1e-9, 0.25):
        sim.advance_to(t)
        p = sim.particles()
        f = p["kind"] == 0
        x = p["position"][f].astype(float)
        v = p["velocity"][f].astype(float)
        rows.append((sim.time, 0.5 * float((p["mass"][f] * (v * v).sum(1)).sum()),
                     float(np.sqrt((v * v).sum(1)).max()),
                     metrics.hydrostatic_error(x, p["pressure"][f].astype(float), H, 1000.0, G,
                                             sc.dx, sc.h), float(x[:, 1].max())))
    t, ke, vmax, perr, top = (np.array(c) for c in zip(*rows))
    pe = 1000.0 * G * H * H * W / 2
    print(f"still tank 10 s: peak KE {ke.max():.3g} J/m at t = {t[ke.argmax()]:.2f} s "
          f"({ke.max() / pe:.2g} of the PE), KE at 10 s {ke[-1]:.3g}; peak speed "
          f"{vmax.max():.3g} m/s; pressure error max {perr.max():.4f}, at 10 s {perr[-1]:.4f}; "
          f"surface {top[0]:.4f} -> {top[-1]:.4f} m; {sim.steps} steps, "
          f"{sim.wall_seconds:.1f} s")
    assert perr.max() < 0.035
    assert vmax.max() < 0.02 * math.sqrt(2 * G * H)
    assert ke.max() < 1e-4 * pe
    assert np.abs(top - top[0]).max() < 0.25 * sc.dx
    assert ke[t >= 9.0].max() < ke.max()


def test_standard_formulation_at_high_density_ratio_warned():
    sc = scenes.air_water_tank()
    sc.formulation = "standard"
    with pytest.warns(UserWarning, match=r"density ratio 775.*unstable at large density "
                                         r"ratios.*multiphase"):
        sc.validate()
    sc = scenes.air_water_tank(air_density=100.0)  # ratio 10: no warning
    sc.formulation = "standard"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sc.validate()
