"""Theory overlays for wedge water entry (docs/theory.md section 14).  SI units, 2D (per metre).

Constant-velocity entry of a wedge of deadrise beta at speed V, time t after keel contact:
    wetted half-width  c = gamma_w V t cot(beta)      gamma_w = 1 (von Karman), pi/2 (Wagner)
    added mass         m_a = rho pi c^2 / 2
    force              F = d(m_a V)/dt = gamma_w^2 rho pi V^3 t cot^2(beta)
                       (Wagner: F = (pi^3/4) rho V^3 t cot^2(beta))
Free fall (mass M per metre, entry speed v0), momentum theory, penetration y:
    m_a = K y^2,  K = (pi rho / 2) gamma_w^2 cot^2(beta)
    v(y) = v0 / (1 + K y^2 / M),  deceleration a(y) = 2 K y v0^2 / (M (1 + K y^2/M)^3)
    peak when m_a = M/5:  a_max = (125/108) v0^2 gamma_w cot(beta) sqrt(pi rho / (10 M)),
    at y* = sqrt(M / (5 K)), time after contact t* = (16/15) y* / v0.
"""
import math
import numbers

import numpy as np

THEORIES = {"von_karman": 1.0, "wagner": math.pi / 2}


def _gamma(theory):
    if theory not in THEORIES:
        raise ValueError(f"theory = {theory!r}: one of {sorted(THEORIES)}")
    return THEORIES[theory]


def _cot(deadrise_deg):
    """cot(beta); ValueError unless 0 < beta < 90 deg: momentum theory is singular for a
    flat bottom (beta = 0: an infinite load at contact) and has no entry at 90 deg."""
    if not (isinstance(deadrise_deg, numbers.Real) and 0.0 < deadrise_deg < 90.0):
        raise ValueError(f"deadrise_deg = {deadrise_deg!r}: 0 < deadrise_deg < 90 (momentum "
                         f"theory is singular for a flat bottom)")
    return 1.0 / math.tan(math.radians(deadrise_deg))


def wetted_half_width(t, velocity, deadrise_deg, theory="wagner"):
    return _gamma(theory) * velocity * np.asarray(t) * _cot(deadrise_deg)


def entry_force(t, velocity, deadrise_deg, rho=1000.0, theory="wagner"):
    """Vertical force per metre on a wedge entering at constant velocity, t after contact."""
    g = _gamma(theory)
    cot = _cot(deadrise_deg)
    return g * g * rho * math.pi * velocity**3 * np.asarray(t) * cot * cot


def von_karman_force(t, velocity, deadrise_deg, rho=1000.0):
    return entry_force(t, velocity, deadrise_deg, rho, "von_karman")


def wagner_force(t, velocity, deadrise_deg, rho=1000.0):
    return entry_force(t, velocity, deadrise_deg, rho, "wagner")


def _K(deadrise_deg, rho, theory):
    cot = _cot(deadrise_deg)
    return 0.5 * math.pi * rho * _gamma(theory) ** 2 * cot * cot


def drop_velocity(y, v0, mass, deadrise_deg, rho=1000.0, theory="wagner"):
    """Velocity of a free-falling wedge at penetration y (gravity neglected)."""
    return v0 / (1.0 + _K(deadrise_deg, rho, theory) * np.asarray(y) ** 2 / mass)


def drop_deceleration(y, v0, mass, deadrise_deg, rho=1000.0, theory="wagner"):
    K = _K(deadrise_deg, rho, theory)
    y = np.asarray(y)
    return 2 * K * y * v0**2 / (mass * (1 + K * y**2 / mass) ** 3)


def drop_time(y, v0, mass, deadrise_deg, rho=1000.0, theory="wagner"):
    """Time after contact to reach penetration y: t = (y + K y^3 / (3 M)) / v0."""
    K = _K(deadrise_deg, rho, theory)
    y = np.asarray(y)
    return (y + K * y**3 / (3 * mass)) / v0


def peak_deceleration(v0, mass, deadrise_deg, rho=1000.0, theory="wagner"):
    cot = _cot(deadrise_deg)
    return 125.0 / 108.0 * v0**2 * _gamma(theory) * cot * math.sqrt(math.pi * rho / (10 * mass))


