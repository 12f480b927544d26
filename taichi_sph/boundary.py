"""Wall and body boundary particles: pressure extrapolated from the fluid (Adami, Hu & Adams
2012; PHYSICS.md section 4).

    P_w = [ sum_f P_f W_wf + (g - a_w) . sum_f rho_f r_wf W_wf ] / sum_f W_wf,  r_wf = x_w - x_f

over the fluid particles f (every phase) near boundary particle w; a_w is the wall's
acceleration (zero for the tank, the rigid-body acceleration at w for a body).  A boundary
particle with no fluid near it takes the background pressure, and P_w is never below it:
a wall does not pull fluid (no tension at walls; without the clamp, the separated flow at a
wedge's knuckle sucks water particles into the body).  Then, for each phase p, the
density that phase has at P_w is stored in rho_w[w, p] (inverse Tait EOS).
"""
import taichi as ti

from . import eos, kernel


@ti.func
def extrapolate(s: ti.template(), w, g):
    """Adami pressure of boundary particle w; g is the current gravity vector."""
    xw = s.x[w]
    hw = s.h[w]
    cx, cy = s.grid.cell_xy(xw)
    sw = ti.cast(0.0, s.real)
    sp = ti.cast(0.0, s.real)
    sr = ti.Vector.zero(s.real, 2)
    for dy in ti.static(range(-s.grid.R, s.grid.R + 1)):
        begin, end = s.grid.row_range(cx, cy + dy)
        for j in range(begin, end):
            r = xw - s.x[j]
            hij = hw
            if ti.static(s.variable_h):
                hij = 0.5 * (hw + s.h[j])
            wt = ti.select(s.phase[j] >= 0, kernel.w(r.norm(), hij), 0.0)
            sw += wt
            sp += wt * s.p[j]
            sr += (wt * s.rho[j]) * r
    aw = ti.Vector.zero(s.real, 2)
    if ti.static(s.max_bodies > 0):
        b = s.body_id[w]
        if b >= 0:
            rw = xw - s.bpos[b]
            om = s.bomg[b]
            al = s.balp[b]
            aw = ti.cast(s.bacc[b] + al * ti.Vector([-rw[1], rw[0]]) - om * om * rw, s.real)
    pb = ti.cast(s.prm[s.PB], s.real)
    pw = pb
    if sw > 0.0:
        pw = ti.max((sp + (g - aw).dot(sr)) / sw, pb)
    s.p[w] = pw
    for k in range(s.n_phases[None]):
        s.rho_w[w, k] = eos.density(pw, s.ph_rho0[k], s.ph_kappa[k], s.ph_gamma[k], s.ph_pb[k])
