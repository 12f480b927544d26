"""Phases and the Tait equation of state (paper eq. 3, docs/theory.md section 3).

    P = kappa [ (rho / rho0)^gamma - 1 ] + P_b,     kappa = rho0 c0^2 / gamma

with one background pressure P_b shared by every phase, so that pressure is continuous across
an interface at rest.
"""
from dataclasses import dataclass

import numpy as np
import taichi as ti


@dataclass
class Phase:
    """A fluid: reference density rho0 [kg/m^3], sound speed c0 [m/s], polytropic gamma [-].

    background_pressure [Pa]: this phase's own P_b; None (the default) means the scene's
    shared Scene.background_pressure.  Phases that touch must have the same one (checked in
    Scene.validate): pressure is continuous across an interface at rest."""
    name: str
    rho0: float
    c0: float
    gamma: float
    background_pressure: float = None

    @property
    def kappa(self) -> float:
        return self.rho0 * self.c0**2 / self.gamma

    def pressure(self, rho, background_pressure=0.0):
        return self.kappa * ((np.asarray(rho) / self.rho0) ** self.gamma - 1.0) + background_pressure

    def density(self, p, background_pressure=0.0):
        """Inverse of eq. 3: the density at which this phase has pressure p."""
        arg = (np.asarray(p) - background_pressure) / self.kappa + 1.0
        return self.rho0 * np.clip(arg, 1e-6, None) ** (1.0 / self.gamma)


def water(c0: float = 80.0) -> Phase:
    return Phase("water", 1000.0, c0, 7.0)


def air(c0: float = 150.0) -> Phase:
    return Phase("air", 1.29, c0, 1.4)


@ti.func
def pressure(rho, rho0, kappa, gamma, pb):
    """Tait EOS, eq. 3 with background pressure; gamma = 7 (water) by multiplications,
    4x cheaper than the general power."""
    r = rho / rho0
    rg = r
    if gamma == 7.0:
        r2 = r * r
        rg = r2 * r2 * r2 * r
    else:
        rg = ti.pow(r, gamma)
    return kappa * (rg - 1.0) + pb


@ti.func
def density(p, rho0, kappa, gamma, pb):
    """Inverse Tait EOS: density of a phase at pressure p."""
    return rho0 * ti.pow(ti.max((p - pb) / kappa + 1.0, 1e-6), 1.0 / gamma)
