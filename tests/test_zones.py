"""Refinement zones (issue 6; docs/theory.md section 12): a particle spacing that varies by region,
h_i = h_factor dx_i, m_i = rho_i dx_i^2, pairs at h_ij = (h_i + h_j) / 2.

Seeding (lattices meet without gap or overlap, walls and bodies at the local spacing), the
neighbour grid's per-particle reach (every pair found, candidates per neighbour measured),
pair-force antisymmetry and momentum conservation with variable h, a still tank with a refined
box (single phase and air-water), the zhao1996 drop zoned vs uniform fine, oger2005's presets,
and bad input.
"""
import time

import numpy as np
import pytest
import taichi as ti

import taichi_sph as ts
from taichi_sph.scenes import library as scenes
from taichi_sph.scenes import zones
from taichi_sph.core import neighbours
from taichi_sph.core.eos import Phase, water
from taichi_sph.core.kernel import grad_np_wendland
from taichi_sph.scenes.seeding import build_particles
from taichi_sph.core.solver import BODY, FLUID, WALL
from taichi_sph.scenes.zones import Zone

from helpers import fluid_arrays, random_fluid, rates_once


def _tank(dx=0.05, zone_list=(), **changes):
    scene = ts.hydrostatic_tank(dx=dx)
    scene.zones = list(zone_list)
    scene.kernel, scene.h_factor = "wendland_c2", 1.5
    for k, v in changes.items():
        setattr(scene, k, v)
    return scene


NESTED = [Zone("mid", (0.6, 0.2), (1.4, 0.7), 0.025),
          Zone("inner", (0.8, 0.3), (1.2, 0.6), 0.0125),
          Zone("corner", (0.0, 0.0), (0.4, 0.3), 0.025)]   # touches two walls


def _nearest(x):
    d = np.hypot(x[:, None, 0] - x[None, :, 0], x[:, None, 1] - x[None, :, 1])
    np.fill_diagonal(d, np.inf)
    return d.min(axis=1), d.argmin(axis=1)


# ------------------------------------------------------------------------------ seeding
def test_lattices_meet_without_gap_or_overlap():
    """Three regions nested two deep plus a zone in a corner: the fluid volumes sum_i dx_i^2
    are the block's area, every particle's nearest neighbour is between 0.75 and 1 local
    spacing (0.75: a fine and a coarse particle across an edge, (dx_c + dx_f) / 2 apart
    diagonally less), each region holds its own spacing, m = rho dx^2, h = h_factor dx."""
    scene = _tank(zone_list=NESTED, info={"depth": 0.9, "relax_zones": False})
    scene.validate()
    a, info = build_particles(scene)
    fl = a["kind"] == FLUID
    x, d = a["x"], a["h"] / scene.h_factor
    assert np.sum(d[fl] ** 2) == pytest.approx(2.0 * 0.9, rel=1e-12)
    np.testing.assert_allclose(a["mass"][fl], a["rho"][fl] * d[fl] ** 2, rtol=1e-12)
    np.testing.assert_allclose(d[fl], zones.spacing_at(scene, x[fl]), rtol=1e-12)
    assert info["per_spacing"] == {"0.0125": 768, "0.025": 448 + 192, "0.05": 512}
    nn, j = _nearest(x[fl])
    local = np.maximum(d[fl], d[fl][j])
    assert nn.min() / local[np.argmin(nn)] > 0.74
    assert np.all(nn <= d[fl] * (1 + 1e-9))


def test_walls_take_the_local_spacing():
    """The wall next to the corner zone is that zone's lattice continued, to the same
    thickness (3 far-field spacings) as elsewhere: wall volumes fill the wall band exactly,
    and wall particles below / left of the corner zone have its spacing."""
    scene = _tank(zone_list=NESTED, info={"relax_zones": False})
    a, info = build_particles(scene)
    w = a["kind"] == WALL
    T = 3 * scene.dx
    W, H = scene.tank.width, scene.tank.height
    band = (W + 2 * T) * (H + 2 * T) - W * H
    assert np.sum(a["vol"][w]) == pytest.approx(band, rel=1e-12)
    xw, dw = a["x"][w], np.sqrt(a["vol"][w])
    np.testing.assert_allclose(a["h"][w], scene.h_factor * dw, rtol=1e-12)
    under = (xw[:, 0] > 0.0) & (xw[:, 0] < 0.4) & (xw[:, 1] < 0.0)
    left = (xw[:, 1] > 0.0) & (xw[:, 1] < 0.3) & (xw[:, 0] < 0.0)
    corner = (xw[:, 0] < 0.0) & (xw[:, 1] < 0.0)
    assert np.allclose(dw[under | left | corner], 0.025)
    assert np.allclose(dw[~(under | left | corner)], 0.05)
    assert under.sum() == round(0.4 / 0.025) * round(T / 0.025)
    nn, _ = _nearest(xw)
    assert nn.min() >= 0.75 * 0.025 - 1e-12