def peak_time(v0, mass, deadrise_deg, rho=1000.0, theory="wagner"):
    """Time after keel contact of the peak deceleration."""
    ystar = math.sqrt(mass / (5 * _K(deadrise_deg, rho, theory)))
    return 16.0 / 15.0 * ystar / v0


def free_fall(drop_height, g=9.81):
    """(time, speed) at the end of a free fall from rest through drop_height."""
    return math.sqrt(2 * drop_height / g), math.sqrt(2 * g * drop_height)


def heeled_drop(v0, mass, deadrise_deg, heel_deg, half_breadth, rho=1000.0,
                theory="wagner", n=20001):
    """Momentum (added-mass) theory of a heeled wedge dropped vertically, applied per side.

    A wedge of deadrise beta heeled by theta meets the water with one side at deadrise
    beta - theta and the other at beta + theta.  Each side s is taken as half of a symmetric
    wedge of its own deadrise beta_s (the per-side form of docs/theory.md section 14; the two
    sides' flows are not coupled and the heel is held constant):
        c_s(y) = min(gamma_w y cot(beta_s), b_s)    wetted width of side s at penetration y,
                                                    b_s = L cos(beta_s) the chine's offset
                                                    from the keel, L = half_breadth / cos beta
        m_a(y) = sum_s (pi rho / 4) c_s^2           (= rho pi c^2 / 2 when symmetric)
    and momentum is conserved between the body and its added mass (gravity neglected):
        v(y) = M v0 / (M + m_a),   deceleration a(y) = M^2 v0^2 m_a'(y) / (M + m_a)^3,
        t(y) = integral_0^y (M + m_a) / (M v0) dy.
    Without the chine cap and heel this is theory.drop_deceleration (a_max at m_a = M/5).
    Once a side's chine wets its added mass is held (flow separation at the chine; the
    added mass that separation adds later, Zhao et al. 1996, is left out).  Returns
    {'peak_deceleration', 'peak_time' (after keel contact), 'peak_penetration',
    'chine_wetting_times' (low side, high side; inf if not reached by the end), 'y', 't', 'a'}
    with y up to 1.5 x the penetration where both chines are wet or 4 y* (the uncapped
    peak's penetration), whichever is less."""
    g = _gamma(theory)
    beta, heel = math.radians(deadrise_deg), math.radians(heel_deg)
    sides = (beta - heel, beta + heel)
    if not (0.0 < sides[0] and sides[1] < 0.5 * math.pi):
        raise ValueError(f"deadrise {deadrise_deg} deg and heel {heel_deg} deg: both sides' "
                         f"deadrise must lie in (0, 90) deg")
    L = half_breadth / math.cos(beta)
    b = [L * math.cos(s) for s in sides]
    k = [g / math.tan(s) for s in sides]          # dc_s/dy before the chine
    y_chine = [bs / ks for bs, ks in zip(b, k)]
    # the uncapped peak's penetration, K the mean of the two sides' K
    k_mean = 0.25 * math.pi * rho * sum(ks * ks for ks in k)
    y_star = math.sqrt(mass / (5 * k_mean))
    y = np.linspace(0.0, min(4 * y_star, 1.5 * max(y_chine)), n)
    c = [np.minimum(ks * y, bs) for ks, bs in zip(k, b)]
    dc = [np.where(ks * y < bs, ks, 0.0) for ks, bs in zip(k, b)]
    ma = sum(0.25 * math.pi * rho * cs * cs for cs in c)
    dma = sum(0.5 * math.pi * rho * cs * d for cs, d in zip(c, dc))
    a = mass**2 * v0**2 * dma / (mass + ma) ** 3
    f = (mass + ma) / (mass * v0)
    t = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(y))])
    j = int(np.argmax(a))
    wet = [float(np.interp(yc, y, t)) if yc <= y[-1] else math.inf for yc in y_chine]
    return {"peak_deceleration": float(a[j]), "peak_time": float(t[j]),
            "peak_penetration": float(y[j]), "chine_wetting_times": tuple(wet),
            "y": y, "t": t, "a": a}
