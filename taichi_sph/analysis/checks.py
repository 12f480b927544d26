"""Run-time bounds a script or test attaches to a run, on top of the solver's own fault
checks (NaN, a particle more than h outside the tank, a flow faster than sound, bodies).
Bounds stop the run with a SimulationError that says which particle, where and when
(PeakSpeed only records the largest fluid speed):

    bound = PhaseBound(scene, "water", y_max=interface + 2 * scene.h,
                       label="2h above the interface")
    sim.advance_to(0.5, on_step=bound)

A bound reads the particle positions back every `every` steps (a download of x and phase).
"""
import numpy as np

from ..core.errors import SceneError, SimulationError


class PhaseBound:
    """Particles of `phase` must stay within y_min <= y <= y_max (either may be None)."""

    def __init__(self, scene, phase, y_max=None, y_min=None, every=10, label=""):
        names = [p.name for p in scene.phases]
        if phase not in names:
            raise SceneError("phase", phase, f"one of the scene's phases {names}")
        if y_max is None and y_min is None:
            raise SceneError("y_max", y_max, "a bound (y_max and/or y_min)")
        if not (isinstance(every, int) and every >= 1):
            raise SceneError("every", every, "an integer >= 1")
        self.phase, self.k = phase, names.index(phase)
        self.y_max, self.y_min, self.every, self.label = y_max, y_min, every, label

    def __call__(self, sim):
        if sim.steps % self.every:
            return
        self.check(sim)

    def check(self, sim):
        s = sim.solver
        n = s.n
        mine = s.phase.to_numpy()[:n] == self.k
        x = s.x.to_numpy()[:n]
        y = np.where(mine, x[:, 1], np.nan)
        for bound, bad, word in ((self.y_max, lambda v, b: v > b, "above"),
                                 (self.y_min, lambda v, b: v < b, "below")):
            if bound is None:
                continue
            with np.errstate(invalid="ignore"):
                out = np.nonzero(bad(y, bound))[0]
            if len(out):
                k = out[np.argmax(np.abs(y[out] - bound))]
                pid = int(s.pid.to_numpy()[k])
                what = f" ({self.label})" if self.label else ""
                raise SimulationError(
                    f"{self.phase} particle {pid} at x = ({x[k, 0]:.4g}, {x[k, 1]:.4g}) is "
                    f"{word} y = {bound:.4g} m{what} ({len(out)} particles) at step "
                    f"{sim.steps}, t = {sim.time:.6g} s", step=sim.steps, time=sim.time,
                    particle=pid)


class PeakSpeed:
    """Largest fluid speed seen every `every` steps (an observer: it never stops the run;
    `peak` holds the value)."""

    def __init__(self, every=20):
        self.every, self.peak = every, 0.0

    def __call__(self, sim):
        if sim.steps % self.every == 0:
            s = sim.solver
            fl = s.phase.to_numpy()[:s.n] >= 0
            v = s.v.to_numpy()[:s.n][fl]
            self.peak = max(self.peak, float(np.sqrt((v ** 2).sum(1)).max()))


def all_of(*checks):
    """One on_step callback running several."""
    def run(sim):
        for c in checks:
            c(sim)
    return run
