"""The particle solver: structure-of-arrays particle fields, the neighbour grid and the
neighbour lists, and the kernels of one time step (the order in which they run is written
out in `integrator.py`).

Static choices (they change the code path, so they are compile-time): precision, formulation,
variable smoothing length, delta-SPH on/off (and its hydrostatic correction), whether
predictor-corrector state is kept, and the maximum number of phases and bodies.  Everything
a user tweaks between runs (gravity and its ramp, viscosity alpha, delta, CFL, background
pressure, phase constants, body mass and inertia) lives in fields, so changing it costs no
recompilation.
"""
import numpy as np
import taichi as ti

from . import boundary, eos, formulation, kernel
from .grid import NeighbourGrid

FLUID, WALL, BODY = 0, 1, 2
KIND_NAMES = {FLUID: "fluid", WALL: "wall", BODY: "body"}

# error codes raised by the checks kernel
ERR_NAN, ERR_ESCAPE, ERR_SPEED, ERR_IN_BODY, ERR_BODY_OUT, ERR_NEIGHBOURS = 1, 2, 3, 4, 5, 6
N_ERR = 7
MAX_VERTICES = 16
HIST = 512  # body time-series rows buffered on the device between downloads
HIST_COLS = 13  # t, x, y, angle, vx, vy, omega, ax, ay, alpha, fx, fy, torque
MAX_SENSORS = 24  # hull pressure sensors per body (scenes.body.RigidBody.sensors)


# The runtime parameters, one Taichi struct field `Solver.prm` (float64, 0-d): each is read
# by the kernels as self.prm.<name>[None], so changing one costs no recompilation.
RUNTIME_PARAMETERS = {
    "gravity": (2, "gravity vector g [m/s^2]"),
    "gravity_ramp": (1, "g ramped in smoothly over this time [s] (0: at once)"),
    "alpha": (1, "Monaghan artificial viscosity alpha (Scene.viscosity)"),
    "delta": (1, "delta-SPH coefficient"),
    "cfl": (1, "Courant number of the acoustic time-step limit"),
    "background_pressure": (1, "P_b shared by the phases [Pa]"),
    "domain_lo": (2, "lower corner of the domain; a particle outside is a fault [m]"),
    "domain_hi": (2, "upper corner of the domain [m]"),
    "body_tolerance": (1, "d = dx/2: contact with a body's outline, and the fault depth [m]"),
    "repulsion_radius": (1, "penetration guard radius r0 over h (0: off)"),
    "contact_release_time": (1, "a contact impulse reaches the body over this time [s]"),
}


