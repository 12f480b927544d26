"""Restart (issue 5): a run continued from a snapshot of its run.h5 is the run that was not
interrupted, to the bit, body included; `taichi-sph run --restart DIR` appends to DIR/run.h5;
a restart folder without a snapshot is a clear error and nothing is written.

Bit-identity needs one thread: with several, the order of the particles inside a cell (the
counting sort's atomics) and the order of the atomic sums of the body load depend on thread
scheduling, so two uninterrupted 2-thread runs already differ by round-off.  The exact
comparison therefore runs in a subprocess started with taichi_sph.init('cpu', threads=1)
(this file run as a script); the other tests share the session's Taichi.
"""
import json
import math
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph import cli
from taichi_sph.scenes import library as scenes
from taichi_sph.io.hdf5 import RunWriter
from taichi_sph.core.neighbours import REORDER_EVERY

HERE = os.path.abspath(__file__)


# ----------------------------------------------------------------------------- exactness
def _cases():
    """(name, scene builder, output interval, t_end - t0, snapshots before the restart)."""
    def oger():  # air and water, heeled free wedge, symplectic
        sc = scenes.oger2005(dx=0.04)
        sc.cfl = 0.25  # 100 steps or more after the restart, before keel contact
        return sc

    def zhao():  # water only, free wedge, predictor-corrector
        sc = scenes.zhao1996(dx=0.03, motion="free")
        sc.integrator = "predictor_corrector"
        return sc
    def zoned():  # variable smoothing length: a refinement zone around the impact
        from taichi_sph.scenes.zones import Zone
        hc = 0.25 * math.tan(math.radians(30.0))
        sc = scenes.wedge_drop(breadth=0.5, deadrise_deg=30.0, side_height=0.29 - hc,
                               mass=241.0, inertia=5.0, cog_height=0.15, entry_velocity=6.15,
                               gap=0.05, water_depth=1.0, tank_half_width=1.2, air_height=0.5,
                               dx=0.05)
        sc.zones = [Zone("impact", (0.7, 0.7), (1.7, 1.4), 0.025)]
        return sc
    # the air case stops at keel contact: air loads on the body, and no dependence on how
    # well a 0.04 m resolution copes with the impact itself
    return [("oger2005_air_symplectic", oger, 0.003, 0.012, 1),
            ("zhao1996_free_predictor_corrector", zhao, 0.004, 0.024, 2),
            ("wedge_drop_zones_symplectic", zoned, 0.004, 0.024, 2)]


def _schedule(t0, interval, k):
    """The run's k-th output time, accumulated as Simulation.run does."""
    t = t0 + interval
    for _ in range(k - 1):
        t += interval
    return t


def _compare(a, b):
    """Names of everything that differs between two run.h5 files (snapshots: every
    dataset and attribute; body series)."""
    bad = []
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        ka, kb = sorted(fa["particles"], key=int), sorted(fb["particles"], key=int)
        if ka != kb:
            return [f"snapshots {ka} != {kb}"]
        for k in ka:
            ga, gb = fa["particles"][k], fb["particles"][k]
            if set(ga) != set(gb):
                bad.append(f"{k}: datasets {sorted(ga)} != {sorted(gb)}")
            for d in ga:
                if d in gb and not np.array_equal(ga[d][()], gb[d][()]):
                    bad.append(f"snapshot {k} {d}")
            for at in ga.attrs:
                if not np.array_equal(ga.attrs[at], gb.attrs.get(at)):
                    bad.append(f"snapshot {k} attr {at}")
        for name in fa["bodies"]:
            names = []
            fa["bodies"][name].visititems(lambda n, o: names.append(n)
                                          if isinstance(o, h5py.Dataset) else None)
            for d in names:  # the series, and sensors/position, sensors/pressure
                x, y = fa["bodies"][name][d][()], fb["bodies"][name][d][()]
                if x.shape != y.shape or not np.array_equal(x, y):
                    bad.append(f"body {name} {d} {x.shape} {y.shape}")
    return bad


def _spoil_tail(h5, t):
    """What a run killed (or failed) after its last snapshot leaves: a snapshot cut short
    and body rows past the last snapshot."""
    with h5py.File(h5, "a") as f:
        k = str(len(f["particles"]))
        f["particles"].create_group(k).create_dataset("position", data=np.zeros((3, 2)))
        for g in f["bodies"].values():
            series = [d for d in g.values() if isinstance(d, h5py.Dataset)]
            if "sensors" in g:  # hull sensors: a pressure row per body row
                series.append(g["sensors/pressure"])
            for d in series:
                n = d.shape[0]
                d.resize(n + 2, axis=0)
                d[n:] = d[n - 1]
            g["time"][-2:] = [t + 1e-4, t + 2e-4]


