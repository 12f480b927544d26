"""Speed against accuracy (taichi_sph/study.py, `taichi-sph study`) and the validation report
(taichi_sph/validate.py, `taichi-sph validate`), issue 7.

Bad input stops before any run starts (SceneError, exit code 2, nothing written): an unknown
parameter, an empty range, a value of the wrong type or out of range in any combination, a
scene without a reference, variable h on a scene without a body.  The analysis functions
(Pareto front, Richardson order, fitted order) are checked on data with a known answer.  A
tiny study (three coarse hydrostatic tanks) writes its CSV, plot and observed order; a
tiny validation report (level smoke, two cases) writes its Markdown page and figures.
"""
import csv
import json
import math

import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph import cli
from taichi_sph.analysis import theory
from taichi_sph.lab import study
from taichi_sph.lab import validate
from taichi_sph.data import load as load_reference

TINY = {"t_end": 0.45, "gravity_ramp": 0.2}  # hydrostatic tank: error from 0.3 s on


# ------------------------------------------------------------------------------ bad input
@pytest.fixture
def no_runs(monkeypatch):
    """Any Simulation built during the test fails it: bad input must stop before a run."""
    def refuse(*a, **k):
        raise AssertionError("a run started")
    monkeypatch.setattr("taichi_sph.simulation.Simulation.__init__", refuse)


@pytest.mark.parametrize("sweeps, match", [
    ({"dxx": [0.1, 0.2]}, "dxx"),                        # unknown parameter
    (["dx="], "dx"),                                     # empty range
    ({"dx": []}, "dx"),                                  # empty range
    ({"cfl": ["fast"]}, "cfl"),                          # wrong type
    ({"cfl": [0.25, 0.0]}, "cfl"),                       # out of range in one combination
    ({"h_factor": [1.33, 2.5]}, "h_factor"),
    ({"integrator": ["rk4"]}, "integrator"),
    ({"dx": [0.1, 0.1]}, "distinct"),
    ({"zones": ["true"]}, "zones"),                      # no body: variable h does not apply
    ({}, "sweep"),                                       # nothing to sweep
    (["dx 0.1"], "key=v1"),
])
def test_bad_sweep_stops_before_any_run(sweeps, match, no_runs, tmp_path):
    out = tmp_path / "study"
    with pytest.raises(ts.SceneError, match=match):
        study.run_study("hydrostatic_tank", sweeps, fixed=TINY, out=str(out))
    assert not out.exists()


@pytest.mark.parametrize("scene", ["wedge_drop", "air_water_tank", "air_water_dam_break",
                                   "no_such_scene"])
def test_scene_without_reference_refused(scene, no_runs):
    with pytest.raises(ts.SceneError, match="scene"):
        study.run_study(scene, {"dx": [0.05, 0.04]})


def test_scene_specific_bad_input(no_runs):
    # dam break: only the Koshizuka & Oka variant has the MPS reference
    with pytest.raises(ts.SceneError, match="koshizuka_oka"):
        study.run_study("dam_break", {"variant": ["martin_moyce"]})
    # wedge entry too coarse for its comparison window (3 dx / V .. knuckle wetting)
    with pytest.raises(ts.SceneError, match="window"):
        study.run_study("wedge_entry", {"dx": [0.02, 0.05]})
    # t_end shorter than the reference window
    with pytest.raises(ts.SceneError, match="t_end"):
        study.run_study("dam_break", {"dx": [0.1]}, fixed={"t_end": 0.1})
    # variable h: the tank width and the water depth on the far-field lattice (2 dx)
    with pytest.raises(ts.SceneError, match="whole multiple"):
        study.run_study("zhao1996", {"zones": [True], "dx": [0.015]})
    with pytest.raises(ts.SceneError, match="unknown|a parameter"):
        study.run_study("zhao1996", {"dx": [0.02]}, fixed={"nonsense": 1})


def test_cli_study_bad_input_exit_code_2(tmp_path, capsys, no_runs):
    out = tmp_path / "s"
    for argv in (["study", "hydrostatic_tank", "--sweep", "dxx=0.1", "--out", str(out)],
                 ["study", "hydrostatic_tank", "--sweep", "dx=", "--out", str(out)],
                 ["study", "wedge_drop", "--sweep", "dx=0.1,0.05", "--out", str(out)],
                 ["study", "hydrostatic_tank", "--sweep", "cfl=2", "--out", str(out)],
                 ["study", "hydrostatic_tank", "--sweep", "dx=0.1", "--set", "nope=1",
                  "--out", str(out)]):
        assert cli.main(argv) == 2, argv
        assert "error" in capsys.readouterr().err
    assert not out.exists()


