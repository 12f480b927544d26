"""The cell list and the neighbour lists of the solver (a mixin of core.solver.Solver,
over its fields): counting sort into cells, re-ordering of the particle fields, and the one
scan of the cells that builds every particle's neighbour list, which every pass then reads:
the density and force passes (fluid particles), the wall and hull pressure and the body loads
(boundary particles), and the pair counts.  Two scans read the cell list instead, since
what they look for is not in the lists: the look for a missing pair (f_find_missing_pair:
pairs beyond the lists' reach) and the hull sensors (bodies.sensor_pressure: points that are
no particle).  The candidate loop itself (`scan_cells`, below)
takes its fields as arguments, so the lists of a point set that is no solver's
(point_lists.py: seeding, rendering) come from the same code.

Neighbour skin (Verlet lists; Scene.neighbour_skin, a runtime parameter within the list
length and cell grid the solver was sized for: a skin that needs more slots per particle or
more cells is another solver, docs/design.md "Code structure").  A list holds the
particles within 2 h_ij + S of its owner, S = neighbour_skin x 2 h_min, at the positions of
the build (x_ref).  The lists are complete while every pair now closer than 2 h_ij is in
them; the pair terms are zero beyond the support (kernel.py), so complete lists give the
sums of lists rebuilt every step (to round-off).  Each step decides, between the motion and
the rates (f_decide_rebuild; integrator.py), at the positions the rates will use (x, and
for the symplectic density pass x - dt/2 v):
  * no particle further than S/2 from its x_ref: complete, kept (two particles close by
    at most S, and an unlisted pair was at least 2 h_ij + S apart: Verlet 1967);
  * further, up to CHECK_UP_TO S: complete unless some pair the lists lack is now inside
    the support.  Only a particle that moved more than S/2 can be in such a pair, so only
    those look for one (f_find_missing_pair: the cells of x_ref within 2 h_ij + S + 2 moved,
    each candidate's distance at the build and now).  This is the test the S/2 rule
    bounds, taken exactly: the rule is what a pair that closed by the sum of the two
    largest displacements would need, while the fastest particles after the paper's
    impact (the escaping air, 40-80 m/s) move with their neighbours and close on them
    by much less (the measurement: docs/design.md, "Neighbour lists kept over steps");
  * further still: rebuilt without looking (the look's reach grows with the motion).
  * and a look costs: once the looks since the last build have evaluated as many distances
    as that build did (its candidates; a look evaluates three per candidate: at the build,
    now and dt/2 back), the lists are rebuilt instead of looked at again.  This is the
    rent-or-buy rule of online algorithms (keep renting until the rent paid equals the
    price, then buy): whatever the flow, the looks never cost more than about the builds
    they replace.  Where the fast particles close on their neighbours slowly (the paper's
    air after contact) the looks keep lists for several steps at a few % of a build each,
    and the rule never bites; where a few particles past S/2 keep the look going for
    many steps (the dam break: 10 % of a step for each look, ~100 steps between builds) it
    caps the looks at one build's worth.
The predictor-corrector keeps the S/2 rule (f_decide_rebuild).
The cell sort, the reach bound and the lists are rebuilt together.  This is the neighbour
skin of molecular dynamics; SPHinXsys's dual time stepping likewise keeps its cell-linked
relations over the acoustic sub-steps of an advection step.  S = 0: the lists are rebuilt
every step, exactly as without a skin.

Re-ordering.  Every REORDER_EVERY-th build (counted over the whole run, so that a continued
run re-orders where the uninterrupted one does: Simulation saves the count) also permutes
every particle field into the cell order, so that neighbours stay close in memory; the other
builds read the sorted order through grid.perm.  Between two builds a particle moves at most
CHECK_UP_TO S, most of them far less (the water ~0.01 h per step at the paper's impact), so
the memory order ages slowly, and re-ordering at every build would cost a copy of every
field each time (9-11 ms against a 60-75 ms build at the paper's resolution:
docs/performance.md).
"""
import numpy as np
import taichi as ti

