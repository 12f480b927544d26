"""Conservation: the fluid-fluid pair forces sum to zero (momentum); the density rate is
-rho div v (mass); each particle keeps its mass and the water its volume over a run.

A fluid-only particle set (no walls) in a closed box without gravity, with a randomly
perturbed lattice, random velocities and random densities (so pressures and the artificial
viscosity are all non-zero), is loaded into a float64 Solver and the rates are evaluated once.
Every pair term is antisymmetric, so sum_i m_i a_i must vanish to round-off relative to
sum_i |m_i a_i|, in both formulations, with one or two phases and with variable h.
"""
import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph.core.eos import Phase, water
from taichi_sph.core import neighbours
from taichi_sph.core.solver import FLUID

from helpers import fluid_arrays, perturbed_lattice, random_fluid, rates_once

BOX = 1.0
DX = 0.04


def _fluid_set(rng, variable_h, two_phases):
    x = perturbed_lattice(rng, BOX, DX)
    phase = np.zeros(len(x), np.int32)
    phases = [water(40.0)]
    if two_phases:
        phases.append(Phase("oil", 800.0, 30.0, 7.0))
        phase[x[:, 1] > 0.5 * BOX] = 1
    h = rng.uniform(1.2, 1.5, len(x)) * DX if variable_h else np.full(len(x), 1.33 * DX)
    return random_fluid(rng, x, DX, phases, phase, h), phases


@pytest.mark.parametrize("formulation", ["standard", "multiphase"])
@pytest.mark.parametrize("variable_h,two_phases", [(False, False), (True, True)])
def test_pair_forces_sum_to_zero(formulation, variable_h, two_phases):
    rng = np.random.default_rng(3)
    arrays, phases = _fluid_set(rng, variable_h, two_phases)
    n = len(arrays["x"])
    s = rates_once(arrays, phases, formulation, 2.0 * arrays["h"].max(),
                   dict(alpha=0.1, delta=0.1, background_pressure=500.0),
                   variable_h=variable_h, delta_on=True)
    a = s.acc.to_numpy()[:n]
    m = s.mass.to_numpy()[:n]
    p = s.p.to_numpy()[:n]
    assert np.ptp(p) > 0  # pressures differ: the pressure term does work
    f = m[:, None] * a
    total = f.sum(axis=0)
    scale = np.abs(f).sum()
    assert scale > 0
    assert np.all(np.abs(total) <= 1e-12 * scale), (total, scale)
    # the same check for the viscous part alone: P = 0 everywhere leaves only viscosity
    s.p.from_numpy(np.zeros(s.capacity))
    s.fluid_rates(n, True, False)
    fv = m[:, None] * s.acc.to_numpy()[:n]
    sv = np.abs(fv).sum()
    assert sv > 1e-3 * scale  # viscosity is active for these random velocities
    assert np.all(np.abs(fv.sum(axis=0)) <= 1e-12 * max(sv, scale))


@pytest.mark.parametrize("formulation", ["standard", "multiphase", "acoustic_interface"])
def test_density_rate_of_a_uniform_expansion(formulation):
    """The continuity equation (eq. 12 / 17) on a square lattice (dx = 0.04, h = 1.33 dx,
    cubic spline, rho = 1000) moving with v = eps (x - c), eps = 0.1 /s: div v = 2 eps, so
    drho/dt = -2 eps rho at every particle whose support is full.  Measured 1.0145 times
    that at all 289 of them: the lattice's kernel moment sum_j V_j r_ij . grad W_ij is
    -2 x 1.0145; asserted to 2 %.  A density that the rates left alone (the volume check
    of test_mass_and_volume_over_a_run cannot see one) gives 0, a sign error -1."""
    x = perturbed_lattice(np.random.default_rng(1), BOX, DX, jitter=0.0)
    n, eps = len(x), 0.1
    arrays = fluid_arrays(x, eps * (x - 0.5 * BOX), np.full(n, 1000.0),
                          np.full(n, 1000.0 * DX * DX), np.full(n, 1.33 * DX),
                          np.zeros(n, np.int32))
    s = rates_once(arrays, [water(40.0)], formulation, 2.66 * DX,
                   dict(alpha=0.1, delta=0.1, background_pressure=0.0), delta_on=True)
    xs, drho = s.x.to_numpy()[:n], s.drho.to_numpy()[:n]
    full = np.all((xs > 3.66 * DX) & (xs < BOX - 3.66 * DX), axis=1)
    assert full.sum() == 289
    ratio = drho[full] / (-2.0 * eps * 1000.0)
    assert np.abs(ratio - 1.0).max() < 0.02, (ratio.min(), ratio.max())

def _fluid_volume(p, phase):
    f = (p["kind"] == FLUID) & (p["phase"] == phase)
    return float((p["mass"][f].astype(np.float64) / p["density"][f].astype(np.float64)).sum())


@pytest.mark.slow
def test_mass_and_volume_over_a_run():
    """An air-water dam break (two phases, masses 775x apart; particles move and the fields
    are re-ordered at every neighbours.REORDER_EVERY-th neighbour-list build, at least 3
    times here): every particle keeps its own mass and phase (read by
    particle id through the public API: a re-ordering that moved masses apart from their
    particles would fail this, where a sorted multiset of one-mass particles could not), no
    particle is lost, and the water's volume sum m_i / rho_i -- what the continuity
    equation (eq. 2 / 17) evolves -- stays within 0.5 % of its start (weakly compressible:
    c0 = 80 m/s keeps |rho / rho0 - 1| near 1 %)."""
    scene = ts.build("air_water_dam_break", dx=0.06)
    scene.neighbour_skin = 0.02  # lists rebuilt often: many re-orderings (the same physics)
    sim = ts.Simulation(scene)
    p0 = sim.particles()
    v0 = _fluid_volume(p0, 0)
    sim.advance_to(0.25)
    # several re-orderings: one at every REORDER_EVERY-th list build (with the neighbour
    # skin the lists are built at fewer steps than every one)
    reorderings = sim.solver.list_builds // neighbours.REORDER_EVERY
    assert reorderings >= 3, (sim.solver.list_builds, sim.steps)
    p1 = sim.particles()
    assert len(p1["mass"]) == len(p0["mass"])
    fluid = p0["kind"] == FLUID
    assert len(np.unique(p0["mass"][fluid])) >= 2  # two masses: a mix-up would show
    moved = np.abs(p1["position"][fluid] - p0["position"][fluid]).max()
    assert moved > 2 * scene.dx  # the column has started to collapse
    np.testing.assert_array_equal(p1["mass"], p0["mass"])
    np.testing.assert_array_equal(p1["phase"], p0["phase"])
    np.testing.assert_array_equal(p1["kind"], p0["kind"])
    v1 = _fluid_volume(p1, 0)
    print(f"water volume {v0:.6f} -> {v1:.6f} m^2 ({(v1 / v0 - 1) * 100:+.3f} %)")
    assert v1 == pytest.approx(v0, rel=5e-3)
