"""Dam break (Koshizuka & Oka 1996 geometry: column a = 1 wide, 2a high, in a 4a x 4a tank)
against the package's reference data (taichi_sph/data/dam_break.json).

T = t sqrt(2 g / a) = t / scene.info['time_scale'], Z = surge front (max x of fluid) / a.
  - front within 0.07 of both inviscid references (Koshizuka & Oka's MPS curve, the PySPH
    delta-SPH curve) for 0.5 <= T <= 2.5, and never behind the experiment (slower: gate,
    friction) by more than 5 %;
  - column height at the left wall (max y of fluid with x < 2 dx) within 0.05 of PySPH's curve
    for T <= 2.5;
  - the front reaches the far wall and the run goes on to T = 6 without NaN or escape
    (Simulation raises SimulationError on either; positions are also checked here).
"""
import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph.core.solver import FLUID

DT_SAMPLE = 0.05  # sampling interval in units of T


def _run(dx, integrator, T_end):
    scene = ts.dam_break(dx=dx)
    scene.integrator = integrator
    a = scene.info["column_width"]
    tau = scene.info["time_scale"]
    sim = ts.Simulation(scene)
    rows = []
    sim.error = None
    for T in np.arange(0.0, T_end + 1e-9, DT_SAMPLE):
        try:
            sim.advance_to(T * tau)
        except ts.SimulationError as e:  # failed by test_runs_to_T6; the other tests use
            sim.error = e                # the rows so far
            break
        p = sim.particles()
        x = p["position"][p["kind"] == FLUID].astype(np.float64)
        assert np.all(np.isfinite(x)), sim.time
        at_wall = x[:, 0] < 2.0 * scene.dx
        rows.append(dict(T=sim.time / tau, Z=x[:, 0].max() / a,
                         H=(x[at_wall, 1].max() / a) if at_wall.any() else 0.0,
                         xmin=x.min(axis=0), xmax=x.max(axis=0)))
    return scene, sim, rows


@pytest.fixture(scope="module")
def symplectic_run():
    """dx = a/40 (40 particles across the column), to T = 6."""
    return _run(0.025, "symplectic", 6.0)


def _front_checks(rows, reference, tol=0.07):
    T = np.array([r["T"] for r in rows])
    Z = np.array([r["Z"] for r in rows])
    win = (T >= 0.5) & (T <= 2.5)
    assert win.sum() >= 35
    for name in ("koshizuka_oka_1996_mps", "pysph_deltasph_dx0.015"):
        ref = reference("dam_break")[name]
        zr = np.interp(T[win], ref["T"], ref["Z"])
        dev = Z[win] - zr
        k = np.abs(dev).argmax()
        assert np.abs(dev).max() <= tol, (name, T[win][k], Z[win][k], zr[k])
    return T, Z


@pytest.mark.slow
def test_surge_front_matches_inviscid_references(symplectic_run, reference):
    scene, sim, rows = symplectic_run
    _front_checks(rows, reference)


@pytest.mark.slow
def test_surge_front_never_behind_experiment(symplectic_run, reference):
    """Inviscid SPH runs ahead of the experiment; it must never be more than 5 % behind."""
    scene, sim, rows = symplectic_run
    exp = reference("dam_break")["koshizuka_oka_1996"]
    T = np.array([r["T"] for r in rows])
    Z = np.array([r["Z"] for r in rows])
    win = T <= max(exp["T"])
    ze = np.interp(T[win], exp["T"], exp["Z"])
    assert np.all(Z[win] >= 0.95 * ze), list(zip(T[win][Z[win] < 0.95 * ze],
                                                 Z[win][Z[win] < 0.95 * ze]))
    # and at the experiment's own points
    zrun = np.interp(exp["T"], T, Z)
    assert np.all(zrun >= 0.95 * np.array(exp["Z"]))


@pytest.mark.slow
def test_column_height_at_left_wall(symplectic_run, reference):
    scene, sim, rows = symplectic_run
    ref = reference("dam_break")["pysph_deltasph_dx0.015"]["column_height_at_left_wall_H"]
    T = np.array([r["T"] for r in rows])
    H = np.array([r["H"] for r in rows])
    win = T <= 2.5
    hr = np.interp(T[win], ref["T"], ref["H"])
    dev = H[win] - hr
    k = np.abs(dev).argmax()
    assert np.abs(dev).max() <= 0.05, (T[win][k], H[win][k], hr[k])
    # the column does fall: H drops by more than the tolerance over the window
    assert H[win][0] - H[win][-1] > 0.5


@pytest.mark.slow
def test_reaches_far_wall_without_escape(symplectic_run):
    scene, sim, rows = symplectic_run
    a = scene.info["column_width"]
    W, Ht = scene.tank.width, scene.tank.height
    assert rows[-1]["T"] >= 4.0 - 1e-9, sim.error   # well past the far-wall impact
    Z = np.array([r["Z"] for r in rows])
    assert Z.max() * a >= W - 2.0 * scene.dx  # the surge hit the far wall
    T = np.array([r["T"] for r in rows])
    assert T[np.argmax(Z * a >= W - 2.0 * scene.dx)] < 3.5
    # no escape: fluid stays in the tank (up to the penetration the solver's fault check allows)
    for r in rows:
        assert np.all(r["xmin"] >= -scene.h) and r["xmax"][0] <= W + scene.h, r["T"]
        assert r["xmax"][1] <= Ht + scene.h, r["T"]


@pytest.mark.slow
def test_runs_to_T6(symplectic_run):
    scene, sim, rows = symplectic_run
    assert sim.error is None, sim.error
    assert sim.time >= 6.0 * scene.info["time_scale"] - 1e-9
    assert rows[-1]["T"] >= 6.0 - 1e-9


@pytest.mark.slow
def test_predictor_corrector_front(reference):
    """The second integrator passes the front criterion too, at a coarser dx = a/30."""
    scene, sim, rows = _run(1.0 / 30.0, "predictor_corrector", 2.5)
    _front_checks(rows, reference)
