"""Conservation: the fluid-fluid pair forces sum to zero (momentum), mass is constant.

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
from taichi_sph.core.solver import FLUID, Solver

BOX = 1.0
DX = 0.04


def _fluid_set(rng, variable_h, two_phases):
    n1 = int(round(BOX / DX))
    ax = (np.arange(n1) + 0.5) * DX
    X, Y = np.meshgrid(ax, ax)
    x = np.stack([X.ravel(), Y.ravel()], axis=1)
    x += rng.uniform(-0.2 * DX, 0.2 * DX, x.shape)
    n = len(x)
    phase = np.zeros(n, np.int32)
    phases = [water(40.0)]
    if two_phases:
        phases.append(Phase("oil", 800.0, 30.0, 7.0))
        phase[x[:, 1] > 0.5 * BOX] = 1
    rho0 = np.array([phases[k].rho0 for k in phase])
    rho = rho0 * (1.0 + rng.uniform(-0.01, 0.01, n))
    h = np.full(n, 1.33 * DX)
    if variable_h:
        h = rng.uniform(1.2, 1.5, n) * DX
    arrays = {
        "x": x, "v": rng.normal(0.0, 0.5, (n, 2)), "rho": rho, "mass": rho0 * DX * DX,
        "vol": np.zeros(n), "h": h, "phase": phase, "kind": np.full(n, FLUID, np.int32),
        "body_id": np.full(n, -1, np.int32), "local": np.zeros((n, 2)),
    }
    return arrays, phases


@pytest.mark.parametrize("formulation", ["standard", "multiphase"])
@pytest.mark.parametrize("variable_h,two_phases", [(False, False), (True, True)])
def test_pair_forces_sum_to_zero(formulation, variable_h, two_phases):
    rng = np.random.default_rng(3)
    arrays, phases = _fluid_set(rng, variable_h, two_phases)
    n = len(arrays["x"])
    cell = 2.0 * arrays["h"].max()
    lo, hi = (-0.1, -0.1), (BOX + 0.1, BOX + 0.1)
    s = Solver(1024, 1024, precision="f64", formulation=formulation, variable_h=variable_h,
               delta_on=True)
    s.load(arrays, phases, [], lo, hi, cell, (lo, hi),
           dict(gravity=(0.0, 0.0), alpha=0.1, delta=0.1, background_pressure=500.0))
    s.rebuild_grid()
    s.equation_of_state(n)
    s.fluid_rates(n, True, True)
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


def test_total_mass_constant_over_a_run():
    """A short dam-break run (particles move and are re-sorted every step): the fluid mass, and
    the multiset of particle masses, do not change."""
    scene = ts.dam_break(dx=0.1)
    sim = ts.Simulation(scene)
    p0 = sim.particles()
    fluid0 = p0["kind"] == FLUID
    m0 = np.sort(p0["mass"][fluid0].astype(np.float64))
    sim.advance_to(0.2)
    assert sim.steps > 20
    p1 = sim.particles()
    fluid1 = p1["kind"] == FLUID
    assert fluid1.sum() == fluid0.sum()
    moved = np.abs(p1["position"][fluid1] - p0["position"][fluid0]).max()
    assert moved > scene.dx  # the column has started to collapse
    m1 = np.sort(p1["mass"][fluid1].astype(np.float64))
    np.testing.assert_array_equal(m1, m0)
    assert m1.sum() == pytest.approx(m0.sum(), rel=1e-12)
    s = sim.solver
    assert sorted(s.pid.to_numpy()[:s.n]) == list(range(s.n))
