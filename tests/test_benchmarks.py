"""The benchmark scripts (benchmarks/*.py, outside CI's figures): their bookkeeping and their
handling of bad arguments, without timing anything.

pysph_compare takes each ratio within a round (our run / the PySPH run of the same round)
and leaves out a round whose PySPH run did not run on its threads; bench.py and oger2005.py
refuse a bad argument with one line and exit code 2 before Taichi or a run starts."""
import importlib
import os
import subprocess
import sys

import pytest

BENCH = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "benchmarks")


def _module(name, monkeypatch):
    monkeypatch.syspath_prepend(BENCH)
    return importlib.import_module(name)


def test_pysph_ratio_is_taken_within_each_round(monkeypatch, capsys):
    """Rounds in which both codes speed up and slow down together: the per-round ratios are
    3, 4 and 2 (median 3), while the ratio of the medians would be 8/2 = 4.  A fourth round
    whose PySPH run shows CPU/wall 1.0 on 2 threads (ratio 10) is flagged and left out."""
    pc = _module("pysph_compare", monkeypatch)
    pysph = [(1.0, 2.0), (2.0, 2.0), (4.0, 2.0), (1.0, 1.0)]  # (fluid M/s, CPU/wall)
    ours = [3.0, 8.0, 8.0, 10.0]
    rounds = iter(range(-1, 4))  # -1: the compile round

    firsts = []

    def fake_round(py, dx, steps, warm, threads, work, first=0):
        k = next(rounds)
        firsts.append(first)
        p_rate, p_cpu = pysph[max(k, 0)]
        o_rate = ours[max(k, 0)]

        def run(rate, cpu_per_wall, pairs=None):
            r = {"particles": 1_000_000, "fluid": 1_000_000, "steps": steps,
                 "seconds": steps / rate, "cpu": cpu_per_wall * steps / rate}
            if pairs:
                r["pairs"] = pairs
            return r
        return [run(p_rate, p_cpu)] + [run(o_rate, 1.6, 10) for _ in pc.OURS]
    monkeypatch.setattr(pc, "ensure_pysph", lambda venv: "python")
    monkeypatch.setattr(pc, "run_round", fake_round)
    (row,) = pc.main(["--dx", "0.01", "--repeats", "4", "--threads", "2", "--steps", "10"])
    out = capsys.readouterr().out
    for code in pc.OURS:
        assert row["ratio " + code] == pytest.approx(3.0)  # b722dc0: 8 / 1.5 = 5.33
        assert row["round ratios " + code] == [3.0, 4.0, 2.0, 10.0]
        assert row["ratio range " + code] == pytest.approx((2.0, 4.0))
        assert (f"{code} / PySPH of the same round: 3.00 (median of 3 round ratios, range "
                f"2.00-4.00)") in out, out
    assert row["pysph off its threads"] == [4]
    assert "left out of the ratios" in out and "10.00*" in out, out
    # the table's medians over the three rounds kept: PySPH's fluid rate 2 M/s (1, 2, 4),
    # not the 1.5 of all four rounds (1, 2, 4, 1) the table printed before; every round's
    # seconds listed, the round left out marked
    assert row["pysph"]["fluid_psps"] == pytest.approx(2e6), row["pysph"]
    assert row["medians over kept rounds"] is True
    pysph_line = next(x for x in out.splitlines() if x.split()[1:2] == ["pysph"])
    assert pysph_line.split()[4:6] == ["2.000", "2.000"], pysph_line
    assert "[10, 5, 2.5, 10*]" in pysph_line, pysph_line
    assert "(medians over the 3 of 4 rounds kept for the ratios" in out, out
    assert firsts == [0, 0, 1, 2, 3]  # the compile round, then each round rotated by one
    for code in pc.OURS:  # the issue's target judged on the median ratio, 3.00 >= 3
        assert row["target met " + code] is True
    assert out.count(">= 3x PySPH on 2 threads: met (3.00x)") == len(pc.OURS), out


