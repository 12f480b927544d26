"""Bad input raises taichi_sph.SceneError naming the parameter, before any kernel runs."""
import dataclasses
import math
import os

import pytest

import taichi_sph as ts
from taichi_sph.scenes.library import Block, wedge_drop


def _tank(**changes):
    return dataclasses.replace(ts.hydrostatic_tank(dx=0.1), **changes)


def _raises(scene, parameter):
    with pytest.raises(ts.SceneError) as e:
        ts.Simulation(scene)
    assert e.value.parameter == parameter, (e.value.parameter, str(e.value))
    assert parameter in str(e.value)
    return e.value


@pytest.mark.parametrize("dx", [-0.05, 0.0, float("nan"), float("inf")])
def test_bad_dx(no_kernels, dx):
    _raises(_tank(dx=dx), "dx")


@pytest.mark.parametrize("cfl", [1.5, 0.0, -0.1])
def test_bad_cfl(no_kernels, cfl):
    err = _raises(_tank(cfl=cfl), "cfl")
    assert err.value == cfl


@pytest.mark.parametrize("h_factor", [0.5, 2.5, -1.33])
def test_h_factor_out_of_range(no_kernels, h_factor):
    _raises(_tank(h_factor=h_factor), "h_factor")


@pytest.mark.parametrize("field,value", [("formulation", "sph"), ("integrator", "euler"),
                                         ("precision", "f16")])
def test_unknown_choice(no_kernels, field, value):
    err = _raises(_tank(**{field: value}), field)
    assert value in str(err)


def test_unknown_phase_in_block(no_kernels):
    scene = _tank()
    scene.blocks = [Block("oil", (0.0, 0.0), (1.0, 0.5))]
    err = _raises(scene, "blocks[0].phase")
    assert "oil" in str(err) and "water" in str(err)


def test_overlapping_blocks(no_kernels):
    scene = _tank()
    scene.blocks = [Block("water", (0.0, 0.0), (1.0, 0.5)),
                    Block("water", (0.8, 0.2), (1.5, 0.6))]
    err = _raises(scene, "blocks[1]")
    assert "overlap" in str(err)


def test_touching_blocks_are_fine():
    """Blocks that share an edge do not overlap (validation only, nothing runs)."""
    scene = _tank()
    scene.blocks = [Block("water", (0.0, 0.0), (1.0, 0.5)),
                    Block("water", (1.0, 0.0), (2.0, 0.5))]
    scene.validate()


def test_empty_scene(no_kernels):
    scene = _tank()
    scene.blocks = []
    _raises(scene, "blocks")


def test_block_outside_tank(no_kernels):
    scene = _tank()
    scene.blocks = [Block("water", (0.0, 0.0), (3.0, 0.5))]
    _raises(scene, "blocks[0]")


def test_builder_rejects_bad_arguments():
    with pytest.raises(ts.SceneError) as e:
        ts.dam_break(variant="ritter")
    assert e.value.parameter == "variant"
    with pytest.raises(ts.SceneError) as e:
        ts.build("no_such_scene")
    assert e.value.parameter == "scene"
    with pytest.raises(ts.SceneError) as e:
        ts.build("dam_break", no_such_key=1.0)
    assert e.value.parameter == "no_such_key"


def test_scene_error_is_a_value_error():
    assert issubclass(ts.SceneError, ValueError)


# ------------------------------------------------------------------ issue 16 item 1
def test_t_end_at_or_before_the_start_is_refused(no_kernels):
    """zhao1996 starts at t0 = contact - 2 dx / v (0.617 s): t_end = 0.05 ran 0 steps."""
    scene = ts.build("zhao1996", t_end=0.05)
    assert scene.start_time > 0.6
    err = _raises(scene, "t_end")
    assert f"{scene.start_time:.6g}" in str(err)
    scene = ts.build("zhao1996")
    scene.t_end = scene.start_time
    _raises(scene, "t_end")


def test_dx_zero_is_the_default_spacing_in_every_scene():
    """dx = 0 means the scene's own default in every builder (it meant 'auto' in dam_break
    and oger2005 and was refused elsewhere)."""
    from taichi_sph.scenes.library import SCENES
    for name, builder in SCENES.items():
        assert ts.build(name, dx=0.0).dx == builder().dx, name
        assert builder(dx=0.0).dx == builder().dx, name
        with pytest.raises(ts.SceneError) as e:
            builder(dx=-0.01)
        assert e.value.parameter == "dx", name


