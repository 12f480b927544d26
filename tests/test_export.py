"""Output anyone can read (issue 16 item 3): run.xdmf read back by meshio's XDMF 3 time-series
reader equal to run.h5; `units` on every dataset and the phase names beside the indices;
gzip + shuffle compression of the snapshots (and --compression none); `taichi-sph export
DIR --csv` (body series and sensors); `taichi-sph --version`; `taichi-sph status`."""
import csv
import json
import os

import h5py
import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph import cli
from taichi_sph.io.hdf5 import (BODY_SERIES, RESTART_ONLY, RunWriter, open_run,
                                snapshot_keys)



@pytest.fixture(scope="module")
def dam_runs(tmp_path_factory):
    """The same small dam break written with gzip and without compression."""
    root = tmp_path_factory.mktemp("dam")
    out = {}
    for comp in ("gzip", "none"):
        scene = ts.dam_break(dx=0.1)
        scene.t_end, scene.output_interval = 0.06, 0.02
        out[comp] = str(root / comp)
        ts.Simulation(scene).run(out=out[comp], compression=comp)
    return out


def _walk(f):
    found = []
    f.visititems(lambda name, obj: found.append((name, obj))
                 if isinstance(obj, h5py.Dataset) else None)
    return found


def test_meshio_reads_the_xdmf_time_series_back(dam_runs):
    import meshio  # in the test extra (pyproject.toml)
    d = dam_runs["gzip"]
    with open_run(d) as f, meshio.xdmf.TimeSeriesReader(os.path.join(d, "run.xdmf")) as r:
        keys = snapshot_keys(f)
        points, cells = r.read_points_cells()
        assert r.num_steps == len(keys) == 4
        n = f["particles/0/position"].shape[0]
        np.testing.assert_array_equal(points, f["particles/0/position"][()])
        assert len(cells) == 1 and cells[0].type == "vertex" and len(cells[0].data) == n
        np.testing.assert_array_equal(cells[0].data[:, 0], np.arange(n))
        for k in range(r.num_steps):
            t, point_data, _ = r.read_data(k)
            g = f["particles"][keys[k]]
            assert t == g.attrs["time"]
            # every field but the restart-only arrays, each equal to run.h5's
            assert set(point_data) == set(g.keys()) - set(RESTART_ONLY)
            assert {"position", "velocity", "pressure", "density", "phase", "kind"} \
                <= set(point_data)
            for name, a in point_data.items():
                np.testing.assert_array_equal(a, g[name][()], err_msg=f"{k} {name}")
        # the particles moved: the positions are per step, not the first step's
        assert not np.array_equal(r.read_data(3)[1]["position"], points)


def test_units_on_every_dataset_and_phase_names(dam_runs):
    d = dam_runs["gzip"]
    expect = {"position": "m", "velocity": "m/s", "pressure": "Pa", "density": "kg/m^3",
              "mass": "kg/m", "volume": "m^2", "acceleration": "m/s^2", "time": "s",
              "force": "N/m", "torque": "N", "angle": "rad"}
    seen = 0
    with h5py.File(os.path.join(d, "run.h5"), "r") as f:
        assert list(f.attrs["phase_names"]) == ["water"]
        assert list(f.attrs["kind_names"]) == ["fluid", "wall", "body"]
        for k in snapshot_keys(f):
            g = f["particles"][k]
            for name in g:
                u = g[name].attrs["units"]
                assert u and u == expect.get(name, u), (k, name, u)
                seen += 1
            assert list(g["phase"].attrs["names"]) == ["water"]
            assert list(g["kind"].attrs["names"]) == ["fluid", "wall", "body"]
            ph = g["phase"][()]
            assert set(np.unique(ph)) <= {-1, 0} and (ph == 0).any()
        for name, obj in _walk(f):
            assert obj.attrs.get("units"), name
    assert seen >= 4 * 14


