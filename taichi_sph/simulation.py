"""A run: scene -> particles -> solver -> time loop -> HDF5 (+ optional callbacks).

    sim = Simulation(scene)          # validates, seeds, loads (no kernel runs on bad input)
    sim.advance_to(0.5)              # steps until t >= 0.5
    sim.particles()                  # NumPy snapshot in creation order
    run(scene, out="runs/db")        # the whole run, written to runs/db/run.h5
    restart("runs/db", t_end=1.0)    # continue from its last snapshot, appending to run.h5

Solvers are cached by their layout (capacity, precision, formulation, ...): a second run with
other runtime parameters (viscosity, CFL, gravity, phase constants, ...) reuses the compiled
kernels.
"""
import json
import math
import os
import time as _time

import numpy as np

from .core import grid, integrator, runtime
from .core.errors import SceneError, SimulationError
from . import preflight
from .progress import choose_mode as progress_mode, reporter as progress_reporter
from .io.hdf5 import RunWriter, check_compression, scene_config
from .io.restart import BODY_STATE, RESTART_VERSION, read_snapshot
from .io.runfile import same_file
from .io.status import RunStatus
from .scenes.seeding import build_particles, wall_layers
from .core.kinds import (ERR_BODY_OUT, ERR_ESCAPE, ERR_IN_BODY, ERR_NAN, ERR_NEIGHBOURS,
                         ERR_SPEED, HIST, HIST_COLS, MAX_SENSORS, SMALLEST_CELLS,
                         SMALLEST_PARTICLES, capacity)
from .core.solver import Solver

_CACHE = {}


def _body_fields(s):
    """The solver's body-state fields in io.restart.BODY_STATE's order."""
    return (s.bpos, s.bang, s.bvel, s.bomg, s.bacc, s.balp, s.bforce, s.btorque, s.bimp,
            s.bimp_t)


def neighbour_slots(arrays, skin=0.0):
    """Neighbour-list slots K per fluid particle: 1.6 times the most neighbours a particle
    can have on the finest lattice, pi (h_max + h_min)^2 / dx_min^2 (variable h: a coarse
    particle at a fine zone), rounded up to 48, 96, 192 or 384 (few distinct solvers).
    A uniform lattice at h = 1.33 dx has 21 neighbours: 48 slots.  skin: the lists' extra
    reach S (neighbours.py), which adds to the radius h_max + h_min."""
    fluid = arrays["phase"] >= 0
    h = arrays["h"][fluid]
    dx_min = math.sqrt(float((arrays["mass"][fluid] / arrays["rho"][fluid]).min()))
    need = 1.6 * math.pi * (float(h.max()) + float(h.min()) + skin) ** 2 / dx_min ** 2
    for k in (48, 96, 192, 384):
        if need <= k:
            return k
    return 16 * math.ceil(need / 16)


def contact_release_time(scene, dx_min):
    """Time over which a body takes a contact impulse (Solver.f_keep_out_of_bodies): the
    acoustic time of the kernel support, 2 h_min / c0 of the densest phase (h_min =
    h_factor dx_min) -- about the time the pressure would have taken to stop the particle."""
    dense = max(scene.phases, key=lambda p: p.rho0)
    return 2.0 * scene.h_factor * dx_min / dense.c0


def get_solver(n, n_cells, precision, formulation, variable_h, delta_on, pc, n_bodies,
               kernel="cubic_spline", n_phases=1, max_neighbours=48):
    key = (capacity(n, SMALLEST_PARTICLES), capacity(n_cells, SMALLEST_CELLS), precision,
           formulation, bool(variable_h), int(delta_on), bool(pc),
           0 if n_bodies == 0 else max(4, n_bodies), kernel,
           1 if n_phases == 1 else max(4, n_phases), max_neighbours)
    if key not in _CACHE:
        _CACHE[key] = Solver(key[0], key[1], precision=precision, formulation=formulation,
                             variable_h=variable_h, delta_on=delta_on, predictor_corrector=pc,
                             max_bodies=key[7], kernel=kernel, max_phases=key[9],
                             max_neighbours=max_neighbours)
    return _CACHE[key]


