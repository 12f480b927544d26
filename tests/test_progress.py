"""Progress of a run (taichi_sph/progress.py; issue 16 item 2): on a terminal a bar (tqdm)
with simulated time, step, dt, particle-steps/s and ETA; when stderr is not a terminal
(a log file, a pipe) plain lines every --progress-every seconds; in a notebook, progress=True
gives the bar; --quiet: nothing.  The ETA is measured from the end of the first step, so
the kernels' compilation does not enter it.  The terminal is a pseudo-terminal (pty) given
to the console script as its stderr."""
import io
import os
import pty
import subprocess
import sys
import types

import pytest

from taichi_sph import cli, progress


def _cli():
    exe = os.path.join(os.path.dirname(sys.executable), "taichi-sph")
    return [exe] if os.path.exists(exe) else [sys.executable, "-m", "taichi_sph.cli"]


def _run_on_tty(argv, timeout=300):
    """Run the console script with stderr on a pty; returns (exit code, what it wrote there)."""
    master, slave = pty.openpty()
    try:
        proc = subprocess.Popen(_cli() + argv, stdout=subprocess.DEVNULL, stderr=slave,
                                stdin=subprocess.DEVNULL)
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the child closed its end
                break
            if not data:
                break
            chunks.append(data)
        rc = proc.wait(timeout=timeout)
    finally:
        os.close(master)
    return rc, b"".join(chunks).decode(errors="replace")


RUN = ["run", "dam_break", "--set", "dx=0.1", "--set", "t_end=0.1"]


@pytest.mark.slow
def test_progress_bar_on_a_terminal(tmp_path):
    rc, text = _run_on_tty(RUN + ["--out", str(tmp_path / "a")])
    assert rc == 0, text
    line = [ln for ln in text.replace("\r", "\n").splitlines() if "ETA" in ln]
    assert line, text
    last = line[-1]
    for word in ("t = ", "/0.1000 s", "step ", "dt = ", "particle-steps/s", "ETA ", "%|"):
        assert word in last, (word, last)
    assert "progress:" not in text  # the bar, not the plain lines


@pytest.mark.slow
def test_quiet_on_a_terminal(tmp_path):
    rc, text = _run_on_tty(RUN + ["--out", str(tmp_path / "b"), "--quiet"])
    assert rc == 0, text
    assert "ETA" not in text and "step" not in text, text


def test_plain_lines_when_not_a_terminal(tmp_path, capsys):
    """Not a terminal (pytest captures stderr): whole lines, no carriage return, several
    during the run, each with t, step, speed and ETA, the last one at t_end."""
    assert cli.main(RUN + ["--out", str(tmp_path / "c"), "--progress-every", "0.02"]) == 0
    out = capsys.readouterr()
    assert "\r" not in out.err
    lines = [ln for ln in out.err.splitlines() if ln.startswith("progress: ")]
    assert len(lines) >= 3, out.err
    for ln in lines[1:]:
        for word in ("t = ", "/0.1000 s", "step ", "particle-steps/s", "ETA "):
            assert word in ln, (word, ln)
    assert "/0.1000 s (100 %)" in lines[-1] and "ETA 0 s" in lines[-1]
    steps = [int(ln.split("step ")[1].split()[0]) for ln in lines]
    assert steps == sorted(steps) and steps[-1] > steps[0]
    assert len(set(steps)) == len(steps), steps  # no step reported twice (the last one was)
    assert "wrote" in out.out


def test_quiet_when_not_a_terminal(tmp_path, capsys):
    assert cli.main(RUN + ["--out", str(tmp_path / "d"), "--quiet"]) == 0
    assert "progress" not in capsys.readouterr().err


class _FakeSim:
    def __init__(self):
        self.time, self.steps = 0.0, 0
        self.solver = types.SimpleNamespace(n=1000, dt={None: 1e-3})