def test_a_resolution_beyond_the_memory_is_refused_before_any_array(no_kernels):
    """dam_break at dx = 1e-5 (2e10 particles) ended in a NumPy MemoryError ('149 GiB'):
    now a SceneError naming dx with the estimated count, the memory and the finest dx that
    fits -- and that dx is accepted against the same memory."""
    from taichi_sph import preflight
    scene = ts.dam_break(dx=1e-5)
    err = _raises(scene, "dx")
    text = str(err)
    assert "2e+10 particles" in text and "GiB" in text and "dx >= " in text
    # a given memory: 1 GiB holds ~1.1 M particles at f32 (412 B device x 2 + 200 B host)
    scene = ts.dam_break(dx=0.001)  # 2 M fluid particles
    with pytest.raises(ts.SceneError) as e:
        preflight.check_memory(scene, available=2**30)
    dx_ok = float(str(e.value).split("dx >= ")[1].split(" m")[0])
    assert 0.001 < dx_ok < 0.002
    preflight.check_memory(ts.dam_break(dx=dx_ok * 1.05), available=2**30)


def test_gravity_with_hydrostatic_init_must_not_point_up(no_kernels):
    """The hydrostatic start is the weight rho |gy| (depth): an upward gy has none."""
    err = _raises(_tank(gravity=(0.0, 9.81), hydrostatic_init=True), "gravity")
    assert "hydrostatic_init" in str(err)
    _tank(gravity=(3.0, -9.81), hydrostatic_init=True).validate()
    _raises(_tank(gravity=(0.0, float("nan"))), "gravity")
    _raises(_tank(gravity=(1.0, 2.0, 3.0)), "gravity")
    _tank(gravity=(3.0, -9.81), hydrostatic_init=False).validate()
    _tank(gravity=(0.0, 0.0), hydrostatic_init=True).validate()


def test_every_spec_bound_is_enforced(no_kernels):
    """Each numeric field spec's bounds (model.SPECS) are what validate enforces: just
    outside is refused naming the field, the bound itself is accepted unless open."""
    from taichi_sph.scenes.model import SPECS
    checked = 0
    for name, s in SPECS.items():
        if s.kind != "number" or name in ("dx", "t_end"):
            continue
        for bound, is_open, step in ((s.low, s.low_open, -1e-3), (s.high, s.high_open, 1e-3)):
            if bound is None:
                continue
            _raises(_tank(**{name: bound + step}), name)
            if not is_open:
                _tank(**{name: float(bound)}).validate()
            checked += 1
    assert checked >= 8
    for name in ("formulation", "integrator", "precision", "kernel"):
        _raises(_tank(**{name: "nope"}), name)
    for name in ("hydrostatic_init", "delta_hydrostatic"):
        _raises(_tank(**{name: "yes"}), name)


def test_out_folder_checks_write_nothing(tmp_path):
    from taichi_sph.preflight import check_out_folder
    before = sorted(os.listdir(tmp_path))
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(ts.SceneError) as e:
        check_out_folder(str(f / "sub"))
    assert e.value.parameter == "out" and "is a file" in str(e.value)
    with pytest.raises(ts.SceneError):
        check_out_folder(str(f))
    with pytest.raises(ts.SceneError) as e:
        check_out_folder("/proc/nope")
    assert "written" in str(e.value)
    run = tmp_path / "run"
    run.mkdir()
    (run / "run.h5").write_text("")
    with pytest.raises(ts.SceneError) as e:
        check_out_folder(str(run))
    assert "overwrite=True" in str(e.value)
    check_out_folder(str(run), overwrite=True)
    check_out_folder(str(tmp_path / "new" / "deeper"))
    # a link to nothing, as out or above it: refused here (os.makedirs raised
    # FileExistsError through it, a traceback from Simulation.run and `taichi-sph run`)
    os.symlink(tmp_path / "nowhere", tmp_path / "dangling")
    for out in (tmp_path / "dangling", tmp_path / "dangling" / "sub"):
        with pytest.raises(ts.SceneError) as e:
            check_out_folder(str(out))
        assert e.value.parameter == "out" and "which does not exist" in str(e.value), out
    os.remove(tmp_path / "dangling")
    # an empty path passed (abspath('') is the current folder), then os.makedirs('')
    # raised FileNotFoundError: a traceback from Simulation.run and `taichi-sph run --out ''`
    with pytest.raises(ts.SceneError) as e:
        check_out_folder("")
    assert e.value.parameter == "out" and "not empty" in str(e.value)
    assert sorted(os.listdir(tmp_path)) == sorted(before + ["file", "run"])
    assert os.listdir(run) == ["run.h5"]


