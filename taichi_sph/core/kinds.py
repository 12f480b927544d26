"""Constants shared by the solver's parts: particle kinds, fault codes, buffer sizes."""

FLUID, WALL, BODY = 0, 1, 2
KIND_NAMES = {FLUID: "fluid", WALL: "wall", BODY: "body"}

# error codes raised by the checks kernel
ERR_NAN, ERR_ESCAPE, ERR_SPEED, ERR_IN_BODY, ERR_BODY_OUT, ERR_NEIGHBOURS = 1, 2, 3, 4, 5, 6
N_ERR = 7
MAX_VERTICES = 16
HIST = 512  # body time-series rows buffered on the device between downloads
HIST_COLS = 13  # t, x, y, angle, vx, vy, omega, ax, ay, alpha, fx, fy, torque
MAX_SENSORS = 24  # hull pressure sensors per body (scenes.body.RigidBody.sensors)
