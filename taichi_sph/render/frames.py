"""Frame sequences: FrameRecorder (frames of a running Simulation) and render_run (frames of
the snapshots of a saved run.h5), with the movie assembled at the end.

    sim.run(out="runs/db", frames=0.01)           # runs/db/frames/frame_00000.png ... movie.mp4
    sim.run(out="runs/db", frames=FrameRecorder("runs/db/frames", 0.01, roi=(...), ...))
    render_run("runs/db")                          # frames of every snapshot of runs/db/run.h5

Every particle is drawn at its own size: the recorder reads each particle's volume and
smoothing length from the solver, render_run from the snapshot (canvas.py).
"""
import glob
import json
import math
import os
import re
import shutil
import tempfile
import time as _time

import numpy as np

from ..core.errors import SceneError
from ..preflight import dangling_link
from .canvas import Canvas
from .fields import check_field, check_roi, fluid_phases
from .images import MOVIES, assemble_movie, check_fps, check_movie, save_png
from .interface import ensure_taichi


def open_run(h5_path):
    """The run.h5 at h5_path opened for reading, as every reader opens it (io.hdf5.open_run:
    readable during a run, after it and after a kill)."""
    from ..io.hdf5 import open_run as _open
    return _open(h5_path)


def sim_particles(sim):
    """sim.particles() plus each particle's volume and smoothing_length (creation order),
    which size it in the frame."""
    p = sim.particles()
    s = sim.solver
    n = s.n
    order = np.argsort(s.pid.to_numpy()[:n])
    p["volume"] = s.vol.to_numpy()[:n][order]
    p["smoothing_length"] = s.h.to_numpy()[:n][order]
    return p


def scene_labels(phases):
    """Names of a scene's (or a run config's) phases, for the colour bars."""
    out = []
    for k, ph in enumerate(phases or []):
        name = ph.get("name") if isinstance(ph, dict) else getattr(ph, "name", None)
        out.append(str(name) if name else f"phase {k}")
    return out or None


def _check_folder(folder, parameter):
    """SceneError unless `folder` is a folder or nothing: not a file, nor a link to nothing
    or under one (os.makedirs cannot make a folder through it)."""
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise SceneError(parameter, folder, "a folder (this is a file)")
    link = dangling_link(folder)
    if link:
        what = "this is" if link == os.path.abspath(folder) else f"{link} is"
        raise SceneError(parameter, folder, f"a folder ({what} a link to "
                         f"{os.readlink(link)}, which does not exist)")


def prepare_folder(folder, parameter="folder"):
    """Create `folder` if needed and check a file can be written there; SceneError if not
    (a folder this call created is removed again).  Returns the folders it created."""
    folder = os.fspath(folder)
    _check_folder(folder, parameter)
    created = []
    p = os.path.abspath(folder)
    while not os.path.exists(p):
        created.append(p)
        p = os.path.dirname(p)
    try:
        os.makedirs(folder, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".probe-", dir=folder)
        os.close(fd)
        os.remove(probe)
    except OSError as e:
        for d in created:
            shutil.rmtree(d, ignore_errors=True)
        raise SceneError(parameter, folder, f"a folder that can be written ({e.strerror})") \
            from None
    return created


FRAME_RE = re.compile(r"frame_\d{5}\.png")


def _frame_files(folder):
    return sorted(p for p in glob.glob(os.path.join(glob.escape(folder), "frame_*.png"))
                  if FRAME_RE.fullmatch(os.path.basename(p)))


