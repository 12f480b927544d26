"""Command line (taichi_sph/cli.py, console script `taichi-sph`).

`taichi-sph scenes` lists every scene with its parameters, defaults and units;
`taichi-sph run SCENE --set key=value --out DIR` writes DIR/run.h5 with exit code 0; bad input
(unknown scene or key, wrong type, out of range) exits with code 2, names the key and writes
nothing (DIR is not created).  Most cases call cli.main in this process (shared Taichi); the
console script itself runs twice in a subprocess.
"""
import inspect
import json
import os
import re
import subprocess
import sys

import h5py
import pytest

from taichi_sph import cli
from taichi_sph.scenes.library import SCENES, UNITS


def _cli():
    exe = os.path.join(os.path.dirname(sys.executable), "taichi-sph")
    return [exe] if os.path.exists(exe) else [sys.executable, "-m", "taichi_sph.cli"]


def _sections(text):
    out, cur = {}, None
    for line in text.splitlines():
        if line and not line.startswith(" "):
            cur = line.split(":", 1)[0]
            out[cur] = []
        elif line.strip() and cur is not None:
            out[cur].append(line)
    return out


def test_scenes_lists_parameters_defaults_units(capsys):
    assert cli.main(["scenes"]) == 0
    sections = _sections(capsys.readouterr().out)
    assert set(SCENES) <= set(sections)
    for name, builder in SCENES.items():
        lines = {ln.split()[0]: ln for ln in sections[name]}
        for p, par in inspect.signature(builder).parameters.items():
            assert p in lines, (name, p)
            ln = lines[p]
            unit = UNITS.get(p)
            if unit:
                assert f"[{unit}]" in ln, (name, ln)
            else:
                assert "[" in ln and "]" in ln, (name, ln)
            default = par.default
            if isinstance(default, bool) or default != 0:
                assert str(default) in ln, (name, ln)
            else:  # 0 means "the scene's default": shown as auto (value) or as 0
                assert "auto" in ln or str(default) in ln, (name, ln)
        for p in ("dx", "cfl", "viscosity", "integrator", "formulation", "precision", "t_end"):
            assert p in lines, (name, p)
    db = {ln.split()[0]: ln for ln in sections["dam_break"]}
    assert "[m]" in db["dx"] and "[s]" in db["t_end"] and "[m/s^2]" in db["gravity"]
    assert "[m/s]" in db["sound_speed"]