@ti.data_oriented
class Solver:

    def __init__(self, capacity, cell_capacity, precision="f32", formulation="multiphase",
                 variable_h=False, delta_on=False, predictor_corrector=False,
                 max_phases=4, max_bodies=0, kernel="cubic_spline", max_neighbours=48):
        self.capacity = capacity
        self.K = max_neighbours  # neighbour-list slots per fluid particle (static)
        self.wendland = kernel == "wendland_c2"  # smoothing kernel (kernel.py), static
        self.real = ti.f32 if precision == "f32" else ti.f64
        self.precision = precision
        self.multiphase = formulation in ("multiphase", "acoustic_interface")  # eqs. 16-17
        self.acoustic = formulation == "acoustic_interface"  # cross-phase pairs: P*, v*
        self.variable_h = bool(variable_h)
        self.delta_on = bool(delta_on)
        self.delta_hydro = delta_on == 2  # delta-SPH less its hydrostatic part
        self.keep_saved = bool(predictor_corrector)
        self.max_phases = max_phases
        self.max_bodies = max_bodies
        self.n = 0
        self.n_bodies_host = 0
        real, vec = self.real, ti.types.vector(2, self.real)
        N = capacity
        # particle fields (structure of arrays)
        self.x = ti.Vector.field(2, real, N)
        self.v = ti.Vector.field(2, real, N)
        self.acc = ti.Vector.field(2, real, N)
        self.rho = ti.field(real, N)
        self.drho = ti.field(real, N)
        self.p = ti.field(real, N)
        self.mass = ti.field(real, N)
        self.vol = ti.field(real, N)       # volume m / rho (boundary particles: dx^2)
        self.h = ti.field(real, N)
        self.phase = ti.field(ti.i32, N)   # fluid phase index; -1 for boundary particles
        self.kind = ti.field(ti.i32, N)    # FLUID, WALL or BODY
        self.pid = ti.field(ti.i32, N)     # index at creation (particles are re-ordered)
        self.body_id = ti.field(ti.i32, N) # -1 unless a body particle
        self.local = ti.Vector.field(2, real, N)  # body frame offset from the body's CoG
        self.nbr = ti.field(ti.i32, N * max_neighbours)  # neighbour list, K slots per particle
        self.ncount = ti.field(ti.i32, N)   # fluid neighbours, nbr[i K + 0 ...]
        self.nbcount = ti.field(ti.i32, N)  # boundary neighbours, nbr[i K + K - 1 ...] down
        self.rho_w = ti.field(real, (N, max_phases))
        self.p_w = ti.field(real, (N, max_phases))  # boundary pressure seen by each phase
        if self.keep_saved:
            self.xn = ti.Vector.field(2, real, N)
            self.vn = ti.Vector.field(2, real, N)
            self.rhon = ti.field(real, N)
        # permutation scratch
        self._tv = [ti.Vector.field(2, real, N) for _ in range(5 if self.keep_saved else 3)]
        self._ts = [ti.field(real, N) for _ in range(5 if self.keep_saved else 4)]
        self._ti = [ti.field(ti.i32, N) for _ in range(4)]
        # phases
        self.n_phases = ti.field(ti.i32, ())
        self.ph_rho0 = ti.field(real, max_phases)
        self.ph_c0 = ti.field(real, max_phases)
        self.ph_gamma = ti.field(real, max_phases)
        self.ph_kappa = ti.field(real, max_phases)
        self.ph_z = ti.field(real, max_phases)    # acoustic impedance rho0 c0
        self.ph_pb = ti.field(real, max_phases)   # each phase's background pressure
        self._own_pb = []                         # Phase.background_pressure (None: shared)
        # runtime parameters, clock, errors
        self.prm = ti.Struct.field({k: (ti.types.vector(2, ti.f64) if dim == 2 else ti.f64)
                                    for k, (dim, _) in RUNTIME_PARAMETERS.items()}, shape=())
        self.t = ti.field(ti.f64, ())
        self.dt = ti.field(ti.f64, ())
        self.dtmin = ti.field(ti.f64, ())
        self.err = ti.field(ti.i32, N_ERR)
        self.err_pid = ti.field(ti.i32, N_ERR)
        # rigid bodies (always float64: few of them, and their time series are the output)
        nb = max(max_bodies, 1)
        self.n_bodies = ti.field(ti.i32, ())
        self.bpos = ti.Vector.field(2, ti.f64, nb)
        self.bang = ti.field(ti.f64, nb)
        self.bvel = ti.Vector.field(2, ti.f64, nb)
        self.bomg = ti.field(ti.f64, nb)
        self.bacc = ti.Vector.field(2, ti.f64, nb)
        self.balp = ti.field(ti.f64, nb)
        self.bforce = ti.Vector.field(2, ti.f64, nb)
        self.btorque = ti.field(ti.f64, nb)
        self.bmass = ti.field(ti.f64, nb)
        self.binertia = ti.field(ti.f64, nb)
        self.bfree = ti.Vector.field(3, ti.i32, nb)  # x, y, angle: 1 free, 0 prescribed
        self.bpos0 = ti.Vector.field(2, ti.f64, nb)
        self.bang0 = ti.field(ti.f64, nb)
        self.bvel0 = ti.Vector.field(2, ti.f64, nb)
        self.bomg0 = ti.field(ti.f64, nb)
        self.bpoly = ti.Vector.field(2, ti.f64, (nb, MAX_VERTICES))  # body frame outline
        self.bnv = ti.field(ti.i32, nb)
        self.brad = ti.field(ti.f64, nb)  # circumradius about the CoG
        self.bimp = ti.Vector.field(2, ti.f64, nb)  # contact impulse not yet applied
        self.bimp_t = ti.field(ti.f64, nb)         # its moment about the CoG
        self.n_kept_out = ti.field(ti.i64, max_phases)  # contacts (f_keep_out_of_bodies)
        self.sens_local = ti.Vector.field(2, ti.f64, (nb, MAX_SENSORS))  # body frame points
        self.sens_n = ti.field(ti.i32, nb)
        self.sens_h = ti.field(ti.f64, nb)  # smoothing length of the body's particles
        # body rows, then the sensors' pressures (columns HIST_COLS ...)
        self.bhist = ti.field(ti.f64, (HIST, nb, HIST_COLS + MAX_SENSORS))
        self.grid = NeighbourGrid(capacity, cell_capacity,
                                  h=self.h if self.variable_h else None)

    # ------------------------------------------------------------------ loading
    def load(self, arrays, phases, bodies, grid_lo, grid_hi, cell, domain, params):
        """Copy a particle set (dict of NumPy arrays) and the run's parameters in."""
        n = len(arrays["x"])
        if n > self.capacity:
            raise ValueError(f"{n} particles exceed solver capacity {self.capacity}")
        if len(phases) > self.max_phases:
            raise ValueError(f"{len(phases)} phases exceed the maximum of {self.max_phases}")
        if len(bodies) > self.max_bodies:
            raise ValueError(f"{len(bodies)} bodies exceed the maximum of {self.max_bodies}")
        self.n = n
        N = self.capacity

        def pad(a, shape_tail=(), dtype=None):
            out = np.zeros((N,) + shape_tail, dtype=dtype or a.dtype)
            out[:n] = a
            return out

        f = np.float32 if self.precision == "f32" else np.float64
        self.x.from_numpy(pad(arrays["x"].astype(f), (2,)))
        self.v.from_numpy(pad(arrays["v"].astype(f), (2,)))
        self.acc.from_numpy(np.zeros((N, 2), f))
        self.rho.from_numpy(pad(arrays["rho"].astype(f)))
        self.drho.from_numpy(np.zeros(N, f))
        self.p.from_numpy(np.zeros(N, f))
        self.mass.from_numpy(pad(arrays["mass"].astype(f)))
        self.vol.from_numpy(pad(arrays["vol"].astype(f)))
        self.h.from_numpy(pad(arrays["h"].astype(f)))
        self.phase.from_numpy(pad(arrays["phase"].astype(np.int32)))
        self.kind.from_numpy(pad(arrays["kind"].astype(np.int32)))
        self.pid.from_numpy(pad(np.arange(n, dtype=np.int32)))
        self.body_id.from_numpy(pad(arrays["body_id"].astype(np.int32)))
        self.local.from_numpy(pad(arrays["local"].astype(f), (2,)))
        self.set_phases(phases)
        self.n_bodies[None] = len(bodies)
        self.n_bodies_host = len(bodies)
        for b, body in enumerate(bodies):
            self.bpos[b] = body["pos"]
            self.bang[b] = body["angle"]
            self.bvel[b] = body["vel"]
            self.bomg[b] = body["omega"]
            self.bacc[b] = (0.0, 0.0)
            self.balp[b] = 0.0
            self.bmass[b] = body["mass"]
            self.binertia[b] = body["inertia"]
            self.bfree[b] = body["free"]
            verts = np.asarray(body["vertices"], dtype=np.float64)
            self.bnv[b] = len(verts)
            self.brad[b] = float(np.linalg.norm(verts, axis=1).max())
            for k, vtx in enumerate(verts):
                self.bpoly[b, k] = vtx
            sens = np.asarray(body.get("sensors", ()), dtype=np.float64).reshape(-1, 2)
            self.sens_n[b] = len(sens)
            for k, q in enumerate(sens):
                self.sens_local[b, k] = q
            own = arrays["body_id"] == b
            self.sens_h[b] = float(arrays["h"][own].max()) if own.any() else 0.0
        self.grid.configure(grid_lo, grid_hi, cell)
        hf = arrays["h"].astype(f)  # as the h field holds them: the grid's reach (grid.py)
        self.grid.set_h_range(hf.min(), hf.max())
        self.set_params(**params)
        self.prm.domain_lo[None] = domain[0]
        self.prm.domain_hi[None] = domain[1]
        self.prm.body_tolerance[None] = params.get("body_tolerance", 0.0)
        self.prm.repulsion_radius[None] = params.get("repulsion_radius", 0.0)  # r0 / h
        self.prm.contact_release_time[None] = params.get("contact_release_time", 0.0)
        self.n_kept_out.fill(0)
        self.bimp.fill(0.0)
        self.bimp_t.fill(0.0)
        self.t[None] = params.get("t0", 0.0)
        self.dt[None] = 0.0
        self.clear_errors()

    def set_phases(self, phases):
        self.n_phases[None] = len(phases)
        for k, ph in enumerate(phases):
            self.ph_rho0[k] = ph.rho0
            self.ph_c0[k] = ph.c0
            self.ph_gamma[k] = ph.gamma
            self.ph_kappa[k] = ph.kappa
            self.ph_z[k] = ph.rho0 * ph.c0
        self._own_pb = [getattr(ph, "background_pressure", None) for ph in phases]

    def set_params(self, gravity=(0.0, -9.81), gravity_ramp=0.0, alpha=0.02, delta=0.0,
                   cfl=0.25, background_pressure=0.0, **_ignored):
        self.prm.gravity[None] = gravity
        self.prm.gravity_ramp[None] = gravity_ramp
        self.prm.alpha[None] = alpha
        self.prm.delta[None] = delta
        self.prm.cfl[None] = cfl
        self.prm.background_pressure[None] = background_pressure
        for k, own in enumerate(self._own_pb):
            self.ph_pb[k] = background_pressure if own is None else own

    def clear_errors(self):
        self.err.fill(0)
        self.err_pid.fill(-1)

    # ------------------------------------------------------------------ helpers
    @ti.func
    def gravity64(self):
        """g(t) = g (1 - cos(pi t / t_ramp)) / 2 for t < t_ramp, then g: a smooth ramp leaves
        a residual acoustic oscillation ~ (pi / omega t_ramp)^2 instead of ~ 2 / (omega t_ramp)
        for a linear one."""
        ramp = ti.cast(1.0, ti.f64)
        tr = self.prm.gravity_ramp[None]
        if tr > 0.0 and self.t[None] < tr:
            ramp = 0.5 * (1.0 - ti.cos(3.141592653589793 * self.t[None] / tr))
        g = self.prm.gravity[None]
        return ti.Vector([g[0] * ramp, g[1] * ramp])

    @ti.func
    def gravity(self):
        """gravity64 in the solver's precision."""
        return ti.cast(self.gravity64(), self.real)

    # ------------------------------------------------------------------ neighbour grid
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

    # ------------------------------------------------------------------ physics kernels
    @ti.kernel
    def equation_of_state(self, n: ti.i32):
        self.f_equation_of_state(n)

    @ti.func
    def f_equation_of_state(self, n):
        """P_i from rho_i for every fluid particle (eq. 3)."""
        for i in range(n):
            k = self.phase[i]
            if k >= 0:
                self.p[i] = eos.pressure(self.rho[i], self.ph_rho0[k], self.ph_kappa[k],
                                         self.ph_gamma[k], self.ph_pb[k])
                self.vol[i] = self.mass[i] / self.rho[i]

    @ti.kernel
    def wall_pressure(self, n: ti.i32):
        self.f_wall_pressure(n)

    @ti.func
    def f_wall_pressure(self, n):
        """Adami extrapolation onto every wall and body particle (boundary.py)."""
        g = self.gravity()
        for w in range(n):
            if self.phase[w] < 0:
                boundary.extrapolate(self, w, g)

    @ti.kernel
    def fluid_rates(self, n: ti.i32, want_acc: ti.template(), want_drho: ti.template()):
        self.f_fluid_rates(n, want_acc, want_drho, 0.0)

    @ti.func
    def f_fluid_rates(self, n, want_acc: ti.template(), want_drho: ti.template(), back):
        """dv/dt and/or drho/dt of every fluid particle: sums of pair terms (formulation.py)
        over its neighbour list, at the pair separations `back` seconds earlier along v
        (formulation.pair)."""
        g = self.gravity()
        alpha = ti.cast(self.prm.alpha[None], self.real)
        delta = ti.cast(self.prm.delta[None], self.real)
        rep = ti.cast(self.prm.repulsion_radius[None], self.real)
        back_r = ti.cast(back, self.real)
        for i in range(n):
            phi = self.phase[i]
            if phi >= 0:
                xi, vi, rhoi, pi, hi = self.x[i], self.v[i], self.rho[i], self.p[i], self.h[i]
                ci = self.ph_c0[phi]
                a = g
                dr = ti.cast(0.0, self.real)
                base = i * ti.static(self.K)
                for k in range(self.ncount[i]):  # the neighbour list (f_build_neighbours)
                    j = self.nbr[base + k]
                    da, ddr = formulation.pair(self, j, xi, vi, rhoi, pi, hi, phi, ci,
                                               alpha, delta, rep, g, back_r, want_acc,
                                               want_drho, formulation.FLUID_NEIGHBOUR)
                    a += da
                    dr += ddr
                top = base + ti.static(self.K - 1)
                for k in range(self.nbcount[i]):
                    j = self.nbr[top - k]
                    da, ddr = formulation.pair(self, j, xi, vi, rhoi, pi, hi, phi, ci,
                                               alpha, delta, rep, g, back_r, want_acc,
                                               want_drho, formulation.BOUNDARY_NEIGHBOUR)
                    a += da
                    dr += ddr
                if ti.static(want_acc):
                    self.acc[i] = a
                if ti.static(want_drho):
                    self.drho[i] = dr

    @ti.kernel
    def advance_density(self, n: ti.i32):
        self.f_advance_density(n)

    @ti.func
    def f_advance_density(self, n):
        """rho += dt drho, then P = Tait(rho) (symplectic scheme: density moves with x)."""
        h = ti.cast(self.dt[None], self.real)
        for i in range(n):
            k = self.phase[i]
            if k >= 0:
                r = self.rho[i] + h * self.drho[i]
                self.rho[i] = r
                self.p[i] = eos.pressure(r, self.ph_rho0[k], self.ph_kappa[k],
                                         self.ph_gamma[k], self.ph_pb[k])
                self.vol[i] = self.mass[i] / r

    @ti.kernel
    def body_loads(self, n: ti.i32):
        self.f_body_loads(n)

    @ti.func
    def f_body_loads(self, n):
        """Force and torque on each body: minus the sum of the pair forces its particles
        exert on the fluid (PHYSICS.md section 5), so body + fluid momentum is conserved."""
        alpha = ti.cast(self.prm.alpha[None], self.real)
        delta = ti.cast(self.prm.delta[None], self.real)
        rep = ti.cast(self.prm.repulsion_radius[None], self.real)
        gr = self.gravity()
        for b in range(self.n_bodies[None]):
            self.bforce[b] = ti.Vector([0.0, 0.0], dt=ti.f64)
            self.btorque[b] = 0.0
        for w in range(n):
            b = self.body_id[w]
            if b >= 0:
                xw = self.x[w]
                f = ti.Vector.zero(ti.f64, 2)
                cx, cy = self.grid.cell_xy(xw)
                kr = self.grid.reach(cx, cy, self.h[w])  # R; variable h: its own (grid.py)
                for dy in range(-kr, kr + 1):
                    begin, end = self.grid.row_range_k(cx, cy + dy, kr)
                    for kk in range(begin, end):
                        j = self.grid.perm[kk]  # sorted slot -> particle
                        phj = self.phase[j]
                        if phj >= 0:
                            da, _ = formulation.pair(self, w, self.x[j], self.v[j], self.rho[j],
                                                     self.p[j], self.h[j], phj,
                                                     self.ph_c0[phj], alpha, delta, rep, gr, 0.0,
                                                     True, False, formulation.BOUNDARY_NEIGHBOUR)
                            f -= ti.cast(self.mass[j] * da, ti.f64)
                r = ti.cast(xw, ti.f64) - self.bpos[b]
                self.bforce[b] += f
                self.btorque[b] += r[0] * f[1] - r[1] * f[0]
        # contact impulses (f_keep_out_of_bodies) as a force, released over CONTACT_TAU
        dt = self.dt[None]
        rel = ti.min(dt / ti.max(self.prm.contact_release_time[None], 1e-30), 1.0)
        g = self.gravity64()
        for b in range(self.n_bodies[None]):
            if dt > 0.0:
                self.bforce[b] += rel / dt * self.bimp[b]
                self.btorque[b] += rel / dt * self.bimp_t[b]
                self.bimp[b] *= 1.0 - rel
                self.bimp_t[b] *= 1.0 - rel
            a = self.bforce[b] / self.bmass[b] + g
            al = self.btorque[b] / self.binertia[b]
            fr = self.bfree[b]
            self.bacc[b] = ti.Vector([a[0] * fr[0], a[1] * fr[1]])
            self.balp[b] = al * fr[2]

    # ------------------------------------------------------------------ integrator kernels
    @ti.func
    def place_bodies(self, n):
        """Body particles rigidly placed from their body's state, with its velocity."""
        for i in range(n):
            b = self.body_id[i]
            if b >= 0:
                c, s = ti.cos(self.bang[b]), ti.sin(self.bang[b])
                lo = ti.cast(self.local[i], ti.f64)
                r = ti.Vector([c * lo[0] - s * lo[1], s * lo[0] + c * lo[1]])
                self.x[i] = ti.cast(self.bpos[b] + r, self.real)
                self.v[i] = ti.cast(self.bvel[b] + self.bomg[b] * ti.Vector([-r[1], r[0]]),
                                    self.real)

    @ti.kernel
    def kick(self, n: ti.i32, frac: ti.f64):
        self.f_kick(n, frac)

    @ti.func
    def f_kick(self, n, frac):
        """v += frac dt a (fluid); V += frac dt A, omega += frac dt alpha (bodies)."""
        h = ti.cast(frac * self.dt[None], self.real)
        for i in range(n):
            if self.phase[i] >= 0:
                self.v[i] += h * self.acc[i]
        hb = frac * self.dt[None]
        for b in range(self.n_bodies[None]):
            self.bvel[b] += hb * self.bacc[b]
            self.bomg[b] += hb * self.balp[b]
        self.place_bodies(n)

    @ti.kernel
    def drift(self, n: ti.i32):
        self.f_drift(n)

    @ti.func
    def f_drift(self, n):
        """x += dt v (fluid), body pose += dt (V, omega), body particles placed."""
        h = ti.cast(self.dt[None], self.real)
        for i in range(n):
            if self.phase[i] >= 0:
                self.x[i] += h * self.v[i]
        for b in range(self.n_bodies[None]):
            self.bpos[b] += self.dt[None] * self.bvel[b]
            self.bang[b] += self.dt[None] * self.bomg[b]
        self.place_bodies(n)

    @ti.kernel
    def predict(self, n: ti.i32):
        self.f_predict(n)

    @ti.func
    def f_predict(self, n):
        """Predictor: save state n, then half-step with the previous rates."""
        h = ti.cast(0.5 * self.dt[None], self.real)
        for i in range(n):
            if ti.static(self.keep_saved):
                self.xn[i] = self.x[i]
                self.vn[i] = self.v[i]
                self.rhon[i] = self.rho[i]
                if self.phase[i] >= 0:
                    self.x[i] += h * self.v[i]
                    self.v[i] += h * self.acc[i]
                    self.rho[i] += h * self.drho[i]
        hb = 0.5 * self.dt[None]
        for b in range(self.n_bodies[None]):
            self.bpos0[b] = self.bpos[b]
            self.bvel0[b] = self.bvel[b]
            self.bang0[b] = self.bang[b]
            self.bomg0[b] = self.bomg[b]
            self.bpos[b] += hb * self.bvel[b]
            self.bang[b] += hb * self.bomg[b]
            self.bvel[b] += hb * self.bacc[b]
            self.bomg[b] += hb * self.balp[b]
        self.place_bodies(n)

    @ti.kernel
    def correct(self, n: ti.i32):
        self.f_correct(n)

    @ti.func
    def f_correct(self, n):
        """Corrector: v = v_n + dt a*, rho = rho_n + dt drho*, x = x_n + dt (v_n + v)/2."""
        h = ti.cast(self.dt[None], self.real)
        for i in range(n):
            if ti.static(self.keep_saved):
                if self.phase[i] >= 0:
                    vnew = self.vn[i] + h * self.acc[i]
                    self.x[i] = self.xn[i] + 0.5 * h * (self.vn[i] + vnew)
                    self.v[i] = vnew
                    self.rho[i] = self.rhon[i] + h * self.drho[i]
        hb = self.dt[None]
        for b in range(self.n_bodies[None]):
            vb = self.bvel0[b] + hb * self.bacc[b]
            ob = self.bomg0[b] + hb * self.balp[b]
            self.bpos[b] = self.bpos0[b] + 0.5 * hb * (self.bvel0[b] + vb)
            self.bang[b] = self.bang0[b] + 0.5 * hb * (self.bomg0[b] + ob)
            self.bvel[b] = vb
            self.bomg[b] = ob
        self.place_bodies(n)

    @ti.kernel
    def advance_clock(self):
        self.f_advance_clock()

    @ti.func
    def f_advance_clock(self):
        self.t[None] += self.dt[None]

    @ti.kernel
    def time_step_and_checks(self, n: ti.i32):
        self.f_time_step_and_checks(n)

    @ti.func
    def f_time_step_and_checks(self, n):
        """New dt (PHYSICS.md section 6) and the fault checks, over all fluid particles:
            dt = min_i( CFL h_i / (c_i + |v_i|),  0.25 sqrt(h_i / |a_i|),  h_i / (alpha c_i) )
        Faults: NaN, a particle outside the domain, a flow speed above the sound speed, a
        body outside the domain (a particle inside a body: f_keep_out_of_bodies)."""
        cfl = self.prm.cfl[None]
        alpha = self.prm.alpha[None]
        lo_d, hi_d = self.prm.domain_lo[None], self.prm.domain_hi[None]
        self.dtmin[None] = 1e30
        for i in range(n):
            k = self.phase[i]
            if k >= 0:
                x, v, a = self.x[i], self.v[i], self.acc[i]
                hi = ti.cast(self.h[i], ti.f64)
                ci = ti.cast(self.ph_c0[k], ti.f64)
                vn = ti.cast(v.norm(), ti.f64)
                an = ti.cast(a.norm(), ti.f64)
                d = cfl * hi / (ci + vn)
                d = ti.min(d, 0.25 * ti.sqrt(hi / ti.max(an, 1e-12)))
                if alpha > 0.0:
                    d = ti.min(d, hi / (alpha * ci))
                ti.atomic_min(self.dtmin[None], d)
                bad = ti.math.isnan(x[0] + x[1] + v[0] + v[1] + self.rho[i] + a[0] + a[1])
                if bad:
                    self.err[ERR_NAN] = 1
                    self.err_pid[ERR_NAN] = self.pid[i]
                elif (x[0] < lo_d[0] or x[0] > hi_d[0] or x[1] < lo_d[1] or x[1] > hi_d[1]):
                    self.err[ERR_ESCAPE] = 1
                    self.err_pid[ERR_ESCAPE] = self.pid[i]
                elif vn > ci:
                    self.err[ERR_SPEED] = 1
                    self.err_pid[ERR_SPEED] = self.pid[i]
        for b in range(self.n_bodies[None]):
            p = self.bpos[b]
            if (p[0] < lo_d[0] or p[0] > hi_d[0] or p[1] < lo_d[1] or p[1] > hi_d[1]):
                self.err[ERR_BODY_OUT] = 1
                self.err_pid[ERR_BODY_OUT] = b
        self.dt[None] = self.dtmin[None]

    @ti.func
    def outline_nearest(self, b, x):
        """Where world point x is relative to body b's outline: the signed distance
        (negative inside), the nearest outline point as an offset from the centre of
        gravity, and the outward unit normal there (world frame).  Even-odd test plus
        distance to the edges; at a vertex the normal is along x - p (outside) or p - x
        (inside)."""
        r = x - self.bpos[b]
        c, s = ti.cos(self.bang[b]), ti.sin(self.bang[b])
        q = ti.Vector([c * r[0] + s * r[1], -s * r[0] + c * r[1]])  # body frame
        nv = self.bnv[b]
        inside = False
        dmin = ti.cast(1e30, ti.f64)
        near = q
        nrm = ti.Vector([0.0, 1.0], dt=ti.f64)
        for k in range(nv):
            a = self.bpoly[b, k]
            e = self.bpoly[b, (k + 1) % nv]
            if (a[1] > q[1]) != (e[1] > q[1]):
                xc = a[0] + (q[1] - a[1]) * (e[0] - a[0]) / (e[1] - a[1])
                if q[0] < xc:
                    inside = not inside
            ab = e - a
            t = ti.min(ti.max((q - a).dot(ab) / ab.dot(ab), 0.0), 1.0)
            pk = a + t * ab
            dk = (q - pk).norm()
            if dk < dmin:
                dmin = dk
                near = pk
                nrm = ti.Vector([ab[1], -ab[0]]) / ab.norm()  # outward: the outline is CCW
        sgn = ti.select(inside, -1.0, 1.0)
        if dmin > 1e-9:
            nrm = sgn * (q - near) / dmin
        return (sgn * dmin, ti.Vector([c * near[0] - s * near[1], s * near[0] + c * near[1]]),
                ti.Vector([c * nrm[0] - s * nrm[1], s * nrm[0] + c * nrm[1]]))

    @ti.func
    def f_keep_out_of_bodies(self, n):
        """Contact with a body's surface, after each position update.  A fluid particle
        closer to body b's outline than d/2, d = prm.body_tolerance = dx/2 (inside it by up to d),
        is put back at d -- where the first fluid layer rests -- along the outward normal n
        at the nearest point p of the outline, and may no longer approach the surface there
        (an inelastic contact):
            x_i = p + d n,    v_i -= min((v_i - V_b - omega_b x r) . n, 0) n
        Deeper than d inside is the ERR_IN_BODY fault (the particle crossed the first layer
        of body particles).  The momentum m_i dv_i the particle gains is the body's loss:
        bimp, bimp_t, which f_body_loads applies as a force over prm.contact_release_time (the
        acoustic time of the kernel support), so body + fluid momentum stays exact.  It is
        the position bound SPHinXsys applies at walls, with the normal velocity added.  What
        it catches: air caught in a film thinner than dx at the contact line, driven into
        the hull by the water's pressure (over the air's density: 1e5-1e6 m/s^2), and water
        at the jet root (oger2005 with air under eqs. 15-17: one thread stopped at
        t = 0.3577 s with an air particle in the hull without it).  n_kept_out counts them
        per phase (docs/design.md gives the counts per run)."""
        d = self.prm.body_tolerance[None]
        for i in range(n):
            if self.phase[i] >= 0:
                for b in range(self.n_bodies[None]):
                    x = ti.cast(self.x[i], ti.f64)
                    if (x - self.bpos[b]).norm() < self.brad[b] + d:
                        sd, near, nw = self.outline_nearest(b, x)
                        if sd < -d:
                            self.err[ERR_IN_BODY] = 1
                            self.err_pid[ERR_IN_BODY] = self.pid[i]
                        elif sd < 0.5 * d:
                            rw = near + d * nw
                            vb = self.bvel[b] + self.bomg[b] * ti.Vector([-rw[1], rw[0]])
                            v = ti.cast(self.v[i], ti.f64)
                            dv = -ti.min((v - vb).dot(nw), 0.0) * nw
                            jm = ti.cast(self.mass[i], ti.f64) * dv
                            self.bimp[b] -= jm
                            self.bimp_t[b] -= rw[0] * jm[1] - rw[1] * jm[0]
                            self.x[i] = ti.cast(self.bpos[b] + rw, self.real)
                            self.v[i] = ti.cast(v + dv, self.real)
                            self.n_kept_out[self.phase[i]] += 1

    @ti.func
    def pair_h(self, hi, j):
        """h_ij = (h_i + h_j) / 2 with variable h, else h_i (the pair terms, the wall
        extrapolation and the pair counts all use it)."""
        hij = hi
        if ti.static(self.variable_h):
            hij = 0.5 * (hi + self.h[j])
        return hij

    @ti.kernel
    def record_bodies(self, row: ti.i32):
        self.f_record_bodies(row)

    @ti.func
    def f_record_bodies(self, row):
        """Body state into row `row` of the device-side history buffer."""
        for b in range(self.n_bodies[None]):
            vals = ti.Vector([self.t[None], self.bpos[b][0], self.bpos[b][1], self.bang[b],
                              self.bvel[b][0], self.bvel[b][1], self.bomg[b],
                              self.bacc[b][0], self.bacc[b][1], self.balp[b],
                              self.bforce[b][0], self.bforce[b][1], self.btorque[b]], dt=ti.f64)
            for c in ti.static(range(HIST_COLS)):
                self.bhist[row, b, c] = vals[c]
            for k in range(self.sens_n[b]):
                self.bhist[row, b, HIST_COLS + k] = self.sensor_pressure(b, k)

    @ti.func
    def sensor_pressure(self, b, k):
        """Pressure at hull sensor k of body b, interpolated from the fluid (every phase) by
        a Shepard sum, P_s = sum_j P_j V_j W(|x_s - x_j|, h_j) / sum_j V_j W(...): half the
        support lies inside the hull, where there is no fluid, and the normalisation by the
        weights present makes the sum a mean of the fluid next to the point (no wall
        particle enters it).  The sensor point is on the outline, given in the body frame
        and carried with the body; no fluid within reach: 0 (the background is gauge)."""
        q = self.sens_local[b, k]
        c, sn = ti.cos(self.bang[b]), ti.sin(self.bang[b])
        xs = self.bpos[b] + ti.Vector([c * q[0] - sn * q[1], sn * q[0] + c * q[1]])
        xr = ti.cast(xs, self.real)
        cx, cy = self.grid.cell_xy(xr)
        kr = self.grid.reach(cx, cy, self.sens_h[b])
        sw = ti.cast(0.0, ti.f64)
        sp = ti.cast(0.0, ti.f64)
        for dy in range(-kr, kr + 1):
            begin, end = self.grid.row_range_k(cx, cy + dy, kr)
            for kk in range(begin, end):
                j = self.grid.perm[kk]  # sorted slot -> particle
                if self.phase[j] >= 0:
                    wt = ti.cast(self.vol[j] * kernel.w_of(self, (xr - self.x[j]).norm(),
                                                           self.h[j]), ti.f64)
                    sw += wt
                    sp += wt * ti.cast(self.p[j], ti.f64)
        return ti.select(sw > 0.0, sp / ti.max(sw, 1e-300), 0.0)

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

    # ------------------------------------------------------------------ read-back
    def particles(self):
        """A snapshot as NumPy arrays, in creation order (by pid)."""
        n = self.n
        order = np.argsort(self.pid.to_numpy()[:n])
        out = {
            "position": self.x.to_numpy()[:n][order],
            "velocity": self.v.to_numpy()[:n][order],
            "density": self.rho.to_numpy()[:n][order],
            "pressure": self.p.to_numpy()[:n][order],
            "mass": self.mass.to_numpy()[:n][order],
            "phase": self.phase.to_numpy()[:n][order],
            "kind": self.kind.to_numpy()[:n][order],
        }
        return out

    def bodies_state(self):
        nb = self.n_bodies[None]
        res = []
        for b in range(nb):
            res.append({
                "position": np.array(self.bpos[b]), "angle": float(self.bang[b]),
                "velocity": np.array(self.bvel[b]), "angular_velocity": float(self.bomg[b]),
                "acceleration": np.array(self.bacc[b]),
                "angular_acceleration": float(self.balp[b]),
                "force": np.array(self.bforce[b]), "torque": float(self.btorque[b]),
            })
        return res

    def compiled_kernel_count(self):
        """How many kernel instantiations this class holds (for no-recompile tests)."""
        total = 0
        for cls in (Solver, NeighbourGrid):
            for name in dir(cls):
                fn = getattr(cls, name)
                prim = getattr(fn, "_primal", None)
                if prim is not None and hasattr(prim, "compiled_kernels"):
                    total += len(prim.compiled_kernels)
        return total