class FrameRecorder:
    """Frames of a running Simulation, every `interval` seconds of simulated time:
    folder/frame_00000.png, frame_00001.png, ... and, at the end, folder/movie.mp4 (movie=
    'auto': mp4 when imageio-ffmpeg is installed, else gif).  Other keywords go to Canvas
    (scale, centre, phases, line_width, ...).

        sim.run(out=DIR, frames=FrameRecorder(DIR + "/frames", 0.01, roi=(0, 0, 1, 0.5)))

    Simulation.run calls it after every step (and at every snapshot); it can be called from
    any loop of one's own (recorder(sim) after each step, recorder.finish() at the end).
    polygons: body outlines in world coordinates: "bodies" (the scene's bodies, where they
    have a polygon), a list, a function sim -> list, or None.  Frames and the movie of an
    earlier recording in the folder (frame_NNNNN.png, movie.mp4, movie.gif) are removed when
    recording starts.
    """

    def __init__(self, folder, interval, field="pressure", roi=None, size=(1280, 720),
                 vrange=None, polygons="bodies", movie="auto", fps=10, interface=True, **canvas):
        if not (isinstance(interval, (int, float)) and math.isfinite(interval) and interval > 0):
            raise SceneError("frames interval", interval, "a time > 0 [s]")
        self.interval = float(interval)
        self.canvas = Canvas(size, field, roi, vrange, interface=interface, **canvas)
        self.movie = check_movie(movie)
        self.fps = check_fps(fps)
        self.polygons = polygons
        self.folder = os.fspath(folder)
        self._created = prepare_folder(self.folder, "frames folder")
        self.paths = []
        self.bound = False
        self.next_t = None
        self.movie_path = None
        self.seconds = 0.0  # wall time spent drawing and saving frames

    @classmethod
    def from_option(cls, option, out):
        """frames= of Simulation.run: an interval [s] or a dict of FrameRecorder arguments
        (folder defaults to out/frames)."""
        kw = dict(option) if isinstance(option, dict) else {"interval": option}
        if "folder" not in kw:
            if out is None:
                raise SceneError("frames", option, "a FrameRecorder, or an interval with out= "
                                 "set (frames go to out/frames)")
            kw["folder"] = os.path.join(out, "frames")
        return cls(**kw)

    def bind(self, sim):
        """Check field, roi and a per-phase vrange against the simulation's particles (a
        vrange key that names no phase of the run, or per-phase ranges for the one bar of
        phases='together', is refused as render_run refuses it: the Canvas would ignore it
        and range that bar on each frame); start the clock."""
        p = sim.particles()
        if self.canvas.phase_names is None:
            self.canvas.phase_names = scene_labels(getattr(sim.scene, "phases", None))
        try:
            check_field(self.canvas.field, p)
            if self.canvas.roi is not None:
                check_roi(self.canvas.roi, p["position"])
            if isinstance(self.canvas.vrange, dict):
                ids = fluid_phases(p["kind"], p.get("phase"))[2]
                self.canvas.phase_ranges(self.canvas.vrange, ids)
        except SceneError:
            for d in self._created:  # leave nothing behind
                shutil.rmtree(d, ignore_errors=True)
            raise
        bp = getattr(sim.scene, "background_pressure", None)
        if isinstance(bp, (int, float)) and math.isfinite(bp):
            self.canvas.background_pressure = float(bp)
        for old in _frame_files(self.folder) + [os.path.join(self.folder, "movie." + m)
                                                for m in MOVIES]:
            if os.path.isfile(old):  # (an old movie beside the new frames: a run that
                os.remove(old)       # stops early makes none)
        self.paths, self.movie_path = [], None
        self.t0 = float(sim.time)
        self.next_t = self.t0
        self.bound = True

    def __call__(self, sim):
        if not self.bound:
            self.bind(sim)
        tol = 1e-9 * max(1.0, abs(sim.time))
        if sim.time >= self.next_t - tol:
            self.frame(sim)
            k = math.floor((sim.time - self.t0) / self.interval + 1e-9) + 1
            self.next_t = self.t0 + k * self.interval

    def frame(self, sim):
        t_wall = _time.perf_counter()
        polys = self.polygons
        if isinstance(polys, str) and polys == "bodies":
            polys = body_polygons(sim)
        elif callable(polys):
            polys = polys(sim)
        img = self.canvas.render(sim_particles(sim), time=sim.time, polygons=polys)
        path = os.path.join(self.folder, f"frame_{len(self.paths):05d}.png")
        save_png(img, path)
        self.paths.append(path)
        self.seconds += _time.perf_counter() - t_wall
        return path

    def finish(self):
        """Assemble the movie (folder/movie.mp4 or movie.gif) from the frames written."""
        if self.movie != "none" and self.paths:
            self.movie_path = assemble_movie(self.paths, os.path.join(
                self.folder, "movie." + self.movie), self.fps)
        return self.movie_path