def test_body_seeded_at_the_finest_zone_it_overlaps():
    scene = scenes.oger2005(resolution="coarse", air=False)
    a, info = build_particles(scene)
    b = a["kind"] == BODY
    assert b.sum() > 0
    np.testing.assert_allclose(a["vol"][b], 0.0125 ** 2, rtol=1e-12)
    np.testing.assert_allclose(a["h"][b], 1.5 * 0.0125, rtol=1e-12)
    assert info["dx_min"] == pytest.approx(0.0125)


def test_relaxation_makes_the_zone_edges_consistent():
    """sum_j V_j grad W_ij (what a constant pressure turns into a force through the
    (P_i + P_j) term) at the fluid particles of a still tank with the nested zones: the
    relaxation at seeding takes its largest value (in units of 1/h_i) down from ~0.2 to a few
    per cent, moves no particle by more than 2 local spacings and clumps none."""
    def consistency(relax):
        scene = _tank(zone_list=NESTED, info={"relax_zones": relax})
        a, _ = build_particles(scene)
        x, h = a["x"], a["h"]
        fl = a["kind"] == FLUID
        vol = np.where(fl, (a["h"] / scene.h_factor) ** 2, a["vol"])
        r = x[:, None, :] - x[None, :, :]
        d = np.hypot(r[..., 0], r[..., 1])
        hij = 0.5 * (h[:, None] + h[None, :])
        g = ((grad_np_wendland(d, hij) * vol[None, :])[..., None] * r).sum(axis=1)
        deep = fl & (x[:, 1] < 0.9 - 2.0 * scene.h)
        return np.hypot(*g[deep].T) * h[deep], x[fl], a["h"][fl] / scene.h_factor
    e0, x0, d0 = consistency(False)
    e1, x1, d1 = consistency(True)
    assert e0.max() > 0.15
    assert e1.max() < 0.2 * e0.max(), (e0.max(), e1.max())
    assert np.sqrt(np.mean(e1 ** 2)) < 0.1 * np.sqrt(np.mean(e0 ** 2))
    assert np.max(np.hypot(*(x1 - x0).T) / d0) < 2.0
    nn, j = _nearest(x1)
    assert np.min(nn / np.maximum(d1, d1[j])) > 0.6


# ------------------------------------------------------------------------------ neighbour grid
def _brute_pairs(p, h, scale=1.0):
    """Per particle, the particles closer than scale (h_i + h_j): fluid and boundary for a
    fluid particle, fluid only for a boundary one (what its neighbour list holds)."""
    x = p["position"].astype(np.float64)
    d = np.hypot(x[:, None, 0] - x[None, :, 0], x[:, None, 1] - x[None, :, 1])
    np.fill_diagonal(d, np.inf)
    near = d < scale * (h[:, None] + h[None, :])
    fluid = p["kind"] == FLUID
    near[~fluid] &= fluid[None, :]
    return near.sum(axis=1)


def test_every_pair_found_with_few_candidates():
    """With variable h the grid has cells on the finest support and each particle its own
    reach (grid.py): every pair closer than h_i + h_j is scanned (brute force), and in the
    finest zone the candidates per neighbour stay within 1.75 times the uniform grid's ~2
    (3.4: the bound is kept per 2 x 2 cells, and this finest zone is small), where cells
    on the largest support would scan 4^2 = 16 times too many (2:1:... with a 4:1 range).
    Without a skin: the reach bound itself (a skin adds its own candidates, the next test)."""
    scene = _tank(zone_list=NESTED, neighbour_skin=0.0)
    sim = ts.Simulation(scene)
    cand, pairs, big_cells = neighbours.neighbour_stats(sim.solver)
    p = sim.particles()
    h = sim.arrays["h"]
    np.testing.assert_array_equal(pairs, _brute_pairs(p, h))
    dx = h / scene.h_factor
    fine = np.isclose(dx, 0.0125) & (p["kind"] == FLUID)
    ratio = cand[fine].sum() / pairs[fine].sum()
    old = big_cells[fine].sum() / pairs[fine].sum()
    coarse = np.isclose(dx, 0.05) & (p["kind"] == FLUID)
    print(f"candidates per neighbour, finest zone: {ratio:.2f} (cells on the largest support: "
          f"{old:.2f}); far field: {cand[coarse].sum() / pairs[coarse].sum():.2f} "
          f"({big_cells[coarse].sum() / pairs[coarse].sum():.2f})")
    assert ratio < 3.5
    assert old > 4 * ratio


@pytest.mark.parametrize("skin", [0.1, 0.5])
def test_lists_hold_every_pair_within_the_skin(skin):
    """A list built with a skin S holds every particle within h_i + h_j + S (brute force),
    4:1 zones: the reach and the band radii of the bound (grid.py) carry S, or the pairs
    between a fine and a coarse particle in the outer S would be missed.  Lattice pairs sit
    exactly on that radius, so the list length lies between the brute counts at (1 -+ 1e-5)
    of it."""
    scene = _tank(zone_list=NESTED, neighbour_skin=skin)
    sim = ts.Simulation(scene)
    s, p, h = sim.solver, sim.particles(), sim.arrays["h"]
    n = s.n
    order = np.argsort(s.pid.to_numpy()[:n])
    listed = (s.ncount.to_numpy()[:n] + s.nbcount.to_numpy()[:n])[order]
    S = skin * 2.0 * h.min()
    x = p["position"].astype(np.float64)
    d = np.hypot(x[:, None, 0] - x[None, :, 0], x[:, None, 1] - x[None, :, 1])
    np.fill_diagonal(d, np.inf)
    fluid = p["kind"] == FLUID
    counts = []
    for scale in (1.0 - 1e-5, 1.0 + 1e-5):
        near = d < scale * (h[:, None] + h[None, :] + S)
        near[~fluid] &= fluid[None, :]
        counts.append(near.sum(axis=1))
    assert np.all(listed >= counts[0]) and np.all(listed <= counts[1])


