"""Neighbour grid: a cell list rebuilt by counting sort.

Cells are squares of side `cell` = (largest kernel support 2 h_max) / R covering the box
[lo, lo + n * cell]; a particle scans the (2R+1) x (2R+1) cells around its own, as 2R+1
contiguous runs (one per row).  R = 2 (cells of side h): 25 h^2 of candidates instead of
36 h^2 for R = 1, since every candidate costs the full (branch-free) pair arithmetic.  `build` computes, for the first n particles, the new order in which
particles of one cell are contiguous; the solver then permutes every particle field into that
order, so a neighbour search reads three contiguous runs of memory (one per row of 3 cells).

Counting sort: count per cell (atomic), exclusive prefix sum (serial, one pass over cells),
scatter.  Within a cell the order depends on thread scheduling; it is deterministic with one
thread.
"""
import math

import taichi as ti


@ti.data_oriented
class NeighbourGrid:
    def __init__(self, capacity: int, cell_capacity: int, reach: int = 2):
        self.R = reach  # cells scanned on each side: cell = largest support / R (static)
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
        nx = self.gdim[0]
        begin, end = 0, 0
        if row >= 0 and row < self.gdim[1]:
            c0 = row * nx + ti.max(cx - self.R, 0)
            c1 = row * nx + ti.min(cx + self.R, nx - 1)
            begin = self.start[c0]
            end = self.start[c1 + 1]
        return begin, end

    @ti.kernel
    def _count(self, x: ti.template(), n: ti.i32):
        self.f__count(x, n)

    @ti.func
    def f__count(self, x: ti.template(), n):
        ncell = self.gdim[0] * self.gdim[1]
        for c in range(ncell):
            self.count[c] = 0
        for i in range(n):
            cx, cy = self.cell_xy(x[i])
            c = cy * self.gdim[0] + cx
            self.cell_of[i] = c
            self.rank[i] = ti.atomic_add(self.count[c], 1)

    @ti.kernel
    def _scan_scatter(self, n: ti.i32):
        self.f__scan_scatter(n)

    @ti.func
    def f__scan_scatter(self, n):
        ncell = self.gdim[0] * self.gdim[1]
        acc = 0
        ti.loop_config(serialize=True)
        for c in range(ncell):
            self.start[c] = acc
            acc += self.count[c]
        self.start[ncell] = acc
        for i in range(n):
            self.perm[self.start[self.cell_of[i]] + self.rank[i]] = i

    def build(self, x, n: int):
        """Sort the first n particles of position field x into cells; fills perm and start."""
        self._count(x, n)
        self._scan_scatter(n)
