"""The step's results pinned: two short runs in float64 on one thread, whose end states are
stored in tests/data/golden.npz, so that a change meant to leave the physics alone (a
re-layout, a faster loop) is shown to leave it alone to round-off (tests/test_golden.py),
and one that changes it fails.

    dam_break   dam_break(dx=0.05), 200 steps: fluid, walls, the symplectic step, delta-SPH
    oger2005    oger2005(dx=0.02, air=True) from its start (t0 = 0.3409 s) to 0.356 s, past
                keel contact: air and water, the refinement zones (variable h), the free
                wedge (Newton-Euler, hull pressure and sensors, contact), the neighbour skin

A change that is meant to change the results regenerates the file, with the reason in its
commit message:

    .venv/bin/python tests/golden.py --write
"""
import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
GOLDEN = os.path.join(HERE, "data", "golden.npz")
FIELDS = ("position", "velocity", "density", "pressure")


def cases():
    """{name: (scene, how far)}: how far is ('steps', n) or ('time', t)."""
    from taichi_sph.scenes import library as scenes
    db = scenes.dam_break(dx=0.05)
    wedge = scenes.oger2005(dx=0.02, air=True)
    for sc in (db, wedge):
        sc.precision = "f64"
    return {"dam_break": (db, ("steps", 200)), "oger2005": (wedge, ("time", 0.356))}


def end_state(scene, how_far):
    """The run's end state: the particles' fields (creation order), the clock, the step
    count and, with bodies, the last row of the body history (t, pose, velocities,
    accelerations, force, torque, then the hull sensors' pressures)."""
    from taichi_sph import Simulation
    sim = Simulation(scene)
    kind, value = how_far
    if kind == "steps":
        for _ in range(value):
            sim.step()
    else:
        sim.advance_to(value)
    p = sim.particles()
    out = {k: np.asarray(p[k], np.float64) for k in FIELDS}
    out["time"] = np.float64(sim.time)
    out["steps"] = np.int64(sim.steps)
    if scene.bodies:
        n_sensors = max(len(b.sensors) for b in scene.bodies)
        out["body"] = sim.body_history()[-1, :, :13 + n_sensors].astype(np.float64)
    return out


def write():
    import taichi_sph
    taichi_sph.init("cpu", threads=1)
    data = {}
    for name, (scene, how_far) in cases().items():
        for k, v in end_state(scene, how_far).items():
            data[f"{name}/{k}"] = v
    os.makedirs(os.path.dirname(GOLDEN), exist_ok=True)
    np.savez_compressed(GOLDEN, **data)
    print(f"wrote {GOLDEN}: {os.path.getsize(GOLDEN)} bytes")


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).add_argument(
        "--write", action="store_true", required=True)
    sys.path.insert(0, os.path.dirname(HERE))
    write()
