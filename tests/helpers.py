"""Particle sets shared by the tests that evaluate the solver's rates once on a prepared set
(test_conservation, test_interface, test_zones): fluid only, no walls, no bodies, in the
box [-0.1, 1.1]^2, float64.  Imported as `helpers` (pytest puts tests/ on sys.path)."""
import math

import numpy as np

from taichi_sph.core.solver import FLUID, Solver
from taichi_sph.scenes.model import DEFAULTS

PAD = 0.1  # the grid and the domain reach this far beyond the unit box


def solver_params(**given):
    """Solver.load's runtime parameters for a prepared set: the Scene defaults
    (scenes/model.py, as Simulation passes them for a default scene) with no gravity,
    `given` (alpha, delta, background_pressure, ...) over them."""
    p = dict(gravity=(0.0, 0.0), gravity_ramp=DEFAULTS["gravity_ramp"],
             alpha=DEFAULTS["viscosity"], delta=DEFAULTS["delta"], cfl=DEFAULTS["cfl"],
             background_pressure=DEFAULTS["background_pressure"])
    p.update(given)
    return p


def fluid_arrays(x, v, rho, mass, h, phase):
    """Solver.load's particle arrays for fluid particles (no walls, no bodies)."""
    n = len(x)
    return {"x": x, "v": v, "rho": rho, "mass": mass, "vol": np.zeros(n), "h": h,
            "phase": np.asarray(phase, np.int32), "kind": np.full(n, FLUID, np.int32),
            "body_id": np.full(n, -1, np.int32), "local": np.zeros((n, 2))}


def perturbed_lattice(rng, box, dx, jitter=0.2):
    """The cell centres ((i + 1/2) dx, (j + 1/2) dx) of a box x box square, each moved by
    up to jitter dx in x and y."""
    ax = (np.arange(int(round(box / dx))) + 0.5) * dx
    X, Y = np.meshgrid(ax, ax)
    x = np.stack([X.ravel(), Y.ravel()], axis=1)
    return x + rng.uniform(-jitter * dx, jitter * dx, x.shape)


def random_fluid(rng, x, spacing, phases, phase, h):
    """Fluid particles at x of the given phases (indices into `phases`), masses
    rho0 spacing^2, densities rho0 (1 +- 1 %) (so pressures differ), velocities N(0, 0.5)
    m/s (so the artificial viscosity acts); spacing and h: numbers or per-particle arrays."""
    rho0 = np.array([p.rho0 for p in phases])[phase]
    rho = rho0 * (1.0 + rng.uniform(-0.01, 0.01, len(x)))
    v = rng.normal(0.0, 0.5, (len(x), 2))
    return fluid_arrays(x, v, rho, rho0 * spacing * spacing, h, phase)


def rates_once(arrays, phases, formulation, cell, params, solver=None, n_cells=1024,
               **options):
    """A float64 Solver (or `solver` again) loaded with `arrays` over the padded unit box,
    no gravity, grid cells of `cell`, the runtime `params` (alpha, delta,
    background_pressure): neighbour lists, equation of state and the fluid rates (pressure,
    viscosity, density rate) evaluated once.  options: Solver's (variable_h, delta_on,
    kernel)."""
    n = len(arrays["x"])
    lo, hi = (-PAD, -PAD), (1.0 + PAD, 1.0 + PAD)
    s = solver
    if s is None:
        s = Solver(max(1024, 1 << int(math.ceil(math.log2(n)))), n_cells, precision="f64",
                   formulation=formulation, **options)
    s.load(arrays, phases, [], lo, hi, cell, (lo, hi), solver_params(**params))
    s.rebuild_grid()
    s.equation_of_state(n)
    s.fluid_rates(n, True, True)
    return s
