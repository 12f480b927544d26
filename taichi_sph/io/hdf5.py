"""The run's HDF5 files: DIR/run.h5 (the run) and DIR/snapshots/snapshot_<k>.h5 (one per
output time), both readable at any time during a run and after it is killed (issue 18).
Layout, units and how to read them live: docs/output.md.

    DIR/run.h5              attrs: version, config (JSON of scene and solver settings),
                            compression, phase_names, kind_names, restarts, error (if any)
      /particles/<k>        external link to snapshots/snapshot_<k>.h5:/ (a reader sees a
                            group: attrs time, step; datasets position (N x 2), velocity,
                            density, pressure, mass, phase, kind, + restart data, below)
      /bodies/<name>/       datasets time (T), position (T x 2), angle, velocity (T x 2),
                            angular_velocity, acceleration (T x 2), angular_acceleration,
                            force (T x 2), torque: one row per time step
      /bodies/<name>/sensors/   (bodies with sensors) position (S x 2, body frame),
                            pressure (T x S): one row per body row
      /vertices             0 .. N-1 (N x 1): the Polyvertex connectivity of run.xdmf

Every dataset carries a `units` attribute; `phase` and `kind` carry `names` (the name of
each index, -1: not a fluid particle).

Why this layout, and not HDF5's single-writer/multiple-reader mode (SWMR): a SWMR writer
may only append to datasets that exist before SWMR starts -- it can create no group, link
or attribute (h5py docs, "Single Writer Multiple Reader"), so a snapshot per output time
cannot be a new group -- and with HDF5 2.0 (h5py 3.16) a file written in SWMR mode can be
opened only by SWMR readers while it is written *and after a kill* ("file is already open
for write (may use <h5clear file> ...)"; measured here): ParaView, meshio or a plain
h5py.File(path) would fail, and a killed run could not be continued.  Instead no file is
ever open for writing under its own name: each snapshot file, and run.h5 after each
snapshot, is written to a temporary file and renamed over its name (files.atomic_path), so
a reader opening either at any moment gets a complete, closed HDF5 file, with no lock held
and no environment variable needed; a kill leaves the last complete versions.  The
snapshots are reached from run.h5 by HDF5 external links (relative: resolved from run.h5's
folder, so the run folder can move), so /particles/<k>/<name> reads as it always did.
run.h5 is rewritten whole at each snapshot (RunWriter.index_due: while that stays cheap):
its body series cost 104 bytes per step (plus 8 per sensor), small against a snapshot's
~60 bytes per particle.

Restart data (Simulation.run writes it into every snapshot; Simulation.from_snapshot reads it):
    /particles/<k>/         datasets acceleration (N x 2), density_rate, volume,
                            smoothing_length, body_id, body_offset (N x 2, body frame),
                            neighbour_reference (N x 2, where the lists were last built),
                            slot (the particle's index in the solver's cell-sorted arrays);
                            attrs dt, grid_cell, list_builds, look_spent, restart_version, kept_out
                            (JSON, per phase) and, per body (B rows, f8), body_position
                            (B x 2), body_angle, body_velocity (B x 2),
                            body_angular_velocity, body_acceleration (B x 2),
                            body_angular_acceleration, body_force (B x 2), body_torque,
                            body_contact_impulse (B x 2), body_contact_moment
"""
import json
import math
import os
import re
import time

import h5py
import numpy as np

from ..version import __version__
from ..core.errors import SceneError
from ..core.kinds import KIND_NAMES as _KINDS
from .files import atomic_path
from .runfile import RESTART_ONLY, open_run, run_file, snapshot_keys  # noqa: F401

BODY_SERIES = (("time", ()), ("position", (2,)), ("angle", ()), ("velocity", (2,)),
               ("angular_velocity", ()), ("acceleration", (2,)), ("angular_acceleration", ()),
               ("force", (2,)), ("torque", ()))