@pytest.mark.parametrize("zoned,integrator", [(False, "symplectic"), (True, "symplectic"),
                                               (False, "predictor_corrector")])
def test_lists_kept_over_steps_still_hold_every_pair(zoned, integrator):
    """Neighbour skin (core/neighbours.py): lists kept over several steps, rebuilt only when
    a pair they lack would come inside the support, still hold every pair inside the
    support at the current positions (brute force), in a tank driven sideways at 3 g
    (uniform h, and the 4:1 zones; both integrators): every 20th step that kept its lists, and every last
    step before a rebuild (where the lists are oldest); and they were both kept and
    rebuilt, or the test would not test the skin.  The lattice puts pairs exactly at the
    support's edge, where float32 and float64 part: the count must lie between the brute
    counts at (1 -+ 1e-5) of the support."""
    scene = _tank(zone_list=NESTED if zoned else (), neighbour_skin=0.1,
                  gravity=(30.0, -9.81), gravity_ramp=0.0, integrator=integrator)
    sim = ts.Simulation(scene)
    builds, checked, last, k = [0], 0, None, -1

    def check(pairs, p, h):
        assert np.all(pairs >= _brute_pairs(p, h, 1.0 - 1e-5))
        assert np.all(pairs <= _brute_pairs(p, h, 1.0 + 1e-5))

    while k < 239 or (builds[-1] < 2 and k < 1199):  # 240 steps, more until two builds
        k += 1
        sim.step()
        builds.append(sim.solver.list_builds)
        if builds[-1] != builds[-2]:  # rebuilt: the step before was the lists' last
            if last is not None:
                check(*last)
                checked += 1
            last = None
            continue
        last = (neighbours.neighbour_stats(sim.solver)[1], sim.particles(), sim.arrays["h"])
        if k % 20 == 19:
            check(*last)
            checked += 1
    kept = sum(b1 == b0 for b0, b1 in zip(builds, builds[1:]))
    print(f"zoned={zoned} {integrator}: {builds[-1]} list builds in {k + 1} steps, "
          f"{checked} checks")
    assert kept >= 120 and builds[-1] >= 2 and checked >= 5


def test_the_looks_spend_at_most_a_build_between_builds():
    """The missing-pair look's rent-or-buy rule (core/neighbours.py): a step looks only while
    the looks since the last build have evaluated fewer distances than that build did.  A
    dam break (uniform h, symplectic, the default skin) looks on most steps once its front
    particles are past S/2; step by step, every look comes after a spending below the build's,
    and the cap is reached (the rule acts), while the lists are still kept over most steps.
    Wrong spending (never reset at a build, or not counted) fails one of the two."""
    sc = ts.dam_break(dx=0.02)
    sc.t_end = 1e9
    sim = ts.Simulation(sc)
    s = sim.solver
    prev = (int(s.look_spent[None]), int(s.build_spent[None]), s.list_builds)
    looked = capped = kept = 0
    for _ in range(600):
        sim.step()
        now = (int(s.look_spent[None]), int(s.build_spent[None]), s.list_builds)
        if now[2] == prev[2]:
            kept += 1
            if now[0] > prev[0]:  # this step looked: the spending before it was below a build
                looked += 1
                assert prev[0] < prev[1], (prev, now)
        else:
            assert now[0] == 0  # a build resets the spending
            capped += prev[0] >= prev[1]
        prev = now
    assert looked >= 20 and capped >= 1 and kept >= 400, (looked, capped, kept)


@ti.kernel
def _decide(s: ti.template(), n: ti.i32, back: ti.f64, look: ti.template()):
    s.f_decide_rebuild(n, back, look)


def _missing_pair(x_ref, x, xm, h, fluid, S, eps):
    """Brute force: some pair not listed at the build (x_ref: |r| >= h_i + h_j + S) inside
    the support now, at x or at the midpoint xm (|r| < h_i + h_j), boundary pairs aside;
    eps > 0 widens both tests (a pair a rounding away counts as missing), eps < 0 narrows
    them."""
    def dist(p):
        return np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
    s2 = h[:, None] + h[None, :]
    unlisted = dist(x_ref) >= (s2 + S) * (1.0 - eps)
    inside = np.minimum(dist(x), dist(xm)) < s2 * (1.0 + eps)
    pair = unlisted & inside & (fluid[:, None] | fluid[None, :])
    np.fill_diagonal(pair, False)
    return bool(pair.any())


