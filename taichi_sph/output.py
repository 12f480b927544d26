"""The run's HDF5 file (layout in README.md, "Output").

    /                       attrs: version, config (JSON of scene and solver settings)
    /particles/<k>/         attrs: time, step;  datasets position (N x 2), velocity (N x 2),
                            density, pressure, mass, phase, kind   (particles in creation order)
    /bodies/<name>/         datasets time, position (T x 2), angle, velocity (T x 2),
                            angular_velocity, acceleration (T x 2), angular_acceleration,
                            force (T x 2), torque

The file is flushed after every write, so it stays readable if the run is killed.
"""
import json

import h5py
import numpy as np

from . import __version__

BODY_SERIES = (("time", ()), ("position", (2,)), ("angle", ()), ("velocity", (2,)),
               ("angular_velocity", ()), ("acceleration", (2,)), ("angular_acceleration", ()),
               ("force", (2,)), ("torque", ()))


class RunWriter:
    def __init__(self, path, config: dict, body_names=(), mode="w"):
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
        self.n_snap = len(self.f["particles"])
        self.f.flush()

    def write_snapshot(self, time, step, particles: dict):
        g = self.f["particles"].create_group(str(self.n_snap))
        g.attrs["time"] = float(time)
        g.attrs["step"] = int(step)
        for k, a in particles.items():
            g.create_dataset(k, data=a)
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
        for key, _ in BODY_SERIES:
            d = g[key]
            n0 = d.shape[0]
            d.resize(n0 + n_new, axis=0)
            d[n0:] = np.asarray(series[key])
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
