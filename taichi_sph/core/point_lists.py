"""Neighbour lists of a point set that is not a running solver's: the seeding relaxation
(scenes.zones.relax) and the interface particles of a rendered snapshot
(render.interface.detect_interface) read them.

The points (positions, smoothing lengths h, a phase: >= 0 fluid, < 0 boundary) are sorted
into the solver's cell list (grid.NeighbourGrid: counting sort, and with variable h each
point's own reach) and the lists are built by the solver's own scan of the cells
(neighbours.scan_cells): point i lists the points j != i with |x_i - x_j| < h_i + h_j + S,
fluid ones from the front of its K slots (ncount), boundary ones from the back (nbcount;
only for a fluid i).  So the candidate loop exists once.  Unlike the solver, K is not a
fault bound: a build that finds more neighbours than K slots is repeated with more.

Everything is float64 (seeding and snapshots are float64 NumPy; the cell sort of a float32
solver is not what is reproduced here, only the pair set).  Taichi fields cannot be resized,
so one PointLists per (capacity, cells, K, variable h) bucket is kept (`lists_for`): a
frame after frame of one run, or the iterations of a relaxation, compile their kernels once.
"""
import math

import numpy as np
import taichi as ti

from . import runtime
from .grid import REACH, NeighbourGrid, cell_side
from .kinds import SMALLEST_CELLS, SMALLEST_PARTICLES, capacity
from .neighbours import scan_cells

SLOTS = (48, 96, 192, 384)
_CACHE = {}


def _slots(k):
    for s in SLOTS:
        if k <= s:
            return s
    return 128 * int(math.ceil(k / 128))


@ti.data_oriented
class PointLists:
    """Positions x, smoothing lengths h and phases of up to `capacity` points, their cell
    list (`grid`) and neighbour lists nbr[i K ...] with counts ncount (fluid, from the
    front) and nbcount (boundary, from the back)."""

    def __init__(self, capacity, cell_capacity, max_neighbours, variable_h):
        self.capacity = capacity
        self.K = max_neighbours  # slots per point (static)
        self.variable_h = bool(variable_h)  # pair radius h_i + h_j, not 2 h_i (static)
        self.n = 0
        self.x = ti.Vector.field(2, ti.f64, capacity)
        self.h = ti.field(ti.f64, capacity)
        self.phase = ti.field(ti.i32, capacity)
        self.nbr = ti.field(ti.i32, capacity * max_neighbours)
        self.ncount = ti.field(ti.i32, capacity)
        self.nbcount = ti.field(ti.i32, capacity)
        self.most = ti.field(ti.i32, ())  # largest neighbour count of the last build
        self.grid = NeighbourGrid(capacity, cell_capacity, REACH,
                                  h=self.h if self.variable_h else None)

    @ti.kernel
    def _build(self, n: ti.i32, skin: ti.f64):
        self.grid.f__count(self.x, n)
        self.grid.f__scan_scatter(n, skin)
        self.most[None] = 0
        for i in range(n):
            nf, nb, _ = scan_cells(self.grid, self.x, self.h, self.phase, self.nbr,
                                   self.K, self.variable_h, i, skin)
            ti.atomic_max(self.most[None], nf + nb)
            self.ncount[i] = nf
            self.nbcount[i] = nb

    def build(self, x, h, phase, skin, lo, hi, cell):
        """Load the points and build their lists; False if some point has more than K
        neighbours (its list is then incomplete)."""
        n = len(x)
        pad = np.zeros((self.capacity, 2))
        pad[:n] = x
        self.x.from_numpy(pad)
        hp = np.zeros(self.capacity)
        hp[:n] = h
        self.h.from_numpy(hp)
        pp = np.full(self.capacity, -1, np.int32)
        pp[:n] = phase
        self.phase.from_numpy(pp)
        self.grid.configure(lo, hi, cell)
        self.grid.set_h_range(float(h.min()), float(h.max()))
        self.n = n
        self._build(n, float(skin))
        return int(self.most[None]) <= self.K

    def pairs(self, rows=None):
        """(I, J): NumPy index arrays of every listed pair (i, j), i over `rows` (default
        all points) in that order, each i's fluid neighbours then its boundary ones."""
        rows = np.arange(self.n) if rows is None else np.asarray(rows, np.int64)
        K = self.K
        nbr = self.nbr.to_numpy()[:self.n * K].reshape(self.n, K)
        nf = self.ncount.to_numpy()[:self.n][rows].astype(np.int64)
        nb = self.nbcount.to_numpy()[:self.n][rows].astype(np.int64)
        cnt = nf + nb
        I = np.repeat(rows, cnt)
        k = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)  # rank in row
        nfr = np.repeat(nf, cnt)
        slot = np.where(k < nfr, k, K - 1 - (k - nfr))
        return I, nbr[I, slot].astype(np.int64)


def lists_for(x, h, phase=None, skin=0.0):
    """The neighbour lists of points x (n x 2) with smoothing lengths h (n) and phases (>= 0
    fluid, < 0 boundary; default all fluid), reach h_i + h_j + skin: a built PointLists
    (reused by the next call of the same bucket: read it before calling again).  Taichi is
    initialised on the CPU if nothing initialised it yet (runtime.ensure).  Cells of side
    (2 h_min + skin) / R as the solver's (grid.py), coarser where the points are so sparse
    that the cells would outnumber them 16 to 1 (any side above that is still exact: the
    reach grows with it)."""
    runtime.ensure()
    x = np.ascontiguousarray(np.asarray(x, np.float64).reshape(-1, 2))
    n = len(x)
    if n == 0:
        raise ValueError("lists_for: no points")
    h = np.broadcast_to(np.asarray(h, np.float64), (n,)).copy()
    phase = np.zeros(n, np.int32) if phase is None else np.asarray(phase, np.int32)
    variable = bool(np.ptp(h) > 0)
    lo, top = x.min(axis=0) - 1e-9, x.max(axis=0) + 1e-9
    cell = cell_side(float(h.min()), float(h.max()), skin, variable)  # as the solver's
    span = np.maximum(top - lo, cell)
    cells = float(np.prod(np.ceil(span / cell)))
    if cells > 16.0 * n + 1024:
        cell *= math.sqrt(cells / (16.0 * n + 1024))
    nxy = np.ceil(span / cell).astype(np.int64) + 1  # bounds NeighbourGrid.configure's
    k = 0
    while True:
        key = (capacity(n, SMALLEST_PARTICLES), capacity(int(nxy[0] * nxy[1]), SMALLEST_CELLS),
               _slots(k), variable)
        if key not in _CACHE:
            _CACHE[key] = PointLists(*key)
        pl = _CACHE[key]
        if pl.build(x, h, phase, skin, lo, top, cell):
            return pl
        k = int(pl.most[None])