class Simulation:
    def __init__(self, scene, arch="cpu", state=None):
        """state: a saved state (read_snapshot) to continue from instead of seeding the
        scene; Simulation.from_snapshot is the way to make one."""
        scene.validate()
        self.scene = scene
        runtime.init(arch)  # before seeding: its relaxation runs on Taichi (point_lists.py)
        if state is None:
            preflight.check_memory(scene)  # before NumPy allocates the lattices
            self.arrays, self.info = build_particles(scene)
        else:
            self.arrays, self.info = state["arrays"], state["info"]
        if self.info["n_fluid"] == 0:
            raise SceneError("blocks", scene.blocks, "at least one fluid particle")
        L = wall_layers(scene)
        dx = scene.dx
        hmax = float(self.arrays["h"].max())
        hmin = float(self.arrays["h"].min())
        skin = scene.neighbour_skin * 2.0 * hmin  # S, the lists' extra reach (neighbours.py)
        # a continued run takes the run's own cell size (its h was float64, the saved h may
        # be float32: another cell size would sort the particles differently)
        # variable h (zones): cells on the finest support, each particle its own reach
        cell = (grid.cell_side(hmin, hmax, skin, np.ptp(self.arrays["h"]) > 0)
                if state is None else state["grid_cell"])
        if state is not None and np.ptp(self.arrays["h"]) == 0:
            # uniform h scans R cells: a continued run's cells bound the skin it can have
            skin = max(0.0, min(skin, grid.REACH * cell - 2.0 * hmax))
        pad = (L + 1) * dx
        lo = (-pad, -pad)
        hi = (scene.tank.width + pad, scene.tank.height + pad)
        n_cells = int(math.ceil((hi[0] - lo[0]) / cell)) * int(math.ceil((hi[1] - lo[1]) / cell))
        # a fluid particle deeper than h inside a wall has crossed it
        margin = scene.h
        domain = ((-margin, -margin), (scene.tank.width + margin, scene.tank.height + margin))
        s = get_solver(len(self.arrays["x"]), n_cells, scene.precision, scene.formulation,
                       np.ptp(self.arrays["h"]) > 0,
                       (2 if scene.delta_hydrostatic else 1) if scene.delta > 0 else 0,
                       scene.integrator == "predictor_corrector", len(scene.bodies),
                       kernel=scene.kernel, n_phases=len(scene.phases),
                       max_neighbours=neighbour_slots(self.arrays, skin))
        self.solver = s
        bodies = [b.initial_state(scene) for b in scene.bodies]
        self.t0 = float(scene.info.get("t0", 0.0))
        dx_min = self.info.get("dx_min", dx)
        s.load(self.arrays, scene.phases, bodies, lo, hi, cell, domain,
               dict(gravity=tuple(scene.gravity), gravity_ramp=scene.gravity_ramp,
                    alpha=scene.viscosity, delta=scene.delta, cfl=scene.cfl,
                    background_pressure=scene.background_pressure, t0=self.t0,
                    body_tolerance=0.5 * dx_min,
                    repulsion_radius=1.0 / scene.h_factor,
                    contact_release_time=contact_release_time(scene, dx_min),
                    skin_length=skin))
        self.step_fn = integrator.STEPS[scene.integrator]
        self.steps = 0
        self.time = self.t0
        self.wall_seconds = 0.0
        self._hist_rows = 0
        self._hist_chunks = []
        self.restarted = None
        if state is None:
            integrator.initialise(s)
            self._check()
            self._record_bodies()
        else:  # the saved rates, dt and order: the next step is the one the run would take
            self._restore(state)
            self._check()

    # -------------------------------------------------------------------- restart
    @classmethod
    def from_snapshot(cls, path, snapshot=None, arch="cpu", t_end=None, output_interval=None):
        """Continue a run from a snapshot of its run.h5 (path: the run folder or the file;
        snapshot: its index, default the last complete one).  The scene comes from the
        file's config (t_end and output_interval may be changed).  Simulation.run(out=the
        same folder) then appends to that run.h5; run(out=another folder) starts a new file.
        SceneError (nothing written) if there is no snapshot with restart data."""
        state = read_snapshot(path, snapshot)
        scene = state["scene"]
        if t_end is not None:
            scene.t_end = t_end
        if output_interval is not None:
            scene.output_interval = output_interval
        sim = cls(scene, arch=arch, state=state)
        sim.restarted = {k: state[k] for k in ("path", "index", "last", "time", "step")}
        return sim

    def _state_data(self):
        """Snapshot extras that make it a restart point (read after particles(), which
        refreshes P and the volumes): datasets (creation order) and attributes."""
        s = self.solver
        n = s.n
        slot = np.argsort(s.pid.to_numpy()[:n])  # solver index of each particle
        data = {"acceleration": s.acc.to_numpy()[:n][slot],
                "density_rate": s.drho.to_numpy()[:n][slot],
                "volume": s.vol.to_numpy()[:n][slot],
                "smoothing_length": s.h.to_numpy()[:n][slot],
                "body_id": s.body_id.to_numpy()[:n][slot],
                "body_offset": s.local.to_numpy()[:n][slot],
                "neighbour_reference": s.x_ref.to_numpy()[:n][slot],
                "slot": slot.astype(np.int32)}
        nb = len(self.scene.bodies)
        attrs = {"dt": float(s.dt[None]), "grid_cell": float(s.grid.cell),
                 "list_builds": s.list_builds, "look_spent": int(s.look_spent[None]),
                 "restart_version": RESTART_VERSION}
        for key, fld in zip(BODY_STATE, _body_fields(s)):
            attrs["body_" + key] = fld.to_numpy()[:nb].astype(np.float64)
        c = self.corrections
        attrs["kept_out"] = json.dumps(c["kept_out"])
        return data, attrs

    def _restore(self, st):
        s = self.solver
        n, N = s.n, s.capacity
        slot = st["slot"]
        pid = np.empty(n, np.int64)
        pid[slot] = np.arange(n)  # pid[k]: the particle at solver index k
        real = np.float32 if s.precision == "f32" else np.float64

        def put(field, a, dtype):
            a = np.asarray(a)[pid].astype(dtype)
            out = np.zeros((N,) + a.shape[1:], dtype)
            out[:n] = a
            field.from_numpy(out)
        for fld, key, dtype in ((s.x, "position", real), (s.v, "velocity", real),
                                (s.acc, "acceleration", real), (s.rho, "density", real),
                                (s.drho, "density_rate", real), (s.p, "pressure", real),
                                (s.mass, "mass", real), (s.vol, "volume", real),
                                (s.h, "smoothing_length", real), (s.phase, "phase", np.int32),
                                (s.kind, "kind", np.int32), (s.body_id, "body_id", np.int32),
                                (s.local, "body_offset", real)):
            put(fld, st["data"][key], dtype)
        put(s.x_ref, st["data"].get("neighbour_reference", st["data"]["position"]), real)
        put(s.pid, np.arange(n), np.int32)
        for b in range(len(self.scene.bodies)):
            for key, fld in zip(BODY_STATE, _body_fields(s)):
                v = st["bodies"][key][b]
                fld[b] = v.tolist() if np.ndim(v) else float(v)
        s.t[None] = st["time"]
        s.dt[None] = st["dt"]
        self.time = float(st["time"])
        self.steps = int(st["step"])
        # the builds so far, which time the re-orderings (neighbours.REORDER_EVERY); a file
        # without the count (version 3) was re-ordered by step number or at every build
        s.builds[None] = int(st.get("list_builds", st["step"]))
        s.look_spent[None] = int(st.get("look_spent", 0))  # the looks' spending since that build
        # the cell list and neighbour lists of the run's last build, from where it was made
        # (the fields are in that build's order): the next step is the one the run would take
        s.rebuild_grid(from_reference=True)

    # -------------------------------------------------------------------- corrections
    @property
    def corrections(self):
        """What the run corrected, counted since it started (or was continued): "kept_out",
        per phase, the particles put back out of a body by the contact
        (Solver.f_keep_out_of_bodies)."""
        s = self.solver
        k = s.n_kept_out.to_numpy()
        return {"kept_out": {ph.name: int(k[i]) for i, ph in enumerate(self.scene.phases)}}

    # -------------------------------------------------------------------- stepping
    def _check(self):
        s = self.solver
        dt = self._dt_next = s.dt[None]  # the next step's dt (Simulation.step reads it here)
        if s.fault[None] or not (dt > 0) or not math.isfinite(dt):
            err = s.err.to_numpy()
            pid = s.err_pid.to_numpy()
            where = self._where
            if err[ERR_NAN]:
                msg = f"NaN in particle {pid[ERR_NAN]}{where(pid[ERR_NAN])}"
                p = pid[ERR_NAN]
            elif err[ERR_ESCAPE]:
                msg = (f"{self._phase_name(pid[ERR_ESCAPE])}particle {pid[ERR_ESCAPE]} left the "
                       f"domain (more than h outside the tank walls){where(pid[ERR_ESCAPE])}")
                p = pid[ERR_ESCAPE]
            elif err[ERR_BODY_OUT]:
                name = self.scene.bodies[pid[ERR_BODY_OUT]].name
                msg, p = f"body {name!r} left the tank", None
            elif err[ERR_IN_BODY]:
                msg = f"fluid particle {pid[ERR_IN_BODY]} entered a body{where(pid[ERR_IN_BODY])}"
                p = pid[ERR_IN_BODY]
            elif err[ERR_NEIGHBOURS]:
                msg = (f"particle {pid[ERR_NEIGHBOURS]} has more than {self.solver.K} "
                       f"neighbours (particles clumping: numerical instability; lower cfl)"
                       f"{where(pid[ERR_NEIGHBOURS])}")
                p = pid[ERR_NEIGHBOURS]
            elif err[ERR_SPEED]:
                msg = (f"particle {pid[ERR_SPEED]} moves faster than its phase's sound speed "
                       f"(numerical instability, or a sound speed too low for the flow: lower "
                       f"cfl or raise c0){where(pid[ERR_SPEED])}")
                p = pid[ERR_SPEED]
            else:
                msg, p = f"time step collapsed to dt = {dt}", None
            raise SimulationError(f"{msg} at step {self.steps}, t = {self.time:.6g} s",
                                  step=self.steps, time=self.time, particle=p)
        if dt < 1e-10:
            raise SimulationError(f"time step collapsed to dt = {dt:.3g} s at step "
                                  f"{self.steps}, t = {self.time:.6g} s", self.steps, self.time)

    def _phase_name(self, pid):
        """'air ' for a particle of phase air (pid: index at creation), '' if unknown."""
        ph = self.arrays["phase"]
        if pid is None or not (0 <= pid < len(ph)) or ph[pid] < 0:
            return ""
        return f"{self.scene.phases[ph[pid]].name} "

    def _where(self, pid):
        if pid is None or pid < 0 or pid >= self.solver.n:
            return ""
        s = self.solver
        k = int(np.nonzero(s.pid.to_numpy()[:s.n] == pid)[0][0])
        x = s.x[k]
        return f" at x = ({x[0]:.4g}, {x[1]:.4g})"

    def step(self):
        dt = self._dt_next  # as _check read it after the last step (one scalar read fewer)
        self.step_fn(self.solver, self.solver.n, self._hist_rows)  # the bodies' row too
        self.steps += 1
        self.time += dt
        self._check()
        self._count_body_row()

    def advance_to(self, t, on_step=None):
        """Step until the clock reaches t."""
        t_wall = _time.perf_counter()
        try:
            while self.time < t - 1e-12:
                self.step()
                if on_step is not None:
                    on_step(self)
        finally:
            self.wall_seconds += _time.perf_counter() - t_wall

    # -------------------------------------------------------------------- read-back
    def particles(self):
        self.solver.equation_of_state(self.solver.n)
        return self.solver.particles()

    def _record_bodies(self):
        """Body state now into the device history (the initial state: a step's kernel
        writes the row of its own end state itself)."""
        if self.scene.bodies:
            self.solver.record_bodies(self._hist_rows)
            self._count_body_row()

    def _count_body_row(self):
        """One more row of the device history written; downloaded when full."""
        if self.scene.bodies:
            self._hist_rows += 1
            if self._hist_rows == HIST:
                self._download_history()

    def _download_history(self):
        if self._hist_rows:
            nb = len(self.scene.bodies)
            self._hist_chunks.append(self.solver.bhist.to_numpy()[:self._hist_rows, :nb].copy())
            self._hist_rows = 0

    def body_history(self):
        """(T, n_bodies, 13 + MAX_SENSORS) array: t, x, y, angle, vx, vy, omega, ax, ay,
        alpha, fx, fy, tau, then the hull sensors' pressures."""
        self._download_history()
        if not self._hist_chunks:
            return np.zeros((0, len(self.scene.bodies), HIST_COLS + MAX_SENSORS))
        if len(self._hist_chunks) > 1:
            self._hist_chunks = [np.concatenate(self._hist_chunks)]
        return self._hist_chunks[0]

    def bodies(self, start=0):
        """{name: {series: ndarray}} of the body time series (rows from `start` on):
        time, position, angle, velocity, angular_velocity, acceleration (Newton-Euler,
        gravity included), angular_acceleration, force and torque from the fluid, and
        "sensor_pressure" (T x S, Pa) at the body's sensors (RigidBody.sensors), when it has
        any."""
        h = self.body_history()[start:]
        out = {}
        for b, body in enumerate(self.scene.bodies):
            r = h[:, b]
            out[body.name] = {
                "time": r[:, 0], "position": r[:, 1:3], "angle": r[:, 3],
                "velocity": r[:, 4:6], "angular_velocity": r[:, 6],
                "acceleration": r[:, 7:9], "angular_acceleration": r[:, 9],
                "force": r[:, 10:12], "torque": r[:, 12]}
            if body.sensors:
                out[body.name]["sensor_pressure"] = r[:, HIST_COLS:HIST_COLS + len(body.sensors)]
        return out

    # -------------------------------------------------------------------- full run
    def run(self, out=None, t_end=None, progress=None, on_output=None, frames=None,
            overwrite=False, compression="gzip"):
        """Run to t_end, writing snapshots every scene.output_interval to out/run.h5 (and
        out/snapshots/, out/run.xdmf, out/status.json: docs/output.md).
        frames: PNG frames during the run, a render.FrameRecorder, or an interval [s] (or a
        dict of FrameRecorder arguments) for out/frames/frame_00000.png ... and movie.mp4 (.gif
        without imageio-ffmpeg).
        progress: True, False, None (bar on a terminal or in a notebook) or 'bar'/'lines'
        (progress.py).  overwrite: replace a run.h5 already in out (else SceneError).
        compression: 'gzip' (gzip + shuffle on the snapshot datasets) or 'none'."""
        scene = self.scene
        t_end = scene.t_end if t_end is None else t_end
        if self.restarted is None and self.steps == 0:
            _check_t_end(t_end, self.time)
        progress_mode(progress)  # a bad progress argument: SceneError before any file
        check_compression(compression)
        writer = None
        restart = self.restarted
        append = (restart is not None and out is not None
                  and same_file(os.path.join(out, "run.h5"), restart["path"]))
        if append and not restart["last"]:
            raise SceneError("out", out, f"another folder: appending the continuation of "
                             f"snapshot {restart['index']} to {restart['path']} would drop "
                             f"its later snapshots")
        preflight.check_out_folder(out, overwrite=overwrite, append=append)
        if frames is not None:  # checked before any file is written, after out: a refused
            if not callable(frames):  # out keeps the frames of its run (bind removes them)
                from .render.frames import FrameRecorder
                frames = FrameRecorder.from_option(frames, out)
            if hasattr(frames, "bind"):
                frames.bind(self)
        self.restarted = None
        if out is not None:
            os.makedirs(out, exist_ok=True)
            cfg = scene_config(scene)
            cfg["particles"] = self.info
            path = os.path.join(out, "run.h5")
            if append:  # drop what follows the snapshot (a killed or failed run's tail)
                try:
                    writer = RunWriter(path, cfg, mode="a", compression=compression)
                except OSError as e:
                    raise SceneError("out", out, f"a run.h5 that can be read and replaced "
                                     f"({e})") from None
                writer.truncate(restart["index"] + 1, restart["time"])
                writer.set_attr("config", json.dumps(cfg))
                writer.del_attr("error")
                runs = json.loads(writer.attrs.get("restarts", "[]"))
                runs.append({"snapshot": restart["index"], "time": restart["time"],
                             "step": restart["step"], "compression": compression})
                writer.set_attr("restarts", json.dumps(runs))
            else:
                writer = RunWriter(path, cfg, [b.name for b in scene.bodies],
                                   body_sensors={b.name: b.sensors for b in scene.bodies},
                                   compression=compression)
        progress = progress_reporter(progress, self, t_end)
        flushed = [len(self.body_history())]

        def flush_bodies():
            if writer is not None and scene.bodies:
                for name, ser in self.bodies(start=flushed[0]).items():
                    writer.append_bodies(name, ser)
                flushed[0] = len(self.body_history())

        def output(write=True):
            if writer is not None and write:
                flush_bodies()  # first: a snapshot in the file has its body series before it
                p = self.particles()
                data, attrs = self._state_data()
                writer.write_snapshot(self.time, self.steps, {**p, **data}, attrs)
            if on_output is not None:
                on_output(self)
            if frames is not None:
                frames(self)

        interval = scene.output_interval if scene.output_interval > 0 else t_end
        output(write=not append)
        if restart is None:
            next_out = self.time + interval
        else:  # the schedule of the run continued: t0 + interval + interval + ...
            next_out = self.t0 + interval
            while next_out <= self.time + 1e-12 * max(1.0, abs(self.time)):
                next_out += interval
        t_wall0 = _time.perf_counter()
        status = RunStatus(self, out, writer, t_end, t_wall0) if out is not None else None
        if status is not None:
            status.update(force=True)

        def step_hook(sim):
            if progress is not None:
                progress.update(sim)
            if frames is not None:
                frames(sim)
            if status is not None and status.due():
                status.update(flush_bodies)

        try:
            while self.time < t_end - 1e-12:
                self.advance_to(min(next_out, t_end),
                                on_step=step_hook if progress is not None or frames is not None
                                or status is not None else None)
                output()
                next_out += interval
                if status is not None:
                    status.update(force=True)
            if frames is not None and hasattr(frames, "finish"):
                frames.finish()
            if status is not None:
                status.update(force=True, state="finished")
        except SimulationError as e:
            if writer is not None:
                flush_bodies()
                writer.set_attr("error", str(e))
            if status is not None:
                status.update(force=True, state="failed", error=str(e))
            raise
        except BaseException as e:  # KeyboardInterrupt, a callback's error, ...
            if status is not None:
                status.update(force=True, state="interrupted",
                              error=f"{type(e).__name__}: {e}")
            raise
        finally:
            if progress is not None:
                progress.close(self)
            if writer is not None:
                writer.close()
        return self