def test_run_writes_run_h5(tmp_path):
    """The console script, in a subprocess: exit code 0 and DIR/run.h5 with the settings."""
    out = tmp_path / "out"
    r = subprocess.run(_cli() + ["run", "dam_break", "--set", "dx=0.1", "--set", "t_end=0.05",
                                 "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    with h5py.File(out / "run.h5", "r") as f:
        cfg = json.loads(f.attrs["config"])
        assert cfg["dx"] == 0.1 and cfg["t_end"] == 0.05
        times = [g.attrs["time"] for g in f["particles"].values()]
        assert len(times) >= 2 and max(times) >= 0.05 - 1e-12
    assert "run.h5" in r.stdout


def test_set_values_of_each_type_reach_the_scene(tmp_path, capsys):
    out = tmp_path / "out"
    rc = cli.main(["run", "hydrostatic_tank", "--set", "dx=0.1", "--set", "t_end=0.01",
                   "--set", "integrator=predictor_corrector", "--set", "gravity=(0.0, -5.0)",
                   "--set", "hydrostatic_init=true", "--set", "water.c0=60",
                   "--set", "output_interval=0.005", "--out", str(out), "--quiet"])
    assert rc == 0, capsys.readouterr().err
    with h5py.File(out / "run.h5", "r") as f:
        cfg = json.loads(f.attrs["config"])
    assert cfg["integrator"] == "predictor_corrector"
    assert cfg["gravity"] == [0.0, -5.0]
    assert cfg["hydrostatic_init"] is True
    assert cfg["phases"][0]["c0"] == 60.0
    assert cfg["output_interval"] == 0.005


BAD = [
    (["run", "no_such_scene", "--set", "dx=0.1"], "no_such_scene"),          # unknown scene
    (["run", "dam_break", "--set", "no_such_key=1"], "no_such_key"),         # unknown key
    (["run", "dam_break", "--set", "water.viscosity=1"], "water.viscosity"), # unknown key
    (["run", "dam_break", "--set", "dx=abc"], "dx"),                         # wrong type
    (["run", "dam_break", "--set", "gravity=1"], "gravity"),                 # wrong type
    (["run", "dam_break", "--set", "hydrostatic_init=maybe"], "hydrostatic_init"),
    (["run", "dam_break", "--set", "cfl=2"], "cfl"),                         # out of range
    (["run", "dam_break", "--set", "dx=-0.1"], "dx"),
    (["run", "dam_break", "--set", "h_factor=5"], "h_factor"),
    (["run", "dam_break", "--set", "viscosity=-1"], "viscosity"),
    (["run", "dam_break", "--set", "integrator=euler"], "integrator"),
    (["run", "dam_break", "--set", "sound_speed=-5"], "sound_speed"),
    (["run", "dam_break", "--set", "column_width=-1"], "column_width"),
    (["run", "hydrostatic_tank", "--set", "depth=-1"], "depth"),
    (["run", "dam_break", "--set", "dx"], "dx"),                             # not key=value
]


@pytest.mark.parametrize("argv,key", BAD, ids=[k for _, k in BAD])
def test_bad_input_exit_2_names_key_writes_nothing(tmp_path, capsys, argv, key):
    out = tmp_path / "never"
    assert cli.main(argv + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert key in err, err
    assert "Traceback" not in err
    assert not out.exists()


def test_unknown_scene_is_named_before_a_missing_out(tmp_path, capsys, monkeypatch):
    """`taichi-sph run nosuch` (no --out): the unknown scene is the error reported (one
    line, exit code 2), not the missing --out."""
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "nosuch"]) == 2
    err = capsys.readouterr().err
    assert "error: scene = 'nosuch'" in err and "dam_break" in err, err
    assert "--out" not in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert os.listdir(tmp_path) == []


def test_console_script_exit_code_2(tmp_path):
    out = tmp_path / "never"
    r = subprocess.run(_cli() + ["run", "dam_break", "--set", "cfl=3", "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "cfl" in r.stderr and "Traceback" not in r.stderr
    assert not out.exists()


# ------------------------------------------------------------------ issue 16 item 1
NO_TRACE = [
    (["run", "dam_break", "--set", "dx=1e-5"], "dx", "particles"),
    # far too fine: named by the memory it needs, before any scan at that spacing (the
    # zones' grading check sampled their edges at dx: 60 GiB at 1e-10; at 1e-300 dx^2
    # underflowed to a ZeroDivisionError)
    (["run", "oger2005", "--set", "dx=1e-10"], "dx", "memory holds"),
    (["run", "dam_break", "--set", "dx=1e-300"], "dx", "memory holds"),
    # values so large that the arithmetic fails (ValueError / OverflowError tracebacks
    # before): the count of a 1e300 m column, a builder's overflow named by its argument
    (["run", "dam_break", "--set", "column_width=1e300"], "dx", "memory holds"),
    (["run", "wedge_drop", "--set", "entry_velocity=1e300"], "entry_velocity",
     "floating point"),
    # the scene is validated before its memory is estimated (run on an unvalidated scene,
    # the estimate gave for h_factor nan / inf an OverflowError or ValueError traceback,
    # for h_factor=0 the tank's grid, for 1e30 dx; for dam_break dx=1e300 a ValueError)
    (["run", "oger2005", "--set", "h_factor=nan"], "h_factor", "1 <= h_factor <= 2"),
    (["run", "dam_break", "--set", "h_factor=inf"], "h_factor", "1 <= h_factor <= 2"),
    (["run", "dam_break", "--set", "h_factor=0"], "h_factor", "1 <= h_factor <= 2"),
    (["run", "zhao1996", "--set", "h_factor=1e30"], "h_factor", "1 <= h_factor <= 2"),
    (["run", "dam_break", "--set", "dx=1e300"], "blocks[0]", "particle spacing"),
    (["run", "zhao1996", "--set", "t_end=0.05"], "t_end", "start time"),
    # oger2005's t_end has no "0: auto" (its default is 0.40 s, its table says t_end > 0);
    # it passed 0 on to wedge_drop, which made it contact + 40 ms without a word
    (["run", "oger2005", "--set", "t_end=0"], "t_end", "t_end > 0"),
    (["run", "dam_break", "--set", "inclusion_fraction=1"], "inclusion_fraction", "parameter"),
    (["run", "dam_break", "--set", "oil.rho0=800"], "oil.rho0", "water.rho0"),
    (["run", "dam_break", "--set", "water.c0=-1"], "water.c0", "c0 > 0"),
]


@pytest.mark.parametrize("argv,key,word", NO_TRACE, ids=[k for _, k, _ in NO_TRACE])
def test_more_bad_input_exit_2(tmp_path, capsys, argv, key, word):
    out = tmp_path / "never"
    assert cli.main(argv + ["--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"error: {key} = " in err and word in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_unwritable_out_exit_2_before_taichi(tmp_path):
    """--out /proc/nope and an --out under a regular file: exit 2, one line, before Taichi
    starts (no '[Taichi] Starting' on stdout), nothing written."""
    f = tmp_path / "a_file"
    f.write_text("x")
    for out in ("/proc/nope", str(f / "run")):
        r = subprocess.run(_cli() + ["run", "dam_break", "--set", "dx=0.1", "--out", out],
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 2, (out, r.stderr)
        assert "--out" in r.stderr and "Traceback" not in r.stderr
        assert "Starting" not in r.stdout
    assert not os.path.exists("/proc/nope")
    assert sorted(os.listdir(tmp_path)) == ["a_file"]


def test_a_folder_holding_a_run_needs_overwrite(tmp_path, capsys):
    out = tmp_path / "run"
    base = ["run", "hydrostatic_tank", "--set", "dx=0.1", "--out", str(out), "--quiet"]
    assert cli.main(base + ["--set", "t_end=0.01"]) == 0
    stamp = os.stat(out / "run.h5").st_mtime_ns
    assert cli.main(base + ["--set", "t_end=0.02"]) == 2
    err = capsys.readouterr().err
    assert "--overwrite" in err and "run.h5" in err and "Traceback" not in err
    assert os.stat(out / "run.h5").st_mtime_ns == stamp  # untouched
    assert cli.main(base + ["--set", "t_end=0.02", "--overwrite"]) == 0
    with h5py.File(out / "run.h5", "r") as f:
        assert json.loads(f.attrs["config"])["t_end"] == 0.02
        assert max(g.attrs["time"] for g in f["particles"].values()) >= 0.02 - 1e-12


@pytest.mark.parametrize("cmd", ["scenes", "status"])
def test_a_listing_whose_reader_closes_the_pipe_ends_quietly(tmp_path, cmd):
    """`taichi-sph scenes | head`, `taichi-sph status DIR | head`: the reader is done, so
    exit 0 and nothing on stderr (status printed a BrokenPipeError traceback)."""
    argv = ["scenes"]
    if cmd == "status":
        (tmp_path / "status.json").write_text(json.dumps({"state": "finished", "time": 1.0}))
        argv = ["status", str(tmp_path)]
    p = subprocess.Popen(_cli() + argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()  # before it writes anything
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 0 and err == "", err


def test_scenes_name_describes_every_key(capsys):
    """`taichi-sph scenes NAME`: every key --set accepts, with unit, allowed values and
    meaning; every key it lists is accepted by --set (so none is documented and refused)."""
    from taichi_sph.scenes.library import parameter_table
    assert cli.main(["scenes", "oger2005"]) == 0
    text = capsys.readouterr().out
    rows = parameter_table("oger2005")
    for r in rows:
        assert f"    {r['key']} " in text, r["key"]
        assert f"allowed: {r['allowed']}" in text
    for r in rows:
        cli.parse_settings("oger2005", [f"{r['key']}={_text(r['type_default'])}"])
    assert cli.main(["scenes", "nope"]) == 2
    capsys.readouterr()
    # --markdown prints every scene: with a name (ignored before) it is refused
    assert cli.main(["scenes", "dam_break", "--markdown"]) == 2
    assert "--markdown = 'dam_break' is not allowed" in capsys.readouterr().err


def _text(v):
    return ",".join(map(str, v)) if isinstance(v, tuple) else str(v)


def test_docs_scenes_md_is_current_and_every_key_in_it_is_accepted(capsys):
    """docs/scenes.md is `taichi-sph scenes --markdown` (regenerate it when a spec
    changes); each key in its tables is accepted by `--set` for every scene (booleans as
    true and as false)."""
    from taichi_sph.scenes.library import parameter_table
    from taichi_sph.scenes.model import COMMON
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(here, "docs", "scenes.md"), encoding="utf-8") as f:
        doc = f.read()
    assert cli.main(["scenes", "--markdown"]) == 0
    assert capsys.readouterr().out == doc, "docs/scenes.md is stale: regenerate it"
    keys = [ln.split("`")[1] for ln in doc.splitlines() if ln.startswith("| `")]
    assert set(COMMON) <= set(keys) and "inclusion_fraction" not in keys
    for name in SCENES:
        rows = parameter_table(name)
        table = {r["key"] for r in rows}
        for k in COMMON:
            assert k in table, (name, k)
        for r in rows:  # each key of the scene's table, as --set spells it, is accepted
            d = r["type_default"]
            texts = ["true", "false"] if isinstance(d, bool) else [_text(d)]
            for text in texts:
                assert cli.parse_settings(name, [f"{r['key']}={text}"]), (name, r["key"])


def test_docs_cli_md_solver_fields_are_the_settable_ones():
    """The solver fields docs/cli.md lists by hand for `--set` are exactly model.COMMON
    (what `--set` accepts besides scene parameters and phase constants): a key documented
    there and refused, or accepted and not documented, fails here."""
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(here, "docs", "cli.md"), encoding="utf-8") as f:
        doc = f.read()
    m = re.search(r"^- a \*\*solver field\*\*:(.*?)^- a \*\*", doc, re.S | re.M)
    assert m, "docs/cli.md: the '- a **solver field**:' item of `--set` is missing"
    item = " ".join(m.group(1).split())
    item = re.sub(r"\([^()]*\)", "", item)         # allowed values, ranges: not keys
    keys = re.findall(r"`([^`]+)`", item)
    from taichi_sph.scenes.model import COMMON
    assert len(keys) == len(set(keys)), keys
    assert set(keys) == set(COMMON), (sorted(set(keys) - set(COMMON)),
                                      sorted(set(COMMON) - set(keys)))


@pytest.mark.parametrize("argv", [["render", "x", "--size", "a", "b"],
                                  ["render", "x", "--movie", "avi"],
                                  ["bogus"], ["run", "dam_break", "--arch", "metal", "--out", "x"]])
def test_argparse_errors_are_one_line_exit_2(argv, capsys):
    """A value of the wrong type, a choice not offered, an unknown command: one line and
    exit code 2, as any bad input (argparse printed its usage block: 5-9 lines)."""
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "error:" in err[0], err


def test_a_warning_is_one_line_once(tmp_path, capsys):
    """A scene warning (Mach number over 0.1) reaches the command line's stderr as one line,
    once: the CLI validates the scene, then the run does again, and Python's warnings
    printed it twice with the source line of each call."""
    argv = ["run", "dam_break", "--set", "dx=0.1", "--set", "t_end=0.002", "--set",
            "water.c0=5", "--out", str(tmp_path / "r"), "--quiet"]
    assert cli.main(argv) == 0
    err = [ln for ln in capsys.readouterr().err.splitlines() if "Mach" in ln or "validate" in ln]
    assert len(err) == 1 and err[0].startswith("taichi-sph: warning: phase water: Mach"), err
