"""Pair interactions: the discrete formulations, artificial viscosity, delta-SPH.

For a fluid particle i and a neighbour j (fluid of any phase, wall or body particle) the pair
contributes to dv_i/dt and drho_i/dt (docs/theory.md, section "Formulations"):

`standard` (paper eqs. 11-12):
    dv_i   += -m_j (P_i/rho_i^2 + P_j/rho_j^2) grad_i W_ij
    drho_i +=  m_j (v_i - v_j) . grad_i W_ij
`multiphase` (paper eqs. 16-17, Colagrossi & Landrini 2003), every pair:
    dv_i   += -m_j (P_i + P_j) / (rho_i rho_j) grad_i W_ij
    drho_i +=  rho_i (m_j / rho_j) (v_i - v_j) . grad_i W_ij
`acoustic_interface` (the default): eqs. 16-17 for pairs of one phase; a pair of two
phases (i of phase a, j of phase b) meets at the acoustic (linearised Riemann) interface
state of Rezavand, Zhang & Hu 2020 (JCP 402:109092, as in SPHinXsys), with the phases'
impedances Z = rho0 c0:
    P*  = (Z_b P_i + Z_a P_j) / (Z_a + Z_b),    v* = (Z_a v_i + Z_b v_j) / (Z_a + Z_b)
    dv_i   += -2 P* V_j / rho_i grad_i W_ij            (P_i + P_j -> 2 P*)
    drho_i +=  2 rho_i V_j (v_i - v*) . grad_i W_ij    (v_i - v_j -> 2 Z_b v_ij / (Z_a + Z_b))
P* is symmetric in (i, j), so the pair forces stay equal and opposite (momentum exact);
with Z_a = Z_b both reduce to eqs. 16-17, which one-phase pairs use unchanged (bit for
bit).  Why: with eq. 16 an air particle squeezed between the water and a hull takes the
water's pressure noise (+-100s of kPa) over its own density, 1e5-1e6 m/s^2, and outruns
sound (issue 13: oger2005 with air stopped at t = 0.3617 s at `medium`).  At air/water
Z_air / Z_water = 2.4e-3: the water sees the air as a free surface at the air's pressure,
the air sees the water as a wall moving at v_water, and the water's noise reaches the air
~400 times weaker.  Walls and hulls present to each phase its own extrapolated pressure
(boundary.py), so the air never reads the water's pressure through the hull.

Artificial viscosity (Monaghan 1992), approaching pairs only:
    dv_i   += -m_j Pi_ij grad_i W_ij,   Pi_ij = -alpha c_ij h_ij mu_ij / rho_ij,
    mu_ij = (v_ij . r_ij) / (|r_ij|^2 + 0.01 h_ij^2)
delta-SPH (Molteni & Colagrossi 2009), same-phase fluid pairs only:
    drho_i += delta h c0_i psi_ij . grad_i W_ij V_j,
    psi_ij = 2 (rho_i - rho_j) r_ij / (|r_ij|^2 + 0.01 h_ij^2)   (docs/theory.md section 7)
with Scene.delta_hydrostatic (a compile-time choice, like delta on/off), rho_i - rho_j less
its hydrostatic part rho_i g.r_ij / c0_i^2 (the linearised Tait density difference of a fluid
at rest), so that a stratified fluid at rest is not diffused: plain delta-SPH is one-sided at
walls and interfaces and drifts there (a still 1:1 two-phase tank: 7.6 % of rho g H after
0.5 s and growing, 3.3 % and steady with the correction).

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

Every particle carries its volume V_j = m_j / rho_j (boundary particles: dx^2).
A boundary particle j (wall or body, phase < 0) has volume V_j and the pressure P_j that the
Adami extrapolation gave it; i sees it with the density rho_j that i's own phase takes at P_j
(docs/theory.md section 8), hence m_j = rho_j V_j.  In the symplectic scheme's density pass the
walls are not yet extrapolated and rho_j = rho_i is used: eq. 17 then reads rho_i V_j v_ij.gradW,
exactly as with any rho_j; for eq. 12 it is the usual m_w = rho_f V_w.  With h_ij = (h_i + h_j)/2 (variable h) every
pair term is antisymmetric, so momentum is conserved to round-off.
"""
import taichi as ti

from . import kernel


FLUID_NEIGHBOUR, BOUNDARY_NEIGHBOUR = 0, 1


