"""Checks made before a run starts (before Taichi, before anything is written), each
raising SceneError with one line that names the parameter, its value and what is allowed.

    check_out_folder(out, overwrite=False)   # --out: a folder that can be created and written,
                                             # not one holding an earlier run (unless overwrite)
    check_memory(scene)                      # the particle count must fit in memory

Memory: a particle costs about 42 real-sized slots (positions, velocities, rates, per-phase
wall values, integrator copies), 13 int32 slots and K = 48 int32 neighbour slots in the
solver's fields (core/solver.py, core/grid.py), for a capacity rounded up to a power of
two from a floor (core/kinds.py: capacity), plus ~200 bytes of NumPy arrays while seeding:
412 B (f32) or 580 B (f64) per slot, plus 16 B per cell of the neighbour grid over the
tank; the estimate is refused when it exceeds the memory available now (psutil).
"""
import math
import os
import tempfile

from .core.errors import SceneError
from .core.kinds import SMALLEST_CELLS, SMALLEST_PARTICLES, capacity

HOST_BYTES = 200          # NumPy arrays per particle while seeding (x, v, rho, m, h, ...)
NEIGHBOUR_SLOTS = 48      # simulation.neighbour_slots on a uniform lattice


def device_bytes_per_particle(precision):
    w = 4 if precision == "f32" else 8
    return 42 * w + 13 * 4 + NEIGHBOUR_SLOTS * 4


def available_memory():
    """Bytes of memory available now (psutil; /proc-free fallback: physical pages)."""
    try:
        import psutil
        return int(psutil.virtual_memory().available)
    except ImportError:  # psutil is a dependency; keep working without it
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


CELL_BYTES = 16           # neighbour grid: count, start (+ per-cell h with zones), int32/f64


def grid_cells(scene):
    """Cells of the neighbour grid over the tank and its walls: side h_min (2 h / grid.REACH,
    core/grid.py) -- a tank far larger than the fluid costs memory here."""
    from .scenes.zones import finest
    from .scenes.seeding import wall_layers
    cell = scene.h_factor * finest(scene)
    pad = (wall_layers(scene) + 1) * scene.dx
    cell = max(cell, 1e-300)
    return ((scene.tank.width + 2 * pad) / cell) * ((scene.tank.height + 2 * pad) / cell)


def estimated_bytes(scene, n, grid=True):
    cap = capacity(n, SMALLEST_PARTICLES)  # the solver's (simulation.get_solver)
    cells = grid_cells(scene)  # (inf: a tank of 1e300 cells, more than any memory)
    cells = capacity(math.ceil(cells), SMALLEST_CELLS) if math.isfinite(cells) else 1 << 1000
    return cap * device_bytes_per_particle(scene.precision) + n * HOST_BYTES \
        + (cells * CELL_BYTES if grid else 0)


def check_memory(scene, available=None):
    """SceneError("dx", ...) if the scene's estimated particle count (seeding.
    estimate_particles) needs more memory than is available."""
    from .scenes.seeding import estimate_particles
    n = estimate_particles(scene)
    need = estimated_bytes(scene, n)
    have = available_memory() if available is None else int(available)
    if need <= have:
        return n
    per = device_bytes_per_particle(scene.precision) * 2 + HOST_BYTES  # capacity up to 2 n
    n_max = have / per
    # in the builder's terms: a zoned scene's dx is its far field's, the builder's (and
    # the user's) its finest (info["auto"]["dx"]); the count scales as 1 / dx^2 with both
    dx = float(scene.info.get("auto", {}).get("dx", scene.dx))
    dx_min = dx * math.sqrt(n / max(n_max, 1.0))
    if estimated_bytes(scene, n, grid=False) <= have:  # the particles fit, not the grid
        raise SceneError("tank", (scene.tank.width, scene.tank.height),
                         f"a tank whose neighbour grid fits in memory: {grid_cells(scene):.3g} "
                         f"cells of side h = {scene.h_factor * scene.dx:.3g} m need "
                         f"~{estimated_bytes(scene, 1) / 2**30:.3g} GiB, "
                         f"{have / 2**30:.3g} GiB is available")
    raise SceneError("dx", dx,
                     f"a spacing the machine's memory holds: about {n:.3g} particles "
                     f"(~{need / 2**30:.3g} GiB) at dx = {dx:g} m, but only "
                     f"{have / 2**30:.3g} GiB is available (about {n_max:.3g} particles): "
                     f"dx >= {dx_min:.3g} m")


def dangling_link(path):
    """The first link to nothing on the way from `path` up to the nearest folder that
    exists (os.makedirs cannot make a folder through one), or None."""
    probe = os.path.abspath(os.fspath(path))
    while not os.path.exists(probe):
        if os.path.islink(probe):
            return probe
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    return None


def check_out_folder(out, overwrite=False, append=False, name="out"):
    """SceneError(name, out, ...) unless `out` is (or can be made) a writable folder that
    holds no earlier run: run.h5 there is refused unless overwrite (append: a continued
    run writing into its own file).  Writes nothing: the test file it makes to see that the
    folder can be written is removed at once."""
    if out is None:
        return
    try:
        path = os.path.abspath(os.fspath(out))
    except TypeError:
        raise SceneError(name, out, "a folder path (text)") from None
    if not os.fspath(out):  # abspath('') is the current folder, os.makedirs('') fails
        raise SceneError(name, out, "a folder path, not empty ('.' for the current folder)")
    if os.path.exists(path) and not os.path.isdir(path):
        raise SceneError(name, out, "a folder (this is a file)")
    link = dangling_link(path)
    if link:
        raise SceneError(name, out, f"a folder path ({link} is a link to "
                         f"{os.readlink(link)}, which does not exist)")
    probe = path
    while not os.path.exists(probe):  # the nearest folder that exists must be writable
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    if not os.path.isdir(probe):
        raise SceneError(name, out, f"a folder path ({probe} is a file, not a folder)")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".taichi-sph-probe-", dir=probe)
        os.close(fd)
        os.remove(tmp)
    except OSError as e:
        raise SceneError(name, out, f"a folder that can be created and written "
                         f"({probe}: {e.strerror or e})") from None
    if os.path.isdir(path):  # a run going on there: a second writer would mix the two
        from .io.status import running_writer
        live = running_writer(path)
        if live:
            raise SceneError(name, out, f"a folder no running process writes to (process "
                             f"{live[0]} on {live[1]} is running the run there: wait for it "
                             f"to end or stop it; if that process is not a taichi-sph run, "
                             f"remove {os.path.join(os.fspath(out), 'status.json')})")
    if append or overwrite:
        return
    if os.path.exists(os.path.join(path, "run.h5")):
        flag = "--overwrite" if name == "--out" else "overwrite=True"
        raise SceneError(name, out, f"a folder holding no run (it holds run.h5 of an earlier "
                         f"run: pass {flag} to replace it, or choose another folder)")