def test_gzip_shuffle_compression_and_none(dam_runs):
    size, stored, raw = {}, {}, {}
    for comp, d in dam_runs.items():
        snaps = os.path.join(d, "snapshots")
        size[comp] = sum(os.path.getsize(os.path.join(snaps, n)) for n in os.listdir(snaps))
        stored[comp] = raw[comp] = 0
        with h5py.File(os.path.join(d, "run.h5"), "r") as f:
            assert f.attrs["compression"] == comp
            p = f["particles/1/pressure"]
            assert (p.compression, p.shuffle) == (("gzip", True) if comp == "gzip"
                                                  else (None, False))
            for k in snapshot_keys(f):
                for d_ in f["particles"][k].values():
                    stored[comp] += d_.id.get_storage_size()
                    raw[comp] += d_.nbytes
    # same data, bit for bit
    with open_run(dam_runs["gzip"]) as a, open_run(dam_runs["none"]) as b:
        for k in snapshot_keys(a):
            for name in a["particles"][k]:
                np.testing.assert_array_equal(a["particles"][k][name][()],
                                              b["particles"][k][name][()])
    data_ratio = stored["gzip"] / raw["gzip"]
    print(f"snapshot data: {raw['gzip']} B stored as {stored['gzip']} B (gzip, "
          f"{data_ratio:.3f}); files: gzip {size['gzip']} B, none {size['none']} B")
    assert stored["none"] == raw["none"]
    assert data_ratio < 0.5, (stored, raw)
    assert size["gzip"] < 0.5 * size["none"], size  # the files, HDF5's own bytes included


def _sensor_run(folder, S=3, rows=5):
    """A run file written through RunWriter with a body carrying S pressure sensors."""
    os.makedirs(folder, exist_ok=True)
    pos = np.array([[0.1 * s, -0.05] for s in range(S)])
    w = RunWriter(os.path.join(folder, "run.h5"), {"name": "x", "phases": [{"name": "water"}]},
                  body_names=["wedge", "plate"], body_sensors={"wedge": pos})
    rng = np.random.default_rng(3)
    series = {}
    for name in ("wedge", "plate"):
        series[name] = {k: rng.standard_normal((rows,) + tail) for k, tail in BODY_SERIES}
        series[name]["time"] = np.arange(rows) * 1e-3
    p = rng.standard_normal((rows, S)) * 1e3
    w.append_bodies("wedge", {k: v[:2] for k, v in series["wedge"].items()}, sensor_rows=p[:2])
    w.append_bodies("wedge", {k: v[2:] for k, v in series["wedge"].items()}, sensor_rows=p[2:])
    w.append_bodies("plate", series["plate"])
    with pytest.raises(ts.SceneError) as e:
        w.append_bodies("wedge", {k: v[:1] for k, v in series["wedge"].items()},
                        sensor_rows=p[:2])
    assert e.value.parameter == "sensor_rows"
    with pytest.raises(ts.SceneError):
        w.append_bodies("plate", series["plate"], sensor_rows=p)
    w.close()
    return series, p, pos


def test_export_csv_columns_and_sensors(tmp_path, capsys):
    d = str(tmp_path / "run")
    series, p, pos = _sensor_run(d)
    with h5py.File(os.path.join(d, "run.h5"), "r") as f:
        np.testing.assert_array_equal(f["bodies/wedge/sensors/pressure"][()], p)
        assert f["bodies/wedge/sensors/pressure"].attrs["units"] == "Pa"
        np.testing.assert_array_equal(f["bodies/wedge/sensors/position"][()], pos)
        assert "sensors" not in f["bodies/plate"]
    assert cli.main(["export", d, "--csv"]) == 0
    assert "wedge.csv" in capsys.readouterr().out
    base = ["time [s]", "x [m]", "y [m]", "angle [rad]", "vx [m/s]", "vy [m/s]",
            "omega [rad/s]", "ax [m/s^2]", "ay [m/s^2]", "alpha [rad/s^2]", "fx [N/m]",
            "fy [N/m]", "torque [N]"]
    for name, extra in (("wedge", ["p0 [Pa]", "p1 [Pa]", "p2 [Pa]"]), ("plate", [])):
        with open(os.path.join(d, "export", f"{name}.csv")) as fh:
            rows = list(csv.reader(fh))
        assert rows[0] == base + extra
        table = np.array(rows[1:], dtype=np.float64)
        s = series[name]
        want = np.column_stack([s[k].reshape(len(s["time"]), -1) for k, _ in BODY_SERIES]
                               + ([p] if extra else []))
        np.testing.assert_array_equal(table, want)  # repr(): to the bit
    with open(os.path.join(d, "export", "wedge_sensors.csv")) as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["sensor", "x [m]", "y [m]"]
    np.testing.assert_array_equal(np.array(rows[1:], float), np.column_stack([np.arange(3),
                                                                              pos]))
    assert not os.path.exists(os.path.join(d, "export", "plate_sensors.csv"))
    # again into DIR/export (export's own folder): its files are replaced
    assert cli.main(["export", d, "--csv", "--quiet"]) == 0
    # into a folder of the user's holding a file of one of those names: refused, the file
    # kept; --overwrite replaces it
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "wedge.csv").write_text("my own table")
    assert cli.main(["export", d, "--csv", "--out", str(mine)]) == 2
    err = capsys.readouterr().err
    assert "--out = " in err and "wedge.csv" in err and "--overwrite" in err, err
    assert sorted(os.listdir(mine)) == ["wedge.csv"]
    assert (mine / "wedge.csv").read_text() == "my own table"
    assert cli.main(["export", d, "--csv", "--out", str(mine), "--overwrite", "--quiet"]) == 0
    assert (mine / "wedge.csv").read_text().startswith("time [s],")


