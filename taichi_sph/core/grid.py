"""Neighbour grid: a cell list rebuilt by counting sort.

Cells are squares of side `cell` = (largest kernel support 2 h_max) / R covering the box
[lo, lo + n * cell]; a particle scans the (2R+1) x (2R+1) cells around its own, as 2R+1
contiguous runs of the sorted order (one per row).  `f__count` then `f__scan_scatter`
compute, for the first n particles, perm: the order in which the particles of one cell are
contiguous (perm[k] is the particle in sorted slot k).  The solver builds from these runs one
neighbour list per fluid particle each step (Solver.f_build_neighbours: a distance test per
candidate) and re-orders every particle field into the sorted order every few steps, so that
neighbours stay close in memory.  R = 2 (cells of side h), measured against R = 1 and R = 3
with neighbour lists (230k particles, one thread): 25 h^2 of candidates instead of 36 h^2
for R = 1 makes the list build 25 % cheaper; R = 3 scans fewer candidates but more rows and
was no faster.

Counting sort: count per cell (atomic), exclusive prefix sum (serial, one pass over cells),
scatter.  Within a cell the order depends on thread scheduling; it is deterministic with one
thread.

Variable smoothing length (refinement zones, `h` given): with cells sized on the largest
support, a particle of a fine zone would scan (h_max / h_min)^2 times more candidates than it
has neighbours (x16 for a 4:1 zone).  So the cells are sized on the *smallest* support
(cell = 2 h_min / R) and each particle scans its own reach of K_i cells on each side,

    K_i = ceil((h_i + H_i) / cell),   H_i = max of hnear over the blocks holding a cell
          within d_i of i's,   d_i = ceil((h_i - h_min) / cell),
    hnear[b] = max of h_j over the particles j with cheb(c, c_j) <= ceil((h_j + h_min) / cell)
          for some cell c of block b   (cheb: cells apart in x or y),

where a block is B x B cells (BLOCK).  A pair closer than 2 h_ij = h_i + h_j has
cheb(c_i, c_j) <= ceil((h_i + h_j) / cell) <= d_i + ceil((h_j + h_min) / cell), so some cell
c within d_i of c_i is within ceil((h_j + h_min) / cell) of c_j: c's block is scanned and
its hnear >= h_j, so H_i >= h_j and j lies within K_i cells.  hnear is rebuilt with the cell
list: the largest h of each block (from the sorted runs, B per block), then for each band of
h values (h_min 2^(m-1), h_min 2^m] a separable running max of that band's blocks over
ceil(kd_m / B) blocks, kd_m = ceil((h_min 2^m + h_min) / cell), the bands max-ed together
(3 bands for a 4:1 range).  Blocks rather than cells: the bound is a little looser within a
block or two of a coarser zone, and costs ~1/B^2 of the cells'.  Measured on oger2005 at the
paper's resolution after contact (462k cells, one thread): sort and bound 29 ms per build per
cell, 8 ms per 2 x 2 block and 4.5 ms per 4 x 4 block, for 4.3 % and 10.8 % more candidates
(the lists' scan costs ~6 ns per candidate): B = 2.  The bound only decides which cells are
scanned; the lists, built by a distance test in sorted order, hold the same particles in the
same order whatever the bound (the same lists, and the same run bit for bit, as per cell).
A particle deep in a fine zone (d_i = 0) scans R cells as with uniform h, one within
~h_c + h_f of a coarser region a little more, a coarse one ~2 h_c / cell.  In the small
still tank of tests/test_zones.py (4:2:1 zones, the finest 0.4 x 0.3 m at dx 0.0125) that is 3.4
candidates per neighbour in the finest zone (2.8 with a bound per cell) and 2.1 in the far
field, where cells on the largest support would scan 23 and 3.0.
The skin S of the lists enters both the reach and the band radii (+ S), so that a pair
within h_i + h_j + S is found; d_i is then 0 for the finest particles.
`reach` and `row_range_k` are what the physics kernels use; without variable h, reach is the
static R.  Cutting each row's run to the cells the disc of the reach crosses (its chord)
scans 18 % fewer candidates for the same lists (the paper's state after contact: 12.57 M
against 15.36 M) and was no faster (102.6 against 101.4 ms per scan, one thread, two runs
each): the scan's cost is per particle and per row more than per candidate.
"""
import math

