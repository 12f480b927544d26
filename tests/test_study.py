"""Speed against accuracy (taichi_sph/lab/study.py, `taichi-sph study`) and the validation report
(taichi_sph/lab/validate.py, `taichi-sph validate`), issue 7.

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
import subprocess
import sys

import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph import cli
from taichi_sph.analysis import convergence as conv
from taichi_sph.analysis import metrics, theory
from taichi_sph.lab import figures, study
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
                  "--out", str(out)],
                 # a key both fixed and swept: the sweep silently replaced the --set value
                 ["study", "hydrostatic_tank", "--sweep", "dx=0.1", "--set", "dx=0.05",
                  "--out", str(out)]):
        assert cli.main(argv) == 2, argv
        assert "error" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("where", ["under_file", "dangling", "under_dangling"])
@pytest.mark.parametrize("command", ["study", "validate", "convergence"])
def test_out_that_cannot_be_a_folder_is_one_line_before_any_run(command, where, tmp_path,
                                                                 capsys, no_runs):
    """--out under a regular file or through a link to nothing: exit code 2 naming --out,
    before any run (study passed these to its first CSV write, after the first run, and
    validate and convergence to os.makedirs: a traceback, exit 1)."""
    (tmp_path / "file").write_text("mine")
    os_link = tmp_path / "dangling"
    os_link.symlink_to(tmp_path / "nowhere")
    out = {"under_file": tmp_path / "file" / "sub", "dangling": os_link,
           "under_dangling": os_link / "sub"}[where]
    (tmp_path / "runs").mkdir()
    argv = {"study": ["study", "hydrostatic_tank", "--sweep", "dx=0.15", "--set",
                      "t_end=0.45", "--set", "gravity_ramp=0.2", "--scheduler", "none"],
            "validate": ["validate", "--level", "smoke", "--case", "hydrostatic_tank"],
            "convergence": ["convergence", "--runs", str(tmp_path / "runs"),
                            "--resolutions", "coarse"]}[command]
    assert cli.main(argv + ["--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--out" in err and str(out) in err, err
    assert (tmp_path / "file").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling", "file", "runs"]
    assert not list((tmp_path / "runs").iterdir())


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
    assert figures.pareto_front(cost, err) == [0, 4, 3]


def test_observed_orders_on_known_data():
    for p_true, dxs in ((2.0, [0.04, 0.02, 0.01]), (1.3, [0.03, 0.02, 0.0125]),
                        (0.7, [0.1, 0.05, 0.03])):
        q = [3.0 - 5.0 * d**p_true for d in dxs]
        p, qinf = conv.richardson_order(dxs, q)
        assert p == pytest.approx(p_true, rel=1e-6) and qinf == pytest.approx(3.0)
        assert conv.fit_order(dxs, [5.0 * d**p_true for d in dxs]) == pytest.approx(p_true)
    # oscillatory convergence: no order
    assert math.isnan(conv.richardson_order([0.04, 0.02, 0.01], [1.0, 1.2, 1.1])[0])
    rows = [{"dx": d, "dx_fine": d, "status": "ok", "quantity": 1 + d**2, "error": d**2,
             "precision": "f32"} for d in (0.08, 0.04, 0.02, 0.01)]
    orders = conv.convergence(rows, ["dx", "precision"])
    assert len(orders) == 1 and len(orders[0]["richardson"]) == 2
    assert orders[0]["order_richardson_finest"] == pytest.approx(2.0)
    assert orders[0]["order_fit_error"] == pytest.approx(2.0)
    # the converged value a body scene's runs are judged against: extrapolated where the
    # finest three are monotone, else the finest run's own value
    assert conv.reference_value([0.04, 0.02, 0.01], [3 - 5 * d**2 for d in (0.04, 0.02, 0.01)]) \
        == (pytest.approx(3.0), "extrapolated")
    assert conv.reference_value([0.04, 0.02, 0.01], [1.0, 1.2, 1.1]) == (1.1, "finest")
    assert conv.reference_value([0.02, 0.01], [1.0, 1.2]) == (1.2, "finest")


def test_metric_functions_on_known_data():
    # dam break: the MPS curve itself has zero error
    ref = load_reference("dam_break")["koshizuka_oka_1996_mps"]
    T = np.arange(0.0, 2.5001, 0.05)
    Z = np.interp(T, ref["T"], ref["Z"])
    assert metrics.dam_break_front_error(T, Z)["error"] == pytest.approx(0.0, abs=1e-12)
    assert metrics.dam_break_front_error(T, Z + 0.1)["error"] == pytest.approx(0.1)
    # wedge entry: a force midway between von Karman and Wagner is inside the band
    t = np.linspace(0, 0.02, 400)
    F = 0.5 * (theory.von_karman_force(t, 5.0, 30.0) + theory.wagner_force(t, 5.0, 30.0))
    r = metrics.wedge_entry_band(t, F, 5.0, 30.0, 0.005, 0.015)
    assert r["error"] == 0.0 and 4 / math.pi**2 < r["quantity"] < 1.0
    r = metrics.wedge_entry_band(t, 1.5 * theory.wagner_force(t, 5.0, 30.0), 5.0, 30.0,
                               0.005, 0.015)
    assert r["error"] == pytest.approx(0.5, rel=0.02)
    assert metrics.band_distance(100.0, 86.6, 136.0) == 0.0
    assert metrics.band_distance(150.0, 86.6, 136.0) == pytest.approx(14 / 136)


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
            "--set", "t_end=0.45", "--set", "gravity_ramp=0.2", "--out", str(out),
            "--scheduler", "none"]  # in this process (the local cluster: tests below)
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    assert "| dx | cfl |" in text
    with open(out / "study.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["cfl"] for r in rows] == ["0.25", "0.5"]
    assert all(r["status"] == "ok" for r in rows)


# ------------------------------------------------------------------------------ dask
TIMINGS = {"setup_s", "first_step_s", "step_s", "wall_s", "psps", "step_s_runs"}


def test_study_on_a_local_cluster_equals_in_process(tmp_path, capsys):
    """`taichi-sph study` (default --scheduler auto, --workers 2) runs its cases on a dask
    LocalCluster of two one-thread workers, and writes the rows of the in-process study:
    the same columns, in run order, every number but the timings equal to the bit (one
    Taichi thread per worker; the in-process run here has one thread under xdist, all cores
    without it, and this scene's result does not depend on it), the same convergence.csv
    and JSON; the plot is drawn."""
    pytest.importorskip("distributed")
    sweeps = ["dx=0.2,0.15,0.1", "cfl=0.5"]
    out = tmp_path / "cluster"
    argv = ["study", "hydrostatic_tank", "--set", "t_end=0.45", "--set", "gravity_ramp=0.2",
            "--workers", "2", "--out", str(out)]
    for sw in sweeps:
        argv += ["--sweep", sw]
    assert cli.main(argv) == 0
    text = capsys.readouterr().out
    assert "3 runs on a local dask cluster of 2 worker processes" in text
    ref = study.run_study("hydrostatic_tank", sweeps, fixed=TINY, out=str(tmp_path / "here"),
                          progress=None, scheduler="none")
    assert [r["status"] for r in ref.rows] == ["ok"] * 3

    def rows(folder):
        with open(folder / "study.csv") as f:
            return list(csv.DictReader(f))
    got, want = rows(out), rows(tmp_path / "here")
    assert list(got[0]) == list(want[0])
    assert [r["run"] for r in got] == ["0", "1", "2"]
    for g, w in zip(got, want):
        assert {k: v for k, v in g.items() if k not in TIMINGS} == \
            {k: v for k, v in w.items() if k not in TIMINGS}
    assert (out / "convergence.csv").read_text() == \
        (tmp_path / "here" / "convergence.csv").read_text()
    jg, jw = (json.loads((d / "study.json").read_text()) for d in (out, tmp_path / "here"))
    for j in (jg, jw):
        j["rows"] = [{k: v for k, v in r.items() if k not in TIMINGS} for r in j["rows"]]
    assert jg == jw and len(jg["convergence"]) == 1
    assert (out / "study.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


_DIES = """
import os
from taichi_sph.lab.parallel import run_remote as _run_remote

def dies_on_run_1(i, *args):
    if i == 1:
        os._exit(1)  # the worker process dies, as one killed for its memory would
    return _run_remote(i, *args)
"""


def test_study_case_whose_worker_dies_is_one_line(tmp_path, capsys, monkeypatch):
    """A case whose worker process dies each time it runs it (here os._exit; in use, a run
    killed for its memory): `taichi-sph study` stops with one line naming the run, exit
    code 3, the rows of the runs that finished written.  Before, dask's KilledWorker came
    out as a traceback (exit 1)."""
    pytest.importorskip("distributed")
    import dask
    from taichi_sph.lab import parallel
    ns = {"__name__": "taichi_sph_test_dies"}  # no importable module: pickled by value
    exec(_DIES, ns)
    monkeypatch.setattr(parallel, "run_remote", ns["dies_on_run_1"])
    out = tmp_path / "st"
    argv = ["study", "hydrostatic_tank", "--sweep", "dx=0.2,0.15,0.1", "--set", "t_end=0.45",
            "--set", "gravity_ramp=0.2", "--workers", "3", "--out", str(out)]
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        assert cli.main(argv) == 3
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "run 1 of the study (dx=0.15)" in err[0], err
    assert "worker process it was on died" in err[0] and "Traceback" not in err[0], err


_DIES_ONCE = """
import os, sys
from taichi_sph import cli
from taichi_sph.lab import parallel

_run_remote = parallel.run_remote

def dies_once(i, *args):
    marker = os.path.join(MARKERS, f"died_{i}")
    if not os.path.exists(marker):  # each case's first run: its worker process dies
        open(marker, "w").close()
        os._exit(1)
    return _run_remote(i, *args)

if __name__ == "__main__":
    parallel.run_remote = dies_once
    sys.exit(cli.main(sys.argv[1:]))
"""


@pytest.mark.slow
def test_study_whose_workers_all_die_once_finishes(tmp_path):
    """Every case's first run kills its worker process (both workers die, their nannies
    start new ones at new addresses): each case runs again and the study finishes with
    all its rows.  Before, the cases placed on the dead workers waited for ever in dask's
    'no-worker' state (the study hung; run_cases now submits them again unplaced)."""
    pytest.importorskip("distributed")
    script = tmp_path / "dies_once.py"
    script.write_text(f"MARKERS = {str(tmp_path)!r}\n" + _DIES_ONCE)
    out = tmp_path / "st"
    r = subprocess.run([sys.executable, str(script), "study", "hydrostatic_tank", "--sweep",
                        "dx=0.2,0.15,0.1", "--set", "t_end=0.45", "--set", "gravity_ramp=0.2",
                        "--workers", "2", "--out", str(out)],
                       capture_output=True, text=True, timeout=150)
    assert r.returncode == 0, r.stderr[-2000:]
    assert sorted(p.name for p in tmp_path.glob("died_*")) == ["died_0", "died_1", "died_2"]
    rows = list(csv.DictReader(open(out / "study.csv")))
    assert [row["status"] for row in rows] == ["ok"] * 3, rows


_TAKEN_OVER = """
import os, time