def test_an_empty_out_is_refused_before_any_kernel(tmp_path, capsys, monkeypatch,
                                                    no_kernels):
    """--out '' (and out='' in Python): one line naming out, exit 2, nothing written (it
    was a FileNotFoundError traceback from os.makedirs(''), exit 1, after the solver ran)."""
    from taichi_sph import cli
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "dam_break", "--set", "dx=0.1", "--set", "t_end=0.01",
                     "--out", ""]) == 2
    err = capsys.readouterr().err
    assert "error: --out = '' is not allowed" in err and "Traceback" not in err
    with pytest.raises(ts.SceneError) as e:
        ts.run(ts.hydrostatic_tank(dx=0.1), out="")
    assert e.value.parameter == "out"
    assert os.listdir(tmp_path) == []


def test_python_run_arguments_are_checked_before_the_solver(tmp_path, no_kernels):
    """ts.run's compression, progress and t_end were checked by Simulation.run, after the
    Simulation had built its solver and run its first kernels; t_end='1' was a TypeError
    and t_end=inf ran for ever."""
    out = tmp_path / "never"
    for kw, name in ((dict(compression="lzf"), "compression"),
                     (dict(progress="bars"), "progress"), (dict(progress=-1), "progress"),
                     (dict(t_end=0.0), "t_end"), (dict(t_end="1"), "t_end"),
                     (dict(t_end=float("inf")), "t_end"), (dict(t_end=float("nan")), "t_end")):
        with pytest.raises(ts.SceneError) as e:
            ts.run(ts.hydrostatic_tank(dx=0.1), out=str(out), **kw)
        assert e.value.parameter == name, kw
    with pytest.raises(ts.SceneError) as e:  # zhao1996 starts at t0 = 0.62 s
        ts.run(ts.build("zhao1996", dx=0.03), out=str(out), t_end=0.5)
    assert e.value.parameter == "t_end" and "0.6" in str(e.value)
    assert not out.exists()


def test_a_folder_whose_run_is_going_on_is_refused(tmp_path, capsys, no_kernels):
    """A folder whose status.json says running, by a process alive on this host: refused
    for --overwrite and --restart (run.h5 appended to) as for a new run, exit 2, nothing
    written.  They were accepted: two processes then wrote one run.h5 and its snapshots,
    the continuation truncating the live run's.  A writer that is gone is no obstacle."""
    import json
    import socket
    import subprocess
    import sys
    from taichi_sph import cli
    d = tmp_path / "run"
    d.mkdir()
    (d / "run.h5").write_text("")  # checked before the run is read
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        doc = {"state": "running", "pid": child.pid, "host": socket.gethostname()}
        (d / "status.json").write_text(json.dumps(doc))
        before = sorted(os.listdir(d))
        for argv in (["run", "hydrostatic_tank", "--set", "dx=0.1", "--out", str(d),
                      "--overwrite"], ["run", "--restart", str(d)]):
            assert cli.main(argv) == 2, argv
            err = capsys.readouterr().err
            assert f"error: --out = '{d}' is not allowed" in err, err
            assert f"process {child.pid}" in err and "Traceback" not in err
        with pytest.raises(ts.SceneError) as e:
            ts.run(ts.hydrostatic_tank(dx=0.1), out=str(d), overwrite=True)
        assert e.value.parameter == "out"
        assert sorted(os.listdir(d)) == before
    finally:
        child.kill()
        child.wait()
    from taichi_sph.preflight import check_out_folder
    check_out_folder(str(d), overwrite=True)  # its process is gone: stopped, not running
    doc["host"] = "another-host"  # cannot be looked at: not refused
    (d / "status.json").write_text(json.dumps(doc))
    check_out_folder(str(d), overwrite=True)


def test_python_run_refuses_a_folder_holding_a_run(tmp_path, no_kernels):
    (tmp_path / "run.h5").write_text("")
    with pytest.raises(ts.SceneError) as e:
        ts.run(ts.hydrostatic_tank(dx=0.1), out=str(tmp_path))
    assert e.value.parameter == "out"


def test_a_tank_too_large_for_its_grid_is_refused(no_kernels):
    """A wall-less domain 'large enough to be out of the way' costs grid cells: 1 km x 1 km
    at h = 0.0133 m is 5.7e9 cells (~128 GiB), refused naming the tank."""
    scene = _tank(tank=ts.Tank(1000.0, 1000.0, walls=False), dx=0.01)
    err = _raises(scene, "tank")
    assert "cells" in str(err) and "GiB" in str(err)


