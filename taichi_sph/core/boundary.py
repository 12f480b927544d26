"""Wall and body boundary particles: pressure extrapolated from the fluid (Adami, Hu & Adams
2012; docs/theory.md section 8).

    P_w = [ sum_f P_f W_wf + (g - a_w) . sum_f rho_f r_wf W_wf ] / sum_f W_wf,  r_wf = x_w - x_f

over the fluid particles f (every phase) near boundary particle w; a_w is the wall's
acceleration (zero for the tank, the rigid-body acceleration at w for a body).  A boundary
particle with no fluid near it takes the background pressure, and P_w is never below it:
a wall does not pull fluid (no tension at walls; without the clamp, the separated flow at a
wedge's knuckle sucks water particles into the body).  P_w (all phases) is stored in p[w]
for output.  What a fluid particle of phase k feels is the same sum over the phase-k
neighbours of w only, p_w[w, k] (clamped at phase k's own P_b; P_w where w has no phase-k
neighbour), with rho_w[w, k] the density phase k has at that pressure (inverse Tait EOS).
Per phase, because at a contact line the all-phase sum extrapolates water's rho g into the
air (an error ~rho_w g h on a ~6 Pa air column) and drives an air vortex in the corner; with
one phase p_w[w, 0] is P_w exactly.  Hulls (body particles) do the same under the default
`acoustic_interface` formulation: the air reads the air's pressure on the hull, not the
water's (SPHinXsys extrapolates each fluid's wall state from that fluid alone).  Under
`multiphase` (eqs. 15-17 for every pair) a hull presents the all-phase P_w to every phase:
there an air particle squeezed between the water and a hull must feel the water's pressure
through the hull, or the water drives it into the body at keel contact (oger2005 with air
stopped at t = 0.3556 s with per-phase hull pressure under eqs. 15-17).
"""
import taichi as ti

from . import eos, kernel

from .kinds import BODY


@ti.func
def extrapolate(s: ti.template(), w, g):
    """Adami pressure of boundary particle w; g is the current gravity vector."""
    xw = s.x[w]
    hw = s.h[w]
    mp = ti.static(s.max_phases)
    sw = ti.Vector.zero(s.real, mp)   # the sums, per phase of the fluid neighbour
    sp = ti.Vector.zero(s.real, mp)
    srx = ti.Vector.zero(s.real, mp)
    sry = ti.Vector.zero(s.real, mp)
    base = w * ti.static(s.K)
    for k in range(s.ncount[w]):  # w's fluid neighbours (neighbours.f_build_neighbours)
        j = s.nbr[base + k]
        r = xw - s.x[j]
        hij = s.pair_h(hw, j)
        phj = s.phase[j]
        wt = kernel.w_of(s, r.norm(), hij)  # zero beyond the support (a skin's extra pairs)
        wr = (wt * s.rho[j]) * r
        for k2 in ti.static(range(mp)):
            on = phj == k2
            sw[k2] += ti.select(on, wt, 0.0)
            sp[k2] += ti.select(on, wt * s.p[j], 0.0)
            srx[k2] += ti.select(on, wr[0], 0.0)
            sry[k2] += ti.select(on, wr[1], 0.0)
    aw = ti.Vector.zero(s.real, 2)
    if ti.static(s.max_bodies > 0):
        b = s.body_id[w]
        if b >= 0:
            rw = xw - s.bpos[b]
            om = s.bomg[b]
            al = s.balp[b]
            aw = ti.cast(s.bacc[b] + al * ti.Vector([-rw[1], rw[0]]) - om * om * rw, s.real)
    pb = ti.cast(s.prm.background_pressure[None], s.real)
    if ti.static(mp == 1):  # one phase: P_w is what it sees (its own P_b)
        pb = s.ph_pb[0]
    ga = g - aw
    sw_all = sw.sum()
    pw = pb
    if sw_all > 0.0:
        pw = ti.max((sp.sum() + (ga[0] * srx.sum() + ga[1] * sry.sum())) / sw_all, pb)
    s.p[w] = pw
    for k in ti.static(range(mp)):
        if k < s.n_phases[None]:
            pk = pw  # a phase with no particle near w sees the all-phase value
            if sw[k] > 0.0 and (ti.static(s.acoustic) or s.kind[w] != BODY):
                pk = ti.max((sp[k] + (ga[0] * srx[k] + ga[1] * sry[k])) / sw[k], s.ph_pb[k])
            s.p_w[w, k] = pk
            s.rho_w[w, k] = eos.density(pk, s.ph_rho0[k], s.ph_kappa[k], s.ph_gamma[k],
                                        s.ph_pb[k])