@pytest.mark.parametrize("zoned", [False, True])
def test_the_rebuild_decision_against_brute_force(zoned):
    """f_decide_rebuild (core/neighbours.py) on lists built at x_ref (a jittered tank),
    then every particle (fluid, wall) moved by a common motion past S/2 plus its own, up to
    0.05-1.0 S, and, for the symplectic density pass's midpoint x - back v, back v likewise:
    the symplectic rule (the missing-pair look) keeps the lists exactly when brute force
    finds no pair the lists lack inside the support, at x or at the midpoint (uniform h and
    the 4:1 zones, h_ij of each pair).  Both outcomes must occur, so that the look is
    tested both ways; then one particle moved 1.5 S towards one it does not list, at x and
    at the midpoint only.  A look that never finds the missing pair, that misses the
    midpoint, or a 'listed' test wider than the build's fails here, where
    test_lists_kept_over_steps_still_hold_every_pair did not tell them.  Below S/2 nothing
    is looked at and the lists are kept; the predictor-corrector (no look) rebuilds past
    S/2."""
    scene = _tank(zone_list=NESTED if zoned else (), neighbour_skin=0.1)
    sim = ts.Simulation(scene)
    s, n = sim.solver, sim.solver.n
    S = float(s.prm.skin_length[None])
    rng = np.random.default_rng(3)
    # off the lattice (on it, the pairs the lists lack are 2 S beyond them), lists rebuilt
    x = s.x.to_numpy()
    x[:n] += rng.uniform(-0.1, 0.1, (n, 2)) * s.h.to_numpy()[:n, None]
    s.x.from_numpy(x)
    s.rebuild_grid()
    x_ref = s.x_ref.to_numpy()[:n].astype(np.float64)
    h = s.h.to_numpy()[:n].astype(np.float64)
    fluid = s.phase.to_numpy()[:n] >= 0
    x_all, v_all = s.x.to_numpy(), s.v.to_numpy()

    def shifted(scale):
        r = rng.uniform(0.0, scale * S, n)
        a = rng.uniform(0.0, 2.0 * np.pi, n)
        return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)

    def decide(d, dm, look=True):
        x, v = x_all.copy(), v_all.copy()
        x[:n] = x_ref + d
        v[:n] = dm  # back = 1: the midpoint is x - v
        s.x.from_numpy(x)
        s.v.from_numpy(v)
        s.look_spent[None] = 0  # each trial may look (the rent-or-buy rule aside)
        _decide(s, n, 1.0, look)
        return int(s.rebuild_now[None]), int(s.n_far[None])

    outcomes = set()
    for trial, spread in enumerate((0.05, 0.2, 0.4, 0.6, 0.8, 1.0) * 2):
        # a flow: a common motion past S/2 and each particle's own, up to `spread` S; the
        # midpoint's likewise, so that nothing moves beyond CHECK_UP_TO S
        common = np.array([rng.uniform(0.55, 0.65), rng.uniform(-0.1, 0.1)]) * S
        d = common + shifted(spread)
        dm = rng.uniform(-0.1, 0.1, 2) * S + shifted(min(spread / 2, 0.2))
        got, far = decide(d, dm)
        xm = x_ref + d - dm
        strict = _missing_pair(x_ref, x_ref + d, xm, h, fluid, S, -1e-4)
        loose = _missing_pair(x_ref, x_ref + d, xm, h, fluid, S, 1e-4)
        assert far > 0 and float(s.moved[None]) <= neighbours.CHECK_UP_TO * S
        assert (got == 1) if strict else (got == 0 or loose), (trial, got, strict, loose)
        outcomes.add(got)
    assert outcomes == {0, 1}, outcomes
    # one fluid particle moved 1.5 S towards a fluid particle it does not list (2 h_ij + S
    # to 2 h_ij + 1.4 S apart), the others still: at x, or at the midpoint only
    r = np.hypot(*(x_ref[:, None] - x_ref[None]).transpose(2, 0, 1))
    s2 = h[:, None] + h[None, :]
    band = (r > (s2 + S) * 1.001) & (r < s2 + 1.4 * S) & fluid[:, None] & fluid[None, :]
    i, j = np.argwhere(band)[0]
    u = (x_ref[j] - x_ref[i]) / r[i, j]
    d, none = np.zeros((n, 2)), np.zeros((n, 2))
    d[i] = 1.5 * S * u
    assert decide(d, none) == (1, 1)     # inside the support at x
    assert decide(none, -d) == (1, 1)    # at x - back v only
    # all within S/2, at x and at the midpoint: kept without a look
    assert decide(shifted(0.24), shifted(0.24)) == (0, 0)
    # the predictor-corrector's S/2 rule: rebuilt as soon as one particle is past S/2
    d = np.zeros((n, 2))
    d[0] = (0.6 * S, 0.0)
    assert decide(d, np.zeros((n, 2)), look=False)[0] == 1
    assert decide(d * 0.8, np.zeros((n, 2)), look=False)[0] == 0