import taichi as ti

from . import runtime

N_BANDS = 6  # bands of h (factors of 2) in the reach bound; the last takes the rest
BLOCK = 2    # cells per side of a block of the reach bound (module docstring)
REACH = 2    # R: cells scanned on each side with uniform h (module docstring)


def cell_side(h_min, h_max, skin, variable):
    """The cells' side for smoothing lengths h_min .. h_max and a list skin S: (2 h_max + S) / R
    with uniform h; with variable h (2 h_min + S) / R, widened by 1e-5 so that a finest
    particle's reach stays R despite rounding (module docstring)."""
    if variable:
        return (2.0 * h_min + skin) / REACH * (1.0 + 1e-5)
    return (2.0 * h_max + skin) / REACH


@ti.data_oriented
class NeighbourGrid:
    def __init__(self, capacity: int, cell_capacity: int, reach: int = REACH, h=None):
        self.R = reach  # cells scanned on each side: cell = largest support / R (static)
        self.serial = runtime.serial_loops()  # one CPU thread: serial loops (static)
        self.variable = h is not None  # per-particle reach from the local largest h (static)
        if self.variable:
            self.h_of = h                                  # the solver's smoothing lengths
            # per block of BLOCK x BLOCK cells (there are at most as many blocks as cells)
            self.hblock = ti.field(ti.f64, cell_capacity)  # largest h in each block
            self.hrow = ti.field(ti.f64, (N_BANDS, cell_capacity))  # per band, along x
            self.hnear = ti.field(ti.f64, cell_capacity)   # ... over +-kb blocks in x and y
            self.hmax = ti.field(ti.f64, ())
            self.hmin = ti.field(ti.f64, ())
            self.bands = ti.Vector.field(3, ti.f64, N_BANDS)  # low, top, radius of each band
        self.capacity = capacity
        self.cell_capacity = cell_capacity
        self.count = ti.field(ti.i32, cell_capacity)
        self.start = ti.field(ti.i32, cell_capacity + 1)
        self.cell_of = ti.field(ti.i32, capacity)
        self.rank = ti.field(ti.i32, capacity)
        self.perm = ti.field(ti.i32, capacity)  # perm[new] = old
        # geometry (runtime): lo_x, lo_y, cell; integer dims in gdim
        self.geom = ti.field(ti.f64, 3)
        self.gdim = ti.field(ti.i32, 2)
        self.nx = 0
        self.ny = 0

    def configure(self, lo, hi, cell):
        nx = max(1, int(math.ceil((hi[0] - lo[0]) / cell)))
        ny = max(1, int(math.ceil((hi[1] - lo[1]) / cell)))
        if nx * ny > self.cell_capacity:
            raise ValueError(f"grid of {nx}x{ny} cells exceeds capacity {self.cell_capacity}")
        self.nx, self.ny, self.cell = nx, ny, cell
        self.lo = (float(lo[0]), float(lo[1]))
        self.hi = (lo[0] + nx * cell, lo[1] + ny * cell)
        self.geom.from_numpy(__import__("numpy").array([lo[0], lo[1], cell], dtype="f8"))
        self.gdim[0] = nx
        self.gdim[1] = ny

    @ti.func
    def cell_xy(self, p):
        """Integer cell coordinates of point p, clamped into the grid."""
        cx = ti.cast(ti.floor((p[0] - self.geom[0]) / self.geom[2]), ti.i32)
        cy = ti.cast(ti.floor((p[1] - self.geom[1]) / self.geom[2]), ti.i32)
        cx = ti.min(ti.max(cx, 0), self.gdim[0] - 1)
        cy = ti.min(ti.max(cy, 0), self.gdim[1] - 1)
        return cx, cy

    @ti.func
    def row_range(self, cx, row):
        """[begin, end) of the particles in cells (cx-R..cx+R, row); empty if row is outside."""
        return self.row_range_k(cx, row, self.R)

    @ti.func
    def row_range_k(self, cx, row, k):
        """[begin, end) of the particles in cells (cx-k..cx+k, row); empty outside."""
        nx = self.gdim[0]
        begin, end = 0, 0
        if row >= 0 and row < self.gdim[1]:
            c0 = row * nx + ti.max(cx - k, 0)
            c1 = row * nx + ti.min(cx + k, nx - 1)
            begin = self.start[c0]
            end = self.start[c1 + 1]
        return begin, end

    @ti.func
    def reach(self, cx, cy, h, skin):
        """Cells to scan on each side of cell (cx, cy) for the neighbours within h + h_j + S
        of a point of smoothing length h (S = skin: the lists' extra reach, the one the cell
        list was built with, f__scan_scatter): the static R, or with variable h
        ceil((h + S + H_c) / cell) (module docstring)."""
        return self.reach_beyond(cx, cy, h, skin, 0.0)

    @ti.func
    def reach_beyond(self, cx, cy, h, skin, extra):
        """As `reach`, for the points within h + h_j + S + extra (extra >= 0: scans of the
        cell list further than the lists' skin S; neighbours.f_find_missing_pair, the hull
        sensors).  With variable h the blocks' bound is searched `extra` further, d =
        ceil((h - h_min + extra) / cell): a pair within h + h_j + S + extra is within
        d + ceil((h_j + h_min + S) / cell) cells, so, as in the module docstring, some cell
        within d holds h_j in its block's hnear.  extra = 0 is `reach`."""
        k = self.R
        if ti.static(self.variable):
            hi = ti.cast(h, ti.f64)
            cell = self.geom[2]
            nx, ny = self.gdim[0], self.gdim[1]
            B = ti.static(BLOCK)
            bnx = (nx + B - 1) // B
            d = ti.max(ti.cast(ti.ceil((hi - self.hmin[None] + extra) / cell), ti.i32), 0)
            hc = ti.cast(0.0, ti.f64)
            for by in range(ti.max(cy - d, 0) // B, ti.min(cy + d, ny - 1) // B + 1):
                for bx in range(ti.max(cx - d, 0) // B, ti.min(cx + d, nx - 1) // B + 1):
                    hc = ti.max(hc, self.hnear[by * bnx + bx])
            k = ti.max(ti.cast(ti.ceil((hi + ti.cast(skin, ti.f64) + extra + hc) / cell),
                               ti.i32), 1)
        else:
            k += ti.cast(ti.ceil(extra / self.geom[2]), ti.i32)
        return k

    @ti.func
    def f__count(self, x: ti.template(), n):
        """Per cell, the particles whose x falls in it (n = 0: nothing is touched, the cell
        list stays as it was -- a step that keeps its neighbour lists)."""
        ncell = self.gdim[0] * self.gdim[1] * ti.select(n > 0, 1, 0)
        ti.loop_config(serialize=self.serial)
        for c in range(ncell):
            self.count[c] = 0
        ti.loop_config(serialize=self.serial)
        for i in range(n):
            cx, cy = self.cell_xy(x[i])
            c = cy * self.gdim[0] + cx
            self.cell_of[i] = c
            self.rank[i] = ti.atomic_add(self.count[c], 1)

    @ti.func
    def f__scan_scatter(self, n, skin):
        """The cells' start offsets and perm from f__count's counts; with variable h, the
        reach bound for lists of skin S = skin (f__dilate)."""
        ncell = self.gdim[0] * self.gdim[1] * ti.select(n > 0, 1, 0)  # n = 0: untouched
        acc = 0
        ti.loop_config(serialize=True)
        for c in range(ncell):
            self.start[c] = acc
            acc += self.count[c]
        if n > 0:
            self.start[ncell] = acc
        ti.loop_config(serialize=self.serial)
        for i in range(n):
            self.perm[self.start[self.cell_of[i]] + self.rank[i]] = i
        if ti.static(self.variable):
            self.f__dilate(ncell, skin)

    def set_h_range(self, hmin, hmax):
        """The smallest and largest h of the run (h is fixed per particle; Solver.load)."""
        if self.variable:
            self.hmin[None] = float(hmin)
            self.hmax[None] = float(hmax)

    @ti.func
    def f__dilate(self, ncell, skin):
        """hnear (module docstring): the largest h of each block, from the sorted runs (one
        run per row of the block, no atomics); then per band of h a running max over the
        band's radius in blocks in x, then in y, max-ed over the bands (ncell = 0:
        untouched)."""
        nx, ny = self.gdim[0], self.gdim[1]
        B = ti.static(BLOCK)
        bnx, bny = (nx + B - 1) // B, (ny + B - 1) // B
        nblock = bnx * bny * ti.select(ncell > 0, 1, 0)
        for b in ti.static(range(N_BANDS)):  # serial, once per rebuild
            low, top, kd = self.band(b, skin)
            self.bands[b] = ti.Vector([low, top, ti.cast((kd + B - 1) // B, ti.f64)])
        ti.loop_config(serialize=self.serial)
        for c in range(nblock):  # largest h per block
            bx, by = c % bnx, c // bnx
            m = ti.cast(0.0, ti.f64)
            for row in range(by * B, ti.min(by * B + B, ny)):
                begin = self.start[row * nx + bx * B]
                end = self.start[row * nx + ti.min(bx * B + B, nx)]
                for k in range(begin, end):
                    m = ti.max(m, ti.cast(self.h_of[self.perm[k]], ti.f64))
            self.hblock[c] = m
        ti.loop_config(serialize=self.serial)
        for c in range(nblock):  # along x, every band
            bx, by = c % bnx, c // bnx
            for b in ti.static(range(N_BANDS)):
                bd = self.bands[b]
                low, top, kb = bd[0], bd[1], ti.cast(bd[2], ti.i32)
                m = ti.cast(0.0, ti.f64)
                if low < self.hmax[None]:
                    for k in range(ti.max(bx - kb, 0), ti.min(bx + kb, bnx - 1) + 1):
                        v = self.hblock[by * bnx + k]
                        if v > low and v <= top:
                            m = ti.max(m, v)
                self.hrow[b, c] = m
        ti.loop_config(serialize=self.serial)
        for c in range(nblock):  # along y, max over the bands
            bx, by = c % bnx, c // bnx
            m = ti.cast(0.0, ti.f64)
            for b in ti.static(range(N_BANDS)):
                low, kb = self.bands[b][0], ti.cast(self.bands[b][2], ti.i32)
                if low < self.hmax[None]:
                    for k in range(ti.max(by - kb, 0), ti.min(by + kb, bny - 1) + 1):
                        m = ti.max(m, self.hrow[b, k * bnx + bx])
            self.hnear[c] = m

    @ti.func
    def band(self, b: ti.template(), skin):
        """(low, top, radius in cells) of h band b: (h_min 2^(b-1), h_min 2^b], the first
        from 0, the last to h_max; radius ceil((top + h_min + S) / cell)."""
        hmin = self.hmin[None]
        top = hmin * (2.0 ** b) * (1.0 + 1e-9)
        low = ti.cast(0.0, ti.f64)
        if ti.static(b > 0):
            low = 0.5 * hmin * (2.0 ** b) * (1.0 + 1e-9)
        if ti.static(b == N_BANDS - 1):
            top = ti.max(top, self.hmax[None])
        kd = ti.cast(ti.ceil((top + hmin + ti.cast(skin, ti.f64)) / self.geom[2]), ti.i32)
        return low, top, kd