def case(i, scene_name, settings, fixed, arch, repeat):
    if i == 0 and not os.path.exists(os.path.join(MARKERS, "died_0")):
        open(os.path.join(MARKERS, "died_0"), "w").close()
        time.sleep(0.5)
        os._exit(1)  # worker 0 dies; case 2, placed behind case 0, goes to worker 1
    with open(os.path.join(MARKERS, f"start_{i}"), "a") as f:
        f.write("x")
    time.sleep(0.1 if i == 1 else 3.0)
    return {"run": i}, None
"""


def test_case_another_worker_took_over_is_not_run_again(tmp_path, monkeypatch):
    """Worker 0 dies in case 0; dask gives cases 0 and 2 (placed on it) to worker 1, which
    starts them: run_cases leaves them there, each case started once and done once.  Before,
    every pending case placed on the dead worker was cancelled and submitted again at the
    next look, a case running on worker 1 too (it started twice, its first run lost)."""
    pytest.importorskip("distributed")
    import logging
    from distributed import Client, LocalCluster
    from taichi_sph.lab import parallel
    ns = {"__name__": "taichi_sph_test_taken_over", "MARKERS": str(tmp_path)}
    exec(_TAKEN_OVER, ns)  # no importable module: pickled by value
    monkeypatch.setattr(parallel, "run_remote", ns["case"])
    monkeypatch.setattr(parallel, "REPLACE_AFTER", 0.5)
    cases = [({"dx": v}, None) for v in (0.1, 0.2, 0.3)]  # placed: 0 and 2 on worker 0
    assert parallel.placement(cases, 2) == [[0, 2], [1]]
    done = []
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None, memory_limit=0,
                      silence_logs=logging.CRITICAL) as cluster, Client(cluster) as client:
        parallel.run_cases(client, "x", cases, {}, "cpu", 1,
                           lambda i, row, band: done.append((i, row["run"])))
    assert sorted(done) == [(0, 0), (1, 1), (2, 2)], done
    assert {i: (tmp_path / f"start_{i}").read_text() for i in range(3)} == \
        {0: "x", 1: "x", 2: "x"}


def test_scheduler_choice():
    """auto: a local cluster with dask, two cases or more and the CPU, else in-process;
    --workers at most one per case; without dask auto is in-process."""
    from taichi_sph.lab import parallel
    have = parallel.dask_available()
    p = parallel.plan("auto", 2, "cpu", 3)
    assert (p.kind, p.workers) == (("local", 2) if have else ("none", 1))
    assert parallel.plan("auto", None, "cpu", 1).kind == "none"
    assert parallel.plan("auto", 4, "cuda", 5).kind == "none"
    assert parallel.plan("none", None, "cpu", 5).kind == "none"
    if have:
        assert parallel.plan("local", 8, "cpu", 3).workers == 3
        assert parallel.plan("tcp://10.0.0.1:8786").address == "tcp://10.0.0.1:8786"
        for ok in ("tcp://10.0.0.1:1", "host.example:65535", "ws://[::1]:8786"):
            assert parallel.plan(ok).address == ok
    # cases that differ only in run-time settings share a worker (and its compiled solver)
    g = parallel.solver_group
    assert g({"dx": 0.1, "cfl": 0.25}) == g({"dx": 0.1, "cfl": 0.5}) != g({"dx": 0.2})
    assert g({"delta": "on"}) == g({"delta": 0.05}) != g({"delta": "off"})


def test_bad_scheduler_exit_code_2(tmp_path, capsys, no_runs, monkeypatch):
    """A bad --scheduler or --workers, or an ADDRESS (or local) without dask.distributed:
    exit code 2, one line naming the option, nothing written, no run started."""
    out = tmp_path / "s"
    base = ["study", "hydrostatic_tank", "--sweep", "dx=0.15,0.1", "--set", "t_end=0.45",
            "--set", "gravity_ramp=0.2", "--out", str(out)]
    cases = [(["--scheduler", "somewhere"], "--scheduler"),
             (["--scheduler", "tcp://host:port"], "--scheduler"),
             (["--workers", "0"], "--workers"),
             (["--scheduler", "none", "--workers", "2"], "--workers")]
    for extra, word in cases:
        assert cli.main(base + extra) == 2, extra
        err = capsys.readouterr().err
        assert word in err and len(err.strip().splitlines()) == 1, err
    if parallel_available():  # a scheduler that does not answer
        from taichi_sph.lab import parallel
        monkeypatch.setattr(parallel, "CONNECT_TIMEOUT", 1.0)
        assert cli.main(base + ["--scheduler", "tcp://127.0.0.1:9"]) == 2
        err = capsys.readouterr().err
        assert "--scheduler = 'tcp://127.0.0.1:9'" in err and "answered" in err, err
    # dask not installed: auto is in-process (no_runs: the run is refused by the fixture),
    # local or an address is bad input
    monkeypatch.setitem(sys.modules, "distributed", None)
    for value in ("tcp://127.0.0.1:8786", "local"):
        assert cli.main(base + ["--scheduler", value]) == 2, value
        err = capsys.readouterr().err
        assert "--scheduler" in err and "dask.distributed is not installed" in err, err
    with pytest.raises(AssertionError, match="a run started"):
        cli.main(base)
    assert not out.exists()


@pytest.mark.parametrize("value", ["tls://127.0.0.1:8786", "ucx://127.0.0.1:8786",
                                   "inproc://127.0.0.1/1/1", "127.0.0.1:99999", "127.0.0.1:0",
                                   "tcp://127.0.0.1:65536", "http://127.0.0.1:8786"])
def test_scheduler_address_scheme_and_port(value, tmp_path, capsys, no_runs):
    """Only [tcp:// or ws://]host:port with a port of 1 to 65535 (no connection tried):
    tls://, ucx://, inproc:// and port 99999 were taken and ended in tracebacks."""
    out = tmp_path / "s"
    assert cli.main(["study", "hydrostatic_tank", "--sweep", "dx=0.15,0.1", "--out", str(out),
                     "--scheduler", value]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"--scheduler = {value!r}" in err, err
    assert "port 1 to 65535" in err and not out.exists()


def _listener(mode):
    """A TCP listener that is no dask scheduler: 'silent' accepts and says nothing, 'garbage'
    answers like a web server, 'close' hangs up at once.  Returns (port, stop)."""
    import socket
    import threading
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    srv.settimeout(0.2)
    stop, held = threading.Event(), []

    def serve():
        while not stop.is_set():
            try:
                c, _ = srv.accept()
            except OSError:
                continue
            if mode == "garbage":
                c.sendall(b"HTTP/1.0 400 Bad Request\r\nContent-Length: 0\r\n\r\n" * 8)
            if mode == "close":
                c.close()
            else:
                held.append(c)
        for c in held:
            c.close()
        srv.close()
    threading.Thread(target=serve, daemon=True).start()
    return srv.getsockname()[1], stop.set


def _study_on_a_thread(out, address, wait):
    """`taichi-sph study` of a small sweep on `address`, run on a thread joined for `wait`
    seconds, so that a hang fails the test instead of hanging it: (still running, {"rc" or
    "error": ...}, seconds waited)."""
    import threading
    import time
    got = {}

    def go():
        try:
            got["rc"] = cli.main(["study", "hydrostatic_tank", "--sweep", "dx=0.15,0.1",
                                  "--out", str(out), "--scheduler", address])
        except BaseException as e:  # noqa: BLE001
            got["error"] = e
    t0 = time.monotonic()
    th = threading.Thread(target=go, daemon=True)
    th.start()
    th.join(wait)
    return th.is_alive(), got, time.monotonic() - t0


@pytest.mark.parametrize("mode", ["silent", "garbage", "close"])
def test_scheduler_address_that_is_no_dask_scheduler(mode, tmp_path, capsys, no_runs,
                                                     monkeypatch):
    """A listener at --scheduler that is no dask scheduler: exit 2 and one line naming
    --scheduler within the connect deadline.  Before, a silent one (or `python3 -m
    http.server`) hung for ever in Client.start, whatever the timeout, and a web server's
    reply read as a frame length ended in numpy's MemoryError (3 EiB)."""
    from taichi_sph.lab import parallel
    if not parallel.dask_available():
        pytest.skip("dask.distributed is not installed")
    monkeypatch.setattr(parallel, "CONNECT_TIMEOUT", 2.0)
    port, stop = _listener(mode)
    address = f"tcp://127.0.0.1:{port}"
    out = tmp_path / "s"
    alive, got, took = _study_on_a_thread(out, address, 30.0)
    stop()
    assert not alive, f"still connecting to a {mode} listener after 30 s"
    assert "error" not in got, repr(got.get("error"))
    assert got["rc"] == 2 and took < 15.0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"--scheduler = {address!r}" in err, err
    assert "dask" in err and not out.exists()


def test_scheduler_whose_workers_never_answer(tmp_path, capsys, no_runs, monkeypatch):
    """A scheduler that answers and has a worker, but whose workers never return from the
    version check (client.run): refused with one line naming --scheduler once
    WORKER_TIMEOUT has passed, nothing written.  Before, _check_workers called client.run
    without a deadline and the study hung there for ever (here: still waiting after 20 s)."""
    import threading
    from taichi_sph.lab import parallel
    if not parallel.dask_available():
        pytest.skip("dask.distributed is not installed")
    release = threading.Event()

    class Hung:  # a client of a scheduler whose one worker hangs in whatever it runs
        closed = False

        def wait_for_workers(self, n, timeout=None):
            return None

        def run(self, fn, *a, **k):
            release.wait()
            return {}

        def close(self):
            Hung.closed = True
    monkeypatch.setattr(parallel, "_connect", lambda address: Hung())
    monkeypatch.setattr(parallel, "WORKER_TIMEOUT", 1.0, raising=False)
    out, address = tmp_path / "s", "tcp://127.0.0.1:8786"
    alive, got, took = _study_on_a_thread(out, address, 20.0)
    release.set()
    assert not alive, "still waiting for the workers after 20 s"
    assert "error" not in got, repr(got.get("error"))
    assert got["rc"] == 2 and took < 10.0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"--scheduler = {address!r}" in err, err
    assert "within 1 s" in err and Hung.closed and not out.exists()


def parallel_available():
    from taichi_sph.lab import parallel
    return parallel.dask_available()


def test_plot_without_matplotlib(tmp_path, monkeypatch):
    """CI installs no matplotlib: the figures fall back to the built-in raster plot."""
    import builtins
    real = builtins.__import__

    def no_mpl(name, *a, **k):
        if name.startswith("matplotlib"):
            raise ImportError(name)
        return real(name, *a, **k)
    monkeypatch.setattr(builtins, "__import__", no_mpl)
    p = figures.Panel("t", "x", "y", logx=True).line([1, 2, 4], [3, 2, 1], "a", "o-")
    p.band(1.5, 2.5, "band").hline(2.0, "ref").vline(2.0, "v")
    path = figures.save_figure([p, figures.Panel("empty")], str(tmp_path / "f.png"))
    assert open(path, "rb").read()[:4] == b"\x89PNG"


# ------------------------------------------------------------------------------ validation
@pytest.mark.slow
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


def test_validation_report_summary_links_reach_their_sections(tmp_path, monkeypatch):
    """The summary table's links point at the ids GitHub and Python-Markdown give the case
    headings (`## hydrostatic_tank` -> #hydrostatic_tank: underscores are kept); they
    pointed at #hydrostatic-tank, which no heading has."""
    import re
    case = lambda lv, out, arch: {"title": "t", "figure": None, "setup": "", "wall": 0.0,
                                  "checks": [validate.Check("n", 1.0, "< 2", True)]}
    for name in ("my_case_one", "two"):
        monkeypatch.setitem(validate.CASES, name, case)
        monkeypatch.setitem(validate.SETTINGS, name, {"smoke": {}})
    validate.run_validation("smoke", str(tmp_path), cases=["my_case_one", "two"],
                            progress=None)
    text = (tmp_path / "validation.md").read_text()

    def github_id(h):
        return re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-")
    ids = {github_id(h) for h in re.findall(r"^## (.+)$", text, re.M)}
    links = re.findall(r"\]\(#([^)]+)\)", text)
    assert links == ["my_case_one", "two"] and set(links) <= ids, (links, ids)


def test_still_air_check_tells_hydrostatic_air_from_flat_air():
    """validate's air_water_tank air check on the quick level's seeded tank (dx = 0.025):
    air at its hydrostatic pressure scores 0; air at one pressure, the column's mean (no
    gradient at all), 0.475; at zero gauge 0.975; both above the bound (0.4) that the
    default formulation meets with 0.20 at quick and full."""
    from taichi_sph.scenes import library as scenes
    from taichi_sph.scenes.seeding import build_particles
    sc = scenes.air_water_tank(dx=0.025, width=0.25, water_depth=0.5, tank_height=1.0)
    sc.validate()
    a, _ = build_particles(sc)
    x = a["x"][(a["kind"] == 0) & (a["phase"] == 1)]
    H, Hi, ra = sc.tank.height, sc.info["interface"], sc.phases[1].rho0
    col = ra * 9.81 * (H - Hi)

    def score(p):
        return validate.air_row_error(x, p, sc) / col
    assert score(sc.background_pressure + ra * 9.81 * (H - x[:, 1])) < 1e-9
    assert score(np.full(len(x), 0.5 * col)) == pytest.approx(0.475, abs=0.01)
    assert score(np.zeros(len(x))) == pytest.approx(0.975, abs=0.01)
    assert score(np.full(len(x), 0.5 * col)) > validate.AIR_COLUMN_BOUND

def test_convergence_check_fails_a_drift_and_passes_an_order():
    """validate's convergence check (change per e-fold of dx, finest pair / coarsest pair,
    under validate.CONVERGING_BELOW = 0.9) on the full level's dam-break spacings 0.05,
    1/30, 0.025: q = ln dx never converges and scores 1.0, failing (the ratio of the raw
    changes, which the check compared before, is 0.71 and passed); q = dx
    (order 1) 0.70, q = dx^2 0.49; q = 1/dx, diverging, 1.41; the dam-break fronts of
    docs/validation.md (2.006, 2.040, 2.058) 0.75; on equal ratios (Zhao's 0.02, 0.015,
    0.01, 0.0075) it is the ratio of the raw changes."""
    dx = [0.05, 1 / 30, 0.025]
    ratio = validate.change_ratio
    assert ratio(dx, [math.log(d) for d in dx]) == pytest.approx(1.0)
    assert abs(math.log(dx[1] / dx[2])) / abs(math.log(dx[0] / dx[1])) == pytest.approx(0.71,
                                                                                    abs=0.005)
    assert ratio(dx, [2.0 + d for d in dx]) == pytest.approx(0.705, abs=0.005)
    assert ratio(dx, [2.0 + d * d for d in dx]) == pytest.approx(0.493, abs=0.005)
    assert ratio(dx, [1.0 / d for d in dx]) == pytest.approx(1.409, abs=0.005)
    bound = validate.CONVERGING_BELOW
    assert not ratio(dx, [math.log(d) for d in dx]) < bound
    assert not ratio(dx, [1.0 / d for d in dx]) < bound
    assert ratio(dx, [2.0 + d for d in dx]) < bound
    assert ratio(dx, [2.006, 2.040, 2.058]) < bound
    z = [0.02, 0.015, 0.01, 0.0075]
    q = [160.0, 134.7, 138.6, 132.0]
    assert ratio(z, q) == pytest.approx(abs(q[3] - q[2]) / abs(q[1] - q[0]))


class _FakeStudy:
    """What validate's convergence case reads of lab.study.run_study's result."""

    def __init__(self, dxs, q, err):
        self.rows = [{"dx_fine": d, "status": "ok", "quantity": v, "error": e, "step_s": 1.0}
                     for d, v, e in zip(dxs, q, err)]
        self.convergence = [{"key": "quantity", "order_richardson_finest": 1.0, "dx": dxs}]
        self.files = {"png": "study.png"}


def test_validation_cases_fail_on_wrong_answers_and_on_reported_rows_only(tmp_path,
                                                                        monkeypatch):
    """A validation case passes only on what it judges: one whose rows are all "reported"
    fails (it showed nothing); the full level's convergence case, on studies with known
    answers (lab.study.run_study replaced), passes runs converging at order 1 and fails a
    Zhao peak drifting like ln dx inside the theory band (no run errs, the band holds, each
    observed order is reported: only the convergence check sees the drift) and a dam-break
    front whose error grows with refinement."""
    monkeypatch.setitem(validate.CASES, "reported_only", lambda lv, out, arch: {
        "title": "reported only", "figure": None, "setup": "", "wall": 0.0,
        "checks": [validate.Check("a number", 1.0, "reported", None)]})
    monkeypatch.setitem(validate.SETTINGS, "reported_only", {"smoke": {}})
    rep = validate.run_validation("smoke", str(tmp_path / "r"), cases=["reported_only"],
                                  progress=None)
    assert rep["passed"] == 0 and rep["cases"][0]["passed"] is False
    assert "judged checks" in (tmp_path / "r" / "validation.md").read_text()

    zdx = validate.SETTINGS["convergence"]["full"]["zhao"]
    ddx = validate.SETTINGS["convergence"]["full"]["dam_break"]

    def verdict(zq, derr):
        def fake(scene, sweeps, out=None, progress=None):
            if scene == "zhao1996":
                return _FakeStudy(zdx, zq, [0.0] * len(zdx))
            return _FakeStudy(ddx, [2.0 + d for d in ddx], derr)
        monkeypatch.setattr(validate, "run_study", fake)
        r = validate.run_validation("full", str(tmp_path / "c"), cases=["convergence"],
                                    progress=None)
        return r["cases"][0]["passed"], r["cases"][0]
    ok, case = verdict([110.0 + 1000.0 * d for d in zdx], list(ddx))
    assert ok, [(c.name, c.value, c.passed) for c in case["checks"]]
    drift = [60.0 - 15.0 * math.log(d) for d in zdx]  # 118.7 .. 133.4 m/s^2: in the band
    ok, case = verdict(drift, list(ddx))
    assert not ok
    assert [c.name.split(":")[0] for c in case["checks"] if c.passed is False] == ["zhao1996"]
    ok, _ = verdict([110.0 + 1000.0 * d for d in zdx], [0.01 / d for d in ddx])
    assert not ok


# ------------------------------------------------------------------------------ impact metrics
def test_reference_theory_numbers_are_the_theorys():
    """The theory numbers shipped with the reference data are what analysis/theory.py gives
    for the case's own parameters, to the digits stored: the Zhao drop's band (86.6 .. 136
    m/s^2 at 17.5 .. 11.2 ms after contact) and the oger2005 section's symmetric Wagner peak
    and the free fall's contact (taichi_sph/data)."""
    z = load_reference("wedge_drops")["zhao_faltinsen_aarsnes_1996"]
    v0, M, beta = z["velocity_at_contact_m_s"], z["mass_kg_per_m"], z["deadrise_deg"]
    for th in ("von_karman", "wagner"):
        assert theory.peak_deceleration(v0, M, beta, theory=th) == pytest.approx(
            z["theory_peak_deceleration_m_s2"][th], abs=0.05)
        assert theory.peak_time(v0, M, beta, theory=th) * 1e3 == pytest.approx(
            z["theory_peak_time_after_contact_ms"][th], abs=0.05)
    o = load_reference("oger2005_wedge")
    tc, vc = theory.free_fall(o["from_paper"]["drop_height_m"])
    assert tc == pytest.approx(o["derived"]["keel_contact_time_s"], abs=5e-5)
    assert vc == pytest.approx(o["derived"]["keel_contact_velocity_m_s"], abs=5e-4)
    d = o["defaults_not_in_paper"]
    assert theory.peak_deceleration(vc, d["mass_kg_per_m"], d["deadrise_deg"]) == pytest.approx(
        d["theory_peak_deceleration_m_s2_wagner_symmetric"], abs=0.05)


def test_heeled_drop_theory_on_known_cases():
    """theory.heeled_drop (per side, chine cap): with no heel and a chine out of reach it is
    the closed form of docs/theory.md section 14; with a heel and no cap it is the closed form
    with K the mean of the two sides' K; with the oger2005 section the low side's chine
    wets before the uncapped peak and the peak is at that wetting."""
    for th in ("wagner", "von_karman"):
        r = theory.heeled_drop(6.15, 241.0, 30.0, 0.0, 10.0, theory=th)
        assert r["peak_deceleration"] == pytest.approx(
            theory.peak_deceleration(6.15, 241.0, 30.0, theory=th), rel=1e-4)
        assert r["peak_time"] == pytest.approx(theory.peak_time(6.15, 241.0, 30.0, theory=th),
                                               rel=1e-3)
        g = theory.THEORIES[th]
        K = 0.5 * math.pi * 1000.0 * g * g * 0.5 * sum(1 / math.tan(math.radians(b))**2
                                                       for b in (5.0, 15.0))
        ys = math.sqrt(990.0 / (5 * K))
        r = theory.heeled_drop(3.459, 990.0, 10.0, 5.0, 50.0, theory=th)
        assert r["peak_deceleration"] == pytest.approx(
            2 * K * ys * 3.459**2 / (990.0 * 1.2**3), rel=1e-4)
        assert r["peak_time"] == pytest.approx(16 / 15 * ys / 3.459, rel=1e-3)
        r = theory.heeled_drop(3.459, 990.0, 10.0, 5.0, 0.4, theory=th)
        assert r["peak_time"] == pytest.approx(r["chine_wetting_times"][0], abs=2e-5)
    with pytest.raises(ValueError, match="deadrise"):
        theory.heeled_drop(3.0, 990.0, 10.0, 12.0, 0.4)


def _synthetic_drop(peak=70.0, t_peak_after=8e-3, sigma=2e-3, t_c=0.3527, heel_deg=5.0,
                    torque=None, dt=1e-5, t_end=0.39):
    """A wedge series with a known answer: the oger2005 body falls at 3.46 m/s to keel contact
    at t_c, the fluid's F_y / M a Gaussian pulse (peak, t_c + t_peak_after, sigma) sampled
    on a sample, the torque given (default 0)."""
    from taichi_sph.scenes import library as scenes
    scene = scenes.oger2005()
    body = scene.bodies[0]
    t = np.round(np.arange(0.341, t_end, dt), 10)
    ang = np.full(len(t), -math.radians(heel_deg))
    off = body.lowest_point((0.0, 0.0), ang[0])
    y = scene.info["water_level"] - off - 3.46 * (t - t_c)
    a = peak * np.exp(-0.5 * ((t - t_c - t_peak_after) / sigma) ** 2)
    tau = np.zeros(len(t)) if torque is None else torque(t)
    om = np.concatenate([[0.0], np.cumsum(0.5 * (tau[1:] + tau[:-1]) * np.diff(t))]) / 60.0
    ang = ang + np.concatenate([[0.0], np.cumsum(0.5 * (om[1:] + om[:-1]) * np.diff(t))])
    h = {"time": t, "position": np.stack([np.full(len(t), 1.6), y], 1), "angle": ang,
         "velocity": np.stack([0 * t, -3.46 + 0 * t], 1), "angular_velocity": om,
         "acceleration": np.stack([0 * t, a - 9.81], 1), "angular_acceleration": tau / 60.0,
         "force": np.stack([0 * t, a * 990.0], 1), "torque": tau}
    return scene, h


def test_impact_metrics_on_a_synthetic_drop():
    from taichi_sph.analysis import impact
    scene, h = _synthetic_drop()
    m = impact.impact_metrics(h, scene.bodies[0], scene.info)
    assert m["contact_time"] == pytest.approx(0.3527, abs=1e-7)
    # the 1 ms centred mean of a Gaussian of sigma 2 ms at its centre
    w = 0.5e-3 / (math.sqrt(2) * 2e-3)
    mean = 70.0 * math.sqrt(math.pi) / (2 * w) * math.erf(w)
    assert m["peak"] == pytest.approx(mean, rel=1e-3)
    assert m["peak_time"] == pytest.approx(0.3527 + 8e-3, abs=1.5e-5)
    # half the (smoothed) peak: s sqrt(2 ln 2) before the peak, s^2 = sigma^2 + (1 ms)^2 / 12
    # (the 1 ms mean widens the Gaussian: 25 us later than sigma alone would give)
    s_eff = math.sqrt(2e-3**2 + 1e-3**2 / 12)
    assert m["half_peak_time"] == pytest.approx(0.3527 + 8e-3 - s_eff * math.sqrt(2 * math.log(2)),
                                                abs=3e-6)
    # at contact: the 1 ms mean of the Gaussian's rising tail (4 sigma before its centre)
    s2 = 2e-3 * math.sqrt(2)
    tail = 70.0 * 2e-3 * math.sqrt(math.pi / 2) / 1e-3 * (math.erf((-7.5e-3) / s2)
                                                          - math.erf((-8.5e-3) / s2))
    assert m["load_at_contact"] == pytest.approx(tail, rel=0.02)
    assert not m["rights"]  # no torque: nothing rights it
    assert all(math.isnan(m[f"keel_overpressure_{k}ms"]) for k in (1, 2, 3))
    # the keel sensor: a linear pressure rise (its centred mean is itself) over an ambient
    p = 6.0 + 2e5 * np.clip(h["time"] - 0.345, 0, None)
    m = impact.impact_metrics(h, scene.bodies[0], scene.info, sensor_pressure=p[:, None],
                              ambient=6.0)
    for k in (1, 2, 3):
        assert m[f"keel_overpressure_{k}ms"] == pytest.approx(2e5 * (0.3527 - k * 1e-3 - 0.345),
                                                              rel=1e-6)


def test_rights_the_wedge_needs_the_heel_to_come_back():
    """A righting torque pulse rights the wedge; a first righting torque followed by a
    larger heeling one does not (the old test of the first torque's sign passed it)."""
    from taichi_sph.analysis import impact
    pulse = lambda t, c, s: np.exp(-0.5 * ((t - c) / s) ** 2)  # noqa: E731
    _, h = _synthetic_drop(torque=lambda t: 5000 * pulse(t, 0.357, 2e-3))
    ok, det = impact.rights_the_wedge(h, 0.3527)
    assert ok and det["impulse"] > 0 and det["heel_change"] < 0
    _, h = _synthetic_drop(torque=lambda t: 5000 * pulse(t, 0.357, 1e-3)
                           - 8000 * pulse(t, 0.366, 2e-3))
    first = int(np.argmax(np.abs(h["angular_acceleration"])
                          > 0.05 * np.abs(h["angular_acceleration"]).max()))
    assert h["angular_acceleration"][first] > 0 and h["angle"][first] < 0  # the old check
    ok, det = impact.rights_the_wedge(h, 0.3527)
    assert not ok and det["impulse"] < 0 and det["heel_change"] > 0


def test_rights_the_wedge_needs_each_of_its_three_conditions():
    """Each condition of rights_the_wedge on its own decides: a series that meets two of
    the three is not righted (heel theta_0 = -5 deg, so the righting sense is +)."""
    from taichi_sph.analysis import impact
    t = np.linspace(0.35, 0.39, 401)
    th0, inertia = -math.radians(5.0), 60.0

    def series(torque, omega0):
        om = omega0 + np.concatenate([[0.0], np.cumsum(0.5 * (torque[1:] + torque[:-1])
                                                       * np.diff(t))]) / inertia
        ang = th0 + np.concatenate([[0.0], np.cumsum(0.5 * (om[1:] + om[:-1]) * np.diff(t))])
        return {"time": t, "angle": ang, "angular_velocity": om, "torque": torque}

    righting = 3000.0 * np.exp(-0.5 * ((t - 0.36) / 3e-3) ** 2)
    ok, det = impact.rights_the_wedge(series(righting, 0.0), 0.35)
    assert ok and det["impulse"] > 0 and det["omega_change"] > 0 and det["heel_change"] < 0
    # the righting impulse, but the wedge spins into the heel faster than it takes back
    ok, det = impact.rights_the_wedge(series(righting, -2.0), 0.35)
    assert not ok and det["impulse"] > 0 and det["omega_change"] > 0 and det["heel_change"] > 0
    # the heel comes back (spinning upright already), but the fluid's impulse heels it
    ok, det = impact.rights_the_wedge(series(-righting, 4.0), 0.35)
    assert not ok and det["impulse"] < 0 and det["omega_change"] < 0 and det["heel_change"] < 0
    # ... and with an angular velocity that something else turned the righting way: only
    # the impulse condition fails
    h = series(-righting, 4.0)
    h["angular_velocity"] = series(righting, 4.0)["angular_velocity"]
    ok, det = impact.rights_the_wedge(h, 0.35)
    assert not ok and det["impulse"] < 0 and det["omega_change"] > 0 and det["heel_change"] < 0
    # impulse and heel righting, the angular velocity's change not (a series in which
    # something other than the fluid turned the body)
    h = series(righting, 0.0)
    h["angular_velocity"] = h["angular_velocity"][0] - (h["angular_velocity"]
                                                        - h["angular_velocity"][0])
    ok, det = impact.rights_the_wedge(h, 0.35)
    assert not ok and det["impulse"] > 0 and det["omega_change"] < 0 and det["heel_change"] < 0


def test_body_study_judged_against_the_converged_value():
    rows = [{"dx": d, "dx_fine": d, "status": "ok", "quantity": 100 - 2000 * d**2,
             "precision": pr} for d in (0.04, 0.02, 0.01) for pr in ("f32", "f64")]
    rows.append({"dx": 0.005, "dx_fine": 0.005, "status": "unstable", "quantity": math.nan,
                 "precision": "f32"})
    q, how = study.judge_against_converged(rows, ["dx", "precision"])
    assert how == "extrapolated" and q == pytest.approx(100.0)
    assert rows[0]["error"] == pytest.approx(2000 * 0.04**2 / 100)
    assert rows[-1]["error"] == math.inf


def _write_synthetic_run(folder, resolution, air, peak, t_peak_after, overpressure):
    """A run.h5 as Simulation.run writes it, with a synthetic wedge series and keel sensor."""
    import h5py
    from taichi_sph.io.hdf5 import RunWriter, scene_config
    from taichi_sph.scenes import library as scenes
    scene = scenes.oger2005(resolution=resolution, air=air)
    _, h = _synthetic_drop(peak=peak, t_peak_after=t_peak_after)
    folder.mkdir(parents=True)
    w = RunWriter(str(folder / "run.h5"), scene_config(scene), ["wedge"])
    w.append_bodies("wedge", h)
    w.close()
    with h5py.File(folder / "run.h5", "a") as f:
        g = f["bodies/wedge"].create_group("sensors")
        ambient = 1.29 * 9.81 * (scene.tank.height - (h["position"][:, 1] - 0.12))
        g["pressure"] = (ambient + overpressure * np.clip(h["time"] - 0.345, 0, None)
                         / (0.3527 - 0.345))[:, None]
        g["position"] = np.array([[0.0, -0.12]])


def test_headline_convergence_from_run_folders(tmp_path):
    """Six synthetic run folders (three resolutions, air and water) with known answers: the
    peak converges with order 2 at ratio 2 (Richardson finds 2, extrapolates the smoothed
    limit), the half-peak times give the air-cushion delay, the keel overpressure is read
    from the sensor less the still air's pressure; not monotone -> no order; missing runs
    are listed; the CLI writes the table."""
    from taichi_sph.lab import headline
    runs = tmp_path / "runs"
    d = {"coarse": 0.0125, "medium": 0.00625, "fine": 0.003125}
    for r, dx in d.items():
        for air in (True, False):
            _write_synthetic_run(runs / f"oger2005_{r}_{'air' if air else 'water'}", r, air,
                                 peak=80.0 - 1e5 * dx**2,
                                 t_peak_after=(8e-3 if air else 6e-3)
                                 + {"coarse": 1e-3, "medium": -1e-3, "fine": 5e-4}[r],
                                 overpressure=500.0 + 1e4 * dx)
    res = headline.headline_convergence(str(runs), out=str(tmp_path / "out"), progress=None)
    by = {(e["key"], e["air"]): e for e in res["table"]}
    k = np.arange(-50, 51) * 1e-5  # the 1 ms mean's 101 samples at dt = 10 us
    f = float(np.mean(np.exp(-0.5 * (k / 2e-3) ** 2)))  # its factor at the Gaussian's peak
    e = by[("peak", True)]
    assert e["monotone"] and e["order"] == pytest.approx(2.0, abs=1e-3)
    assert e["extrapolated"] == pytest.approx(80.0 * f, rel=1e-6)
    assert not by[("peak_time", True)]["monotone"]  # coarse +1, medium -1, fine +0.5 ms
    assert by[("cushion_delay", True)]["values"] == pytest.approx([2e-3] * 3, abs=2e-5)
    e = by[("keel_overpressure_1ms", True)]
    # the pressure rise 7.7 ms long reaches `overpressure` at contact: 1 ms before, 6.7/7.7
    assert e["values"] == pytest.approx([(500 + 1e4 * dx) * 6.7 / 7.7 for dx in d.values()],
                                        rel=1e-3)
    assert e["order"] == pytest.approx(1.0, abs=1e-2)
    assert ("keel_overpressure_1ms", False) not in by
    assert (tmp_path / "out" / "convergence.png").exists()
    assert "| peak F_y/M (1 ms mean) [m/s^2] | air |" in (tmp_path / "out" /
                                                         "convergence.md").read_text()
    # a missing run is listed, not run; the CLI
    import shutil
    shutil.rmtree(runs / "oger2005_fine_water")
    res = headline.headline_convergence(str(runs), progress=None)
    assert res["missing"] == [str(runs / "oger2005_fine_water")]
    assert cli.main(["convergence", "--runs", str(runs), "--out", str(tmp_path / "c2"),
                     "--resolutions", "coarse,medium", "--quiet"]) == 0
    assert (tmp_path / "c2" / "convergence.md").exists()


def test_headline_convergence_bad_input(tmp_path, capsys, no_runs):
    (tmp_path / "f").write_text("mine")
    for argv, word in ((["--runs", str(tmp_path / "none")], "--runs"),
                       (["--runs", str(tmp_path), "--resolutions", "coarse,huge"], "huge"),
                       (["--runs", str(tmp_path), "--resolutions", ","], "--resolutions"),
                       (["--runs", str(tmp_path), "--resolutions", "fine,fine"], "distinct"),
                       # --run-missing writes under RUNS: a file there is refused first
                       (["--runs", str(tmp_path / "f"), "--run-missing"], "--runs"),
                       # a folder holding none of the runs: a table of nothing, refused
                       (["--runs", str(tmp_path), "--resolutions", "coarse"], "holds none")):
        assert cli.main(["convergence", *argv, "--out", str(tmp_path / "o")]) == 2, argv
        assert word in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    bad = tmp_path / "r" / "oger2005_coarse_air"
    bad.mkdir(parents=True)
    (bad / "run.h5").write_text("not hdf5")
    with pytest.raises(ts.SceneError, match="run.h5"):
        from taichi_sph.lab import headline
        headline.headline_convergence(str(tmp_path / "r"), ["coarse"], progress=None)