def _after_first_step(monkeypatch, mode, first_step_seconds):
    """A Progress of `mode` over a fake 0.1 s run on a patched clock, updated after a first
    step of 1 ms of simulated time that took first_step_seconds (the compilation); returns
    (progress, fake sim, clock ([seconds], settable), the stream it writes to)."""
    clock = [0.0]
    monkeypatch.setattr(progress.time, "perf_counter", lambda: clock[0])
    sim = _FakeSim()
    stream = io.StringIO()
    rep = progress.Progress(sim, 0.1, mode, interval=0.0, stream=stream)
    clock[0] = first_step_seconds
    sim.time, sim.steps = 0.001, 1
    rep.update(sim)
    return rep, sim, clock, stream


def test_eta_excludes_compilation(monkeypatch):
    """The first step takes 100 s (compilation), each later one 0.01 s for 1 ms of simulated
    time: at t = 0.011 s of 0.1 s the ETA is 0.89 s -- counting from the run's start it
    would be 100.1 s / 0.011 * 0.089 = 810 s."""
    rep, sim, clock, stream = _after_first_step(monkeypatch, "lines", 100.0)
    for _ in range(10):
        clock[0] += 0.01
        sim.time += 0.001
        sim.steps += 1
        rep.update(sim)
    speed, eta = rep.numbers(sim)
    assert eta == pytest.approx(0.89, rel=1e-6)
    assert speed == pytest.approx(10 * 1000 / 0.1, rel=1e-6)  # particle-steps/s
    last = stream.getvalue().splitlines()[-1]
    assert "ETA 1 s" in last and "0.10 M particle-steps/s" in last and "step 11" in last


def test_last_step_reported_once(monkeypatch):
    """close() reports the last step unless update() just did: each step once (the 100 %
    line was printed twice when the last update reported it)."""
    rep, sim, clock, stream = _after_first_step(monkeypatch, "lines", 1.0)
    clock[0] += 0.01
    sim.time, sim.steps = 0.1, 2
    rep.update(sim)          # interval 0: reports step 2
    rep.close(sim)           # nothing new to report
    steps = [ln.split("step ")[1].split()[0] for ln in stream.getvalue().splitlines()]
    assert steps == ["1", "2"], stream.getvalue()
    sim.steps = 3
    rep.close(sim)           # a step after the last report: reported
    assert stream.getvalue().splitlines()[-1].split("step ")[1].startswith("3")


def test_notebook_gets_the_bar(monkeypatch):
    """In a Jupyter kernel (IPython's ZMQInteractiveShell) stderr is no terminal, yet
    progress=True and progress=None give the bar (tqdm.auto draws a widget there)."""
    shell = type("ZMQInteractiveShell", (), {})()
    monkeypatch.setitem(sys.modules, "IPython",
                        types.SimpleNamespace(get_ipython=lambda: shell))
    not_a_tty = io.StringIO()
    assert progress.choose_mode(True, not_a_tty) == "bar"
    assert progress.choose_mode(None, not_a_tty) == "bar"
    assert progress.choose_mode(False, not_a_tty) is None
    monkeypatch.setitem(sys.modules, "IPython", types.SimpleNamespace(get_ipython=lambda: None))
    assert progress.choose_mode(True, not_a_tty) == "lines"
    assert progress.choose_mode(None, not_a_tty) is None


def test_bar_text(monkeypatch):
    rep, sim, clock, stream = _after_first_step(monkeypatch, "bar", 5.0)
    clock[0] = 6.0
    sim.time, sim.steps = 0.05, 50
    rep.update(sim)
    rep.close()
    text = stream.getvalue().replace("\r", "\n")
    line = [ln for ln in text.splitlines() if "step 50" in ln][-1]
    assert "t = 0.0500/0.1000 s" in line and " 50%|" in line and "ETA 1 s" in line


def test_bad_progress_argument():
    from taichi_sph import SceneError
    for bad in ("sometimes", -1.0, 0):
        with pytest.raises(SceneError) as e:
            progress.choose_mode(bad)
        assert e.value.parameter == "progress"