from .kinds import ERR_NEIGHBOURS

REORDER_EVERY = 8  # list builds between re-orderings of the particle fields
CHECK_UP_TO = 2.0  # skins: past this displacement the lists are rebuilt without the check


class NeighbourPasses:
    @ti.func
    def f__gather(self, n):
        ti.loop_config(serialize=self.serial)
        for k in range(n):  # (n = 0: no re-order this step)
            i = self.grid.perm[k]
            self._tv[0][k] = self.x[i]
            self._tv[1][k] = self.v[i]
            self._tv[2][k] = self.local[i]
            self._tv[3][k] = self.x_ref[i]
            self._ts[0][k] = self.rho[i]
            self._ts[1][k] = self.mass[i]
            self._ts[2][k] = self.vol[i]
            self._ts[3][k] = self.h[i]
            self._ti[0][k] = self.phase[i]
            self._ti[1][k] = self.kind[i]
            self._ti[2][k] = self.pid[i]
            self._ti[3][k] = self.body_id[i]
            if ti.static(self.keep_saved):
                self._tv[4][k] = self.xn[i]
                self._tv[5][k] = self.vn[i]
                self._ts[4][k] = self.rhon[i]

    @ti.func
    def f__scatter_back(self, n):
        ti.loop_config(serialize=self.serial)
        for k in range(n):
            self.grid.perm[k] = k  # the fields are in cell order now
            self.x[k] = self._tv[0][k]
            self.v[k] = self._tv[1][k]
            self.local[k] = self._tv[2][k]
            self.x_ref[k] = self._tv[3][k]
            self.rho[k] = self._ts[0][k]
            self.mass[k] = self._ts[1][k]
            self.vol[k] = self._ts[2][k]
            self.h[k] = self._ts[3][k]
            self.phase[k] = self._ti[0][k]
            self.kind[k] = self._ti[1][k]
            self.pid[k] = self._ti[2][k]
            self.body_id[k] = self._ti[3][k]
            if ti.static(self.keep_saved):
                self.xn[k] = self._tv[4][k]
                self.vn[k] = self._tv[5][k]
                self.rhon[k] = self._ts[4][k]

    @ti.func
    def f_rebuild_grid(self, n, reorder, set_ref):
        """Counting sort into cells of the reference positions x_ref (grid.perm: sorted slot
        -> particle), then, if reorder, every particle field permuted into that order (which
        makes perm the identity), then the neighbour lists.  set_ref: x_ref = x first (a
        continued run builds from the x_ref it saved instead, which gives the lists of the
        uninterrupted run).  Scans read particle perm[k] for slot k, so the fields need not
        be re-ordered at every build (module docstring).  The rates acc and drho are not
        carried: both schemes recompute them after the rebuild before reading them."""
        ti.loop_config(serialize=self.serial)
        for i in range(n * set_ref):
            self.x_ref[i] = self.x[i]
        self.grid.f__count(self.x_ref, n)
        self.grid.f__scan_scatter(n, self.prm.skin_length[None])
        self.f__gather(n * reorder)
        self.f__scatter_back(n * reorder)
        self.f_build_neighbours(n)

    def rebuild_grid(self, from_reference=False):
        """Counting-sort the particles into cells, re-order every particle field, and build
        the neighbour lists (f_rebuild_grid, from the host).  from_reference: from the saved
        x_ref of a continued run, not re-ordered (its fields are in the order of that
        build already)."""
        self._rebuild_grid(self.n, 0 if from_reference else 1, 0 if from_reference else 1)

    @ti.kernel
    def _rebuild_grid(self, n: ti.i32, reorder: ti.i32, set_ref: ti.i32):
        self.f_rebuild_grid(n, reorder, set_ref)

    @ti.func
    def f_decide_rebuild(self, n, back, look: ti.template()):
        """rebuild_now: 1 unless a skin S > 0 is set and the lists still hold every pair
        inside the support (module docstring): no particle further than S/2 from its x_ref,
        or, with `look` (static) and up to CHECK_UP_TO S, no pair found missing by
        f_find_missing_pair.  Displacements are taken at x and at x - back v (the symplectic
        density pass's midpoint), moved is the largest.  The predictor-corrector does not
        look (look = False, back = 0): its rates are taken at the predicted positions but
        its step ends at the corrected ones, where the hull sensors read the cell list, and
        only the S/2 rule leaves room for that.  No look once the looks since the last build
        have evaluated as many distances as that build (look_spent, build_spent: the
        rent-or-buy rule of the module docstring).  reorder_now: this build is the
        REORDER_EVERY-th since the last re-ordering.  builds counts the builds of the run
        (Solver.list_builds)."""
        skin = self.prm.skin_length[None]
        on = ti.select(skin > 0.0, 1, 0)
        back_r = ti.cast(back, self.real)
        self.moved[None] = 0.0
        self.n_far[None] = 0
        ti.loop_config(serialize=self.serial)
        for i in range(n * on):
            d = self.x[i] - self.x_ref[i]
            m = ti.max(d.norm(), (d - back_r * self.v[i]).norm())
            ti.atomic_max(self.moved[None], m)
            if ti.static(look):
                if m > 0.5 * skin:  # the particles that look (a few % of them)
                    self.far[ti.atomic_add(self.n_far[None], 1)] = i
        moved = self.moved[None]
        check = ti.select(on == 1 and moved > 0.5 * skin
                          and moved <= ti.static(CHECK_UP_TO) * skin
                          and self.look_spent[None] < self.build_spent[None], 1, 0)
        if ti.static(not look):
            check = 0
        self.missing[None] = 0
        ti.loop_config(serialize=self.serial)
        for k in range(self.n_far[None] * check):
            self.f_find_missing_pair(self.far[k], skin, moved, back)
        rebuild = ti.select(on == 0 or moved > 0.5 * skin, 1, 0)
        rebuild = ti.select(check == 1 and self.missing[None] == 0, 0, rebuild)
        if rebuild == 1:
            self.look_spent[None] = 0
        self.rebuild_now[None] = rebuild
        due = ti.select((self.builds[None] + 1) % REORDER_EVERY == 0, 1, 0)
        self.reorder_now[None] = rebuild * due
        self.builds[None] += rebuild

    @ti.func
    def f_find_missing_pair(self, i, skin, moved, back):
        """missing = 1 if particle i, one that has moved more than S/2 from x_ref (at x or at
        x - back v: f_decide_rebuild lists those in `far` and calls this for them only), is
        in a pair the lists lack that is now inside the support: j not listed at the build
        (|x_ref,i - x_ref,j| >= 2 h_ij + S) but |x_i - x_j| < 2 h_ij, or the same at the
        positions back v earlier.  Only such a pair needs a rebuild, and
        only a particle that moved more than S/2 can be in one (two that moved less close
        by less than S).  The candidates: the cells of x_ref,i within 2 h_ij + S + 2 moved
        (grid.reach_beyond).  The listed test is taken a little inside the build's (1e-4 of
        r^2) and the support test a little outside, so that rounding can only ask for a
        rebuild."""
        xr = self.x_ref[i]
        vi = self.v[i]
        back_r = ti.cast(back, self.real)
        hi, xi = self.h[i], self.x[i]
        fluid_i = self.phase[i] >= 0
        skin_r = ti.cast(skin, self.real)
        cx, cy = self.grid.cell_xy(xr)
        kr = self.grid.reach_beyond(cx, cy, hi, skin, 2.0 * ti.cast(moved, ti.f64))
        spent = 0
        for dy in range(-kr, kr + 1):
            begin, end = self.grid.row_range_k(cx, cy + dy, kr)
            spent += 3 * (end - begin)  # three distances per candidate
            for kk in range(begin, end):
                j = self.grid.perm[kk]
                s = 2.0 * self.pair_h(hi, j)
                r0 = xr - self.x_ref[j]
                r = xi - self.x[j]
                rm = r - back_r * (vi - self.v[j])
                inside = ti.min(r.dot(r), rm.dot(rm)) < s * s * (1.0 + 1e-4)
                listed = r0.dot(r0) < (s + skin_r) * (s + skin_r) * (1.0 - 1e-4)
                if inside and not listed and j != i and (fluid_i or self.phase[j] >= 0):
                    self.missing[None] = 1
        self.look_spent[None] += spent

    @ti.func
    def f_build_neighbours(self, n):
        """For every particle i, the particles j within |x_i - x_j| < 2 h_ij + S (S: the
        skin, module docstring) at the reference positions x_ref, in cell order, into
        nbr[i K ...] (scan_cells): the one scan of the cells, which every pass then shares
        instead of each evaluating the pair terms on every candidate (~2 candidates per
        neighbour).  More than K neighbours is a fault (ERR_NEIGHBOURS): K is 1.6 times the
        lattice count of the finest spacing (Simulation), so only a clump of particles --
        itself an instability -- overflows.  ncand: candidates scanned."""
        K = ti.static(self.K)
        skin = ti.cast(self.prm.skin_length[None], self.real)
        if n > 0:
            self.build_spent[None] = 0
        ti.loop_config(serialize=self.serial)
        for i in range(n):
            nf, nb, nc = scan_cells(self.grid, self.x_ref, self.h, self.phase, self.nbr,
                                    K, self.variable_h, i, skin)
            self.build_spent[None] += nc
            if nf + nb > K:
                self.err[ERR_NEIGHBOURS] = 1
                self.err_pid[ERR_NEIGHBOURS] = self.pid[i]
                nf = ti.min(nf, K)
                nb = ti.min(nb, K - nf)
            self.ncount[i] = nf
            self.nbcount[i] = nb
            self.ncand[i] = nc

    @ti.func
    def pair_h(self, hi, j):
        """h_ij = (h_i + h_j) / 2 with variable h, else h_i (the pair terms, the wall
        extrapolation and the pair counts all use it)."""
        hij = hi
        if ti.static(self.variable_h):
            hij = 0.5 * (hi + self.h[j])
        return hij

    @ti.func
    def pairs_inside(self, i):
        """Entries of particle i's neighbour list within the support 2 h_ij now (a list
        holds a skin more)."""
        xi, hi = self.x[i], self.h[i]
        base = i * ti.static(self.K)
        inside = 0
        for k in range(self.ncount[i]):
            j = self.nbr[base + k]
            inside += ti.select((xi - self.x[j]).norm() < 2.0 * self.pair_h(hi, j), 1, 0)
        for k in range(self.nbcount[i]):
            j = self.nbr[base + ti.static(self.K - 1) - k]
            inside += ti.select((xi - self.x[j]).norm() < 2.0 * self.pair_h(hi, j), 1, 0)
        return inside

    @ti.kernel
    def count_pairs(self, n: ti.i32) -> ti.types.vector(3, ti.i64):
        """Diagnostics, from the neighbour lists: (fluid-particle neighbour pairs within the
        support, boundary-particle pairs with fluid within the support, candidates scanned
        by fluid particles at the last build)."""
        fluid = ti.cast(0, ti.i64)
        bnd = ti.cast(0, ti.i64)
        cand = ti.cast(0, ti.i64)
        for i in range(n):
            inside = self.pairs_inside(i)
            if self.phase[i] >= 0:
                cand += self.ncand[i]
                fluid += inside
            else:
                bnd += inside
        return ti.Vector([fluid, bnd, cand])


