"""The run's HDF5 file (layout in README.md, "Output").

    /                       attrs: version, config (JSON of scene and solver settings)
    /particles/<k>/         attrs: time, step;  datasets position (N x 2), velocity (N x 2),
                            density, pressure, mass, phase, kind   (particles in creation order)
    /bodies/<name>/         datasets time, position (T x 2), angle, velocity (T x 2),
                            angular_velocity, acceleration (T x 2), angular_acceleration,
                            force (T x 2), torque
    /bodies/<name>/sensors/ datasets position (S x 2, body frame, m), pressure (T x S, Pa):
                            the hull sensors (RigidBody.sensors), a row per body row

Restart data (Simulation.run writes it into every snapshot; Simulation.from_snapshot reads it):
    /particles/<k>/         datasets acceleration (N x 2), density_rate, volume,
                            smoothing_length, body_id, body_offset (N x 2, body frame),
                            slot (the particle's index in the solver's cell-sorted arrays);
                            attrs dt, grid_cell, restart_version and, per body (B rows, f8), body_position
                            (B x 2), body_angle, body_velocity (B x 2), body_angular_velocity,
                            body_acceleration (B x 2), body_angular_acceleration,
                            body_force (B x 2), body_torque

The file is flushed after every write, so it stays readable if the run is killed.
"""
import json

import h5py
import numpy as np

from .. import __version__

BODY_SERIES = (("time", ()), ("position", (2,)), ("angle", ()), ("velocity", (2,)),
               ("angular_velocity", ()), ("acceleration", (2,)), ("angular_acceleration", ()),
               ("force", (2,)), ("torque", ()))


class RunWriter:
    def __init__(self, path, config: dict, body_names=(), mode="w", body_sensors=None):
        self.path = path
        self.f = h5py.File(path, mode)
        if mode == "w":
            self.f.attrs["version"] = __version__
            self.f.attrs["config"] = json.dumps(config, default=_jsonable)
            self.f.create_group("particles")
            bg = self.f.create_group("bodies")
            for name in body_names:
                g = bg.create_group(name)
                for key, tail in BODY_SERIES:
                    g.create_dataset(key, shape=(0,) + tail, maxshape=(None,) + tail,
                                     dtype="f8", chunks=(1024,) + tail)
                pts = (body_sensors or {}).get(name)
                if pts is not None and len(pts):  # hull pressure sensors (RigidBody.sensors)
                    sg = g.create_group("sensors")
                    sg.create_dataset("position", data=np.asarray(pts, dtype="f8"))
                    sg["position"].attrs["frame"] = "body"
                    sg.create_dataset("pressure", shape=(0, len(pts)),
                                      maxshape=(None, len(pts)), dtype="f8",
                                      chunks=(1024, len(pts)))
        self.n_snap = len(self.f["particles"])
        self.f.flush()

    def write_snapshot(self, time, step, particles: dict, attrs=None):
        g = self.f["particles"].create_group(str(self.n_snap))
        g.attrs["time"] = float(time)
        g.attrs["step"] = int(step)
        for k, a in particles.items():
            g.create_dataset(k, data=a)
        for k, a in (attrs or {}).items():
            g.attrs[k] = a
        self.n_snap += 1
        self.f.flush()
        if self.n_snap <= 200 or self.n_snap % 20 == 0:  # run.xdmf for ParaView (xdmf.py)
            self.write_xdmf()

    def write_xdmf(self):
        from .xdmf import write_xdmf_open
        write_xdmf_open(self.f, self.path)

    def append_bodies(self, name, series: dict):
        g = self.f["bodies"][name]
        n_new = len(series["time"])
        if n_new == 0:
            return
        keys = [(key, g[key]) for key, _ in BODY_SERIES]
        if "sensors" in g:
            keys.append(("sensor_pressure", g["sensors/pressure"]))
        for key, d in keys:
            n0 = d.shape[0]
            d.resize(n0 + n_new, axis=0)
            d[n0:] = np.asarray(series[key])
        self.f.flush()

    def truncate(self, n_snapshots, t_max):
        """Keep snapshots 0 .. n_snapshots - 1 and the body rows with time <= t_max (a run
        continued from snapshot n_snapshots - 1 appends after them)."""
        parts = self.f["particles"]
        for key in sorted(parts.keys(), key=int):
            if int(key) >= n_snapshots:
                del parts[key]
        self.n_snap = len(parts)
        tol = 1e-12 * max(1.0, abs(t_max))
        for g in self.f["bodies"].values():
            keep = int(np.searchsorted(g["time"][()], t_max + tol, side="right"))
            for key in [k for k, _ in BODY_SERIES] + ["sensors/pressure"]:
                if key in g and g[key].shape[0] > keep:
                    g[key].resize(keep, axis=0)
        self.f.flush()

    def set_attr(self, key, value):
        self.f.attrs[key] = value
        self.f.flush()

    def close(self):
        if self.f:
            try:
                self.write_xdmf()
            finally:
                self.f.close()
                self.f = None


def _jsonable(o):
    if hasattr(o, "__dataclass_fields__"):
        import dataclasses
        d = dataclasses.asdict(o)
        d["type"] = type(o).__name__
        return d
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def scene_config(scene):
    import dataclasses
    d = {f.name: getattr(scene, f.name) for f in dataclasses.fields(scene)}
    return json.loads(json.dumps(d, default=_jsonable))


def scene_from_config(cfg):
    """The Scene that `scene_config` wrote (run.h5's config attribute, parsed): the inverse
    used to continue a run.  SceneError if the config does not describe a scene."""
    from ..scenes.body import RigidBody
    from ..core.eos import Phase
    from ..core.errors import SceneError
    from ..scenes.library import Block, Scene, Tank
    import dataclasses

    def make(cls, d):
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})
    try:
        d = dict(cfg)
        d.pop("particles", None)
        d["tank"] = make(Tank, d["tank"])
        d["blocks"] = [make(Block, {**b, "lo": tuple(b["lo"]), "hi": tuple(b["hi"])})
                       for b in d["blocks"]]
        d["phases"] = [make(Phase, p) for p in d["phases"]]
        d["bodies"] = [make(RigidBody, {**b, "polygon": [tuple(v) for v in b["polygon"]],
                                        "position": tuple(b["position"]),
                                        "velocity": tuple(b["velocity"])})
                       for b in d.get("bodies") or []]
        d["gravity"] = tuple(d.get("gravity", (0.0, -9.81)))
        if d.get("zones"):
            from ..scenes.zones import Zone
            d["zones"] = [make(Zone, {**z, "lo": tuple(z["lo"]), "hi": tuple(z["hi"])})
                          for z in d["zones"]]
        return make(Scene, d)
    except (KeyError, TypeError, ValueError, AttributeError) as e:
        raise SceneError("config", type(e).__name__ + ": " + str(e),
                         "the scene configuration of a taichi-sph run") from None
