"""The fluid passes of a time step (a mixin of core.solver.Solver, over its fields): the
equation of state (eq. 3), the wall pressure (boundary.py), the fluid rates as sums of pair
terms (formulation.py: eqs. 11-12 or 16-17 and the interface state), the integrators'
updates (kick, drift, predict, correct), and the time step with the fault checks."""
import taichi as ti

from . import boundary, eos, formulation
from .kinds import ERR_BODY_OUT, ERR_ESCAPE, ERR_NAN, ERR_SPEED, N_ERR


class FluidPasses:
    @ti.kernel
    def equation_of_state(self, n: ti.i32):
        self.f_equation_of_state(n)

    @ti.func
    def f_equation_of_state(self, n):
        """P_i from rho_i for every fluid particle (eq. 3)."""
        ti.loop_config(serialize=self.serial)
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
        ti.loop_config(serialize=self.serial)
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
        ti.loop_config(serialize=self.serial)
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

    @ti.func
    def f_advance_density(self, n):
        """rho += dt drho, then P = Tait(rho) (symplectic scheme: density moves with x)."""
        h = ti.cast(self.dt[None], self.real)
        ti.loop_config(serialize=self.serial)
        for i in range(n):
            k = self.phase[i]
            if k >= 0:
                r = self.rho[i] + h * self.drho[i]
                self.rho[i] = r
                self.p[i] = eos.pressure(r, self.ph_rho0[k], self.ph_kappa[k],
                                         self.ph_gamma[k], self.ph_pb[k])
                self.vol[i] = self.mass[i] / r

    @ti.func
    def f_kick_bodies(self, frac):
        if ti.static(self.max_bodies > 0):  # no loop at all in a scene without bodies
            hb = frac * self.dt[None]
            ti.loop_config(serialize=True)  # a loop over the bodies: no dispatch
            for b in range(self.n_bodies[None]):
                self.bvel[b] += hb * self.bacc[b]
                self.bomg[b] += hb * self.balp[b]

    @ti.func
    def f_kick_drift(self, n, frac):
        """The symplectic scheme's kick and drift in one loop over the fluid particles:
        v += frac dt a, then x += dt v; bodies kicked (V, omega), then moved (pose), their
        particles placed once."""
        hk = ti.cast(frac * self.dt[None], self.real)
        h = ti.cast(self.dt[None], self.real)
        ti.loop_config(serialize=self.serial)
        for i in range(n):
            if self.phase[i] >= 0:
                v = self.v[i] + hk * self.acc[i]
                self.v[i] = v
                self.x[i] += h * v
        self.f_kick_bodies(frac)
        self.f_drift_bodies()
        self.place_bodies(n)

    @ti.func
    def f_drift_bodies(self):
        if ti.static(self.max_bodies > 0):
            ti.loop_config(serialize=True)  # a loop over the bodies: no dispatch
            for b in range(self.n_bodies[None]):
                self.bpos[b] += self.dt[None] * self.bvel[b]
                self.bang[b] += self.dt[None] * self.bomg[b]

    @ti.kernel
    def predict(self, n: ti.i32):
        self.f_predict(n)

    @ti.func
    def f_predict(self, n):
        """Predictor: save state n, then half-step with the previous rates."""
        h = ti.cast(0.5 * self.dt[None], self.real)
        ti.loop_config(serialize=self.serial)
        for i in range(n):
            if ti.static(self.keep_saved):
                self.xn[i] = self.x[i]
                self.vn[i] = self.v[i]
                self.rhon[i] = self.rho[i]
                if self.phase[i] >= 0:
                    self.x[i] += h * self.v[i]
                    self.v[i] += h * self.acc[i]
                    self.rho[i] += h * self.drho[i]
        if ti.static(self.max_bodies > 0):
            hb = 0.5 * self.dt[None]
            ti.loop_config(serialize=True)  # a loop over the bodies: no dispatch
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
        ti.loop_config(serialize=self.serial)
        for i in range(n):
            if ti.static(self.keep_saved):
                if self.phase[i] >= 0:
                    vnew = self.vn[i] + h * self.acc[i]
                    self.x[i] = self.xn[i] + 0.5 * h * (self.vn[i] + vnew)
                    self.v[i] = vnew
                    self.rho[i] = self.rhon[i] + h * self.drho[i]
        if ti.static(self.max_bodies > 0):
            hb = self.dt[None]
            ti.loop_config(serialize=True)  # a loop over the bodies: no dispatch
            for b in range(self.n_bodies[None]):
                vb = self.bvel0[b] + hb * self.bacc[b]
                ob = self.bomg0[b] + hb * self.balp[b]
                self.bpos[b] = self.bpos0[b] + 0.5 * hb * (self.bvel0[b] + vb)
                self.bang[b] = self.bang0[b] + 0.5 * hb * (self.bomg0[b] + ob)
                self.bvel[b] = vb
                self.bomg[b] = ob
        self.place_bodies(n)

    @ti.func
    def f_advance_clock(self):
        self.t[None] += self.dt[None]

    @ti.kernel
    def time_step_and_checks(self, n: ti.i32):
        self.f_time_step_and_checks(n, False)

    @ti.func
    def f_time_step_and_checks(self, n, kick_first: ti.template()):
        """New dt (docs/theory.md section 11) and the fault checks, over all fluid particles:
            dt = min_i( CFL h_i / (c_i + |v_i|),  0.25 sqrt(h_i / |a_i|),  h_i / (alpha c_i) )
        Faults: NaN, a particle outside the domain, a flow speed above the sound speed, a
        body outside the domain (a particle inside a body: f_keep_out_of_bodies).
        kick_first (static): the kick v += dt/2 a first, in the same loop (the symplectic scheme's
        last kick: each particle's v += dt/2 a, then its dt from that v; one parallel loop
        fewer per step, the same arithmetic)."""
        cfl = self.prm.cfl[None]
        alpha = self.prm.alpha[None]
        lo_d, hi_d = self.prm.domain_lo[None], self.prm.domain_hi[None]
        hk = ti.cast(0.5 * self.dt[None], self.real)
        self.dtmin[None] = 1e30
        ti.loop_config(serialize=self.serial)
        for i in range(n):
            k = self.phase[i]
            if k >= 0:
                if ti.static(kick_first):
                    self.v[i] += hk * self.acc[i]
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
        if ti.static(kick_first):
            self.f_kick_bodies(0.5)  # with this step's dt, before it is replaced below
            self.place_bodies(n)
        if ti.static(self.max_bodies > 0):
            ti.loop_config(serialize=True)  # a loop over the bodies: no dispatch
            for b in range(self.n_bodies[None]):
                p = self.bpos[b]
                if (p[0] < lo_d[0] or p[0] > hi_d[0] or p[1] < lo_d[1] or p[1] > hi_d[1]):
                    self.err[ERR_BODY_OUT] = 1
                    self.err_pid[ERR_BODY_OUT] = b
        self.dt[None] = self.dtmin[None]
        fault = 0  # any fault flag of the run so far: the host reads this one scalar
        for k in ti.static(range(N_ERR)):
            fault = fault | self.err[k]
        self.fault[None] = fault
