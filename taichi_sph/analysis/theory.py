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

import numpy as np

THEORIES = {"von_karman": 1.0, "wagner": math.pi / 2}


def _gamma(theory):
    if theory not in THEORIES:
        raise ValueError(f"theory = {theory!r}: one of {sorted(THEORIES)}")
    return THEORIES[theory]


def wetted_half_width(t, velocity, deadrise_deg, theory="wagner"):
    return _gamma(theory) * velocity * np.asarray(t) / math.tan(math.radians(deadrise_deg))


def entry_force(t, velocity, deadrise_deg, rho=1000.0, theory="wagner"):
    """Vertical force per metre on a wedge entering at constant velocity, t after contact."""
    g = _gamma(theory)
    cot = 1.0 / math.tan(math.radians(deadrise_deg))
    return g * g * rho * math.pi * velocity**3 * np.asarray(t) * cot * cot


def von_karman_force(t, velocity, deadrise_deg, rho=1000.0):
    return entry_force(t, velocity, deadrise_deg, rho, "von_karman")


def wagner_force(t, velocity, deadrise_deg, rho=1000.0):
    return entry_force(t, velocity, deadrise_deg, rho, "wagner")


def _K(deadrise_deg, rho, theory):
    cot = 1.0 / math.tan(math.radians(deadrise_deg))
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
    cot = 1.0 / math.tan(math.radians(deadrise_deg))
    return 125.0 / 108.0 * v0**2 * _gamma(theory) * cot * math.sqrt(math.pi * rho / (10 * mass))


def peak_time(v0, mass, deadrise_deg, rho=1000.0, theory="wagner"):
    """Time after keel contact of the peak deceleration."""
    ystar = math.sqrt(mass / (5 * _K(deadrise_deg, rho, theory)))
    return 16.0 / 15.0 * ystar / v0


def free_fall(drop_height, g=9.81):
    """(time, speed) at the end of a free fall from rest through drop_height."""
    return math.sqrt(2 * drop_height / g), math.sqrt(2 * g * drop_height)