def test_pysph_rounds_rotate_the_order_of_the_codes(monkeypatch, tmp_path):
    """run_round(first=k) runs PySPH, predictor_corrector and symplectic starting with the
    k-th (mod 3) and returns them in that canonical order."""
    pc = _module("pysph_compare", monkeypatch)
    ran = []

    def fake_run(argv, env):
        ran.append("pysph" if argv[0] == "py" else argv[-2])
        return ran[-1]
    monkeypatch.setattr(pc, "_run", fake_run)
    for first, order in ((0, ["pysph", "predictor_corrector", "symplectic"]),
                         (1, ["predictor_corrector", "symplectic", "pysph"]),
                         (5, ["symplectic", "pysph", "predictor_corrector"])):
        ran.clear()
        out = pc.run_round("py", 0.01, 10, 1, 2, str(tmp_path), first=first)
        assert ran == order and out == ["pysph", "predictor_corrector", "symplectic"]


def _bad_paths(tmp):
    """A file, a folder of other things, a missing folder and a stand-in PySPH venv (its
    python passes ensure_pysph's check and runs nothing: a run gets no RESULT and fails)."""
    (tmp / "file").write_text("x")
    (tmp / "folder").mkdir()
    (tmp / "folder" / "notes.txt").write_text("x")
    venv = tmp / "venv"
    (venv / "bin").mkdir(parents=True)
    (venv / "pyvenv.cfg").write_text("home = /usr/bin\n")
    py = venv / "bin" / "python"
    py.write_text("#!/bin/sh\nexit 0\n")
    py.chmod(0o755)
    return {"file": str(tmp / "file"), "folder": str(tmp / "folder"),
            "missing": str(tmp / "missing"), "venv": str(venv), "out": str(tmp / "out")}


def _script(name, *args, cwd=None):
    # as a user runs them: without ENABLE_TAICHI_HEADER_PRINT=0, so that a script that
    # imports taichi before taichi_sph (which sets it) prints Taichi's banner, and fails
    env = {k: v for k, v in os.environ.items() if k != "ENABLE_TAICHI_HEADER_PRINT"}
    return subprocess.run([sys.executable, os.path.join(BENCH, name), *args],
                          capture_output=True, text=True, env=env, timeout=120, cwd=cwd)