def test_the_look_scans_as_far_as_the_motion():
    """Two fluid particles alone, 2 h + 3.5 S apart at the list build and three cells apart
    (the lists' own scan, R = 2 cells, does not reach), each moved 1.9 S towards the other:
    now inside the support, a pair the lists lack, which only a look reaching 2 moved
    further than the lists finds (grid.reach_beyond in f_find_missing_pair)."""
    h, S = 0.015, 0.003
    cell = (2.0 * h + S) / 2.0
    x0 = 0.5 - 0.5 % cell + 0.9 * cell  # near the right end of a cell: j is 3 cells on
    x = np.array([[x0, 0.5], [x0 + 2.0 * h + 3.5 * S, 0.5]])
    arrays = fluid_arrays(x, np.zeros((2, 2)), np.full(2, 1000.0), np.full(2, 0.1),
                          np.full(2, h), [0, 0])
    s = rates_once(arrays, [water(40.0)], "standard", cell, dict(skin_length=S),
                   n_cells=8192)
    x_ref = s.x_ref.to_numpy()[:2]
    c = np.floor((x_ref[:, 0] - s.grid.geom[0]) / cell)
    assert abs(c[1] - c[0]) == s.grid.R + 1 and s.ncount.to_numpy()[:2].tolist() == [0, 0]
    order = np.argsort(x_ref[:, 0])  # the solver's order (re-ordered by cell)
    xs = s.x.to_numpy()
    xs[order[0], 0] += 1.9 * S
    xs[order[1], 0] -= 1.9 * S
    s.x.from_numpy(xs)
    _decide(s, 2, 0.0, True)
    assert (s.rebuild_now[None], s.n_far[None], s.missing[None]) == (1, 2, 1)


# ------------------------------------------------------------------------------ conservation
def _fluid_set(rng, spacing):
    """Fluid particles on the lattices of a zoned unit box (spacings 0.04 / 0.02 / 0.01,
    nested), perturbed, with random velocities and densities."""
    scene = ts.Scene("box", ts.Tank(1.0, 1.0), [ts.Block("water", (0.0, 0.0), (1.0, 1.0))],
                     [water(40.0)], dx=spacing,
                     zones=[Zone("a", (0.24, 0.24), (0.8, 0.8), spacing / 2),
                            Zone("b", (0.4, 0.4), (0.64, 0.64), spacing / 4)],
                     kernel="wendland_c2", info={"relax_zones": False})
    x, ph, d = zones.fluid_lattice(scene)
    x = x + rng.uniform(-0.2, 0.2, x.shape) * d[:, None]
    phases = [water(40.0), Phase("oil", 800.0, 30.0, 7.0)]
    return random_fluid(rng, x, d, phases, (x[:, 1] > 0.5).astype(np.int32), 1.5 * d), phases


def _loaded(arrays, phases, formulation, kernel, s=None):
    """The rates once through the zoned grid (cells on the finest support, variable h)."""
    return rates_once(arrays, phases, formulation, arrays["h"].min() * (1 + 1e-5),
                      dict(alpha=0.1, delta=0.1, background_pressure=500.0), solver=s,
                      n_cells=16384, variable_h=True, delta_on=True, kernel=kernel)


@pytest.mark.parametrize("kernel", ["wendland_c2", "cubic_spline"])
@pytest.mark.parametrize("formulation", ["standard", "multiphase"])
def test_momentum_conserved_across_zones(formulation, kernel):
    """sum_i m_i a_i = 0 to round-off over a fluid on three nested lattices (4:2:1), two
    phases, pressure and artificial viscosity active, through the zoned grid."""
    rng = np.random.default_rng(7)
    arrays, phases = _fluid_set(rng, 0.04)
    n = len(arrays["x"])
    s = _loaded(arrays, phases, formulation, kernel)
    f = s.mass.to_numpy()[:n, None] * s.acc.to_numpy()[:n]
    scale = np.abs(f).sum()
    assert scale > 0 and np.ptp(s.h.to_numpy()[:n]) > 0
    assert np.all(np.abs(f.sum(axis=0)) <= 1e-12 * scale), (f.sum(axis=0), scale)


@pytest.mark.parametrize("kernel", ["wendland_c2", "cubic_spline"])
def test_pair_force_antisymmetric_with_variable_h(kernel):
    """Two particles of spacings 0.02 and 0.01 (h 1:2), at distances across the whole
    support and in every direction: m_i a_i = -m_j a_j to round-off."""
    rng = np.random.default_rng(11)
    phases = [water(40.0)]
    worst = 0.0
    s = None
    for _ in range(40):
        hs = np.array([0.03, 0.015])
        r = rng.uniform(0.05, 1.99) * hs.mean()
        th = rng.uniform(0, 2 * np.pi)
        x = np.array([[0.5, 0.5], [0.5 + r * np.cos(th), 0.5 + r * np.sin(th)]])
        v = rng.normal(0, 1.0, (2, 2))
        rho = 1000.0 * (1 + rng.uniform(-0.01, 0.01, 2))
        arrays = fluid_arrays(x, v, rho, 1000.0 * (hs / 1.5) ** 2, hs, np.zeros(2))
        s = _loaded(arrays, phases, "multiphase", kernel, s)
        pid = s.pid.to_numpy()[:2]
        f = (s.mass.to_numpy()[:2, None] * s.acc.to_numpy()[:2])[np.argsort(pid)]
        assert np.abs(f[0]).sum() > 0
        worst = max(worst, np.abs(f[0] + f[1]).max() / np.abs(f[0]).max())
    assert worst < 1e-13, worst


