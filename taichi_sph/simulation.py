"""A run: scene -> particles -> solver -> time loop -> HDF5 (+ optional callbacks).

    sim = Simulation(scene)          # validates, seeds, loads (no kernel runs on bad input)
    sim.advance_to(0.5)              # steps until t >= 0.5
    sim.particles()                  # NumPy snapshot in creation order
    run(scene, out="runs/db")        # the whole run, written to runs/db/run.h5

Solvers are cached by their layout (capacity, precision, formulation, ...): a second run with
other runtime parameters (viscosity, CFL, gravity, phase constants, ...) reuses the compiled
kernels.
"""
import math
import os
import sys
import time as _time

import numpy as np

from . import integrator, runtime
from .errors import SceneError, SimulationError
from .output import RunWriter, scene_config
from .seeding import build_particles, wall_layers
from .solver import ERR_ESCAPE, ERR_IN_BODY, ERR_NAN, ERR_SPEED, Solver

_CACHE = {}


def _bucket(n, lo=1024):
    return max(lo, 1 << int(math.ceil(math.log2(max(n, 1)))))


def get_solver(n, n_cells, precision, formulation, variable_h, delta_on, pc, n_bodies):
    key = (_bucket(n), _bucket(n_cells, 256), precision, formulation, bool(variable_h),
           bool(delta_on), bool(pc), 0 if n_bodies == 0 else max(4, n_bodies))
    if key not in _CACHE:
        _CACHE[key] = Solver(key[0], key[1], precision=precision, formulation=formulation,
                             variable_h=variable_h, delta_on=delta_on, predictor_corrector=pc,
                             max_bodies=key[7])
    return _CACHE[key]


