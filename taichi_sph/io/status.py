"""Where a run stands: DIR/status.json, written whole (files.write_atomic) by the running
Simulation.run at every snapshot and at most every STATUS_SECONDS of wall time between
them, and read by `taichi-sph status DIR` (issue 18 item 3).

status.json (all SI units, times in s):
    state         running | finished | failed | interrupted
    pid, host     the process writing it (a 'running' run whose process is gone on this
                  host was killed)
    started, updated   UTC, ISO 8601
    time, t0 (the scene's start), t_end, step, dt, particles
    run_steps, run_wall_seconds   steps and wall time of this process (a continued run
                  counts from its restart), particle_steps_per_second, eta_seconds
    snapshots, last_snapshot_time
    bodies        {name: {time, position [m], angle [rad], velocity [m/s],
                  angular_velocity [rad/s], force [N/m], torque [N]}}: the last body row
    error         the SimulationError's message, or null
"""
import datetime
import json
import math
import os
import socket
import time as _time

import numpy as np

from ..core.errors import SceneError
from .files import write_atomic

STATUS_NAME = "status.json"
STATUS_SECONDS = 2.0


def _utc(t=None):
    return datetime.datetime.fromtimestamp(_time.time() if t is None else t,
                                           datetime.timezone.utc).isoformat(timespec="seconds")


class StatusFile:
    """status.json of a run folder; update() rewrites it (at most every `interval` s of wall
    time unless force=True)."""

    def __init__(self, folder, interval=STATUS_SECONDS):
        self.path = os.path.join(os.fspath(folder), STATUS_NAME)
        self.interval = interval
        self.last = -math.inf
        self.started = _utc()

    def due(self):
        return _time.monotonic() - self.last >= self.interval

    def update(self, fields, force=False):
        if not force and not self.due():
            return False
        doc = {"state": "running", "pid": os.getpid(), "host": socket.gethostname(),
               "started": self.started, "updated": _utc()}
        doc.update(fields)
        write_atomic(self.path, json.dumps(doc, indent=1, default=_plain) + "\n")
        self.last = _time.monotonic()
        return True


def _plain(o):
    if hasattr(o, "tolist"):
        return o.tolist()
    return str(o)


def _process_gone(pid, host):
    """True if the writing process is known not to exist any more (same host only)."""
    if host != socket.gethostname() or not isinstance(pid, int):
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False
    return False


def running_writer(folder):
    """(pid, host) of the process that status.json in `folder` says is running the run
    there, if that process is alive on this host (not this process); else None.  A run on
    another host cannot be looked at: it is not reported (a killed one would otherwise
    block its folder for ever)."""
    try:
        with open(os.path.join(os.fspath(folder), STATUS_NAME)) as f:
            st = json.load(f)
    except (OSError, ValueError):
        return None
    if not isinstance(st, dict) or st.get("state") != "running":
        return None
    pid, host = st.get("pid"), st.get("host")
    if host != socket.gethostname() or not isinstance(pid, int) or pid == os.getpid() \
            or _process_gone(pid, host):
        return None
    return pid, host


def read_status(folder):
    """What is known of the run in `folder`: status.json's fields, completed (or, without
    status.json, made) from run.h5: snapshots, last snapshot time, body rows, error.
    SceneError if the folder holds neither."""
    from .hdf5 import open_run, snapshot_keys
    folder = os.fspath(folder)
    sj, h5 = os.path.join(folder, STATUS_NAME), os.path.join(folder, "run.h5")
    if not os.path.isdir(folder):
        raise SceneError("DIR", folder, "a run folder (it does not exist)")
    if not os.path.isfile(sj) and not os.path.isfile(h5):
        raise SceneError("DIR", folder, "a run folder holding status.json or run.h5")
    st = {}
    if os.path.isfile(sj):
        try:
            with open(sj) as f:
                st = json.load(f)
        except (OSError, ValueError) as e:
            raise SceneError("DIR", folder, f"a run folder with a readable status.json ({e})") \
                from None
    if os.path.isfile(h5):
        try:
            with open_run(h5) as f:
                keys = snapshot_keys(f)
                st["snapshots"] = len(keys)
                if keys:
                    g = f["particles"][keys[-1]]
                    st["last_snapshot_time"] = float(g.attrs.get("time", math.nan))
                    st.setdefault("time", st["last_snapshot_time"])
                    st.setdefault("step", int(g.attrs.get("step", 0)))
                    st.setdefault("particles", int(g["position"].shape[0]))
                if "error" in f.attrs and not st.get("error"):
                    st["error"] = str(f.attrs["error"])
                cfg = json.loads(f.attrs.get("config", "{}"))
                st.setdefault("t_end", cfg.get("t_end"))
                st.setdefault("t0", (cfg.get("info") or {}).get("t0", 0.0))
                st.setdefault("scene", cfg.get("name"))
                if "bodies" not in st and "bodies" in f:
                    st["bodies"] = {}
                    for name, g in f["bodies"].items():
                        if g["time"].shape[0]:
                            st["bodies"][name] = {k: g[k][-1].tolist() for k in
                                                  ("time", "position", "angle", "velocity",
                                                   "angular_velocity", "force", "torque")}
                st.setdefault("state", "failed" if st.get("error") else "unknown")
        except (OSError, KeyError, ValueError) as e:
            st["h5_error"] = f"run.h5 cannot be read: {e}"
    if st.get("state") == "running" and _process_gone(st.get("pid"), st.get("host")):
        st["state"] = "stopped"
    return st