def test_sweep_parsing_and_combinations():
    sw = study.parse_sweeps("dam_break", ["dx=0.1,0.05", "precision=f32,f64", "delta=on,off",
                                          "integrator=symplectic"])
    assert sw == {"dx": [0.1, 0.05], "precision": ["f32", "f64"], "delta": ["on", "off"],
                  "integrator": ["symplectic"]}
    assert len(study.combinations(sw, "product")) == 8
    each = study.combinations(sw, "each")
    assert len(each) == 4 and each[0] == {"dx": 0.1, "precision": "f32", "delta": "on",
                                          "integrator": "symplectic"}
    scene, metric, _ = study.build_case("dam_break", {"dx": 0.1, "delta": "off"})
    assert scene.delta == 0.0 and scene.t_end == pytest.approx(2.5 * scene.info["time_scale"])
    scene, _, _ = study.build_case("dam_break", {"dx": 0.1, "delta": "on"})
    assert scene.delta == 0.1
    # variable h on a body scene: a zone at dx around the impact, far field at 2 dx
    scene, _, _ = study.build_case("zhao1996", {"dx": 0.02, "zones": True})
    assert scene.dx == pytest.approx(0.04) and len(scene.zones) == 1
    assert scene.zones[0].dx == pytest.approx(0.02)
    assert scene.tank.height / 0.04 == pytest.approx(round(scene.tank.height / 0.04))


# ------------------------------------------------------------------------------ analysis
def test_pareto_front():
    cost = [1.0, 2.0, 3.0, 4.0, 2.5, math.nan]
    err = [0.5, 0.6, 0.2, 0.1, 0.2, 0.0]
    assert study.pareto_front(cost, err) == [0, 4, 3]


def test_observed_orders_on_known_data():
    for p_true, dxs in ((2.0, [0.04, 0.02, 0.01]), (1.3, [0.03, 0.02, 0.0125]),
                        (0.7, [0.1, 0.05, 0.03])):
        q = [3.0 - 5.0 * d**p_true for d in dxs]
        p, qinf = study.richardson_order(dxs, q)
        assert p == pytest.approx(p_true, rel=1e-6) and qinf == pytest.approx(3.0)
        assert study.fit_order(dxs, [5.0 * d**p_true for d in dxs]) == pytest.approx(p_true)
    # oscillatory convergence: no order
    assert math.isnan(study.richardson_order([0.04, 0.02, 0.01], [1.0, 1.2, 1.1])[0])
    rows = [{"dx": d, "dx_fine": d, "status": "ok", "quantity": 1 + d**2, "error": d**2,
             "precision": "f32"} for d in (0.08, 0.04, 0.02, 0.01)]
    conv = study.convergence(rows, ["dx", "precision"])
    assert len(conv) == 1 and len(conv[0]["richardson"]) == 2
    assert conv[0]["order_richardson_finest"] == pytest.approx(2.0)
    assert conv[0]["order_fit_error"] == pytest.approx(2.0)


def test_metric_functions_on_known_data():
    # dam break: the MPS curve itself has zero error
    ref = load_reference("dam_break")["koshizuka_oka_1996_mps"]
    T = np.arange(0.0, 2.5001, 0.05)
    Z = np.interp(T, ref["T"], ref["Z"])
    assert study.dam_break_front_error(T, Z)["error"] == pytest.approx(0.0, abs=1e-12)
    assert study.dam_break_front_error(T, Z + 0.1)["error"] == pytest.approx(0.1)
    # wedge entry: a force midway between von Karman and Wagner is inside the band
    t = np.linspace(0, 0.02, 400)
    F = 0.5 * (theory.von_karman_force(t, 5.0, 30.0) + theory.wagner_force(t, 5.0, 30.0))
    r = study.wedge_entry_band(t, F, 5.0, 30.0, 0.005, 0.015)
    assert r["error"] == 0.0 and 4 / math.pi**2 < r["quantity"] < 1.0
    r = study.wedge_entry_band(t, 1.5 * theory.wagner_force(t, 5.0, 30.0), 5.0, 30.0,
                               0.005, 0.015)
    assert r["error"] == pytest.approx(0.5, rel=0.02)
    assert study.band_distance(100.0, 86.6, 136.0) == 0.0
    assert study.band_distance(150.0, 86.6, 136.0) == pytest.approx(14 / 136)


