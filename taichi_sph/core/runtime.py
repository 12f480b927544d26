"""Taichi initialisation, once per process."""
import contextlib
import io
import os

os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

import taichi as ti  # noqa: E402

ARCHS = {"cpu": "cpu", "cuda": "cuda", "vulkan": "vulkan", "gpu": "gpu"}
_state = {"arch": None, "implicit": False}
# "gpu": Taichi's ti.gpu list without OpenGL and GLES, whose probes (with_opengl) end the
# process with SIGSEGV on a machine without a GL driver (seen on a headless Linux box:
# ts.init("gpu") exit 139, no message); this package runs on cuda or vulkan in any case
_NOT_PROBED = ("opengl", "gles")


def gpu_archs():
    """The Taichi archs "gpu" tries, in Taichi's order (cuda, metal, vulkan, ...)."""
    return [a for a in ti.gpu if getattr(a, "name", str(a)) not in _NOT_PROBED]


def init(arch="cpu", threads=None, **kwargs):
    """ti.init on the named arch unless already initialised; returns the arch in use.
    Always explicit: ti.gpu may silently pick software Vulkan on a machine without a GPU.
    Taichi runs on one arch per process: once initialised by a call of init, a later call
    returns the arch in use.  Initialised by `ensure` (the CPU, for a helper that ran
    before any choice was made), a later call asking for another arch is refused: its
    fields were allocated on the CPU, and switching would silently lose the arch asked
    for.  An arch the machine lacks (cuda without a CUDA device) is refused with a
    SceneError: Taichi itself would fall back to the CPU, and a run or benchmark asked for
    on the GPU would then report CPU figures as the GPU's.  So is "gpu" where Taichi finds
    none of its GPU archs (gpu_archs) and falls back to the CPU.  Not caught: a Vulkan
    device that is software (lavapipe, SwiftShader): Taichi 1.7 does not say which device
    its Vulkan backend picked, so "vulkan" (or "gpu" ending on vulkan) runs there."""
    from .errors import SceneError
    if arch not in ARCHS:
        raise SceneError("arch", arch, f"one of {sorted(ARCHS)}")
    if _state["arch"] is not None:
        if _state["implicit"] and arch != _state["arch"]:
            raise SceneError("arch", arch, f"{_state['arch']!r}, the arch Taichi already runs "
                             f"on in this process (initialised for seeding or rendering before "
                             f"any was chosen): call taichi_sph.init({arch!r}) before them")
        return _state["arch"]
    # a GPU arch that is missing is reported below in one line, not by Taichi's warnings
    wanted = gpu_archs() if arch == "gpu" else getattr(ti, ARCHS[arch])
    opts = dict(arch=wanted, log_level=ti.WARN if arch == "cpu" else ti.ERROR,
                default_fp=ti.f32)
    if threads and arch == "cpu":
        opts["cpu_max_num_threads"] = int(threads)
    opts.update(kwargs)
    with contextlib.redirect_stdout(io.StringIO()):  # Taichi's own "Starting on arch=..."
        ti.init(**opts)                               # line: the arch is the one asked for
    got = ti.lang.impl.current_cfg().arch
    if arch == "gpu" and got not in wanted:  # Taichi falls back to the CPU without a word
        raise SceneError("arch", arch, f"an arch this machine has (no GPU found: Taichi "
                         f"found none of {', '.join(a.name for a in wanted)} and fell back to "
                         f"{got.name}): use cpu")
    if arch != "gpu" and got != wanted:
        raise SceneError("arch", arch, f"an arch this machine has (Taichi found no {arch} "
                                       f"device and fell back to {got.name}): cpu")
    if arch != "cpu" and "log_level" not in kwargs:
        ti.set_logging_level(ti.WARN)  # back to the level of a CPU start
    _state["arch"] = arch
    return arch


def ensure():
    """Taichi for a helper that needs it outside a Simulation (the seeding relaxation, the
    interface particles and frames of a snapshot): initialised on the CPU if nothing
    initialised it yet (init then refuses another arch), else left as it is.  Returns the
    arch in use."""
    if _state["arch"] is None:
        init("cpu")
        _state["implicit"] = True
    return _state["arch"]


def serial_loops():
    """True where Taichi runs on the CPU with one thread (init(threads=1), as the tests and
    the bit-identical checks do): there the solver's loops over particles are compiled as
    serial loops (ti.loop_config(serialize=...)).  A parallel loop on the CPU is handed to
    Taichi's thread pool, ~25 us per loop whether it has work or not (benchmarks/
    loop_dispatch.py; docs/performance.md, "What the step costs"), which on one thread buys
    nothing; a step has ~30 of them.  Each iteration's arithmetic and their order are those
    of the one-thread parallel loop; the compiled code differs, and so do the results, by
    round-off (at most 2e-13 of a field's scale on tests/test_golden.py's two cases, against
    their states stored from parallel loops, 2026-12-24).  Two serial runs are the same to the bit."""
    cfg = ti.lang.impl.current_cfg()
    return cfg.arch.name in ("x64", "arm64") and cfg.cpu_max_num_threads == 1


def initialised_arch():
    return _state["arch"]
