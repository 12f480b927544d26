"""Body contact (the geometric bound at a hull, as SPHinXsys's BoundingFromWall): a particle
driven into a body is put back on its surface and the body takes its momentum."""
import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph.scenes.body import RigidBody


def _box(w, h):
    pts = [(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)]
    return pts + [pts[0]]


def _momentum(sim):
    """Fluid momentum and body momentum (Simulation.particles and .bodies: the body's
    velocity at the end of the last step, its initial one before any), and the contact
    impulse the body has still to take (Solver.bimp: it has no public equivalent)."""
    p = sim.particles()
    fl = p["phase"] >= 0
    fluid = (p["mass"][fl, None] * p["velocity"][fl]).sum(0)
    body = sim.scene.bodies[0]
    v = sim.bodies()[body.name]["velocity"]
    v = v[-1] if len(v) else np.asarray(body.velocity, np.float64)
    return fluid, body.mass * v, np.array(sim.solver.bimp[0])


def _one_particle_and_a_box(dx):
    """A free 0.2 m box (4 kg/m, top face at y = 0.4) and one water particle, no gravity,
    float64; returns the simulation and the particle's solver index."""
    body = RigidBody("box", _box(0.2, 0.2), mass=4.0, inertia=0.1, position=(0.5, 0.3))
    scene = ts.Scene(name="contact", tank=ts.Tank(1.0, 1.0), dx=dx, t_end=1.0,
                     blocks=[ts.Block("water", (0.8, 0.8), (0.8 + dx, 0.8 + dx))],
                     phases=[ts.water()], gravity=(0.0, 0.0), precision="f64",
                     bodies=[body])
    sim = ts.Simulation(scene)
    s = sim.solver
    return sim, int(np.nonzero(s.phase.to_numpy()[:s.n] >= 0)[0][0])


def test_particle_driven_into_a_body_is_put_back_and_momentum_kept():
    """One water particle, 0.3 dx inside the top of a free box (no gravity, fluid at rest
    pressure), moving down into it at 1 m/s and sideways at 0.3 m/s: after one step it sits
    dx/2 above the top face (where the first fluid layer rests), with no downward velocity
    relative to the box, its sideways velocity kept, and the box has taken the momentum it
    lost -- over the next steps, as a force."""
    dx = 0.02
    sim, i = _one_particle_and_a_box(dx)
    s = sim.solver
    top = 0.3 + 0.1
    s.x[i] = (0.52, top - 0.3 * dx)
    s.v[i] = (0.3, -1.0)
    total0 = sum(_momentum(sim))
    dt0 = s.dt[None]
    sim.step()
    i = int(np.nonzero(s.phase.to_numpy()[:s.n] >= 0)[0][0])  # a list build re-orders
    x, v = np.array(s.x[i]), np.array(s.v[i])
    assert x[1] == pytest.approx(top + 0.5 * dx, abs=1e-9)
    assert x[0] == pytest.approx(0.52 + 0.3 * dt0, abs=1e-9)  # moved along the normal only
    vb = sim.bodies()["box"]["velocity"][-1]
    assert 0.0 <= v[1] - vb[1] < 0.02  # from -1 m/s (then half a kick of pressure)
    assert v[0] == pytest.approx(0.3, abs=1e-6)
    assert sim.corrections["kept_out"] == {"water": 1}
    lost = 0.4 * 1.0  # m (1000 dx^2) times the 1 m/s it may no longer have
    for _ in range(100):
        sim.step()
    fluid, bod, pending = _momentum(sim)
    # the impulse reached the body (as a force, released over the contact time: half of
    # each step's force is applied in the next step's first kick, hence 1e-3, not 1e-12)
    assert np.linalg.norm(fluid + bod + pending - total0) < 1e-3 * lost
    assert np.linalg.norm(pending) < 1e-3 * lost
    assert bod[1] < 0  # pushed down by the particle it stopped


def test_particle_deep_inside_a_body_is_a_fault():
    """Deeper than dx/2 inside (past the first layer of body particles) is not put back:
    the run stops, naming the particle."""
    dx = 0.02
    sim, i = _one_particle_and_a_box(dx)
    s = sim.solver
    s.x[i] = (0.52, 0.4 - 0.8 * dx)
    with pytest.raises(ts.SimulationError, match=f"fluid particle {int(s.pid[i])} entered a body"):
        sim.step()
    assert sim.corrections["kept_out"] == {"water": 0}