def _num(v, fmt):
    return "?" if v is None or (isinstance(v, float) and not math.isfinite(v)) else fmt.format(v)


def describe(folder):
    """Lines of text: where the run in `folder` stands (read_status)."""
    st = read_status(folder)
    state = st.get("state", "unknown")
    note = {"running": f"running (pid {st.get('pid')} on {st.get('host')})",
            "stopped": f"stopped: its process (pid {st.get('pid')}) is gone without "
                       f"finishing (killed?); `taichi-sph run --restart {folder}` continues it",
            "finished": "finished", "failed": "failed", "interrupted": "interrupted",
            "unknown": "state unknown (no status.json: written by an older version?)"}
    lines = [f"{folder}: {note.get(state, state)}"]
    if st.get("updated"):
        lines.append(f"  last written {st['updated']} (started {st.get('started', '?')})")
    t, te, t0 = st.get("time"), st.get("t_end"), st.get("t0") or 0.0
    frac = (f" ({min(100.0, 100 * (t - t0) / (te - t0)):.1f} % from t0 = {t0:.6g} s)"
            if isinstance(t, (int, float)) and isinstance(te, (int, float)) and te > t0
            else "")
    lines.append(f"  t = {_num(t, '{:.6g}')} s of t_end = {_num(te, '{:.6g}')} s{frac}, "
                 f"step {st.get('step', '?')}"
                 + (f", dt = {st['dt']:.3g} s" if st.get("dt") else "")
                 + (f", {st['particles']} particles" if st.get("particles") else ""))
    if st.get("run_wall_seconds") is not None:
        eta = st.get("eta_seconds")
        lines.append(f"  speed: {_num(st.get('particle_steps_per_second'), '{:.3g}')} "
                     f"particle-steps/s, {st.get('run_steps', '?')} steps in "
                     f"{st['run_wall_seconds']:.1f} s wall"
                     + (f", ETA {eta:.0f} s" if state == "running" and eta is not None
                        else ""))
    if "snapshots" in st:
        lines.append(f"  snapshots: {st['snapshots']} in run.h5"
                     + (f", last at t = {st['last_snapshot_time']:.6g} s"
                        if st.get("last_snapshot_time") is not None else ""))
    for name, b in (st.get("bodies") or {}).items():
        try:
            lines.append(f"  body {name} at t = {b['time']:.6g} s: position "
                         f"({b['position'][0]:.5g}, {b['position'][1]:.5g}) m, angle "
                         f"{math.degrees(b['angle']):.4g} deg, velocity "
                         f"({b['velocity'][0]:.4g}, {b['velocity'][1]:.4g}) m/s, force "
                         f"({b['force'][0]:.4g}, {b['force'][1]:.4g}) N/m")
        except (KeyError, TypeError, IndexError):
            continue
    if st.get("error"):
        lines.append(f"  error: {st['error']}")
    if st.get("h5_error"):
        lines.append(f"  {st['h5_error']}")
    return lines


class RunStatus:
    """out/status.json of a running Simulation.run (StatusFile above): time, step, speed, last
    body state; every STATUS_SECONDS of wall time (and at each snapshot, the end or an
    error).  Every LIVE_INDEX_SECONDS without a snapshot it also has the body rows written
    to run.h5, so a reader sees them during a long output interval."""
    LIVE_INDEX_SECONDS = 30.0

    def __init__(self, sim, out, writer, t_end, t_wall0):
        self.sim, self.writer, self.t_end, self.t_wall0 = sim, writer, t_end, t_wall0
        self.file = StatusFile(out)
        self.time0, self.steps0 = sim.time, sim.steps

    def due(self):
        return self.file.due()

    def update(self, flush_bodies=None, force=False, state="running", error=None):
        sim, s = self.sim, self.sim.solver
        now = _time.perf_counter()
        if (flush_bodies is not None and self.writer is not None
                and _time.monotonic() - self.writer.written > self.LIVE_INDEX_SECONDS):
            flush_bodies()
            self.writer.flush()
        wall = now - self.t_wall0
        steps = sim.steps - self.steps0
        frac = (sim.time - self.time0) / max(self.t_end - self.time0, 1e-12)
        bodies = {}
        for body, st in zip(sim.scene.bodies, s.bodies_state()):
            bodies[body.name] = {"time": sim.time, **{k: np.asarray(st[k]).tolist() for k in (
                "position", "angle", "velocity", "angular_velocity", "force", "torque")}}
        w = self.writer
        fields = {"state": state, "scene": sim.scene.name, "time": sim.time, "t0": sim.t0,
                  "t_end": self.t_end, "step": sim.steps, "dt": float(s.dt[None]),
                  "particles": s.n, "run_steps": steps, "run_wall_seconds": wall,
                  "particle_steps_per_second": steps * s.n / wall if wall > 0 else None,
                  "eta_seconds": max(0.0, wall * (1 - frac) / frac) if frac > 0 else None,
                  "snapshots": w.linked if w is not None else None,  # in run.h5
                  "last_snapshot_time": w.snapshots[w.linked - 1]["time"] if w is not None
                  and w.linked else None,
                  "bodies": bodies, "error": error}
        self.file.update(fields, force=force)