def test_a_gpu_arch_the_machine_lacks_is_refused_not_run_on_the_cpu(tmp_path):
    """`--arch cuda` where Taichi finds no CUDA device: one line naming the arch, exit 2,
    nothing written (Taichi itself would fall back to the CPU, and the run would be reported
    as the GPU's).  Where a CUDA device exists the run starts on it instead."""
    import subprocess
    import sys
    code = ("import taichi as ti, taichi_sph as ts\n"
            "from taichi_sph.core import runtime\n"
            "try:\n    runtime.init('cuda')\nexcept ts.SceneError as e:\n    print('refused:', e)\n"
            "else:\n    print('running on', ti.lang.impl.current_cfg().arch.name)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    if "refused:" in r.stdout:
        assert "arch = 'cuda'" in r.stdout and "fell back" in r.stdout
        exe = os.path.join(os.path.dirname(sys.executable), "taichi-sph")
        cli = [exe] if os.path.exists(exe) else [sys.executable, "-m", "taichi_sph.cli"]
        out = tmp_path / "never"
        c = subprocess.run(cli + ["run", "hydrostatic_tank", "--arch", "cuda", "--out", str(out)],
                           capture_output=True, text=True, timeout=120)
        assert c.returncode == 2 and "Traceback" not in c.stderr
        assert len(c.stderr.strip().splitlines()) == 1 and "arch" in c.stderr
        assert not out.exists()
    else:
        assert "running on cuda" in r.stdout


def test_gpu_that_falls_back_to_the_cpu_is_refused(monkeypatch):
    """ts.init('gpu') where Taichi finds no GPU arch and falls back to the CPU: one
    SceneError naming arch 'gpu' ("no GPU found ... use cpu"), as for cuda.  Before, 'gpu'
    was let through whatever arch Taichi ended on (a run asked for on the GPU timed on the
    CPU).  In-process, without Taichi: ti.init replaced, the arch it reports chosen here."""
    import taichi as ti
    from taichi_sph.core import runtime
    got = {}

    class Cfg:
        arch = None
    monkeypatch.setattr(runtime.ti, "init", lambda **kw: got.update(kw))
    monkeypatch.setattr(runtime.ti.lang.impl, "current_cfg", lambda: Cfg)
    monkeypatch.setattr(runtime.ti, "set_logging_level", lambda level: None)
    for reported, refused in ((ti.x64, True), (ti.cuda, False), (ti.vulkan, False)):
        monkeypatch.setitem(runtime._state, "arch", None)
        monkeypatch.setitem(runtime._state, "implicit", False)
        Cfg.arch = reported
        if refused:
            with pytest.raises(ts.SceneError) as e:
                runtime.init("gpu")
            assert e.value.parameter == "arch" and e.value.value == "gpu"
            assert "no GPU found" in e.value.allowed and "use cpu" in e.value.allowed
            assert runtime._state["arch"] is None
        else:
            assert runtime.init("gpu") == "gpu"
        # the archs tried: Taichi's GPU list without the OpenGL probes that crash
        names = [a.name for a in got["arch"]]
        assert names[0] == "cuda" and "vulkan" in names
        assert "opengl" not in names and "gles" not in names


def test_gpu_init_here_is_refused_or_runs_on_a_gpu():
    """A real ts.init('gpu') in a fresh process (Taichi initialises once per process): on
    this machine without a GPU it is refused in one SceneError line (exit 1 from python -c,
    within seconds); where a GPU exists it runs on it.  Before, on a Linux machine without a
    GL driver, it died of SIGSEGV (exit -11) in Taichi's OpenGL probe of ti.gpu, and without
    that crash it would have run on the CPU."""
    import subprocess
    import sys
    code = ("import taichi as ti, taichi_sph as ts\n"
            "try:\n    ts.init('gpu')\nexcept ts.SceneError as e:\n    print('refused:', e)\n"
            "else:\n    print('running on', ti.lang.impl.current_cfg().arch.name)\n")
    env = dict(os.environ, ENABLE_TAICHI_HEADER_PRINT="0")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=60, env=env)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    if "refused:" in r.stdout:
        assert "arch = 'gpu'" in r.stdout and "no GPU found" in r.stdout, r.stdout
        assert len(r.stdout.strip().splitlines()) == 1, r.stdout
    else:
        assert r.stdout.split()[-1] in ("cuda", "metal", "vulkan", "dx11", "dx12", "amdgpu")