def child(out):
    """Run each case uninterrupted (A) and interrupted + continued (B); print a JSON report."""
    ts.init("cpu", threads=1)
    report = {}
    for name, build, interval, span, k in _cases():
        sc = build()
        t0 = sc.info["t0"]
        sc.output_interval, sc.t_end = interval, t0 + span
        a, b = os.path.join(out, name, "A"), os.path.join(out, name, "B")
        sim_a = ts.Simulation(sc).run(out=a, progress=False)
        sc = build()
        sc.output_interval, sc.t_end = interval, t0 + span
        sim_b = ts.Simulation(sc).run(out=b, t_end=_schedule(t0, interval, k), progress=False)
        steps_b, builds_b = sim_b.steps, sim_b.solver.list_builds
        _spoil_tail(os.path.join(b, "run.h5"), sim_b.time)
        if name.startswith("oger"):
            sim_c = ts.restart(b)
        else:
            sim_c = ts.Simulation.from_snapshot(b).run(out=b, progress=False)
        with h5py.File(os.path.join(b, "run.h5"), "r") as f:
            restarts = json.loads(f.attrs["restarts"])
        report[name] = {"builds_total": sim_a.solver.list_builds, "builds_before": builds_b,
                        "builds_end": sim_c.solver.list_builds,
                        "steps_total": sim_a.steps, "steps_before": steps_b,
                        "steps_after": sim_c.steps - steps_b, "end_steps": sim_c.steps,
                        "restarts": restarts, "n": sim_a.info["n_total"],
                        "diff": _compare(os.path.join(a, "run.h5"), os.path.join(b, "run.h5"))}
    print("REPORT " + json.dumps(report))


