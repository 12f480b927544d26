"""Progress line of `taichi-sph run` (issue 5): on a terminal it shows simulated time, steps,
dt, particle-steps/s and ETA; with --quiet, or when stderr is not a terminal, nothing.
The terminal is a pseudo-terminal (pty) given to the console script as its stderr."""
import os
import pty
import subprocess
import sys

import pytest

from taichi_sph import cli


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
def test_progress_line_on_a_terminal(tmp_path):
    rc, text = _run_on_tty(RUN + ["--out", str(tmp_path / "a")])
    assert rc == 0, text
    line = text.replace("\r", "\n").strip().splitlines()
    line = [ln for ln in line if "ETA" in ln]
    assert line, text
    last = line[-1]
    for word in ("t = ", "/0.1000 s", "step ", "dt = ", "particle-steps/s", "ETA "):
        assert word in last, (word, last)


@pytest.mark.slow
def test_quiet_on_a_terminal(tmp_path):
    rc, text = _run_on_tty(RUN + ["--out", str(tmp_path / "b"), "--quiet"])
    assert rc == 0, text
    assert "ETA" not in text and "step" not in text, text


def test_no_progress_when_not_a_terminal(tmp_path, capsys):
    assert cli.main(RUN + ["--out", str(tmp_path / "c")]) == 0
    out = capsys.readouterr()
    assert "ETA" not in out.err and "\r" not in out.err
    assert "wrote" in out.out