def test_every_builder_parameter_is_checked_before_the_builder_runs(no_kernels):
    """Each scene builder's numeric parameters (library.PARAMS) are refused just outside
    their bounds, and as NaN or infinity, naming the parameter: NaN heel_deg crashed in the
    zone layout, velocity = 0 divided by zero, and breadth = -1, side_height = -1,
    heel_deg = 100 or deadrise_deg = -10 built and ran a body that is no wedge."""
    import inspect
    from taichi_sph.scenes.library import PARAMS, SCENES, SPECS
    checked = 0
    for scene, builder in SCENES.items():
        for name in inspect.signature(builder).parameters:
            s = PARAMS.get(name)
            if name in SPECS or s is None or s.kind != "number":
                continue
            for value in (float("nan"), float("inf")):
                with pytest.raises(ts.SceneError) as e:
                    builder(**{name: value})
                assert e.value.parameter == name, (scene, name, str(e.value))
            for bound, step in ((s.low, -1e-3), (s.high, 1e-3)):
                if bound is None:
                    continue
                with pytest.raises(ts.SceneError) as e:
                    builder(**{name: bound + step})
                assert e.value.parameter == name, (scene, name, str(e.value))
                checked += 1
    assert checked >= 40
    # ranges over two parameters: the centre of gravity inside the section, the wedge
    # inside its tank (a 0.8 m wedge at dx 0.01 needs a half width of 0.44 m)
    with pytest.raises(ts.SceneError) as e:
        wedge_drop(cog_height=0.3)  # the default section is 0.2705 m high
    assert e.value.parameter == "cog_height"
    wedge_drop(cog_height=0.27)
    with pytest.raises(ts.SceneError) as e:
        wedge_drop(tank_half_width=0.43)
    assert e.value.parameter == "tank_half_width"
    wedge_drop(tank_half_width=0.45)
    # with other (larger) numbers given, the builder's own refusal still names its parameter
    # (b51b46b's ArithmeticError/ValueError catch took SceneError, a ValueError, for an
    # arithmetic failure and named the largest number given: mass = 990)
    with pytest.raises(ts.SceneError) as e:
        wedge_drop(cog_height=0.3, mass=990.0, water_depth=1.0)
    assert e.value.parameter == "cog_height" and "floating point" not in str(e.value), e.value


def test_a_scene_built_on_another_names_its_own_parameter(no_kernels):
    """zhao1996 and oger2005 build a wedge_drop: a spacing too coarse for the tank they give
    it is refused as their dx, not as wedge_drop's tank_half_width, which they do not take."""
    from taichi_sph.scenes.library import oger2005, zhao1996
    for build, dx in ((zhao1996, 0.3), (oger2005, 0.6)):
        with pytest.raises(ts.SceneError) as e:
            build(dx=dx)
        assert e.value.parameter == "dx" and "tank_half_width" in str(e.value)
        assert "a spacing the scene fits" in str(e.value), str(e.value)
    with pytest.raises(ts.SceneError) as e:  # a value of its own that wedge_drop refuses
        oger2005(gap=0.7, heel_deg=5.0)       # (gap > the 0.61 m drop)
    assert e.value.parameter == "gap" and "floating point" not in str(e.value), e.value


@pytest.mark.parametrize("field, value, parameter", [
    ("phases", None, "phases"), ("phases", ["water"], "phases[0]"),
    ("blocks", "water", "blocks"), ("blocks", [{"phase": "water"}], "blocks[0]"),
    ("blocks", [Block("water", (0.0, float("nan")), (1.0, 0.4))], "blocks[0].lo"),
    ("blocks", [Block("water", (0.0, 0.0), ("1", 0.4))], "blocks[0].hi"),
    ("bodies", None, "bodies"), ("bodies", [{"name": "b"}], "bodies[0]"),
    ("tank", (2.0, 1.0), "tank"),
])
def test_scene_parts_of_the_wrong_kind_are_named(no_kernels, field, value, parameter):
    """A Scene built by hand whose tank, phases, blocks or bodies are not of their kind (None,
    a text, a dict, a block corner that is not two finite numbers): one SceneError naming
    the field, not a TypeError or AttributeError from inside validate."""
    _raises(_tank(**{field: value}), parameter)


def test_an_infinite_value_is_told_it_must_be_finite():
    """inf satisfies 'dx > 0' (and a scene builder's 'dx >= 0'), the bound the refusal gave
    as its reason: the refusal of a number with only a lower bound says it must be finite."""
    from taichi_sph.scenes.model import SPECS
    with pytest.raises(ts.SceneError) as e:
        SPECS["dx"].check("dx", math.inf)
    assert str(e.value).endswith("a finite number, dx > 0"), str(e.value)
    with pytest.raises(ts.SceneError) as e:
        SPECS["dx"].check("dx", -1.0)
    assert str(e.value).endswith("not allowed: dx > 0"), str(e.value)