@ti.func
def scan_cells(grid: ti.template(), x: ti.template(), h: ti.template(), phase: ti.template(),
               nbr: ti.template(), K: ti.template(), variable_h: ti.template(), i, skin):
    """The scan of the cells: the neighbours of point i, the points j != i of the cell list
    `grid` (sorted from the positions x) with |x_i - x_j| < h_i + h_j + S (variable_h,
    static; else 2 h_i + S), written into nbr[i K ... (i + 1) K - 1]: neighbours of
    phase >= 0 (fluid) from the front, of phase < 0 (boundary) from the back, the latter
    only for a point i of phase >= 0 (a boundary particle's terms read its fluid
    neighbours only).  Returns (fluid neighbours, boundary neighbours, candidates scanned);
    the counts are not capped at K (past K the last slot is overwritten, so nothing
    outside i's slots is touched): the caller decides what an overflow means.  The one
    loop over candidates: the solver's lists (NeighbourPasses.f_build_neighbours) and
    those of any other point set (point_lists.PointLists: seeding, rendering) are built by
    it.  The compaction is branch-free (every candidate is written, the count advances only
    for a neighbour): 2x faster here than storing neighbours only."""
    xi, hi = x[i], h[i]
    fluid_i = phase[i] >= 0
    base = i * K
    nf, nb, nc = 0, 0, 0  # fluid neighbours from the front, boundary from the back
    cx, cy = grid.cell_xy(xi)
    kr = grid.reach(cx, cy, hi, skin)  # within h_i + h_j + S
    for dy in range(-kr, kr + 1):
        begin, end = grid.row_range_k(cx, cy + dy, kr)
        nc += end - begin
        for kk in range(begin, end):
            j = grid.perm[kk]  # sorted slot -> point
            r = xi - x[j]
            s2 = 2.0 * hi
            if ti.static(variable_h):
                s2 = hi + h[j]
            s2 += skin
            near = ti.select((r.dot(r) < s2 * s2) & (j != i), 1, 0)
            if phase[j] < 0:  # rare, so well predicted
                nbr[base + K - 1 - ti.min(nb, K - 1)] = j
                nb += near * ti.select(fluid_i, 1, 0)
            else:
                nbr[base + ti.min(nf, K - 1)] = j
                nf += near
    return nf, nb, nc