def body_polygons(sim):
    """World outlines of a Simulation's bodies at its current state (for polygons=)."""
    out = []
    for b, body in enumerate(getattr(sim.scene, "bodies", None) or []):
        if hasattr(body, "world_vertices"):
            out.append(body.world_vertices(np.array(sim.solver.bpos[b], dtype=float),
                                           float(sim.solver.bang[b])))
    return out


def h5_body_polygons(f, t):
    """World outlines at time t of the bodies of an open run.h5: the body-frame polygon from
    the config, placed by the /bodies/<name> position and angle series (interpolated)."""
    out = []
    try:
        bodies = json.loads(f.attrs.get("config", "{}")).get("bodies") or []
    except (TypeError, ValueError):
        return out
    for body in bodies:
        try:
            ring = np.asarray(body["polygon"], dtype=float)
            pos, ang = np.asarray(body["position"], float), float(body.get("angle", 0.0))
            g = f["bodies"][body["name"]] if "bodies" in f else None
            if g is not None and g["time"].shape[0] > 0:
                ts = g["time"][()]
                p = g["position"][()]
                pos = np.array([np.interp(t, ts, p[:, 0]), np.interp(t, ts, p[:, 1])])
                ang = float(np.interp(t, ts, g["angle"][()]))
        except (KeyError, TypeError, ValueError, IndexError):
            continue
        if ring.ndim == 2 and ring.shape[1] == 2 and len(ring) >= 2:
            c, sn = math.cos(ang), math.sin(ang)
            out.append(ring @ np.array([[c, -sn], [sn, c]]).T + pos)
    return out


def _snapshot(group):
    return {k: group[k][()] for k in group.keys()}


def run_ranges(f, keys, canvas, polygons="bodies"):
    """{colour-bar label: (min, max)} over the snapshots `keys` of an open run.h5, one per
    colour scale the canvas draws, so that colours mean the same in every frame: the widest
    over the snapshots of the automatic range each frame would take on its own (Canvas: on
    the pixels one sees, the fluid a body covers left out, the fraction canvas.clip of the
    phase's visible pixels beyond it), each snapshot drawn once at half the canvas's size
    (Canvas.ranging_copy; the range then differs by 1-2 % from the full size's); a snapshot
    where a bar's phases show no pixel gives that bar nothing.  polygons as render_run's."""
    probe = canvas.ranging_copy()
    out = {}
    for k in keys:
        g = f["particles"][k]
        t = float(g.attrs.get("time", 0.0))
        probe.vrange = None
        probe.render(_snapshot(g), time=t, polygons=_frame_polygons(polygons, f, k, t))
        for label, scale in probe.last_scales:
            if label not in probe.last_seen:  # nothing of it in view: no range from here
                continue
            # the range its pixels give, not the Scale's widening of a zero-width one (a
            # run's first frame at rest: speed 0 -+ 1/2 made a run's speed bar -0.5 .. max)
            a, b = probe.last_auto.get(label, (scale.lo, scale.hi))
            lo, hi = out.get(label, (math.inf, -math.inf))
            out[label] = (min(lo, a), max(hi, b))
    return {k: (lo, hi) if hi > lo else (lo - 0.5, lo + 0.5) for k, (lo, hi) in out.items()}


def _frame_polygons(polygons, f, key, t):
    """The body outlines of snapshot `key` (time t) from render_run's polygons argument."""
    if isinstance(polygons, str) and polygons == "bodies":
        return h5_body_polygons(f, t)
    return polygons(int(key), t) if callable(polygons) else polygons


