"""The rigid bodies' passes (a mixin of core.solver.Solver, over its fields): loads from
the pair forces (docs/theory.md, rigid bodies), rigid placement of their particles, contact
with their outline, and the body series with the hull pressure sensors."""
import taichi as ti

from . import formulation, kernel
from .kinds import ERR_IN_BODY, HIST_COLS


class BodyPasses:
    @ti.kernel
    def body_loads(self, n: ti.i32):
        self.f_body_loads(n)

    @ti.func
    def f_body_loads(self, n):
        """Force and torque on each body: minus the sum of the pair forces its particles
        exert on the fluid (docs/theory.md section 10), so body + fluid momentum is conserved."""
        alpha = ti.cast(self.prm.alpha[None], self.real)
        delta = ti.cast(self.prm.delta[None], self.real)
        rep = ti.cast(self.prm.repulsion_radius[None], self.real)
        gr = self.gravity()
        ti.loop_config(serialize=True)  # a loop over the bodies: no dispatch
        for b in range(self.n_bodies[None]):
            self.bforce[b] = ti.Vector([0.0, 0.0], dt=ti.f64)
            self.btorque[b] = 0.0
        ti.loop_config(serialize=self.serial)
        for w in range(n):
            b = self.body_id[w]
            if b >= 0:
                xw = self.x[w]
                f = ti.Vector.zero(ti.f64, 2)
                base = w * ti.static(self.K)
                for k in range(self.ncount[w]):  # w's fluid neighbours (f_build_neighbours)
                    j = self.nbr[base + k]
                    phj = self.phase[j]
                    da, _ = formulation.pair(self, w, self.x[j], self.v[j], self.rho[j],
                                             self.p[j], self.h[j], phj, self.ph_c0[phj],
                                             alpha, delta, rep, gr, 0.0, True, False,
                                             formulation.BOUNDARY_NEIGHBOUR)
                    f -= ti.cast(self.mass[j] * da, ti.f64)
                r = ti.cast(xw, ti.f64) - self.bpos[b]
                self.bforce[b] += f
                self.btorque[b] += r[0] * f[1] - r[1] * f[0]
        # contact impulses (f_keep_out_of_bodies) as a force, released over CONTACT_TAU
        dt = self.dt[None]
        rel = ti.min(dt / ti.max(self.prm.contact_release_time[None], 1e-30), 1.0)
        g = self.gravity64()
        ti.loop_config(serialize=True)  # a loop over the bodies: no dispatch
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

    @ti.func
    def place_bodies(self, n):
        """Body particles rigidly placed from their body's state, with its velocity (no loop
        at all in a scene without bodies)."""
        if ti.static(self.max_bodies > 0):
            ti.loop_config(serialize=self.serial)
            for i in range(n):
                b = self.body_id[i]
                if b >= 0:
                    c, s = ti.cos(self.bang[b]), ti.sin(self.bang[b])
                    lo = ti.cast(self.local[i], ti.f64)
                    r = ti.Vector([c * lo[0] - s * lo[1], s * lo[0] + c * lo[1]])
                    self.x[i] = ti.cast(self.bpos[b] + r, self.real)
                    self.v[i] = ti.cast(self.bvel[b] + self.bomg[b] * ti.Vector([-r[1], r[0]]),
                                        self.real)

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
        ti.loop_config(serialize=self.serial)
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

    @ti.kernel
    def record_bodies(self, row: ti.i32):
        self.f_record_bodies(row)

    @ti.func
    def f_record_bodies(self, row):
        """Body state into row `row` of the device-side history buffer."""
        ti.loop_config(serialize=True)  # a loop over the bodies: no dispatch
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
        # the cells hold the particles at x_ref, up to `moved` from x (neighbours.py): the
        # reach of h + h_j + S + max(0, moved - S) covers them
        skin = self.prm.skin_length[None]
        kr = self.grid.reach_beyond(cx, cy, self.sens_h[b], skin,
                                    ti.max(ti.cast(self.moved[None], ti.f64) - skin, 0.0))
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