# ------------------------------------------------------------------------------ diagnostics
@ti.kernel
def _count_neighbours(s: ti.template(), n: ti.i32, cand: ti.types.ndarray(),
                      pairs: ti.types.ndarray()):
    """Per particle: the candidates its last list build scanned (Solver.ncand) and the pairs
    of its neighbour list within the support 2 h_ij now (the lists hold a skin more)."""
    for i in range(n):
        p = s.pairs_inside(i)
        cand[s.pid[i]] = s.ncand[i]
        pairs[s.pid[i]] = p


def neighbour_stats(s):
    """(candidates, neighbours, candidates of a grid with cells on the largest support) per
    particle in creation order, for the particles as they are now (s: a Solver, Simulation.solver;
    neighbours of a fluid particle: fluid and boundary, of a boundary particle: fluid).  The
    last is what the uniform-h grid (cell = 2 h_max / R, (2R+1)^2 cells) would scan."""
    cand = np.zeros(s.n, np.int32)
    pairs = np.zeros(s.n, np.int32)
    _count_neighbours(s, s.n, cand, pairs)
    x = s.x.to_numpy()[:s.n].astype(np.float64)[np.argsort(s.pid.to_numpy()[:s.n])]
    R = s.grid.R
    cell = 2.0 * float(s.h.to_numpy()[:s.n].max()) / R
    c = np.floor((x - x.min(0)) / cell).astype(np.int64)
    nx, ny = c[:, 0].max() + 1, c[:, 1].max() + 1
    cnt = np.zeros((ny + 2 * R, nx + 2 * R), np.int64)
    np.add.at(cnt, (c[:, 1] + R, c[:, 0] + R), 1)
    box = np.zeros_like(cnt)
    for oy in range(-R, R + 1):
        for ox in range(-R, R + 1):
            box += np.roll(np.roll(cnt, oy, 0), ox, 1)
    return cand, pairs, box[c[:, 1] + R, c[:, 0] + R]
