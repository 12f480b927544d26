"""Progress of a run: a bar on a terminal or in a notebook, plain lines in a log file.

    sim.run(out="runs/a", progress=True)      # bar (terminal, notebook) or lines (log file)
    sim.run(out="runs/a", progress="lines")   # plain lines every 10 s of wall time
    sim.run(out="runs/a", progress=False)     # nothing
    sim.run(out="runs/a", progress=2.0)       # plain lines every 2 s of wall time
    progress=None (the default): a bar on a terminal or in a notebook, nothing otherwise

Each report gives the simulated time t / t_end, the step, dt, the speed in particle-steps
per second and the ETA.  Speed and ETA are measured from the end of the run's first step:
that step compiles the kernels (seconds to minutes), which would otherwise enter the first
estimates (an ETA of 5,652 s where the run took 12 s).  ETA = (t_end - t) / (simulated
seconds per wall second since then).  The bar is drawn by tqdm (tqdm.auto: a widget in a
Jupyter notebook, text on a terminal), a well-kept library that already handles terminals,
notebooks and redraws; lines mode writes whole lines (no carriage returns) that a log file
or a pipe keeps.
"""
import io
import os
import sys
import time

MODES = ("bar", "lines")
LINE_INTERVAL = 10.0  # seconds of wall time between two lines (progress="lines")
BAR_INTERVAL = 0.25   # seconds of wall time between two redraws of the bar


def in_notebook():
    """True inside a Jupyter kernel (IPython's ZMQ shell)."""
    shell = sys.modules.get("IPython")
    try:
        return shell is not None and \
            type(shell.get_ipython()).__name__ == "ZMQInteractiveShell"
    except Exception:  # an IPython without a running shell
        return False


def choose_mode(progress, stream=None):
    """'bar', 'lines' or None (no progress) for a run's `progress` argument: True (bar on a
    terminal or in a notebook, lines otherwise), None (bar on a terminal or in a notebook,
    nothing otherwise), False, or a mode named outright."""
    from .core.errors import SceneError
    stream = sys.stderr if stream is None else stream
    interactive = _isatty(stream) or in_notebook()
    if progress is None:
        return "bar" if interactive else None
    if progress is False:
        return None
    if progress is True:
        return "bar" if interactive else "lines"
    if progress in MODES:
        return progress
    if _seconds(progress):
        return "lines"
    raise SceneError("progress", progress, f"True, False, None, one of {MODES}, or seconds "
                     f"> 0 between plain lines")


def _seconds(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0 \
        and v != float("inf")


def _isatty(stream):
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def _columns(stream):
    try:
        size = os.get_terminal_size(stream.fileno())
        return size.columns if size.lines > 0 else 0
    except (AttributeError, OSError, ValueError, io.UnsupportedOperation):
        return 0


def _duration(s):
    """12 s, 3 min 05 s, 2 h 03 min."""
    s = max(0.0, float(s))
    if s < 60:
        return f"{s:.0f} s"
    if s < 3600:
        return f"{int(s // 60)} min {int(s % 60):02d} s"
    return f"{int(s // 3600)} h {int(s % 3600 // 60):02d} min"


class Progress:
    """Reports one run: `update(sim)` after every step, `close()` at the end.  mode 'bar'
    (tqdm) or 'lines'; interval: wall seconds between lines."""

    def __init__(self, sim, t_end, mode, interval=None, stream=None):
        self.mode, self.t_end = mode, float(t_end)
        self.stream = sys.stderr if stream is None else stream
        self.interval = (LINE_INTERVAL if mode == "lines" else BAR_INTERVAL) \
            if interval is None else float(interval)
        self.t_start, self.steps_start = sim.time, sim.steps
        self.warm = None  # (wall, sim time, steps) at the end of the first step
        self.last = -float("inf")
        self.reported = None  # sim.steps at the last report
        self.bar = None
        if mode == "bar":
            from tqdm.auto import tqdm
            cols = _columns(self.stream)  # 0 on a pty of unknown size: tqdm draws nothing
            self.bar = tqdm(total=1000, file=self.stream, leave=True,
                            dynamic_ncols=cols > 0, ncols=None if cols > 0 else 120,
                            nrows=None if cols > 0 else 20,
                            bar_format="{desc}  {percentage:3.0f}%|{bar}|",
                            mininterval=0.0, miniters=1)
            self.bar.set_description_str(f"{self._time_text(sim.time)}  compiling kernels "
                                         f"(first step)")

    def _time_text(self, t):
        return f"t = {t:.4f}/{self.t_end:.4f} s"

    def numbers(self, sim, now=None):
        """(speed [particle-steps/s] or None, ETA [s] or None), from the end of the first
        step on."""
        now = time.perf_counter() if now is None else now
        if self.warm is None:
            return None, None
        w0, t0, n0 = self.warm
        el = now - w0
        if el <= 0 or sim.steps <= n0:
            return None, None
        speed = (sim.steps - n0) * sim.solver.n / el
        rate = (sim.time - t0) / el  # simulated seconds per wall second
        eta = (self.t_end - sim.time) / rate if rate > 0 else None
        return speed, eta

    def text(self, sim, now=None):
        """'step 120  dt = 1.2e-04 s  1.23 M particle-steps/s  ETA 12 s'."""
        speed, eta = self.numbers(sim, now)
        sp = "-- M particle-steps/s" if speed is None else \
            f"{speed / 1e6:.2f} M particle-steps/s"
        et = "ETA after the first steps" if eta is None else f"ETA {_duration(eta)}"
        return f"step {sim.steps}  dt = {sim.solver.dt[None]:.2e} s  {sp}  {et}"

    def update(self, sim):
        now = time.perf_counter()
        if self.warm is None:  # end of the first step: compilation is behind us
            self.warm = (now, sim.time, sim.steps)
        if now - self.last < self.interval:
            return
        self.last = now
        self._report(sim, now)

    def _report(self, sim, now):
        self.reported = sim.steps
        if self.bar is not None:
            span = max(self.t_end - self.t_start, 1e-300)
            frac = min(1.0, max(0.0, (sim.time - self.t_start) / span))
            self.bar.n = int(round(1000 * frac))
            self.bar.set_description_str(f"{self._time_text(sim.time)}  "
                                         f"{self.text(sim, now)}")  # refreshes
        else:
            span = max(self.t_end - self.t_start, 1e-300)
            pct = 100.0 * min(1.0, (sim.time - self.t_start) / span)
            self.stream.write(f"progress: {self._time_text(sim.time)} ({pct:.0f} %)  "
                              f"{self.text(sim, now)}\n")
            self.stream.flush()

    def close(self, sim=None):
        """The last report (unless the last step was just reported: once, not twice)."""
        if sim is not None and self.warm is not None and sim.steps != self.reported:
            self._report(sim, time.perf_counter())
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def reporter(progress, sim, t_end, interval=None):
    """A Progress for Simulation.run's `progress` argument, or None (no progress)."""
    mode = choose_mode(progress)
    if _seconds(progress) and interval is None:
        interval = float(progress)
    return None if mode is None else Progress(sim, t_end, mode, interval)
