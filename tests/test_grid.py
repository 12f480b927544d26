"""Neighbour grid (counting-sort cell list, taichi_sph/core/grid.py) as the solver uses it.

After Solver.rebuild_grid the candidates a particle scans (the 2R+1 rows of 2R+1 cells
around its cell, through grid.cell_xy / grid.row_range, exactly as the physics kernels do)
must contain exactly the brute-force set of pairs closer than R cells (the kernel support); particles in the
first and last cells, exactly on cell borders, on the grid's outer edges and at the same
point included.
"""
import numpy as np
import pytest
import taichi as ti

from taichi_sph.core.eos import water
from taichi_sph.core.solver import FLUID, WALL, Solver

from helpers import solver_params

LO = (-0.5, -0.25)
CELL = 0.125          # a power of two: cell borders are exact in float32 and float64
NX, NY = 16, 10
HI = (LO[0] + NX * CELL, LO[1] + NY * CELL)


@ti.kernel
def _scan(s: ti.template(), n: ti.i32, cell: ti.types.ndarray(dtype=ti.i32, ndim=2),
          rng: ti.types.ndarray(dtype=ti.i32, ndim=2)):
    """For each particle i: its cell (cx, cy) and the [begin, end) of the three rows scanned."""
    for i in range(n):
        cx, cy = s.grid.cell_xy(s.x[i])
        cell[i, 0] = cx
        cell[i, 1] = cy
        for dy in ti.static(range(-s.grid.R, s.grid.R + 1)):
            b, e = s.grid.row_range(cx, cy + dy)
            rng[i, 2 * (dy + s.grid.R)] = b
            rng[i, 2 * (dy + s.grid.R) + 1] = e


def _positions(rng, n_random):
    """Random points in the grid box plus the awkward ones: cell borders, grid edges, corners,
    coincident points, pairs exactly one cell apart."""
    pts = [rng.uniform(LO, HI, (n_random, 2))]
    bx = LO[0] + CELL * np.arange(NX + 1)          # every vertical border, both outer edges
    by = LO[1] + CELL * np.arange(NY + 1)
    pts.append(np.stack([bx, rng.uniform(LO[1], HI[1], len(bx))], axis=1))
    pts.append(np.stack([rng.uniform(LO[0], HI[0], len(by)), by], axis=1))
    BX, BY = np.meshgrid(bx[::3], by[::3])          # lattice corners (on two borders at once)
    pts.append(np.stack([BX.ravel(), BY.ravel()], axis=1))
    pts.append(np.array([LO, HI, (LO[0], HI[1]), (HI[0], LO[1])]))   # the grid's four corners
    # first and last cells, near their outer edges
    pts.append(np.stack([rng.uniform(LO[0], LO[0] + 0.2 * CELL, 20),
                         rng.uniform(LO[1], LO[1] + 0.2 * CELL, 20)], axis=1))
    pts.append(np.stack([rng.uniform(HI[0] - 0.2 * CELL, HI[0], 20),
                         rng.uniform(HI[1] - 0.2 * CELL, HI[1], 20)], axis=1))
    # exactly one cell size apart across a border, and two particles at the same point
    pts.append(np.array([(0.0, 0.0), (CELL, 0.0), (0.0, CELL), (0.3, 0.3), (0.3, 0.3)]))
    x = np.concatenate(pts)
    assert np.all(x >= np.array(LO)) and np.all(x <= np.array(HI))
    return x


def _arrays(x):
    n = len(x)
    return {
        "x": x, "v": np.zeros((n, 2)), "rho": np.full(n, 1000.0), "mass": np.ones(n),
        "vol": np.zeros(n), "h": np.full(n, CELL / 2),
        "phase": np.where(np.arange(n) % 5 == 4, -1, 0).astype(np.int32),  # every 5th: wall
        "kind": np.where(np.arange(n) % 5 == 4, WALL, FLUID).astype(np.int32), "body_id": np.full(n, -1, np.int32),
        "local": np.zeros((n, 2)),
    }


def _brute_pairs(x, reach, strict=None):
    """Pairs (i, j) with |x_i - x_j| <= reach cells, or < strict if given."""
    d = np.hypot(x[:, None, 0] - x[None, :, 0], x[:, None, 1] - x[None, :, 1])
    i, j = np.nonzero(d <= reach * CELL if strict is None else d < strict)
    return set(zip(i.tolist(), j.tolist()))


