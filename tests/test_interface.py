"""The acoustic interface state for pairs of different phases (formulation
"acoustic_interface", the default; core/formulation.py, docs/theory.md):

    P* = (Z_b P_i + Z_a P_j) / (Z_a + Z_b),  v* = (Z_a v_i + Z_b v_j) / (Z_a + Z_b),  Z = rho0 c0
    dv_i/dt  += -2 P* V_j / rho_i grad_i W_ij,   drho_i/dt += 2 rho_i V_j (v_i - v*) . grad_i W_ij

Checked on a randomly perturbed, randomly moving air-water particle set in a box (no walls,
no gravity), float64, rates evaluated once:
  - the pair forces sum to zero (momentum exact across phases) to round-off;
  - particles whose neighbours are all of their own phase get exactly the rates of eqs. 16-17
    (formulation "multiphase"), bit for bit; particles with neighbours of the other phase do
    not (the cross-phase terms are active);
  - for one air-water pair, the acceleration and density rate are the eqs. 16-17 values
    scaled by 2 P* / (P_i + P_j) and 2 Z_b / (Z_a + Z_b): the formula itself;
  - a one-phase run is bit-identical under both formulations (the interface state is compiled
    out).
"""
import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph.core.eos import air, water

from helpers import fluid_arrays, perturbed_lattice, random_fluid, rates_once

BOX, DX = 1.0, 0.04


def _air_water_set(rng):
    x = perturbed_lattice(rng, BOX, DX)
    phases = [water(80.0), air(150.0)]
    phase = (x[:, 1] > 0.5 * BOX).astype(np.int32)
    return random_fluid(rng, x, DX, phases, phase, np.full(len(x), 1.33 * DX)), phases


def _rates(arrays, phases, formulation, alpha=0.1):
    """Acceleration, density rate, mass and pressure in creation order."""
    n = len(arrays["x"])
    s = rates_once(arrays, phases, formulation, 2.0 * arrays["h"].max(),
                   dict(alpha=alpha, delta=0.0, background_pressure=0.0))
    order = np.argsort(s.pid.to_numpy()[:n])  # creation order
    return (s.acc.to_numpy()[:n][order], s.drho.to_numpy()[:n][order],
            s.mass.to_numpy()[:n][order], s.p.to_numpy()[:n][order])


def test_interface_state_conserves_momentum_and_leaves_one_phase_pairs_alone():
    rng = np.random.default_rng(7)
    arrays, phases = _air_water_set(rng)
    a, dr, m, p = _rates(arrays, phases, "acoustic_interface")
    a_mp, dr_mp, _, _ = _rates(arrays, phases, "multiphase")
    f = m[:, None] * a
    scale = np.abs(f).sum()
    assert np.ptp(p) > 0 and scale > 0
    assert np.all(np.abs(f.sum(axis=0)) <= 1e-12 * scale), (f.sum(axis=0), scale)
    # which particles have a neighbour of the other phase (support 2h)
    x, ph = arrays["x"], arrays["phase"]
    d = np.linalg.norm(x[:, None, :] - x[None, :, :], axis=2)
    mixed = ((d < 2.0 * 1.33 * DX) & (ph[:, None] != ph[None, :])).any(axis=1)
    assert 0 < mixed.sum() < len(x) / 2
    np.testing.assert_array_equal(a[~mixed], a_mp[~mixed])
    np.testing.assert_array_equal(dr[~mixed], dr_mp[~mixed])
    # at the interface the air is shielded from the water's pressure: its acceleration there
    # changes by orders of magnitude, not by round-off
    air_mixed = mixed & (ph == 1)
    change = np.linalg.norm(a[air_mixed] - a_mp[air_mixed], axis=1)
    assert np.median(change) > 1e-2 * np.median(np.linalg.norm(a_mp[air_mixed], axis=1))


@pytest.mark.parametrize("p_water,p_air", [(2000.0, 50.0), (-300.0, 800.0)])
def test_one_pair_meets_at_the_acoustic_interface_state(p_water, p_air):
    """Two particles, water at x = 0 and air at x = 0.7 h, given pressures through their
    densities (inverse Tait): the rates equal the eqs. 16-17 ones times the interface ratios."""
    phases = [water(80.0), air(150.0)]
    h = 1.33 * DX
    rho = [phases[0].density(p_water, 0.0), phases[1].density(p_air, 0.0)]
    arrays = fluid_arrays(np.array([[0.5, 0.5], [0.5 + 0.7 * h, 0.52]]),
                          np.array([[0.3, -0.1], [-1.0, 0.4]]), np.array(rho),
                          np.array([phases[0].rho0, phases[1].rho0]) * DX * DX,
                          np.full(2, h), [0, 1])
    a, dr, m, p = _rates(arrays, phases, "acoustic_interface", alpha=0.0)
    a_mp, dr_mp, _, _ = _rates(arrays, phases, "multiphase", alpha=0.0)
    np.testing.assert_allclose(p, [p_water, p_air], rtol=1e-9, atol=1e-6)
    z = np.array([ph.rho0 * ph.c0 for ph in phases])
    p_star = (z[1] * p[0] + z[0] * p[1]) / (z[0] + z[1])
    np.testing.assert_allclose(a, a_mp * (2.0 * p_star / (p[0] + p[1])), rtol=1e-10)
    np.testing.assert_allclose(dr, dr_mp * np.array([2 * z[1], 2 * z[0]]) / z.sum(), rtol=1e-10)
    np.testing.assert_allclose(m[0] * a[0], -m[1] * a[1], rtol=1e-10)


def test_one_phase_run_is_identical_under_both_formulations():
    runs = []
    for formulation in ("acoustic_interface", "multiphase"):
        sc = ts.dam_break(dx=0.1)
        sc.formulation = formulation
        sim = ts.Simulation(sc)
        sim.advance_to(0.05)
        runs.append((sim.steps, sim.particles()))
    assert runs[0][0] == runs[1][0] > 5
    for key in ("position", "velocity", "density", "pressure"):
        np.testing.assert_array_equal(runs[0][1][key], runs[1][1][key])
