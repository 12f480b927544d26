"""Restart points: what a snapshot of run.h5 holds so that a run can continue from it
(Simulation writes them, read_snapshot reads one back), and which snapshots hold it.  The
format (the datasets, the body state, RESTART_VERSION) is in docs/output.md."""
import json
import os

import numpy as np

from ..core.errors import SceneError
from .hdf5 import scene_from_config
from .runfile import open_run, snapshot_keys

RESTART_VERSION = 5
# neighbour_reference: where the neighbour lists were last built (neighbours.py x_ref); a
# file without it (version 2) restarts from lists rebuilt at the saved positions.  The
# attribute list_builds (version 4): the builds so far, which time the re-orderings;
# look_spent (version 5): what the missing-pair looks spent since that build (neighbours.py)
OPTIONAL_RESTART = ("neighbour_reference",)
RESTART_DATASETS = ("position", "velocity", "density", "pressure", "mass", "phase", "kind",
                    "acceleration", "density_rate", "volume", "smoothing_length", "body_id",
                    "body_offset", "slot")
# the body state a restart point holds, one attribute body_<name> each (Simulation writes
# and restores them from the solver's fields of the same order)
BODY_STATE = ("position", "angle", "velocity", "angular_velocity", "acceleration",
              "angular_acceleration", "force", "torque", "contact_impulse", "contact_moment")


def restart_ready(g, n_bodies):
    if not all(k in g for k in RESTART_DATASETS):
        return False
    need = ["time", "step", "dt", "grid_cell"] + ["body_" + k for k in BODY_STATE]
    if not all(k in g.attrs for k in (need if n_bodies else need[:4])):
        return False
    n = g["position"].shape[0]
    return all(g[k].shape[:1] == (n,) for k in RESTART_DATASETS)


def read_snapshot(path, snapshot=None):
    """The state saved in a snapshot of a run.h5 (path: the file or its folder; snapshot:
    index, default the last one holding restart data): scene, particle data, body state,
    time, step, dt.  SceneError if there is none; the file is only read."""
    path = os.fspath(path)
    h5 = os.path.join(path, "run.h5") if os.path.isdir(path) else path
    what = "a run folder whose run.h5 holds a snapshot with restart data"
    if not os.path.isfile(h5):
        raise SceneError("restart", path, what + " (there is no run.h5)")
    try:
        f = open_run(h5)
    except OSError as e:
        raise SceneError("restart", path, f"{what} (run.h5 cannot be read: {e})") from None
    with f:
        try:
            cfg = json.loads(f.attrs["config"])
            parts = f["particles"]
            keys = snapshot_keys(f)
            nb = len(cfg.get("bodies") or [])
        except (KeyError, ValueError, TypeError, AttributeError) as e:
            raise SceneError("restart", path, f"{what} (run.h5 is not a taichi-sph run file: "
                             f"{type(e).__name__} {e})") from None
        ready = [k for k in keys if restart_ready(parts[k], nb)]
        if not ready:
            why = ("it holds no snapshot" if not keys else
                   f"none of its {len(keys)} snapshots holds restart data (written by an "
                   f"older version, or cut short)")
            raise SceneError("restart", path, f"{what} ({why})")
        try:
            scene = scene_from_config(cfg)
        except SceneError as e:
            raise SceneError("restart", path, f"{what} (its config does not describe a "
                             f"scene: {e.value})") from None
        if snapshot is None:
            key = ready[-1]
        else:  # a snapshot number; negative: counted back from the last one with restart data
            k = int(snapshot)
            key = ready[k] if -len(ready) <= k < 0 else str(k)
            if key not in ready:
                raise SceneError("snapshot", snapshot, f"one of the snapshots with restart "
                                 f"data: {ready[0]} .. {ready[-1]}")
        g = parts[key]
        data = {k: g[k][()] for k in RESTART_DATASETS + OPTIONAL_RESTART if k in g}
        bodies = {k: np.asarray(g.attrs["body_" + k]) for k in BODY_STATE} if nb else {}
        time, step, dt = float(g.attrs["time"]), int(g.attrs["step"]), float(g.attrs["dt"])
        grid_cell = float(g.attrs["grid_cell"])
        builds = int(g.attrs.get("list_builds", step))
        look_spent = int(g.attrs.get("look_spent", 0))
        later = [k for k in keys if int(k) > int(key)]
        info = cfg.get("particles")
    slot = data["slot"].astype(np.int64)
    if sorted(slot.tolist()) != list(range(len(slot))):
        raise SceneError("restart", path, f"{what} (snapshot {key}: slot is not a permutation)")
    if not info:
        kind = data["kind"]
        info = {"n_fluid": int((kind == 0).sum()), "n_total": len(kind)}
    arrays = {"x": data["position"], "v": data["velocity"], "rho": data["density"],
              "mass": data["mass"], "vol": data["volume"], "h": data["smoothing_length"],
              "phase": data["phase"], "kind": data["kind"], "body_id": data["body_id"],
              "local": data["body_offset"]}
    return {"scene": scene, "arrays": arrays, "info": info, "data": data, "bodies": bodies,
            "slot": slot, "time": time, "step": step, "dt": dt, "grid_cell": grid_cell,
            "list_builds": builds, "look_spent": look_spent, "index": int(key),
            "last": key == ready[-1], "later": len(later), "path": os.path.abspath(h5)}