def _check(s, x_created):
    """Candidate pairs found through the grid (in creation indices) vs brute force."""
    n = s.n
    pid = s.pid.to_numpy()[:n]
    assert sorted(pid) == list(range(n)), "rebuild lost or duplicated particles"
    xs = s.x.to_numpy()[:n].astype(np.float64)
    np.testing.assert_array_equal(xs, x_created[pid])     # fields re-ordered consistently
    start = s.grid.start.to_numpy()
    perm = s.grid.perm.to_numpy()[:n]
    assert sorted(perm) == list(range(n))
    ncell = NX * NY
    assert start[0] == 0 and start[ncell] == n and np.all(np.diff(start[:ncell + 1]) >= 0)
    cell = np.zeros((n, 2), np.int32)
    R = s.grid.R
    rng = np.zeros((n, 2 * (2 * R + 1)), np.int32)
    _scan(s, n, cell, rng)
    # each particle sits inside its own cell's run of the sorted order
    c = cell[:, 1] * NX + cell[:, 0]
    k = np.arange(n)
    assert np.all((start[c] <= k) & (k < start[c + 1]))
    # the cell is the one its coordinates give (upper edges clamped into the last cell)
    expect = np.floor((xs - np.array(LO)) / CELL).astype(int)
    expect = np.minimum(expect, [NX - 1, NY - 1])
    np.testing.assert_array_equal(cell, expect)
    found = set()
    for i in range(n):
        cand = np.concatenate([np.arange(rng[i, 2 * r], rng[i, 2 * r + 1])
                               for r in range(2 * R + 1)])
        assert len(np.unique(cand)) == len(cand), "a candidate scanned twice"
        # candidates are exactly the particles of the (2R+1)^2 cells around i's cell
        cc = cell[cand]
        assert np.all(np.abs(cc - cell[i]).max(axis=1) <= R)
        near = np.nonzero(np.abs(cell - cell[i]).max(axis=1) <= R)[0]
        assert len(near) == len(cand)
        d = np.hypot(*(xs[cand] - xs[i]).T)
        for j in cand[d <= R * CELL]:
            found.add((int(pid[i]), int(pid[j])))
    brute = _brute_pairs(x_created, R)
    assert len(brute) > 10 * n  # a meaningful neighbour set
    missing, extra = brute - found, found - brute
    assert not missing and not extra, (sorted(missing)[:5], sorted(extra)[:5])
    # the neighbour lists the density and force passes read: for each fluid particle,
    # exactly the other particles closer than the kernel support 2h, each once, in cell
    # order; fluid neighbours from the front of its K slots, boundary ones from the back
    K = s.K
    cnt, bcnt = s.ncount.to_numpy()[:n], s.nbcount.to_numpy()[:n]
    nbr = s.nbr.to_numpy()[:n * K].reshape(n, K)
    phase = s.phase.to_numpy()[:n]
    listed = set()
    for i in np.nonzero(phase >= 0)[0]:
        front, back = nbr[i, :cnt[i]], nbr[i, K - 1 - np.arange(bcnt[i])]
        assert np.all(phase[front] >= 0) and np.all(phase[back] < 0)
        assert np.all(np.diff(front) > 0) and np.all(np.diff(back) > 0)
        listed.update((int(pid[i]), int(pid[j])) for j in np.concatenate([front, back]))
    fluid_created = np.zeros(n, bool)
    fluid_created[pid] = phase >= 0
    support = {(i, j) for i, j in _brute_pairs(x_created, 0.0, strict=2.0 * CELL / 2)
               if i != j and fluid_created[i]}
    assert len(support) > 5 * n and bcnt.sum() > n
    missing, extra = support - listed, listed - support
    assert not missing and not extra, (sorted(missing)[:5], sorted(extra)[:5])


@pytest.mark.parametrize("precision", ["f64", "f32"])
def test_grid_finds_brute_force_neighbours(precision):
    rng = np.random.default_rng(7)
    x = _positions(rng, 600)
    if precision == "f32":
        x = x.astype(np.float32).astype(np.float64)
    n = len(x)
    s = Solver(1024, 256, precision=precision, formulation="multiphase")
    s.load(_arrays(x), [water()], [], LO, HI, CELL, (LO, HI), solver_params())
    assert (s.grid.nx, s.grid.ny) == (NX, NY)
    s.rebuild_grid()
    _check(s, x)
    # move every particle (writing in the current, sorted order) and rebuild again: the
    # second sort starts from a permuted state
    pid = s.pid.to_numpy()[:n]
    x2 = _positions(rng, n - (len(x) - 600))
    assert len(x2) == n
    if precision == "f32":
        x2 = x2.astype(np.float32).astype(np.float64)
    buf = np.zeros((s.capacity, 2), dtype=np.float32 if precision == "f32" else np.float64)
    buf[:n] = x2[pid]
    s.x.from_numpy(buf)
    s.rebuild_grid()
    _check(s, x2)


def test_neighbour_overflow_is_a_fault():
    """A clump with more neighbours than the K list slots sets ERR_NEIGHBOURS (naming a
    particle of the clump) and keeps the stored counts within the slots; well-spread
    particles do not."""
    from taichi_sph.core.solver import ERR_NEIGHBOURS
    rng = np.random.default_rng(3)
    spread = _positions(rng, 200)
    clump = np.array([0.3, 0.3]) + rng.uniform(-0.01, 0.01, (60, 2))  # 60 within 0.03 < 2h
    for x, faulty in ((spread, False), (np.concatenate([spread, clump]), True)):
        s = Solver(1024, 256, precision="f64", formulation="multiphase", max_neighbours=48)
        s.load(_arrays(x), [water()], [], LO, HI, CELL, (LO, HI), solver_params())
        s.rebuild_grid()
        err, pid = s.err.to_numpy(), s.err_pid.to_numpy()
        assert bool(err[ERR_NEIGHBOURS]) == faulty
        n = len(x)
        cnt, bcnt = s.ncount.to_numpy()[:n], s.nbcount.to_numpy()[:n]
        assert np.all(cnt + bcnt <= 48)
        if faulty:  # a particle of the clump or within the support 2h = CELL of it
            assert np.hypot(*(x[pid[ERR_NEIGHBOURS]] - 0.3)) < CELL + 0.015


def test_neighbour_overflow_stops_the_run_with_a_message():
    import taichi_sph as ts
    from taichi_sph.core.solver import ERR_NEIGHBOURS
    sim = ts.Simulation(ts.hydrostatic_tank(dx=0.1))
    sim.solver.err[ERR_NEIGHBOURS] = 1  # as f_build_neighbours sets it
    sim.solver.err_pid[ERR_NEIGHBOURS] = 0
    sim.solver.fault[None] = 1  # as the step's f_time_step_and_checks then sets it
    with pytest.raises(ts.SimulationError, match=r"particle 0 has more than 48 neighbours "
                                                 r"\(particles clumping.*at step 0, t = "):
        sim._check()