def run(scene, out=None, arch="cpu", progress=None, t_end=None, overwrite=False,
        compression="gzip"):
    """Run a scene to its t_end (or `t_end`); write out/run.h5 if `out` is given (a folder
    already holding a run.h5 only with overwrite=True: checked before anything runs)."""
    scene.validate()
    preflight.check_out_folder(out, overwrite=overwrite)
    # Simulation.run's own checks, before the Simulation builds the solver
    if t_end is not None:
        _check_t_end(t_end, float(scene.info.get("t0", 0.0)))
    progress_mode(progress)
    check_compression(compression)
    return Simulation(scene, arch=arch).run(out=out, t_end=t_end, progress=progress,
                                            overwrite=overwrite, compression=compression)


def restart(run_dir, arch="cpu", progress=None, t_end=None, output_interval=None,
            compression="gzip"):
    """Continue the run in run_dir from the last snapshot of its run.h5 to its t_end (or
    `t_end`), appending to that file."""
    progress_mode(progress)  # before from_snapshot builds the solver
    check_compression(compression)
    sim = Simulation.from_snapshot(run_dir, arch=arch, t_end=t_end,
                                   output_interval=output_interval)
    return sim.run(out=os.path.dirname(sim.restarted["path"]), progress=progress,
                   compression=compression)


def _check_t_end(t_end, start):
    """SceneError unless t_end is a finite time after a fresh run's start."""
    try:
        ok = t_end > start and math.isfinite(t_end)
    except TypeError:
        ok = False
    if not ok:
        raise SceneError("t_end", t_end, f"a time after the run's start t0 = {start:.6g} s")