def render_run(run_dir, field="pressure", roi=None, size=(1280, 720), every=1, vrange=None,
               movie="auto", fps=10, out=None, polygons="bodies", interface=True, **canvas_kw):
    """Frames of every `every`-th snapshot of run_dir/run.h5 into out (default
    run_dir/frames): frame_00000.png ... and movie.mp4 (or .gif, see FrameRecorder).  The
    colour ranges are fixed over all those frames, so a colour means the same value in every
    frame: vrange (vmin, vmax) for every bar, {phase name or index: (vmin, vmax)} for those
    phases' bars, and for the bars it leaves out (vrange None: all) run_ranges: per bar (per
    phase where the canvas draws a bar per phase) the widest over the snapshots of the range
    each frame would take on its own (the fraction `clip`, default 1 %, of the phase's
    visible pixels beyond it; symmetric about the centre for the symmetric and log scales).
    polygons: "bodies" (outlines of the run's bodies, from its config and body series), a
    list of outlines, a function (snapshot index, time) -> list, or None.  Other keywords go
    to Canvas (scale, centre, phases, ...).  All input is checked before anything is written;
    frames are drawn into a temporary folder that replaces the old frames only once every
    frame is done.  Returns the frame paths."""
    h5_path = os.path.join(os.fspath(run_dir), "run.h5")
    if not os.path.isfile(h5_path):
        raise SceneError("DIR", run_dir, "a run folder containing run.h5")
    if not (isinstance(every, int) and every >= 1):
        raise SceneError("every", every, "an integer >= 1")
    canvas = Canvas(size, field, roi, vrange, interface=interface, **canvas_kw)
    movie = check_movie(movie)
    fps = check_fps(fps)
    out = os.fspath(out) if out is not None else os.path.join(os.fspath(run_dir), "frames")
    parent = os.path.dirname(os.path.abspath(out))
    _check_folder(out, "out")
    if not os.path.isdir(parent):
        why = "is a file" if os.path.exists(parent) else "does not exist"
        raise SceneError("out", out, f"a folder that can be written (its parent {parent} {why})")
    from ..io.hdf5 import snapshot_keys
    try:
        f = open_run(h5_path)
    except OSError as e:
        raise SceneError("DIR", run_dir, f"a run folder with a readable run.h5 ({e})") from None
    with f:
        keys = snapshot_keys(f)[::every]
        if not keys:
            raise SceneError("DIR", run_dir, "a run whose run.h5 holds at least one snapshot")
        cfg = json.loads(f.attrs.get("config", "{}"))
        first = f["particles"][keys[0]]
        check_field(field, {k: first[k] for k in first.keys()})
        pos0 = first["position"][()]
        if canvas.roi is not None:
            check_roi(canvas.roi, pos0)
        else:
            canvas.roi = canvas.auto_roi(pos0)
        if canvas.phase_names is None:
            canvas.phase_names = scene_labels(cfg.get("phases"))
        bp = cfg.get("background_pressure")
        if isinstance(bp, (int, float)) and math.isfinite(bp):
            canvas.background_pressure = float(bp)
        dx = cfg.get("dx")
        if canvas.dx is None and isinstance(dx, (int, float)) and dx > 0:
            canvas.dx = float(dx)  # only for particles without a volume
        if canvas.vrange is None or isinstance(canvas.vrange, dict):
            _, _, ids = fluid_phases(first["kind"][()],
                                     first["phase"][()] if "phase" in first else None)
            given = canvas.phase_ranges(canvas.vrange or {}, ids)
            auto = run_ranges(f, keys, canvas, polygons)
            canvas.vrange = {label: given[g[0]] if g and g[0] in given else auto[label]
                             for label, g in canvas._groups(ids) if label in auto
                             or (g and g[0] in given)}
        ensure_taichi()
        try:
            tmp = tempfile.mkdtemp(prefix=".frames-partial-", dir=parent)
        except OSError as e:
            raise SceneError("out", out, f"a folder that can be written ({e.strerror})") from None
        try:
            paths = []
            for n, k in enumerate(keys):
                g = f["particles"][k]
                t = float(g.attrs.get("time", 0.0))
                img = canvas.render(_snapshot(g), time=t,
                                    polygons=_frame_polygons(polygons, f, k, t))
                p = os.path.join(tmp, f"frame_{n:05d}.png")
                save_png(img, p)
                paths.append(p)
            if movie != "none":
                assemble_movie(paths, os.path.join(tmp, "movie." + movie), fps)
            # swap in: old frames and movies of ours go, the new ones move in
            os.makedirs(out, exist_ok=True)
            for old in _frame_files(out) + [os.path.join(out, "movie." + m) for m in MOVIES]:
                if os.path.isfile(old):
                    os.remove(old)
            for name in sorted(os.listdir(tmp)):
                os.replace(os.path.join(tmp, name), os.path.join(out, name))
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return [os.path.join(out, os.path.basename(p)) for p in paths]