# ------------------------------------------------------------------------------ a tiny study
def test_tiny_study_writes_csv_plot_and_order(tmp_path):
    out = tmp_path / "study"
    res = study.run_study("hydrostatic_tank", {"dx": [0.15, 0.1, 0.075]}, fixed=TINY,
                          out=str(out), progress=None)
    assert len(res.rows) == 3
    for r in res.rows:
        assert r["status"] == "ok", r
        assert r["particles"] > 0 and r["steps"] > 10 and r["step_s"] > 0
        assert r["psps"] == pytest.approx(r["particles"] * (r["steps"] - 1) / r["step_s"])
        assert 0.0 <= r["error"] < 0.05
    with open(out / "study.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3
    for col in ("dx", "status", "particles", "steps", "step_s", "wall_s", "psps", "error",
                "quantity"):
        assert col in rows[0]
    assert (out / "study.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "convergence.csv").exists()
    data = json.loads((out / "study.json").read_text())
    assert len(data["convergence"]) == 1 and data["convergence"][0]["dx"] == [0.15, 0.1, 0.075]
    assert "convergence" in res.table()


def test_cli_study_one_run(tmp_path, capsys):
    out = tmp_path / "s"
    argv = ["study", "hydrostatic_tank", "--sweep", "dx=0.15", "--sweep", "cfl=0.25,0.5",
            "--set", "t_end=0.45", "--set", "gravity_ramp=0.2", "--out", str(out)]
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    assert "| dx | cfl |" in text
    with open(out / "study.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["cfl"] for r in rows] == ["0.25", "0.5"]
    assert all(r["status"] == "ok" for r in rows)


def test_plot_without_matplotlib(tmp_path, monkeypatch):
    """CI installs no matplotlib: the figures fall back to the built-in raster plot."""
    import builtins
    real = builtins.__import__

    def no_mpl(name, *a, **k):
        if name.startswith("matplotlib"):
            raise ImportError(name)
        return real(name, *a, **k)
    monkeypatch.setattr(builtins, "__import__", no_mpl)
    p = study.Panel("t", "x", "y", logx=True).line([1, 2, 4], [3, 2, 1], "a", "o-")
    p.band(1.5, 2.5, "band").hline(2.0, "ref").vline(2.0, "v")
    path = study.save_figure([p, study.Panel("empty")], str(tmp_path / "f.png"))
    assert open(path, "rb").read()[:4] == b"\x89PNG"


# ------------------------------------------------------------------------------ validation
def test_validation_report_smoke(tmp_path, monkeypatch):
    """Level smoke, two cases, plus a case that goes unstable: one Markdown page with each
    case's figure, numbers, tolerance and pass/fail; the unstable case fails with the
    solver's message and the others still run."""
    def unstable(lv, out, arch):
        raise ts.SimulationError("NaN in particle 3 at step 7, t = 0.01 s", 7, 0.01, 3)
    monkeypatch.setitem(validate.CASES, "broken", unstable)
    monkeypatch.setitem(validate.SETTINGS, "broken", {"smoke": {}})
    out = tmp_path / "val"
    rep = validate.run_validation("smoke", str(out), cases=["hydrostatic_tank", "zhao1996",
                                                            "broken"], progress=None)
    assert rep["total"] == 3
    text = (out / "validation.md").read_text()
    for name in ("hydrostatic_tank", "zhao1996", "broken"):
        assert f"## {name}" in text
    assert "| quantity | value | tolerance | result |" in text
    assert "NaN in particle 3 at step 7" in text
    assert "![hydrostatic_tank](hydrostatic_tank.png)" in text
    assert (out / "hydrostatic_tank.png").exists() and (out / "zhao1996.png").exists()
    by = {c["name"]: c for c in rep["cases"]}
    assert by["broken"]["passed"] is False
    assert by["hydrostatic_tank"]["checks"]  # numbers with tolerances
    with pytest.raises(ts.SceneError, match="level"):
        validate.run_validation("medium", str(out))
    with pytest.raises(ts.SceneError, match="case"):
        validate.run_validation("smoke", str(out), cases=["nope"])
