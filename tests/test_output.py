"""The run's HDF5 file (taichi_sph/io/hdf5.py, Simulation.run(out=DIR)): layout, snapshot
times, readable while a run is going on and after it is killed, and after a run that fails."""
import json
import math
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph.core.solver import FLUID

DATASETS = {"position": 2, "velocity": 2, "density": 1, "pressure": 1, "phase": 1, "kind": 1}


def _cli():
    exe = os.path.join(os.path.dirname(sys.executable), "taichi-sph")
    return [exe] if os.path.exists(exe) else [sys.executable, "-m", "taichi_sph.cli"]


def _check_snapshot(g, n):
    assert "time" in g.attrs
    for name, width in DATASETS.items():
        d = g[name][()]
        assert d.shape == ((n, 2) if width == 2 else (n,)), (name, d.shape)


def _max_dt(scene):
    """Upper bound of any time step: the CFL limit cfl h / c0 (docs/theory.md section 11)."""
    return scene.cfl * scene.h / min(p.c0 for p in scene.phases)


@pytest.mark.parametrize("interval", [0.02, 0.05])
def test_file_layout_and_snapshot_times(tmp_path, interval):
    scene = ts.dam_break(dx=0.1)
    scene.t_end = 0.1
    scene.output_interval = interval
    scene.viscosity = 0.03
    sim = ts.Simulation(scene)
    sim.run(out=str(tmp_path))
    end = sim.particles()
    n = len(end["position"])
    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert f.attrs["version"] == ts.__version__
        cfg = json.loads(f.attrs["config"])
        assert cfg["dx"] == scene.dx and cfg["viscosity"] == 0.03
        assert cfg["cfl"] == scene.cfl and cfg["integrator"] == scene.integrator
        assert cfg["output_interval"] == interval and cfg["t_end"] == scene.t_end
        assert cfg["name"] == "dam_break"
        snaps = f["particles"]
        keys = sorted(snaps.keys(), key=int)
        assert keys == [str(k) for k in range(len(keys))]
        expected = int(round(scene.t_end / interval)) + 1
        assert len(keys) == expected
        times = np.array([snaps[k].attrs["time"] for k in keys])
        targets = np.minimum(np.arange(len(keys)) * interval, scene.t_end)
        assert times[0] == 0.0
        assert np.all(times >= targets - 1e-12)
        assert np.all(times < targets + _max_dt(scene) + 1e-12), (times, targets)
        for k in keys:
            _check_snapshot(snaps[k], n)
        last = snaps[keys[-1]]
        np.testing.assert_array_equal(last["position"][()], end["position"])
        np.testing.assert_array_equal(last["kind"][()], end["kind"])
        assert (last["kind"][()] == FLUID).sum() == sim.info["n_fluid"]
        first = snaps["0"]
        assert not np.array_equal(first["position"][()], last["position"][()])  # it moved
        assert np.all(first["density"][()][first["kind"][()] == FLUID] > 0)


def _complete_snapshots(f):
    out = []
    for k in sorted(f["particles"].keys(), key=int):
        g = f["particles"][k]
        if all(name in g for name in DATASETS) and "time" in g.attrs:
            out.append(k)
    return out


@pytest.mark.slow
def test_readable_while_running_and_after_kill(tmp_path):
    out = tmp_path / "run"
    cmd = _cli() + ["run", "dam_break", "--set", "dx=0.05", "--set", "t_end=20",
                    "--set", "output_interval=0.01", "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    path = out / "run.h5"
    seen = []
    try:
        deadline = time.time() + 120
        while time.time() < deadline and proc.poll() is None:
            time.sleep(0.5)
            if not path.exists():
                continue
            try:  # plain h5py, HDF5's default locking: run.h5 is never open for writing
                with h5py.File(path, "r") as f:
                    seen = _complete_snapshots(f)
                    if len(seen) >= 2:
                        pos = f["particles"][seen[1]]["position"][()]
                        assert pos.ndim == 2 and pos.shape[1] == 2
                        break
            except OSError as e:  # a half-written file would land here: it must not
                raise AssertionError(f"run.h5 could not be read while the run wrote it: {e}")
        assert proc.poll() is None, proc.communicate()
        assert len(seen) >= 2, "no two snapshots within 120 s"
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    with h5py.File(path, "r") as f:
        json.loads(f.attrs["config"])
        keys = _complete_snapshots(f)
        assert len(keys) >= 2
        n = f["particles"][keys[0]]["position"].shape[0]
        for k in keys:
            _check_snapshot(f["particles"][k], n)
        times = [f["particles"][k].attrs["time"] for k in keys]
        assert np.all(np.diff(times) > 0)
        assert "error" not in f.attrs


def test_nan_stops_the_run_and_the_file_stays_readable(tmp_path):
    scene = ts.dam_break(dx=0.1)
    scene.t_end = 0.2
    scene.output_interval = 0.02
    sim = ts.Simulation(scene)
    s = sim.solver
    injected = {}

    def inject(sim):
        if sim.time > 0 and not injected:
            kind = s.kind.to_numpy()[:s.n]
            k = int(np.nonzero(kind == FLUID)[0][len(np.nonzero(kind == FLUID)[0]) // 2])
            s.v[k] = [math.nan, math.nan]
            injected.update(time=sim.time, step=sim.steps, pid=int(s.pid[k]))

    with pytest.raises(ts.SimulationError) as e:
        sim.run(out=str(tmp_path), on_output=inject)
    err = e.value
    assert injected
    assert err.step is not None and err.step > injected["step"]
    assert err.time is not None and err.time > injected["time"]
    n = sim.info["n_total"]
    assert err.particle is not None and 0 <= err.particle < n
    msg = str(err)
    assert "NaN" in msg and f"step {err.step}" in msg and f"particle {err.particle}" in msg
    assert f"t = {err.time:.6g}" in msg
    # the particle it names is broken
    p = sim.particles()
    bad = lambda i: not np.all(np.isfinite(np.r_[p["position"][i], p["velocity"][i],
                                                 p["density"][i]]))
    assert bad(err.particle)
    assert bad(injected["pid"])
    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert msg in f.attrs["error"]
        keys = _complete_snapshots(f)
        assert len(keys) >= 2
        for k in keys:
            _check_snapshot(f["particles"][k], n)
        assert np.all(np.isfinite(f["particles"]["0"]["velocity"][()]))
        assert np.all(np.isfinite(f["particles"]["1"]["velocity"][()]))


def test_escape_stops_the_run(tmp_path):
    """A fluid particle outside the domain: SimulationError naming step, time and particle."""
    scene = ts.dam_break(dx=0.1)
    scene.t_end = 0.1
    sim = ts.Simulation(scene)
    s = sim.solver
    sim.step()
    kind = s.kind.to_numpy()[:s.n]
    k = int(np.nonzero(kind == FLUID)[0][0])
    pid = int(s.pid[k])
    s.x[k] = [scene.tank.width + 1.0, 0.5]
    with pytest.raises(ts.SimulationError) as e:
        sim.run(out=str(tmp_path))
    assert e.value.particle == pid
    assert e.value.step == 2
    assert f"particle {pid}" in str(e.value) and "step 2" in str(e.value)
    with h5py.File(tmp_path / "run.h5", "r") as f:
        assert "left the domain" in f.attrs["error"]