@pytest.mark.slow
def test_continued_run_is_bit_identical_single_thread(tmp_path):
    r = subprocess.run([sys.executable, HERE, "child", str(tmp_path)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("REPORT ")][-1]
    report = json.loads(line[len("REPORT "):])
    assert set(report) == {c[0] for c in _cases()}
    for name, rep in report.items():
        print(name, {k: v for k, v in rep.items() if k != "diff"})
        assert rep["diff"] == [], (name, rep["diff"][:10])
        assert rep["steps_after"] >= 100, (name, rep)
        assert rep["end_steps"] == rep["steps_total"]
        # the build count carries on, and a re-ordering (every REORDER_EVERY-th build, timed
        # by that count) falls after the restart
        assert rep["builds_end"] == rep["builds_total"]
        assert rep["builds_end"] - rep["builds_before"] >= REORDER_EVERY, (name, rep)
        assert len(rep["restarts"]) == 1 and rep["restarts"][0]["step"] == rep["steps_before"]


# ----------------------------------------------------------------------------- CLI
def _zhao_settings(t_end_after_t0, interval=0.003):
    sc = scenes.zhao1996(dx=0.03)
    return ["--set", "dx=0.03", "--set", f"t_end={sc.info['t0'] + t_end_after_t0!r}",
            "--set", f"output_interval={interval}"], sc.info["t0"]


def test_cli_restart_appends_to_run_h5(tmp_path, capsys):
    d = str(tmp_path / "run")
    sets, t0 = _zhao_settings(0.006)
    assert cli.main(["run", "zhao1996"] + sets + ["--out", d, "--quiet"]) == 0
    h5 = os.path.join(d, "run.h5")
    with h5py.File(h5, "r") as f:
        n0 = len(f["particles"])
        t_first = f["particles"][str(n0 - 1)].attrs["time"]
        rows0 = f["bodies/wedge/time"].shape[0]
    t_end = t0 + 0.012
    assert cli.main(["run", "--restart", d, "--set", f"t_end={t_end!r}"]) == 0
    out = capsys.readouterr().out
    assert f"from snapshot {n0 - 1}" in out and "run.h5" in out
    with h5py.File(h5, "r") as f:
        keys = sorted(f["particles"], key=int)
        assert len(keys) > n0 and keys == [str(k) for k in range(len(keys))]
        times = [f["particles"][k].attrs["time"] for k in keys]
        steps = [f["particles"][k].attrs["step"] for k in keys]
        assert np.all(np.diff(times) > 0) and np.all(np.diff(steps) > 0)
        assert times[n0 - 1] == t_first and times[-1] >= t_end - 1e-12
        assert json.loads(f.attrs["config"])["t_end"] == t_end
        assert json.loads(f.attrs["restarts"])[0]["snapshot"] == n0 - 1
        assert json.loads(f.attrs["restarts"])[0]["compression"] == "gzip"  # its writer's
        bt = f["bodies/wedge/time"][()]
        assert len(bt) > rows0 and np.all(np.diff(bt) > 0)  # one row per step, no gap
        assert bt[-1] == times[-1]
        # the series carries on across the restart: steps of one dt, smooth velocity
        dts = np.diff(bt)
        assert dts[rows0 - 1] < 2 * np.median(dts)
        vy = f["bodies/wedge/velocity"][()][:, 1]
        assert abs(vy[rows0] - vy[rows0 - 1]) < 0.05
        for k in keys:
            assert {"acceleration", "density_rate", "slot"} <= set(f["particles"][k])
    # already at t_end: nothing to do, nothing written
    before = open(h5, "rb").read()
    assert cli.main(["run", "--restart", d]) == 0
    assert "nothing to do" in capsys.readouterr().out
    assert open(h5, "rb").read() == before
    # ... into another --out too: no copy that ran no step (its status said 't = T of
    # t_end = an earlier time')
    assert cli.main(["run", "--restart", d, "--out", str(tmp_path / "copy")]) == 0
    assert "nothing written" in capsys.readouterr().out
    assert not (tmp_path / "copy").exists()
    # --out elsewhere: a new run.h5 that starts at the snapshot continued from
    other = str(tmp_path / "fork")
    assert cli.main(["run", "--restart", d, "--out", other, "--quiet",
                     "--set", f"t_end={t0 + 0.015!r}"]) == 0
    with h5py.File(os.path.join(other, "run.h5"), "r") as f:
        assert f["particles"]["0"].attrs["time"] == times[-1]
        assert f["particles"]["0"].attrs["step"] == steps[-1]
    assert open(h5, "rb").read() == before


def test_restart_of_an_older_single_file_run(tmp_path):
    """A run.h5 of the older layout (snapshots as groups inside it) continues: its snapshots
    move out into snapshot files, linked from run.h5, their data unchanged."""
    from taichi_sph.io.hdf5 import snapshot_keys
    d = str(tmp_path / "run")
    sets, t0 = _zhao_settings(0.006)
    assert cli.main(["run", "zhao1996"] + sets + ["--out", d, "--quiet"]) == 0
    h5, old = os.path.join(d, "run.h5"), os.path.join(d, "old.h5")
    with h5py.File(h5, "r") as f, h5py.File(old, "w") as g:
        for k, v in f.attrs.items():
            g.attrs[k] = v
        f.copy(f["bodies"], g, "bodies")
        parts = g.create_group("particles")
        keys = snapshot_keys(f)
        for k in keys:
            f.copy(f["particles"][k], parts, k)
        before = {k: f["particles"][k]["position"][()] for k in keys}
        rows0 = f["bodies/wedge/time"].shape[0]
    import shutil
    shutil.rmtree(os.path.join(d, "snapshots"))
    os.replace(old, h5)
    with h5py.File(h5, "r") as f:
        assert all(isinstance(f["particles"].get(k, getlink=True), h5py.HardLink) for k in keys)
    assert cli.main(["run", "--restart", d, "--set", f"t_end={t0 + 0.012!r}", "--quiet"]) == 0
    with h5py.File(h5, "r") as f:
        new = snapshot_keys(f)
        assert len(new) > len(keys) and new == [str(k) for k in range(len(new))]
        for k in new:
            link = f["particles"].get(k, getlink=True)
            assert isinstance(link, h5py.ExternalLink) and link.filename == \
                f"snapshots/snapshot_{int(k):05d}.h5"
        for k in keys:
            np.testing.assert_array_equal(f["particles"][k]["position"][()], before[k])
        times = [f["particles"][k].attrs["time"] for k in new]
        assert np.all(np.diff(times) > 0) and times[-1] >= t0 + 0.012 - 1e-12
        bt = f["bodies/wedge/time"][()]
        assert len(bt) > rows0 and np.all(np.diff(bt) > 0)


def _listing(root):
    out = {}
    for dirpath, _, files in os.walk(root):
        for fn in files:
            p = os.path.join(dirpath, fn)
            out[os.path.relpath(p, root)] = open(p, "rb").read()
    return out


def test_restart_without_snapshot_is_an_error_and_writes_nothing(tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    nosnap = tmp_path / "nosnap"
    nosnap.mkdir()
    RunWriter(str(nosnap / "run.h5"), {"name": "x"}).close()   # a file, no snapshot
    old = tmp_path / "old"
    old.mkdir()
    w = RunWriter(str(old / "run.h5"), {"name": "x"})          # snapshots without restart data
    w.write_snapshot(0.0, 0, {"position": np.zeros((4, 2)), "velocity": np.zeros((4, 2)),
                              "density": np.ones(4), "pressure": np.zeros(4),
                              "mass": np.ones(4), "phase": np.zeros(4, np.int32),
                              "kind": np.zeros(4, np.int32)})
    w.close()
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "run.h5").write_text("not an HDF5 file")
    before = _listing(tmp_path)
    for d, word in ((tmp_path / "missing", "no run.h5"), (empty, "no run.h5"),
                    (nosnap, "no snapshot"), (old, "restart data"), (junk, "cannot be read")):
        assert cli.main(["run", "--restart", str(d)]) == 2, d
        err = capsys.readouterr().err
        assert "error: restart = " in err and word in err, err
        assert "Traceback" not in err
        with pytest.raises(ts.SceneError) as e:
            ts.Simulation.from_snapshot(str(d))
        assert e.value.parameter == "restart"
        assert _listing(tmp_path) == before
    assert not (tmp_path / "missing").exists()


def test_restart_bad_arguments(tmp_path, capsys):
    d = str(tmp_path / "run")
    sets, _ = _zhao_settings(0.001, 0.001)
    assert cli.main(["run", "zhao1996"] + sets + ["--out", d, "--quiet"]) == 0
    before = _listing(tmp_path)
    for argv, word in ((["run", "zhao1996", "--restart", d], "scene"),
                       (["run", "--restart", d, "--set", "dx=0.01"], "dx"),
                       (["run", "--restart", d, "--set", "t_end=abc"], "t_end"),
                       (["run", "--restart", d, "--set", "t_end=-1"], "t_end"),
                       (["run", "--restart", d, "--out", str(tmp_path / "run" / "run.h5")],
                        "--out"),
                       (["run", "--out", d], "scene"),
                       (["run", "zhao1996"], "--out")):
        assert cli.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert f"error: {word} = " in err, (argv, err)
        assert _listing(tmp_path) == before
    with pytest.raises(ts.SceneError) as e:
        ts.Simulation.from_snapshot(d, snapshot=99)
    assert e.value.parameter == "snapshot"
    # continuing an earlier snapshot into its own file would drop the later ones
    sim = ts.Simulation.from_snapshot(d, snapshot=0)
    with pytest.raises(ts.SceneError) as e:
        sim.run(out=d)
    assert e.value.parameter == "out"
    assert _listing(tmp_path) == before


def test_run_and_restart_options_are_checked_before_the_solver(tmp_path, capsys,
                                                               monkeypatch):
    """--progress-every, --compression and --out of `run --restart` are refused (one line
    naming the option, exit 2, nothing written) before the run is loaded: loading builds
    the solver.  They were checked after it, --progress-every named `progress` (sim.run's
    argument), and --compression was not checked at all when the run was already at t_end."""
    d = str(tmp_path / "run")
    other = tmp_path / "other"
    base = ["run", "hydrostatic_tank", "--set", "dx=0.1", "--set", "t_end=0.01", "--quiet"]
    assert cli.main(base + ["--out", d]) == 0
    assert cli.main(base + ["--out", str(other)]) == 0
    capsys.readouterr()
    before = _listing(tmp_path)
    from taichi_sph import simulation

    def refuse(*args, **kwargs):
        raise AssertionError("a solver was requested: bad input was not caught first")
    monkeypatch.setattr(simulation, "get_solver", refuse)
    cases = [(base + ["--out", str(tmp_path / "new"), "--progress-every", v], "--progress-every")
             for v in ("0", "-1", "nan", "inf")]
    cases += [(["run", "--restart", d, "--set", "t_end=0.02", "--progress-every", "0"],
               "--progress-every"),
              (["run", "--restart", d, "--compression", "lzf"], "compression"),  # at t_end
              (["run", "--restart", d, "--set", "t_end=0.02", "--compression", "lzf"],
               "compression"),
              (["run", "--restart", d, "--set", "t_end=0.02", "--out", str(other)], "--out")]
    for argv, word in cases:
        assert cli.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert f"error: {word} = " in err and "Traceback" not in err, (argv, err)
        assert len(err.strip().splitlines()) == 1, err
        assert _listing(tmp_path) == before, argv
    for kw, name in ((dict(compression="lzf"), "compression"), (dict(progress="x"), "progress")):
        with pytest.raises(ts.SceneError) as e:  # the same in Python
            ts.restart(d, t_end=0.02, **kw)
        assert e.value.parameter == name
    assert _listing(tmp_path) == before


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "child":
        child(sys.argv[2])