# ------------------------------------------------------------------------------ still tanks
def _nearest_ratio(x, d, sel):
    """min over the particles sel of (distance to the nearest particle) / (mean spacing of
    the two)."""
    idx = np.nonzero(sel)[0]
    r = np.hypot(x[idx, None, 0] - x[None, :, 0], x[idx, None, 1] - x[None, :, 1])
    r[np.arange(len(idx)), idx] = np.inf
    j = r.argmin(axis=1)
    return float(np.min(r.min(axis=1) / (0.5 * (d[idx] + d[j]))))


def _edge_distance(x, lo, hi):
    """Distance of each point to the boundary of the box [lo, hi]."""
    ox = np.maximum(np.maximum(lo[0] - x[:, 0], x[:, 0] - hi[0]), 0.0)
    oy = np.maximum(np.maximum(lo[1] - x[:, 1], x[:, 1] - hi[1]), 0.0)
    inn = np.minimum.reduce([x[:, 0] - lo[0], hi[0] - x[:, 0], x[:, 1] - lo[1], hi[1] - x[:, 1]])
    return np.where((ox > 0) | (oy > 0), np.hypot(ox, oy), inn)


def _still_tank_checks(scene, sim, box, level, ref, rho_ref, t_settled, samples, label,
                       interface=None):
    """Step through `samples`; after t_settled: depth-binned pressure of phase 0 (bins of the
    far-field spacing over the box and 2 h of transition each side; all spacings together,
    then each spacing alone) within 3 % of the hydrostatic ref(y), at least 3 h under the
    surface `level`; speeds within 2 h of the box edges below 1 % of their phase's sound
    speed.  At every sample: the nearest pair of a particle within 2 h of the box edges (and,
    given `interface`, farther than 2 h from it) above 0.5 (mean) spacing."""
    nf = sim.info["n_fluid"]
    d = sim.arrays["h"] / scene.h_factor
    c0 = np.array([ph.c0 for ph in scene.phases])
    hc = scene.h
    lo, hi = box.lo, box.hi
    worst = {"p": 0.0, "v": 0.0, "nn": np.inf}
    t0 = time.perf_counter()
    for t in samples:
        sim.advance_to(t)
        p = sim.particles()
        x = p["position"].astype(np.float64)
        edge = np.zeros(len(x), bool)
        edge[:nf] = _edge_distance(x[:nf], lo, hi) < 2.0 * hc
        if interface is not None:
            edge[:nf] &= np.abs(x[:nf, 1] - interface) > 2.0 * hc
        worst["nn"] = min(worst["nn"], _nearest_ratio(x, d, edge))
        if sim.time < t_settled:
            continue
        xf, P, v = x[:nf], p["pressure"][:nf].astype(np.float64), p["velocity"][:nf]
        ph = p["phase"][:nf]
        e = edge[:nf]
        worst["v"] = max(worst["v"], float(np.max(np.hypot(*v[e].T) / c0[ph[e]])))
        cols = (ph == 0) & (xf[:, 0] > lo[0] - 2 * hc) & (xf[:, 0] < hi[0] + 2 * hc) \
            & (xf[:, 1] < level - 3.0 * hc)
        rows = np.floor(xf[:, 1] / scene.dx).astype(int)
        for sel in (cols, cols & np.isclose(d[:nf], box.dx), cols & np.isclose(d[:nf], scene.dx)):
            for r in np.unique(rows[sel]):
                s = sel & (rows == r)
                err = abs(P[s].mean() - ref(xf[s, 1]).mean()) / rho_ref
                worst["p"] = max(worst["p"], err)
    print(f"{label}: {sim.info['n_total']} particles, {sim.steps} steps, "
          f"{time.perf_counter() - t0:.1f} s: max binned pressure error {worst['p']:.4f} of "
          f"rho g H, max speed at the box edges {worst['v']:.2e} c0, nearest pair "
          f"{worst['nn']:.3f} spacings")
    assert worst["p"] < 0.03
    assert worst["v"] < 0.01
    assert worst["nn"] > 0.5
    return worst


@pytest.mark.slow
def test_still_tank_with_a_refined_box():
    """Hydrostatic tank (depth 0.9, width 2, gravity ramped in over 0.3 s), far field
    dx = 0.05, a box (0.6..1.4) x (0.2..0.7) at 0.025 in the middle of the water; Wendland C2,
    h = 1.5 dx_i, delta-SPH less its hydrostatic part.  From 0.5 s to 1.0 s: pressure across
    the transition within 3 % of rho g (H - y), no current above 1 % of c0 at the box edges;
    no clumping at any time."""
    box = Zone("box", (0.6, 0.2), (1.4, 0.7), 0.025)
    scene = _tank(zone_list=[box], t_end=1.0, delta=0.1, delta_hydrostatic=True)
    sim = ts.Simulation(scene)
    H, rho, g = 0.9, 1000.0, 9.81
    _still_tank_checks(scene, sim, box, H, lambda y: rho * g * (H - y), rho * g * H, 0.5,
                       np.arange(0.05, 1.0 + 1e-9, 0.05), "still tank, refined box")