class Simulation:
    def __init__(self, scene, arch="cpu"):
        scene.validate()
        self.scene = scene
        self.arrays, self.info = build_particles(scene)
        if self.info["n_fluid"] == 0:
            raise SceneError("blocks", scene.blocks, "at least one fluid particle")
        runtime.init(arch)
        L = wall_layers(scene)
        dx = scene.dx
        hmax = float(self.arrays["h"].max())
        cell = 2.0 * hmax
        pad = (L + 1) * dx
        lo = (-pad, -pad)
        hi = (scene.tank.width + pad, scene.tank.height + pad)
        n_cells = int(math.ceil((hi[0] - lo[0]) / cell)) * int(math.ceil((hi[1] - lo[1]) / cell))
        # a fluid particle deeper than h inside a wall has crossed it
        margin = scene.h
        domain = ((-margin, -margin), (scene.tank.width + margin, scene.tank.height + margin))
        s = get_solver(len(self.arrays["x"]), n_cells, scene.precision, scene.formulation,
                       np.ptp(self.arrays["h"]) > 0, scene.delta > 0,
                       scene.integrator == "predictor_corrector", len(scene.bodies))
        self.solver = s
        bodies = [b.initial_state(scene) for b in scene.bodies]
        self.t0 = float(scene.info.get("t0", 0.0))
        s.load(self.arrays, scene.phases, bodies, lo, hi, cell, domain,
               dict(gravity=tuple(scene.gravity), gravity_ramp=scene.gravity_ramp,
                    alpha=scene.viscosity, delta=scene.delta, cfl=scene.cfl,
                    background_pressure=scene.background_pressure, t0=self.t0))
        self.step_fn = integrator.STEPS[scene.integrator]
        self.steps = 0
        self.time = self.t0
        self.wall_seconds = 0.0
        self.body_series = [dict((k, []) for k in _SERIES_KEYS) for _ in scene.bodies]
        integrator.initialise(s)
        self._check()
        self._record_bodies()

    # -------------------------------------------------------------------- stepping
    def _check(self):
        s = self.solver
        dt = s.dt[None]
        err = s.err.to_numpy()
        if err.any() or not (dt > 0) or not math.isfinite(dt):
            pid = s.err_pid.to_numpy()
            where = self._where
            if err[ERR_NAN]:
                msg = f"NaN in particle {pid[ERR_NAN]}{where(pid[ERR_NAN])}"
                p = pid[ERR_NAN]
            elif err[ERR_ESCAPE]:
                msg = f"particle {pid[ERR_ESCAPE]} left the domain{where(pid[ERR_ESCAPE])}"
                p = pid[ERR_ESCAPE]
            elif err[ERR_IN_BODY]:
                msg = f"fluid particle {pid[ERR_IN_BODY]} entered a body{where(pid[ERR_IN_BODY])}"
                p = pid[ERR_IN_BODY]
            elif err[ERR_SPEED]:
                msg = (f"particle {pid[ERR_SPEED]} moves faster than its phase's sound speed "
                       f"(numerical instability; lower cfl){where(pid[ERR_SPEED])}")
                p = pid[ERR_SPEED]
            else:
                msg, p = f"time step collapsed to dt = {dt}", None
            raise SimulationError(f"{msg} at step {self.steps}, t = {self.time:.6g} s",
                                  step=self.steps, time=self.time, particle=p)
        if dt < 1e-10:
            raise SimulationError(f"time step collapsed to dt = {dt:.3g} s at step "
                                  f"{self.steps}, t = {self.time:.6g} s", self.steps, self.time)

    def _where(self, pid):
        if pid is None or pid < 0:
            return ""
        s = self.solver
        k = int(np.nonzero(s.pid.to_numpy()[:s.n] == pid)[0][0])
        x = s.x[k]
        return f" at x = ({x[0]:.4g}, {x[1]:.4g})"

    def step(self):
        dt = self.solver.dt[None]
        self.step_fn(self.solver)
        self.steps += 1
        self.time += dt
        self._check()
        self._record_bodies()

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
        if not self.body_series:
            return
        for b, st in enumerate(self.solver.bodies_state()):
            ser = self.body_series[b]
            ser["time"].append(self.time)
            for k in _SERIES_KEYS[1:]:
                ser[k].append(st[k])

    def bodies(self):
        """{name: {series: ndarray}} of the body time series so far."""
        return {b.name: {k: np.asarray(v) for k, v in ser.items()}
                for b, ser in zip(self.scene.bodies, self.body_series)}

    # -------------------------------------------------------------------- full run
    def run(self, out=None, t_end=None, progress=None, on_output=None):
        """Run to t_end, writing snapshots every scene.output_interval to out/run.h5."""
        scene = self.scene
        t_end = scene.t_end if t_end is None else t_end
        writer = None
        if out is not None:
            os.makedirs(out, exist_ok=True)
            cfg = scene_config(scene)
            cfg["particles"] = self.info
            writer = RunWriter(os.path.join(out, "run.h5"), cfg,
                               [b.name for b in scene.bodies])
        if progress is None:
            progress = sys.stderr.isatty()
        flushed = [0] * len(self.body_series)

        def output():
            if writer is not None:
                writer.write_snapshot(self.time, self.steps, self.particles())
                for b, body in enumerate(scene.bodies):
                    ser = self.body_series[b]
                    writer.append_bodies(body.name, {k: v[flushed[b]:] for k, v in ser.items()})
                    flushed[b] = len(ser["time"])
            if on_output is not None:
                on_output(self)

        interval = scene.output_interval if scene.output_interval > 0 else t_end
        output()
        next_out = self.time + interval
        t_wall0 = _time.perf_counter()
        last_print = [0.0]

        def report(sim):
            now = _time.perf_counter()
            if now - last_print[0] > 1.0:
                last_print[0] = now
                el = now - t_wall0
                rate = sim.steps * sim.solver.n / max(el, 1e-9)
                frac = (sim.time - self.t0) / max(t_end - self.t0, 1e-12)
                eta = el * (1 - frac) / max(frac, 1e-9)
                sys.stderr.write(f"\r t = {sim.time:.4f}/{t_end:.4f} s  step {sim.steps}  "
                                 f"dt = {sim.solver.dt[None]:.2e}  {rate / 1e6:.2f} M "
                                 f"particle-steps/s  ETA {eta:.0f} s   ")
                sys.stderr.flush()

        try:
            while self.time < t_end - 1e-12:
                self.advance_to(min(next_out, t_end), on_step=report if progress else None)
                output()
                next_out += interval
        except SimulationError as e:
            if writer is not None:
                for b, body in enumerate(scene.bodies):
                    ser = self.body_series[b]
                    writer.append_bodies(body.name, {k: v[flushed[b]:] for k, v in ser.items()})
                writer.set_attr("error", str(e))
            raise
        finally:
            if progress:
                sys.stderr.write("\n")
            if writer is not None:
                writer.close()
        return self


_SERIES_KEYS = ("time", "position", "angle", "velocity", "angular_velocity", "acceleration",
                "angular_acceleration", "force", "torque")


def run(scene, out=None, arch="cpu", progress=None, t_end=None):
    """Run a scene to its t_end (or `t_end`); write out/run.h5 if `out` is given."""
    return Simulation(scene, arch=arch).run(out=out, t_end=t_end, progress=progress)