def test_export_bad_input_writes_nothing(tmp_path, capsys):
    d = str(tmp_path / "run")
    _sensor_run(d)
    before = sorted(os.listdir(d))
    for argv, word in ((["export", d], "format"),
                       (["export", str(tmp_path / "missing"), "--csv"], "DIR"),
                       (["export", d, "--csv", "--out", os.path.join(d, "run.h5")], "--out"),
                       (["export", d, "--csv", "--out", os.path.join(d, "run.h5", "x")],
                        "--out"),  # under a file: os.makedirs raised a traceback
                       (["status", str(tmp_path / "missing")], "DIR"),
                       (["run", "dam_break", "--out", str(tmp_path / "x"),
                         "--compression", "lzf"], "compression")):
        assert cli.main(argv) == 2, argv
        err = capsys.readouterr().err
        assert f"error: {word} = " in err and "Traceback" not in err, err
    assert sorted(os.listdir(d)) == before and not os.path.exists(tmp_path / "x")


def test_version(capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(["--version"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith(f"taichi-sph {ts.__version__} (") and "h5py " in out


def test_status_of_finished_and_failed_runs(dam_runs, tmp_path, capsys):
    assert cli.main(["status", dam_runs["gzip"]]) == 0
    text = capsys.readouterr().out
    assert ": finished" in text and "snapshots: 4 in run.h5" in text
    st = json.load(open(os.path.join(dam_runs["gzip"], "status.json")))
    with open_run(dam_runs["gzip"]) as f:
        last = f["particles"][snapshot_keys(f)[-1]]
        assert st["time"] == last.attrs["time"] and st["step"] == last.attrs["step"]
    assert st["particle_steps_per_second"] > 0 and st["error"] is None
    # a run stopped by a NaN: failed, with the error
    scene = ts.dam_break(dx=0.1)
    scene.t_end, scene.output_interval = 0.06, 0.02
    sim = ts.Simulation(scene)

    def spoil(sim):
        if sim.time > 0:
            k = int(np.nonzero(sim.solver.kind.to_numpy()[:sim.solver.n] == 0)[0][0])
            sim.solver.v[k] = [float("nan"), float("nan")]
    with pytest.raises(ts.SimulationError) as e:
        sim.run(out=str(tmp_path / "bad"), on_output=spoil)
    assert cli.main(["status", str(tmp_path / "bad")]) == 0
    text = capsys.readouterr().out
    assert ": failed" in text and f"error: {e.value}" in text


def test_run_h5_rewrites_held_to_a_share_of_the_wall_time(tmp_path):
    """A run.h5 slow to rewrite (a long run's body series) is not rewritten at every
    snapshot: the snapshot file is there at once, run.h5 and run.xdmf link it at the next
    rewrite (here flush)."""
    import xml.etree.ElementTree as ET
    d = tmp_path / "run"
    d.mkdir()
    p = {"position": np.zeros((100, 2), np.float32), "pressure": np.ones(100, np.float32)}
    w = RunWriter(str(d / "run.h5"), {"name": "x"})
    w.index_cost = 0.0  # a cheap run.h5 (whatever the load on this machine): rewritten at once
    w.write_snapshot(0.0, 0, p)

    def linked():
        with open_run(str(d)) as f:
            keys = snapshot_keys(f)
        grids = ET.parse(str(d / "run.xdmf")).getroot().findall("./Domain/Grid/Grid")
        return keys, len(grids)
    assert linked() == (["0"], 1)
    w.index_cost = 1e3  # as if run.h5 took 1000 s to write
    w.write_snapshot(0.1, 1, p)
    assert (d / "snapshots" / "snapshot_00001.h5").exists()
    assert linked() == (["0"], 1)
    w.flush()
    assert linked() == (["0", "1"], 2)
    w.index_cost = 1e3
    w.write_snapshot(0.2, 2, p)
    w.close()
    assert linked() == (["0", "1", "2"], 3)