@pytest.mark.slow
def test_air_water_tank_with_a_refined_box():
    """air_water_tank (water 0.5 under air 0.5, 1 m wide, 775:1), far field dx = 0.05, a box
    (0.3..0.7)^2 at 0.025 across the interface; Wendland C2, h = 1.5 dx_i.  From 0.3 s to
    0.6 s: water pressure across the transition within 3 % of hydrostatic, no current at the
    box edges above 1 % of each phase's sound speed; no clumping at the transition.  (At the
    interface itself the first air row pairs up to ~0.55 spacing in the first 0.1 s with or
    without zones -- a uniform tank at 0.05 does the same -- so the clumping check leaves out
    2 h each side of it.)"""
    scene = scenes.air_water_tank(dx=0.05, t_end=0.6)
    box = Zone("box", (0.3, 0.3), (0.7, 0.7), 0.025)
    scene.zones, scene.kernel, scene.h_factor = [box], "wendland_c2", 1.5
    sim = ts.Simulation(scene)
    g, d, top = 9.81, 0.5, 1.0
    rw, ra = scene.phase("water").rho0, scene.phase("air").rho0
    _still_tank_checks(scene, sim, box, d, lambda y: ra * g * (top - d) + rw * g * (d - y),
                       rw * g * d, 0.3, np.arange(0.05, 0.6 + 1e-9, 0.05),
                       "air-water tank, refined box", interface=d)


# ------------------------------------------------------------------------------ wedge drops
def _zhao(zoned):
    """zhao1996 at dx = 0.01 (the wedge seeded at 0.01 and 2 dx above the water in both);
    zoned: 0.01 in a box around the wedge and the impact area (0.5 m under the surface,
    0.45 m each side of the chines), 0.02 elsewhere.  Both with
    the zoned scenes' numerics (Wendland C2, h = 1.5 dx, delta-SPH less its hydrostatic part)
    and a tank 1.46 high (a whole number of 0.02 spacings; there is no air)."""
    scene = scenes.zhao1996(dx=0.01)
    scene.tank.height = 1.46
    scene.kernel, scene.h_factor, scene.delta_hydrostatic = "wendland_c2", 1.5, True
    if zoned:
        scene.dx = 0.02
        scene.zones = [Zone("impact", (0.5, 0.5), (1.9, 1.4), 0.01)]
    return scene


@pytest.mark.slow
def test_zhao1996_zoned_matches_uniform_fine():
    """Mean deceleration (fluid force / mass) of the zoned drop within 5 % of the uniform
    fine one over the two halves of the impact, 0-10 ms and 10-20 ms after contact (the rise
    and the peak); particle counts, wall times (after the first step, which compiles) and
    the peaks of 1 ms and 2 ms means printed.  Why means over windows and not a peak: the
    raw series carries acoustic noise of +-20 % with a period of a few ms, whose highest
    sample moves with any change -- even of round-off: the 2 ms-mean peak of the uniform run
    was 106.4 m/s^2 at 13.6 ms in one build and 117.0 at 18.9 ms in another that changed the
    symplectic density update, while the window means moved by < 2 %."""
    out = {}
    for zoned in (False, True):
        scene = _zhao(zoned)
        sim = ts.Simulation(scene)
        sim.step()
        tw = time.perf_counter()
        sim.advance_to(scene.t_end)
        wall = time.perf_counter() - tw
        h = sim.bodies()["wedge"]
        t = h["time"] - scene.info["contact_time"]
        a = h["force"][:, 1] / 241.0
        means = []
        for lo, hi in ((0.0, 10e-3), (10e-3, 20e-3)):
            m = (t >= lo) & (t < hi)
            means.append(np.trapezoid(a[m], t[m]) / (t[m][-1] - t[m][0]))
        peaks = []
        for wms in (1, 2):
            w = max(1, int(round(wms * 1e-3 / np.median(np.diff(t)))))
            sm = np.convolve(a, np.ones(w) / w, mode="same")
            peaks.append(f"{sm.max():.1f} at {t[np.argmax(sm)] * 1e3:.1f} ms ({wms} ms mean)")
        out[zoned] = (means, sim.info["n_total"])
        print(f"zhao1996 {'zones 0.01/0.02' if zoned else 'uniform 0.01   '}: mean "
              f"{means[0]:.1f} m/s^2 over 0-10 ms, {means[1]:.1f} over 10-20 ms; peak "
              f"{'; '.join(peaks)}; {sim.info['n_total']} particles, {sim.steps} steps, "
              f"{wall:.1f} s")
    assert out[True][1] < 0.5 * out[False][1]
    for zoned_mean, fine_mean in zip(out[True][0], out[False][0]):
        assert zoned_mean == pytest.approx(fine_mean, rel=0.05)
    assert out[False][0][1] > 60.0  # the peak of the impact lies in the second window


