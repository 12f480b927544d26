"""Constants shared by the solver's parts: particle kinds, fault codes, buffer sizes (no
Taichi here: preflight sizes a run from them before Taichi is imported)."""
import math

FLUID, WALL, BODY = 0, 1, 2
KIND_NAMES = {FLUID: "fluid", WALL: "wall", BODY: "body"}

# error codes raised by the checks kernel
ERR_NAN, ERR_ESCAPE, ERR_SPEED, ERR_IN_BODY, ERR_BODY_OUT, ERR_NEIGHBOURS = 1, 2, 3, 4, 5, 6
N_ERR = 7
MAX_VERTICES = 16
HIST = 512  # body time-series rows buffered on the device between downloads
HIST_COLS = 13  # t, x, y, angle, vx, vy, omega, ax, ay, alpha, fx, fy, torque
MAX_SENSORS = 24  # hull pressure sensors per body (scenes.body.RigidBody.sensors)

# Capacities (particles, cells) in powers of two from these floors up: the fields' sizes
# are compiled into the kernels, and a solver (or point lists) of another capacity compiles
# every kernel again, 25-30 s per solver on this machine (the measurements:
# docs/performance.md, "Compile time").  Every scene up to 16,384 particles shares one
# capacity, so tweaking dx and re-running in a session does not recompile; the cost is
# memory, ~0.5-2 kB per particle slot (8-32 MB at the floor).
SMALLEST_PARTICLES = 16384
SMALLEST_CELLS = 32768


def capacity(count, floor):
    """The power of two >= count, at least floor: the size of the fields that hold it."""
    return max(int(floor), 1 << int(math.ceil(math.log2(max(count, 1)))))
