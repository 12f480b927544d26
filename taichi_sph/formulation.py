"""Pair interactions: the two discrete formulations, artificial viscosity, delta-SPH.

For a fluid particle i and a neighbour j (fluid of any phase, wall or body particle) the pair
contributes to dv_i/dt and drho_i/dt:

`standard` (paper eqs. 11-12):
    dv_i   += -m_j (P_i/rho_i^2 + P_j/rho_j^2) grad_i W_ij
    drho_i +=  m_j (v_i - v_j) . grad_i W_ij
`multiphase` (paper eqs. 16-17, Colagrossi & Landrini 2003):
    dv_i   += -m_j (P_i + P_j) / (rho_i rho_j) grad_i W_ij
    drho_i +=  rho_i (m_j / rho_j) (v_i - v_j) . grad_i W_ij
Artificial viscosity (Monaghan 1992), approaching pairs only:
    dv_i   += -m_j Pi_ij grad_i W_ij,   Pi_ij = -alpha c_ij h_ij mu_ij / rho_ij,
    mu_ij = (v_ij . r_ij) / (|r_ij|^2 + 0.01 h_ij^2)
delta-SPH (Molteni & Colagrossi 2009), same-phase fluid pairs only:
    drho_i += delta h c0_i psi_ij . grad_i W_ij V_j,   psi_ij = 2 (rho_i - rho_j) r_ij / |r_ij|^2
with Scene.delta_hydrostatic, rho_i - rho_j less its hydrostatic part rho_i g.r_ij / c0_i^2
(the linearised Tait density difference of a fluid at rest), so that a stratified fluid at rest
is not diffused: plain delta-SPH is one-sided at walls and interfaces and drifts there.

Penetration guard (boundary particles only): closer than r0 = dx -- the rest distance
between a fluid particle and the first boundary layer, so it is zero at rest -- a fluid
particle is pushed out with
    dv_i += |P_i + P_j| / rho_i (1 - r/r0) / r0 * r_ij / |r_ij|
This is what keeps the last air particles under a keel from being crushed into the body at
contact: the (P_i + P_j) form has no net force on a particle squeezed between the water and
a wall.  Its stiffness is the pressure term's own scale |P_i + P_j| / rho_i: about c^2 for
air (2 P_b / rho_air), a hundred times less for water, which the pressure field already
keeps out of walls.  r0 must reach dx (the boundary particles' spacing): with r0 = dx/2 the repulsion
vanishes midway between two boundary particles and a squeezed particle slips through.
It is a pair force, counted in the body's load, so body + fluid momentum stays exact.

A boundary particle j (wall or body, phase < 0) has volume V_j and the pressure P_j that the
Adami extrapolation gave it; i sees it with the density rho_j that i's own phase takes at P_j
(PHYSICS.md section 4), hence m_j = rho_j V_j.  In the symplectic scheme's density pass the
walls are not yet extrapolated and rho_j = rho_i is used: eq. 17 then reads rho_i V_j v_ij.gradW,
exactly as with any rho_j; for eq. 12 it is the usual m_w = rho_f V_w.  With h_ij = (h_i + h_j)/2 (variable h) every
pair term is antisymmetric, so momentum is conserved to round-off.
"""
import taichi as ti

from . import kernel


@ti.func
def pair(s: ti.template(), j, xi, vi, rhoi, pi, hi, phi, ci, alpha, delta, rep,
         want_acc: ti.template(), want_drho: ti.template()):
    """(dv_i/dt, drho_i/dt) contributions of neighbour j to fluid particle i; the static
    flags drop the parts a pass does not need."""
    r = xi - s.x[j]
    r2 = r.dot(r)
    hij = hi
    if ti.static(s.variable_h):
        hij = 0.5 * (hi + s.h[j])
    gw = kernel.grad_factor(ti.sqrt(r2), hij) * r
    phj_raw = s.phase[j]
    bnd = phj_raw < 0
    phj = ti.max(phj_raw, 0)
    rho_bnd = rhoi  # density-only pass: walls not yet extrapolated; eq. 17 needs only V_j
    if ti.static(want_acc):
        rho_bnd = s.rho_w[j, phi]
    rhoj = ti.select(bnd, rho_bnd, s.rho[j])
    mj = ti.select(bnd, rhoj * s.vol[j], s.mass[j])
    pj = s.p[j]
    vij = vi - s.v[j]
    vg = vij.dot(gw)
    da = ti.Vector.zero(s.real, 2)
    dr = ti.cast(0.0, s.real)
    eta2 = 0.01 * hij * hij
    if ti.static(want_acc):
        if ti.static(s.multiphase):
            da = -(mj * (pi + pj) / (rhoi * rhoj)) * gw
        else:
            da = -mj * (pi / (rhoi * rhoi) + pj / (rhoj * rhoj)) * gw
        # artificial viscosity
        vr = vij.dot(r)
        cj = ti.select(bnd, ci, s.ph_c0[phj])
        mu = hij * vr / (r2 + eta2)
        piij = -alpha * 0.5 * (ci + cj) * mu / (0.5 * (rhoi + rhoj))
        da -= ti.select((vr < 0.0) & (not bnd), mj * piij, 0.0) * gw
        # penetration guard: closer than r0 = dx to a boundary particle (the rest spacing), a
        # linear repulsion |P_i + P_j| / rho_i (1 - r/r0) / r0 along r
        rr = ti.sqrt(r2)
        r0 = rep * hij
        stiff = ti.abs(pi + pj) / rhoi
        r0s = ti.max(r0, 1e-6 * hij)
        push = ti.max(1.0 - rr / r0s, 0.0) * stiff / (r0s * ti.max(rr, 1e-6 * hij))
        da += ti.select(bnd and r0 > 0.0, push, 0.0) * r
    if ti.static(want_drho):
        if ti.static(s.multiphase):
            dr = rhoi * mj / rhoj * vg
        else:
            dr = mj * vg
    if ti.static(want_drho and s.delta_on):
        same = phj_raw == phi
        drh = rhoi - rhoj
        if s.prm[s.DHYD] != 0.0:  # minus the hydrostatic difference rho_i g.r_ij / c_i^2
            drh -= rhoi * s.gravity().dot(r) / (ci * ci)
        psi = 2.0 * drh * r.dot(gw) / (r2 + eta2)
        dr += ti.select(same, delta * hij * ci * psi * mj / rhoj, 0.0)
    return da, dr