# ------------------------------------------------------------------------------ oger2005
@pytest.mark.slow
def test_oger2005_resolutions():
    """Zoned by default with `resolution` presets (dx: the finest spacing); `paper` seeds
    about the paper's 230,000 particles; the parameter is listed by `taichi-sph scenes`."""
    names = [p for p, *_ in scenes.scene_parameters("oger2005")]
    assert "resolution" in names and "zones" in names and "dx" in names
    sc = scenes.oger2005(resolution="paper")
    assert [z.dx for z in sc.zones] == [0.005, 0.0025] and sc.dx == 0.01
    x, _, d = zones.fluid_lattice(sc)  # air and water (relaxation skipped: it is slow here)
    body = sc.bodies[0]
    layers = 3
    n = ((~body.covers(x, d)).sum() + len(zones.tank_walls(sc, layers)[0])
         + len(body.particles(zones.body_spacing(sc, body), layers)[0]))
    print(f"oger2005 resolution=paper: {n} particles")
    assert 220_000 < n < 240_000, n
    coarse = scenes.oger2005(resolution="coarse", air=False)
    coarse.validate()
    _, info = build_particles(coarse)
    assert info["n_total"] < 8000
    assert scenes.oger2005(dx=0.02, air=False).zones[1].dx == 0.02
    assert not scenes.oger2005(resolution="coarse", zones=False).zones
    with pytest.raises(ts.SceneError, match="resolution"):
        scenes.oger2005(resolution="huge")


# ------------------------------------------------------------------------------ bad input
def _bad(zone_list, match, **changes):
    scene = _tank(zone_list=zone_list, **changes)
    with pytest.raises(ts.SceneError, match=match) as e:
        ts.Simulation(scene)
    return e.value


def test_overlap_without_nesting(no_kernels):
    e = _bad([Zone("a", (0.4, 0.2), (1.0, 0.6), 0.025), Zone("b", (0.8, 0.4), (1.4, 0.8), 0.025)],
             "overlap without nesting")
    assert e.parameter == "zones[b]" and "'a'" in str(e)
    _bad([Zone("a", (0.4, 0.2), (1.0, 0.6), 0.025), Zone("a2", (0.4, 0.2), (1.0, 0.6), 0.025)],
         "the same box")


def test_spacing_ratio_above_two(no_kernels):
    e = _bad([Zone("fine", (0.6, 0.2), (1.4, 0.6), 0.0125)], "factor 2")
    assert e.parameter == "zones[fine].dx" and "far field" in str(e)
    # nested 2:1 twice, but the inner zone shares an edge with its parent's, so it touches
    # the far field at 4:1
    e = _bad([Zone("mid", (0.6, 0.2), (1.4, 0.6), 0.025),
              Zone("inner", (0.6, 0.3), (1.0, 0.5), 0.0125)], "factor 2")
    assert e.parameter == "zones[inner].dx"
    # a zone coarser than the far field is refused too
    e = _bad([Zone("coarse", (0.4, 0.2), (0.8, 0.6), 0.1)], "at most the far-field spacing")
    assert e.parameter == "zones[coarse].dx"


def test_zones_meeting_where_a_finer_one_ends_pass_the_grading(no_kernels):
    """'inner' (2:1 in 'mid') reaches mid's right edge, where the sibling 'beyond' (2:1 too)
    abuts mid: every region it touches is within a factor 2.  The line x = 1.0 where mid and
    beyond meet is strictly inside neither, so a grading sample there (at the end of inner's
    top and bottom edges) found the far field (4:1) and refused the zones."""
    scene = _tank(zone_list=[Zone("mid", (0.2, 0.2), (1.0, 1.0), 0.025),
                             Zone("inner", (0.6, 0.4), (1.0, 0.8), 0.0125),
                             Zone("beyond", (1.0, 0.2), (1.4, 1.0), 0.025)])
    zones.validate(scene)
    # the same inner zone with no zone beyond does touch the far field at 4:1
    scene.zones = scene.zones[:2]
    with pytest.raises(ts.SceneError, match="factor 2") as e:
        zones.validate(scene)
    assert e.value.parameter == "zones[inner].dx" and "far field" in str(e.value)


def test_zone_outside_the_tank(no_kernels):
    e = _bad([Zone("out", (1.8, 0.2), (2.2, 0.6), 0.025)], "inside the tank")
    assert e.parameter == "zones[out]"
    _bad([Zone("neg", (-0.1, 0.2), (0.4, 0.6), 0.025)], "inside the tank")


def test_zone_off_the_lattice(no_kernels):
    e = _bad([Zone("odd", (0.61, 0.2), (1.41, 0.6), 0.025)], "lattice lines")
    assert e.parameter == "zones[odd]"
    _bad([Zone("odd2", (0.6, 0.2), (1.4, 0.6), 0.03)], "whole multiple")
    _bad([Zone("z", (0.6, 0.2), (1.4, 0.6), 0.025)], "tank.width",
         tank=ts.Tank(2.01, 1.35))
    _bad([Zone("z", (0.6, 0.2), (1.4, 0.6), -0.025)], "finite number > 0")
    _bad([Zone("z", (0.6, 0.2), (1.4, 0.6), 0.025), Zone("z", (0.0, 0.0), (0.2, 0.2), 0.025)],
         "distinct zone names")