@pytest.mark.parametrize("script, args, option", [
    ("oger2005.py", ["--resolution", "paper,bogus"], "--resolution"),  # paper never starts
    ("oger2005.py", ["--cfl", "-1"], "--cfl"),
    ("oger2005.py", ["--t-end", "0.1"], "--t-end"),            # before the release (0.34 s)
    ("oger2005.py", ["--t-end", "inf"], "--t-end = inf is not allowed: a finite time after "
                                        "the release"),         # was 't_end > 0'
    ("oger2005.py", ["--t-end", "nan"], "--t-end = nan is not allowed: a finite time after "
                                        "the release"),
    ("oger2005.py", ["--threads", "0"], "--threads"),
    ("oger2005.py", ["--threads", "-2"], "--threads"),
    ("oger2005.py", ["--arch", "metal"], "--arch"),
    ("oger2005.py", ["--threads", "two"], "--threads"),         # argparse's own, one line
    ("bench.py", ["--threads", "0"], "--threads"),
    ("bench.py", ["--sizes", "10000", "0"], "--sizes"),
    ("bench.py", ["--sizes", "10000", "10000000000"], "--sizes"),  # beyond the memory (8 TB)
    ("bench.py", ["--steps", "0"], "--steps"),
    ("bench.py", ["--repeats", "-1"], "--repeats"),
    ("bench.py", ["--precisions", "f16"], "--precisions"),
    ("bench.py", ["--scene", "oger2005"], "--integrators = 'predictor_corrector'"),  # its cfl
    ("pysph_compare.py", ["--dx", "0"], "--dx"),
    ("pysph_compare.py", ["--dx", "0.02", "-0.01"], "--dx"),
    ("pysph_compare.py", ["--dx", "inf"], "--dx"),
    ("pysph_compare.py", ["--dx", "5"], "--dx"),                # wider than the column
    ("pysph_compare.py", ["--dx", "1e-9"], "--dx"),   # beyond the memory (was: PySPH ran)
    ("pysph_compare.py", ["--steps", "0"], "--steps"),
    ("pysph_compare.py", ["--repeats", "0"], "--repeats"),
    ("pysph_compare.py", ["--warm", "-1"], "--warm"),
    ("pysph_compare.py", ["--threads", "0"], "--threads"),
    ("pysph_compare.py", ["--dx", "x"], "--dx"),                # argparse's own, one line
    ("pysph_compare.py", ["--pysph-venv", "{file}"], "--pysph-venv"),
    ("pysph_compare.py", ["--pysph-venv", "{folder}"], "--pysph-venv"),
    ("pysph_compare.py", ["--json", "{missing}/out.json"], "--json"),
    ("where_time_goes.py", ["--dx", "0"], "--dx"),
    ("where_time_goes.py", ["--dx", "5"], "--dx"),               # wider than the column
    ("where_time_goes.py", ["--threads", "0"], "--threads"),
    ("where_time_goes.py", ["--steps", "0"], "--steps"),
    ("where_time_goes.py", ["--warm", "-1"], "--warm"),
    ("where_time_goes.py", ["--steps", "x"], "--steps"),          # argparse's own, one line
    ("loop_dispatch.py", ["--threads", "0"], "--threads"),
    ("loop_dispatch.py", ["--n", "0"], "--n"),
    ("loop_dispatch.py", ["--repeats", "-3"], "--repeats"),
    ("segment.py", ["{missing}"], "RUN_DIR"),
    ("segment.py", ["{folder}"], "RUN_DIR"),                      # no run.h5 there
    ("segment.py", ["{folder}", "--span", "0"], "--span"),
    ("segment.py", ["{folder}", "--span", "nan"], "--span"),
    ("segment.py", ["{folder}", "--cfl", "0"], "--cfl"),
    ("segment.py", ["{folder}", "--neighbour-skin", "-1"], "--neighbour-skin"),
    ("segment.py", ["{folder}", "--threads", "0"], "--threads"),
    ("output_size.py", ["--scene", "bogus"], "--scene"),
    ("output_size.py", ["--dx", "0"], "--dx"),
    ("output_size.py", ["--dx", "5"], "--dx"),
    ("output_size.py", ["--span", "0"], "--span"),
    ("output_size.py", ["--interval", "-1"], "--interval"),
    ("output_size.py", ["--write-particles", "0"], "--write-particles"),
    ("output_size.py", ["--body-rows", "0"], "--body-rows"),
    ("output_size.py", ["--out", "{file}"], "--out"),
    ("check_xdmf_vtk.py", [], "DIR"),                              # argparse's own, one line
    ("check_xdmf_vtk.py", ["{missing}"], "DIR"),
    ("check_xdmf_vtk.py", ["{folder}"], "DIR"),                     # no run.xdmf there
    ("frame_figures.py", ["--dx", "0"], "--dx"),                  # not the coarse preset
    ("frame_figures.py", ["--dx", "5"], "--dx"),
    ("frame_figures.py", ["--t-end", "0.1"], "--t-end"),          # before the start
    ("frame_figures.py", ["--t-end", "inf"], "--t-end"),
    ("frame_figures.py", ["--threads", "0"], "--threads"),
    ("frame_figures.py", ["--out", "{file}"], "--out"),
])
def test_benchmark_bad_argument_is_one_line_exit_2(script, args, option, tmp_path):
    """Refused before Taichi starts or any case runs: exit code 2, one line on stderr naming
    the option, nothing on stdout (the header comes after the checks).  At b722dc0 (each
    run under a 20 s limit): oger2005.py with 'paper,bogus' was still running `paper`, with
    --threads 0 ran (on all cores), with --cfl -1, --t-end 0.1 and --arch metal ended in a
    SceneError traceback (exit 1), with --threads -2 in Taichi's 'ValueError:
    vector::_M_default_append'; bench.py with --threads 0, --sizes ... 0 and --steps 0 ran,
    --repeats -1 ended in an IndexError, --precisions f16 in a traceback; argparse's own
    errors took 4 lines (usage).  pysph_compare.py before its check_args (with a stand-in
    PySPH venv, as here) took every bad value but --dx x, ran its compile round and ended
    in a traceback (exit 1); --pysph-venv FILE in venv's CalledProcessError, and a folder
    of other things would have had a venv and PySPH installed into it."""
    paths = _bad_paths(tmp_path)
    args = [a.format(**paths) for a in args]
    if script == "pysph_compare.py" and "--pysph-venv" not in args:
        args += ["--pysph-venv", paths["venv"]]  # never installs PySPH, should a check fail
    if script in ("output_size.py", "frame_figures.py") and "--out" not in args:
        args += ["--out", paths["out"]]
    p = _script(script, *args, cwd=tmp_path)
    err = p.stderr.strip().splitlines()
    assert p.returncode == 2 and len(err) == 1 and option in err[0], (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr and p.stdout == "", p.stdout
    assert not os.path.exists(paths["out"]) and not os.path.exists(paths["missing"])
    assert sorted(os.listdir(tmp_path)) == ["file", "folder", "venv"]  # nothing written


def test_bench_row_is_the_median_and_the_range_fastest_first(monkeypatch, capsys):
    """Four repeats of 1, 4, 2 and 3 s (10 steps of 1000 particles): the row's wall time is
    their median 2.5 s (250000 ns per particle-step) and the range 100000.0-400000.0 ns,
    fastest first.  At b722dc0 the row was the slower middle run (3 s, 300000 ns) and the
    range printed slowest first (400000.0-100000.0)."""
    bench = _module("bench", monkeypatch)
    walls = iter([1.0, 4.0, 2.0, 3.0])

    def fake_case(scene, n, prec, integ, steps, arch, warm=5, skin=None):
        w = next(walls)
        return {"scene": scene, "precision": prec, "integrator": integ, "particles": 1000,
                "fluid": 800, "steps": steps, "wall_s": w, "psps": 1000 * steps / w,
                "nips": 20000 * steps / w, "pairs": 20000, "builds": 1, "skin": 0.1,
                "neighbours": 20.0, "candidates_per_neighbour": 2.5}
    monkeypatch.setattr(bench, "run_case", fake_case)
    monkeypatch.setattr(bench, "init", lambda arch, threads: None)
    bench.main(["--sizes", "10000", "--steps", "10", "--precisions", "f32", "--integrators",
                "symplectic", "--repeats", "4"])
    row = capsys.readouterr().out.splitlines()[-1].split()
    assert row[5] == "2.50" and row[11] == "250000.0", row      # wall s, ns/p-step
    assert row[12:14] == ["(100000.0-400000.0", "ns"], row


def test_benchmarks_judge_issue_17s_targets(monkeypatch):
    """Each script prints the verdict on its target from its own figures: a ratio just
    under 3 is not met; `paper` with air to 0.40 s in 19.9 min is met, in 20.1 min not,
    and a run that stopped is not judged; one size off the mean by more than 20 % fails
    the scaling target, and sizes short of 10k..1M are said to be so."""
    pc = _module("pysph_compare", monkeypatch)
    assert "NOT met (2.99x)" in pc.target_verdict(2.99, 2)
    assert ": met (3.01x) (this run on 1 threads" in pc.target_verdict(3.01, 1)
    og = _module("oger2005", monkeypatch)
    r = dict(resolution="paper", air=True, wall=19.9 * 60, stopped=None)
    assert ": met (19.9 min)" in og.target_line(r, "cpu", 2, 0.40)
    assert ": NOT met (20.1 min)" in og.target_line(dict(r, wall=20.1 * 60), "cpu", 2, 0.40)
    assert "not judged" in og.target_line(dict(r, stopped="NaN at t = 0.36 s"), "cpu", 2, 0.4)
    assert og.target_line(dict(r, air=False), "cpu", 2, 0.40) is None
    assert "<= 2 min on an H100: NOT met" in og.target_line(r, "cuda", 2, 0.40)
    assert "(this run: 1 threads, --cfl 0.5; the target" in og.target_line(
        r, "cpu", 1, 0.40, ["--cfl 0.5"])
    bench = _module("bench", monkeypatch)
    sizes = [10000, 50000, 1000000]
    assert bench.scaling_verdict([100.0, 110.0, 120.0], sizes).endswith(": met")
    assert "NOT met" in bench.scaling_verdict([100.0, 100.0, 150.0], sizes)  # +29 % of mean
    assert "do not span" in bench.scaling_verdict([100.0, 100.0], [10000, 230000])