@ti.func
def pair(s: ti.template(), j, xi, vi, rhoi, pi, hi, phi, ci, alpha, delta, rep, g, back,
         want_acc: ti.template(), want_drho: ti.template(), nb: ti.template()):
    """(dv_i/dt, drho_i/dt) contributions of neighbour j to fluid particle i.  The static
    flags drop the parts a pass does not need, and nb (FLUID_NEIGHBOUR or
    BOUNDARY_NEIGHBOUR: the neighbour lists keep the two apart) the parts that do not
    apply to j: viscosity and delta-SPH for a boundary particle, the wall pressure and the
    penetration guard for a fluid one.  One rsqrt per pair and the divisions 1/h_ij,
    1/(r^2 + eta^2) and, for viscosity, 1/(rho_i + rho_j); the interface weights come from
    a table of the phases (Solver.ph_zw); V_j = m_j / rho_j is kept per particle (s.vol).
    back: the terms are taken at r_ij - back v_ij, the separation `back` seconds earlier
    along the drift (the symplectic density pass: dt/2, its midpoint; see integrator.py);
    ignored (statically) by the passes that compute accelerations.  The neighbour list is
    that of x_{n+1}: the shift is a few % of h, and a pair it moves across the support edge
    has W ~ 0 there."""
    bnd = ti.static(nb == BOUNDARY_NEIGHBOUR)
    vij = vi - s.v[j]
    r = xi - s.x[j]
    if ti.static(want_drho and not want_acc):  # only the symplectic density pass shifts
        r -= back * vij
    r2 = r.dot(r)
    hij = s.pair_h(hi, j)
    inv_h = 1.0 / hij
    inv_r = ti.rsqrt(r2 + 1e-12 * hij * hij)
    rr = r2 * inv_r
    fw = kernel.grad_fast_of(s, rr, inv_r, hij, inv_h)  # cubic spline or Wendland C2
    gw = fw * r
    vj = s.vol[j]
    pj_all = s.p[j]  # for a wall: extrapolated from every phase
    eta2 = 0.01 * hij * hij
    inv_re = 1.0 / (r2 + eta2)
    rhoj = s.rho[j]
    inv_rhoi = 1.0 / rhoi  # loop-invariant in the caller's j loop: hoisted
    cross_phase = ti.static(s.acoustic and not bnd and s.max_phases > 1)
    wi, wj = ti.cast(1.0, s.real), ti.cast(1.0, s.real)
    if ti.static(cross_phase):  # 2 Z_j / (Z_i + Z_j), 2 Z_i / (Z_i + Z_j): 1, 1 in one phase
        phj = s.phase[j]
        wi, wj = s.ph_zw[phi, phj], s.ph_zw[phj, phi]
    da = ti.Vector.zero(s.real, 2)
    dr = ti.cast(0.0, s.real)
    if ti.static(want_acc):
        pj = pj_all
        rho_b = rhoj
        if ti.static(bnd):
            if ti.static(s.max_phases > 1):
                pj = s.p_w[j, phi]  # the wall as phase phi's fluid sees it
            if ti.static(not s.multiphase):
                rho_b = s.rho_w[j, phi]
        if ti.static(s.multiphase):
            psum = pi + pj
            if ti.static(cross_phase):  # the acoustic interface state: P_i + P_j -> 2 P*
                psum = wi * pi + wj * pj  # = P_i + P_j exactly for one phase
            da = -(vj * psum * inv_rhoi) * gw
        else:
            mj = rho_b * vj
            da = -mj * (pi / (rhoi * rhoi) + pj / (rho_b * rho_b)) * gw
        if ti.static(not bnd):
            # artificial viscosity, fluid pairs only (free-slip walls)
            vr = vij.dot(r)
            cj = ci
            if ti.static(s.max_phases > 1):
                cj = s.ph_c0[s.phase[j]]
            mu = hij * vr * inv_re
            piij = -alpha * (ci + cj) * mu / (rhoi + rhoj)
            da -= ti.select(vr < 0.0, (rhoj * vj) * piij, 0.0) * gw  # m_j = rho_j V_j
        else:
            # penetration guard: closer than r0 = rep h_ij to a boundary particle, a linear
            # repulsion |P_i + P_j| / rho_i (1 - r/r0) / r0 along r
            inv_r0 = inv_h / ti.max(rep, 1e-6)
            stiff = ti.abs(pi + pj_all) * inv_rhoi  # the squeeze comes from every phase
            push = ti.max(1.0 - rr * inv_r0, 0.0) * stiff * inv_r0 * inv_r
            da += ti.select(rep > 0.0, push, 0.0) * r
    if ti.static(want_drho):
        vg = vij.dot(gw)
        if ti.static(cross_phase):  # v_i - v_j -> 2 (v_i - v*) = 2 Z_b v_ij / (Z_a + Z_b)
            vg = wi * vg
        if ti.static(s.multiphase or bnd):
            dr = rhoi * vj * vg
        else:
            dr = rhoj * vj * vg
        if ti.static(s.delta_on and not bnd):
            psi = 2.0 * (rhoi - rhoj) * fw * r2 * inv_re
            if ti.static(s.delta_hydro):  # less the hydrostatic part rho_i g.r_ij / c_i^2
                psi -= 2.0 * ((rhoi / (ci * ci)) * g.dot(r)) * fw * r2 * inv_re  # hoisted
            if ti.static(s.max_phases > 1):
                psi = ti.select(s.phase[j] == phi, psi, 0.0)
            dr += delta * hij * ci * psi * vj
    return da, dr
