"""Live reading (issue 18): another process reads run.h5 at any time while a run writes it,
with no environment variable, and sees the snapshots and body rows grow; a reader holding
the file open does not stop the writer; a killed run stays readable and `taichi-sph status`
says it stopped; files written atomically take the umask's mode, as run.h5 does."""
import json
import os
import signal
import stat
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph import cli
from taichi_sph.io.hdf5 import open_run, snapshot_keys

WRITER = """
import sys, taichi_sph as ts
from taichi_sph.scenes import library as scenes
ts.init("cpu", threads=1)
sc = scenes.zhao1996(dx=0.03)
sc.output_interval, sc.t_end = 0.0015, sc.info["t0"] + 10.0
ts.Simulation(sc).run(out=sys.argv[1], progress=False)
"""

# a reader in its own process: plain h5py.File with HDF5's default file locking (the issue's
# BlockingIOError) and open_run; every snapshot it lists must be complete
READER = """
import json, sys, time, h5py
from taichi_sph.io.hdf5 import open_run
path, hold = sys.argv[1], sys.argv[2] == "hold"

def look(f):
    keys = sorted(f["particles"].keys(), key=int)
    n = f["particles"][keys[0]]["position"].shape[0]
    for k in keys:
        g = f["particles"][k]
        assert all(g[d].shape[0] == n for d in ("position", "velocity", "pressure", "slot"))
        t = g.attrs["time"]
    rows = f["bodies/wedge/time"][()]
    return {"snapshots": len(keys), "rows": len(rows), "t_rows": float(rows[-1]),
            "t_snap": float(t)}

reads = []
with h5py.File(path, "r") as f:           # plain h5py, default locking
    reads.append(look(f))
    held = f if hold else None
    deadline = time.time() + 150
    while time.time() < deadline:
        time.sleep(0.3)
        with open_run(path) as g:
            r = look(g)
        if r["snapshots"] >= reads[0]["snapshots"] + 2:
            reads.append(r)
            break
    if hold:
        reads.append(look(held))          # the version held open still reads whole
print("READS " + json.dumps(reads))
"""


def _env():
    env = dict(os.environ)
    env.pop("HDF5_USE_FILE_LOCKING", None)
    env["PYTHONPATH"] = os.pathsep.join([os.path.dirname(os.path.dirname(
        os.path.abspath(ts.__file__)))] + [p for p in [env.get("PYTHONPATH")] if p])
    return env


def _wait_for_snapshots(path, n, proc, timeout=600):  # a cold start compiles kernels
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if os.path.exists(path):
            with open_run(path) as f:
                if len(snapshot_keys(f)) >= n and f["bodies/wedge/time"].shape[0] > 0:
                    return
        time.sleep(0.3)
    raise AssertionError(f"no {n} snapshots within {timeout} s: "
                         f"{proc.communicate() if proc.poll() is not None else 'running'}")


@pytest.mark.slow
def test_another_process_reads_while_the_run_writes_and_after_a_kill(tmp_path, capsys):
    out = tmp_path / "run"
    h5 = str(out / "run.h5")
    writer = subprocess.Popen([sys.executable, "-c", WRITER, str(out)], env=_env(),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        _wait_for_snapshots(h5, 2, writer)
        for mode in ("fresh", "hold"):
            r = subprocess.run([sys.executable, "-c", READER, h5, mode], env=_env(),
                               capture_output=True, text=True, timeout=200)
            assert r.returncode == 0, r.stderr[-3000:]
            reads = json.loads([ln for ln in r.stdout.splitlines()
                                if ln.startswith("READS ")][-1][6:])
            first, second = reads[0], reads[1]
            # what a reader sees grows between two reads: snapshots and body rows
            assert second["snapshots"] >= first["snapshots"] + 2, reads
            assert second["rows"] > first["rows"] and second["t_rows"] > first["t_rows"]
            # the body rows reach the last snapshot (written before it)
            assert first["t_rows"] >= first["t_snap"] and second["t_rows"] >= second["t_snap"]
            if mode == "hold":  # held open across the writer's later snapshots: unchanged
                assert reads[2] == first, reads
        assert writer.poll() is None, "the writer stopped while being read"
        assert cli.main(["status", str(out)]) == 0
        text = capsys.readouterr().out
        assert "running (pid" in text and "body wedge" in text and "particle-steps/s" in text
    finally:
        if writer.poll() is None:
            os.kill(writer.pid, signal.SIGKILL)
        writer.communicate()
    assert writer.returncode == -signal.SIGKILL
    # killed: plain h5py reads every snapshot; status says the process is gone; the run
    # can be continued from its last snapshot
    with h5py.File(h5, "r") as f:
        keys = snapshot_keys(f)
        assert len(keys) >= 4 and keys == sorted(f["particles"].keys(), key=int)
        n = f["particles"]["0"]["position"].shape[0]
        times = [f["particles"][k].attrs["time"] for k in keys]
        assert np.all(np.diff(times) > 0)
        assert all(f["particles"][k]["pressure"].shape == (n,) for k in keys)
        assert f["bodies/wedge/time"][-1] >= times[-1]
    assert cli.main(["status", str(out)]) == 0
    text = capsys.readouterr().out
    assert "stopped" in text and "killed?" in text
    sim = ts.Simulation.from_snapshot(str(out))
    assert sim.restarted["index"] == len(keys) - 1 and sim.time == times[-1]


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_atomic_files_take_the_umask_mode(tmp_path, umask):
    old = os.umask(umask)
    try:
        scene = ts.dam_break(dx=0.1)
        scene.t_end, scene.output_interval = 0.02, 0.01
        out = str(tmp_path / "run")
        ts.Simulation(scene).run(out=out, frames={"interval": 0.01, "size": (320, 180)})
        direct = str(tmp_path / "direct.txt")
        open(direct, "w").close()
    finally:
        os.umask(old)
    want = 0o666 & ~umask
    assert _mode(direct) == want
    files = [os.path.join(out, n) for n in ("run.h5", "run.xdmf", "status.json")]
    files += [os.path.join(out, "snapshots", n) for n in os.listdir(os.path.join(out,
                                                                                 "snapshots"))]
    frames = [os.path.join(out, "frames", n) for n in os.listdir(os.path.join(out, "frames"))
              if n.endswith(".png")]
    assert frames, os.listdir(os.path.join(out, "frames"))
    for p in files + frames:
        assert _mode(p) == want == _mode(os.path.join(out, "run.h5")), (p, oct(_mode(p)))