# SI units of every dataset (2-D: per metre of depth, so a volume is m^2 and a force N/m)
UNITS = {"time": "s", "position": "m", "velocity": "m/s", "acceleration": "m/s^2",
         "density": "kg/m^3", "pressure": "Pa", "mass": "kg/m", "phase": "1", "kind": "1",
         "density_rate": "kg/(m^3 s)", "volume": "m^2", "smoothing_length": "m",
         "body_id": "1", "body_offset": "m", "slot": "1", "vertices": "1",
         "neighbour_reference": "m"}
BODY_UNITS = {"time": "s", "position": "m", "angle": "rad", "velocity": "m/s",
              "angular_velocity": "rad/s", "acceleration": "m/s^2",
              "angular_acceleration": "rad/s^2", "force": "N/m", "torque": "N"}
SENSOR_UNITS = {"position": "m", "pressure": "Pa"}
KIND_NAMES = tuple(_KINDS[k] for k in range(len(_KINDS)))  # kind 0, 1, 2: fluid, wall, body
COMPRESSIONS = ("gzip", "none")
# HDF5 1.10 file format, both bounds: its chunk indexes (no v1 B-tree node per chunked
# dataset) take a small snapshot's gzip file from 46.6 to 14.9 kB (measured, 51.6 kB of data),
# and any HDF5 >= 1.10 (2016; ParaView >= 5.6) reads it; a newer upper bound could use
# format features only the newest library reads.
LIBVER = ("v110", "v110")
INDEX_SHARE = 0.05  # most of the wall time rewriting run.h5 may take (RunWriter.index_due)
INDEX_CHEAP = 0.05  # [s] a run.h5 written faster than this is rewritten at every snapshot
GZIP_LEVEL = 4
SNAPSHOT_DIR = "snapshots"


def snapshot_file(k):
    """Path of snapshot k's file, relative to the run folder."""
    return f"{SNAPSHOT_DIR}/snapshot_{int(k):05d}.h5"


def check_compression(compression):
    """'gzip' (gzip level 4 + shuffle, the default) or 'none'; SceneError otherwise."""
    if compression not in COMPRESSIONS:
        raise SceneError("compression", compression, " or ".join(COMPRESSIONS))
    return compression


def _names_attr(names):
    return np.array([str(n) for n in names], dtype=h5py.string_dtype())


