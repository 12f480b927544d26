"""The cell list and the neighbour lists of the solver (a mixin of core.solver.Solver,
over its fields): counting sort into cells, periodic re-ordering of the particle fields,
one scan of the cells per step building every fluid particle's neighbour list, which the
density and force passes share."""
import taichi as ti

from .kinds import ERR_NEIGHBOURS


class NeighbourPasses:
    @ti.func
    def f__gather(self, n):
        for k in range(n):  # (n = 0: no re-order this step)
            i = self.grid.perm[k]
            self._tv[0][k] = self.x[i]
            self._tv[1][k] = self.v[i]
            self._tv[2][k] = self.local[i]
            self._ts[0][k] = self.rho[i]
            self._ts[1][k] = self.mass[i]
            self._ts[2][k] = self.vol[i]
            self._ts[3][k] = self.h[i]
            self._ti[0][k] = self.phase[i]
            self._ti[1][k] = self.kind[i]
            self._ti[2][k] = self.pid[i]
            self._ti[3][k] = self.body_id[i]
            if ti.static(self.keep_saved):
                self._tv[3][k] = self.xn[i]
                self._tv[4][k] = self.vn[i]
                self._ts[4][k] = self.rhon[i]

    @ti.func
    def f__scatter_back(self, n):
        for k in range(n):
            self.grid.perm[k] = k  # the fields are in cell order now
            self.x[k] = self._tv[0][k]
            self.v[k] = self._tv[1][k]
            self.local[k] = self._tv[2][k]
            self.rho[k] = self._ts[0][k]
            self.mass[k] = self._ts[1][k]
            self.vol[k] = self._ts[2][k]
            self.h[k] = self._ts[3][k]
            self.phase[k] = self._ti[0][k]
            self.kind[k] = self._ti[1][k]
            self.pid[k] = self._ti[2][k]
            self.body_id[k] = self._ti[3][k]
            if ti.static(self.keep_saved):
                self.xn[k] = self._tv[3][k]
                self.vn[k] = self._tv[4][k]
                self.rhon[k] = self._ts[4][k]

    @ti.func
    def f_rebuild_grid(self, n, reorder):
        """Counting sort into cells (grid.perm: sorted slot -> particle), then, if reorder,
        every particle field permuted into that order (which makes perm the identity), then
        the neighbour lists.  Scans read particle perm[k] for slot k, so the fields need not
        be re-ordered every step: particles move ~0.03 h per step, and re-ordering every
        REORDER_EVERY steps (integrator.py) keeps neighbours close in memory for half the
        copying.  The rates acc and drho are not carried: both schemes recompute them after
        the rebuild before reading them."""
        self.grid.f__count(self.x, n)
        self.grid.f__scan_scatter(n)
        self.f__gather(n * reorder)
        self.f__scatter_back(n * reorder)
        self.f_build_neighbours(n)

    def rebuild_grid(self):
        """Counting-sort the particles into cells, re-order every particle field, and build
        the neighbour lists (f_rebuild_grid, from the host)."""
        self._rebuild_grid(self.n)

    @ti.kernel
    def _rebuild_grid(self, n: ti.i32):
        self.f_rebuild_grid(n, 1)

    @ti.func
    def f_build_neighbours(self, n):
        """For every fluid particle i, the particles j within the support |x_i - x_j| < 2 h_ij
        (boundary particles included), in cell order, into nbr[i K ...]: one scan of the
        cells per step, which the density and force passes then share instead of each
        evaluating the pair terms on every candidate (~2 candidates per neighbour).  The
        compaction is branch-free (every candidate is written, the count advances only for
        a neighbour): 2x faster here than storing neighbours only.  More than K neighbours is a fault (ERR_NEIGHBOURS): K is 1.6 times the
        lattice count of the finest spacing (Simulation), so only a clump of particles --
        itself an instability -- overflows."""
        K = ti.static(self.K)
        for i in range(n):
            if self.phase[i] >= 0:
                xi, hi = self.x[i], self.h[i]
                base = i * K
                nf, nb = 0, 0  # fluid neighbours from the front, boundary ones from the back
                cx, cy = self.grid.cell_xy(xi)
                kr = self.grid.reach(cx, cy, hi)
                for dy in range(-kr, kr + 1):
                    begin, end = self.grid.row_range_k(cx, cy + dy, kr)
                    for kk in range(begin, end):
                        j = self.grid.perm[kk]  # sorted slot -> particle
                        r = xi - self.x[j]
                        s2 = 2.0 * hi
                        if ti.static(self.variable_h):
                            s2 = hi + self.h[j]
                        near = ti.select((r.dot(r) < s2 * s2) & (j != i), 1, 0)
                        if self.phase[j] < 0:  # rare, so well predicted
                            self.nbr[base + K - 1 - ti.min(nb, K - 1)] = j
                            nb += near
                        else:
                            self.nbr[base + ti.min(nf, K - 1)] = j
                            nf += near
                if nf + nb > K:
                    self.err[ERR_NEIGHBOURS] = 1
                    self.err_pid[ERR_NEIGHBOURS] = self.pid[i]
                    nf = ti.min(nf, K)
                    nb = ti.min(nb, K - nf)
                self.ncount[i] = nf
                self.nbcount[i] = nb

    @ti.func
    def pair_h(self, hi, j):
        """h_ij = (h_i + h_j) / 2 with variable h, else h_i (the pair terms, the wall
        extrapolation and the pair counts all use it)."""
        hij = hi
        if ti.static(self.variable_h):
            hij = 0.5 * (hi + self.h[j])
        return hij

    @ti.kernel
    def count_pairs(self, n: ti.i32) -> ti.types.vector(3, ti.i64):
        """Diagnostics: (fluid-particle neighbour pairs within the support, boundary-particle
        pairs with fluid within the support, candidates scanned by fluid particles)."""
        fluid = ti.cast(0, ti.i64)
        bnd = ti.cast(0, ti.i64)
        cand = ti.cast(0, ti.i64)
        for i in range(n):
            xi = self.x[i]
            hi = self.h[i]
            cx, cy = self.grid.cell_xy(xi)
            kr = self.grid.reach(cx, cy, hi)  # R; variable h: the particle's own (grid.py)
            for dy in range(-kr, kr + 1):
                begin, end = self.grid.row_range_k(cx, cy + dy, kr)
                for kk in range(begin, end):
                    j = self.grid.perm[kk]  # sorted slot -> particle
                    inside = (xi - self.x[j]).norm() < 2.0 * self.pair_h(hi, j)
                    if self.phase[i] >= 0:
                        cand += 1
                        if inside:
                            fluid += 1
                    elif inside and self.phase[j] >= 0:
                        bnd += 1
        return ti.Vector([fluid, bnd, cand])
