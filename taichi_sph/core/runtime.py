"""Taichi initialisation, once per process."""
import os

os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")
import taichi as ti  # noqa: E402

ARCHS = {"cpu": "cpu", "cuda": "cuda", "vulkan": "vulkan", "gpu": "gpu"}
_state = {"arch": None}


def init(arch="cpu", threads=None, **kwargs):
    """ti.init on the named arch unless already initialised; returns the arch in use.
    Always explicit: ti.gpu may silently pick software Vulkan on a machine without a GPU."""
    from .errors import SceneError
    if arch not in ARCHS:
        raise SceneError("arch", arch, f"one of {sorted(ARCHS)}")
    if _state["arch"] is not None:
        return _state["arch"]
    opts = dict(arch=getattr(ti, ARCHS[arch]), log_level=ti.WARN, default_fp=ti.f32)
    if threads and arch == "cpu":
        opts["cpu_max_num_threads"] = int(threads)
    opts.update(kwargs)
    ti.init(**opts)
    _state["arch"] = arch
    return arch


def initialised_arch():
    return _state["arch"]