class RunWriter:
    """Writes a run: RunWriter(path, config, body_names) then write_snapshot (one file per
    output time), append_bodies (rows of the body series), close.

    body_sensors: {body name: S x 2 sensor positions [m, body frame]}; each
    append_bodies(name, series, sensor_rows) then takes an n x S array of their pressures
    [Pa] (NaN rows if left out), stored as /bodies/<name>/sensors/pressure beside the body's
    n rows.  compression: 'gzip' (level 4 + shuffle filter on every snapshot dataset) or
    'none'.  mode 'a' continues an existing run file (truncate then drops its tail); an
    older single-file run.h5 (snapshots as groups inside it) has its snapshots moved out
    into snapshot files on the way."""

    def __init__(self, path, config: dict, body_names=(), mode="w", body_sensors=None,
                 compression="gzip"):
        check_compression(compression)
        self.path = os.path.abspath(os.fspath(path))
        self.folder = os.path.dirname(self.path)
        self.compression = compression
        self.attrs = {}
        self.snapshots = []   # {"file", "time", "step", "datasets": {name: (shape, dtype)}}
        self.series = {}      # body name -> {series key: [arrays]}
        self.sensors = {}     # body name -> S x 2 positions
        self.n_particles = None
        self._xdmf_grids = []
        self.index_cost, self.written, self.linked = 0.0, -math.inf, 0
        if mode == "a":
            self._load()
        elif mode == "w":
            self.attrs["version"] = __version__
            self.attrs["config"] = json.dumps(config, default=_jsonable)
            for name in body_names:
                self.series[name] = {key: [] for key, _ in BODY_SERIES}
            for name, pos in (body_sensors or {}).items():
                if pos is not None and len(pos):  # a body without sensors: []
                    self.add_sensors(name, pos)
        else:
            raise ValueError(f"mode {mode!r}: 'w' or 'a'")
        self.attrs["compression"] = compression
        cfg = json.loads(self.attrs.get("config", "{}"))
        self.attrs["phase_names"] = _names_attr(p.get("name", str(i)) for i, p in
                                                enumerate(cfg.get("phases") or []))
        self.attrs["kind_names"] = _names_attr(KIND_NAMES)
        self.closed = False
        self.write_index()
        if mode == "w":
            self._remove_snapshot_files(0)

    # ------------------------------------------------------------------ sensors
    def add_sensors(self, name, positions):
        """Hull pressure sensors of body `name`: S x 2 positions [m] in the body frame."""
        pos = np.asarray(positions, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 2 or len(pos) == 0:
            raise SceneError("body_sensors", f"{name}: shape {pos.shape}",
                             "an S x 2 array of sensor positions (S >= 1)")
        if name not in self.series:
            raise SceneError("body_sensors", name, f"one of the bodies {sorted(self.series)}")
        if self.series[name]["time"]:
            raise SceneError("body_sensors", name, "sensors declared before any row of the body")
        self.sensors[name] = pos
        self.series[name]["sensor_pressure"] = []

    # ------------------------------------------------------------------ snapshots
    def write_snapshot(self, time, step, particles: dict, attrs=None):
        """Snapshot k (k = 0, 1, ...) of the particles into snapshots/snapshot_<k>.h5 (whole,
        then renamed), then run.h5 and run.xdmf rewritten to include it."""
        k = len(self.snapshots)
        rel = snapshot_file(k)
        os.makedirs(os.path.join(self.folder, SNAPSHOT_DIR), exist_ok=True)
        target = os.path.join(self.folder, rel)
        datasets = {}
        with atomic_path(target) as tmp:
            with h5py.File(tmp, "w", libver=LIBVER) as g:
                g.attrs["time"] = float(time)
                g.attrs["step"] = int(step)
                g.attrs["snapshot"] = k
                for key, a in (attrs or {}).items():
                    g.attrs[key] = a
                for name, a in particles.items():
                    a = np.asarray(a)
                    d = g.create_dataset(name, data=a, **self._filters(a))
                    d.attrs["units"] = UNITS.get(name, "")
                    if name == "phase":
                        d.attrs["names"] = self.attrs["phase_names"]
                    elif name == "kind":
                        d.attrs["names"] = self.attrs["kind_names"]
                    datasets[name] = (a.shape, a.dtype)
        if "position" in datasets:
            self.n_particles = datasets["position"][0][0]
        self.snapshots.append({"file": rel, "time": float(time), "step": int(step),
                               "datasets": datasets})
        if self.index_due():
            self.write_index()
            self.write_xdmf()

    def _filters(self, a):
        if self.compression == "none" or a.size < 64 or a.dtype.kind not in "fiub":
            return {}
        return {"compression": "gzip", "compression_opts": GZIP_LEVEL, "shuffle": True}

    @property
    def n_snap(self):
        return len(self.snapshots)

    # ------------------------------------------------------------------ bodies
    def append_bodies(self, name, series: dict, sensor_rows=None):
        """Rows of body `name`'s series (dict of arrays, one row per step: BODY_SERIES);
        sensor_rows: n x S pressures [Pa] of its sensors (or series["sensor_pressure"], as
        Simulation.bodies gives them).  Held until the next rewrite of run.h5 (snapshot,
        flush, close)."""
        if name not in self.series:
            raise SceneError("body", name, f"one of the bodies {sorted(self.series)}")
        n_new = len(series["time"])
        if n_new == 0:
            return
        if sensor_rows is None:
            sensor_rows = series.get("sensor_pressure")
        new = {}
        for key, tail in BODY_SERIES:
            new[key] = np.array(series[key], dtype=np.float64)
            if new[key].shape != (n_new,) + tail:
                raise SceneError(f"{name}.{key}", new[key].shape, f"shape {(n_new,) + tail}")
        if name in self.sensors:
            S = len(self.sensors[name])
            new["sensor_pressure"] = (np.full((n_new, S), np.nan) if sensor_rows is None
                                      else np.array(sensor_rows, dtype=np.float64))
            if new["sensor_pressure"].shape != (n_new, S):
                raise SceneError("sensor_rows", new["sensor_pressure"].shape,
                                 f"shape {(n_new, S)} ({n_new} rows of body {name}'s {S} "
                                 f"sensors)")
        elif sensor_rows is not None:
            raise SceneError("sensor_rows", name, "a body given sensors (body_sensors=)")
        for key, a in new.items():  # all checked: nothing is added on bad input
            self.series[name][key].append(a)

    def body_rows(self, name):
        """Body `name`'s series written so far: {key: array}."""
        return {key: (np.concatenate(v) if v else
                      np.zeros((0,) + ((len(self.sensors[name]),) if key == "sensor_pressure"
                                       else dict(BODY_SERIES)[key])))
                for key, v in self.series[name].items()}

    # ------------------------------------------------------------------ run.h5
    def write_index(self):
        """run.h5, whole: attributes, body series, links to the snapshot files; written to a
        temporary file and renamed over run.h5 (atomic_path)."""
        t0 = time.monotonic()
        with atomic_path(self.path) as tmp:
            with h5py.File(tmp, "w", libver=LIBVER) as f:
                for key, v in self.attrs.items():
                    f.attrs[key] = v
                parts = f.create_group("particles")
                for k, s in enumerate(self.snapshots):
                    parts[str(k)] = h5py.ExternalLink(s["file"], "/")
                bg = f.create_group("bodies")
                for name in self.series:
                    g = bg.create_group(name)
                    rows = self.body_rows(name)
                    for key, tail in BODY_SERIES:
                        d = g.create_dataset(key, data=rows[key], maxshape=(None,) + tail,
                                             chunks=True)
                        d.attrs["units"] = BODY_UNITS[key]
                    if name in self.sensors:
                        sg = g.create_group("sensors")
                        S = len(self.sensors[name])
                        d = sg.create_dataset("position", data=self.sensors[name])
                        d.attrs["units"] = SENSOR_UNITS["position"]
                        d.attrs["frame"] = "body"
                        d = sg.create_dataset("pressure", data=rows["sensor_pressure"],
                                              maxshape=(None, S), chunks=True)
                        d.attrs["units"] = SENSOR_UNITS["pressure"]
                if self.n_particles is not None:
                    d = f.create_dataset("vertices", data=np.arange(
                        self.n_particles, dtype=np.int32).reshape(-1, 1),
                        **self._filters(np.zeros(self.n_particles, np.int32)))
                    d.attrs["units"] = UNITS["vertices"]
        self.written = time.monotonic()
        self.index_cost = self.written - t0
        self.linked = len(self.snapshots)

    def index_due(self):
        """Whether a snapshot rewrites run.h5 now: yes if the last rewrite took less than
        INDEX_CHEAP seconds, or less than INDEX_SHARE of the wall time since it -- a long
        run's body series makes run.h5 grow, and rewriting it at every snapshot would cost
        time quadratic in the steps.  A snapshot not yet linked is linked by the next
        rewrite (flush, a later snapshot, close); Simulation.run flushes at least every 30 s."""
        return (self.index_cost < INDEX_CHEAP
                or time.monotonic() - self.written >= self.index_cost / INDEX_SHARE)

    def flush(self):
        """Rewrite run.h5 (and run.xdmf) now: body rows appended since the last rewrite,
        and snapshots not yet linked, become readable."""
        self.write_index()
        self.write_xdmf()

    def write_xdmf(self):
        """run.xdmf beside run.h5 (xdmf.py), from what this writer knows (no file read)."""
        from .xdmf import grid_text, document, xdmf_path_for
        from .files import write_atomic
        n_done = len(self._xdmf_grids)
        for k in range(n_done, self.linked):  # only what run.h5 links
            s = self.snapshots[k]
            self._xdmf_grids.append(grid_text(k, s["time"], s["datasets"],
                                              os.path.basename(self.path)))
        write_atomic(xdmf_path_for(self.path), document(self._xdmf_grids[:self.linked]))

    def truncate(self, n_snapshots, t_max):
        """Keep snapshots 0 .. n_snapshots - 1 and the body rows with time <= t_max (a run
        continued from snapshot n_snapshots - 1 appends after them); removes the later
        snapshot files once run.h5 no longer links them."""
        del self.snapshots[n_snapshots:]
        del self._xdmf_grids[n_snapshots:]
        tol = 1e-12 * max(1.0, abs(t_max))
        for name in self.series:
            rows = self.body_rows(name)
            keep = int(np.searchsorted(rows["time"], t_max + tol, side="right"))
            self.series[name] = {key: [a[:keep]] for key, a in rows.items()}
        self.write_index()
        self._remove_snapshot_files(n_snapshots)
        self.write_xdmf()

    def _remove_snapshot_files(self, first):
        """Remove snapshot files k >= first, and temporary files a killed writer left."""
        folder = os.path.join(self.folder, SNAPSHOT_DIR)
        if not os.path.isdir(folder):
            return
        for fn in os.listdir(folder):
            m = re.fullmatch(r"snapshot_(\d+)\.h5", fn)
            if (m and int(m.group(1)) >= first) or fn.startswith(".tmp-"):
                os.remove(os.path.join(folder, fn))

    def set_attr(self, key, value):
        """A root attribute of run.h5, written at once."""
        self.attrs[key] = value
        self.write_index()

    def del_attr(self, key):
        if key in self.attrs:
            del self.attrs[key]
            self.write_index()

    def close(self):
        if not self.closed:
            self.closed = True
            self.write_index()
            self.write_xdmf()

    # ------------------------------------------------------------------ continuing
    def _load(self):
        """Read an existing run.h5 (mode 'a'): attributes, body series, snapshot list."""
        with h5py.File(self.path, "r") as f:
            for key, v in f.attrs.items():
                self.attrs[key] = v
            for name, g in (f["bodies"].items() if "bodies" in f else ()):
                self.series[name] = {key: [g[key][()]] for key, _ in BODY_SERIES if key in g}
                if "sensors" in g:
                    self.sensors[name] = g["sensors/position"][()]
                    self.series[name]["sensor_pressure"] = [g["sensors/pressure"][()]]
            parts = f["particles"] if "particles" in f else {}
            for key in sorted(parts.keys(), key=int):
                link = parts.get(key, getlink=True)
                if isinstance(link, h5py.ExternalLink):
                    rel = link.filename
                elif isinstance(link, h5py.HardLink):  # an older single-file run.h5
                    rel = self._move_out(parts[key], int(key))
                else:
                    rel = None
                g = parts.get(key) if rel else None
                if g is None:  # a link to a removed file: the run's tail ends here
                    break
                datasets = {n: (g[n].shape, g[n].dtype) for n in g.keys()
                            if isinstance(g[n], h5py.Dataset)}
                if "position" in datasets:
                    self.n_particles = datasets["position"][0][0]
                self.snapshots.append({"file": rel, "time": float(g.attrs.get("time", 0.0)),
                                       "step": int(g.attrs.get("step", 0)),
                                       "datasets": datasets})

    def _move_out(self, group, k):
        """Copy a snapshot group of an older run.h5 into its own snapshot file."""
        rel = snapshot_file(k)
        os.makedirs(os.path.join(self.folder, SNAPSHOT_DIR), exist_ok=True)
        with atomic_path(os.path.join(self.folder, rel)) as tmp:
            with h5py.File(tmp, "w", libver=LIBVER) as g:
                for key, v in group.attrs.items():
                    g.attrs[key] = v
                for name in group.keys():
                    group.file.copy(group[name], g, name)
        return rel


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
