"""Which fluid particles lie at a free surface or at an interface between two fluid phases
(the paper's Fig. 3 draws them as black points): a kernel-weighted neighbour count over the
particles' neighbour lists (core.point_lists: the solver's cell list and scan of it), each
particle with its own smoothing length and spacing."""
import math

import numpy as np
import taichi as ti

from ..core import kernel, runtime
from ..core.errors import SceneError
from ..core.kinds import BODY
from ..core.point_lists import lists_for
from .fields import fluid_phases


def ensure_taichi():
    """Taichi initialised (on the CPU if nothing chose an arch yet: runtime.ensure)."""
    runtime.ensure()


@ti.kernel
def _interface_sums(pl: ti.template(), n: ti.i32,
                    vol: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    kind: ti.types.ndarray(dtype=ti.i32, ndim=1),
                    rho: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    tot: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    oth: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    othrho: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    nearb: ti.types.ndarray(dtype=ti.i32, ndim=1)):
    """Per fluid particle i (pl: its neighbour lists, within 2 h_ij, phase -1 off the fluid):
    the Shepard sum sum_j V_j W(r_ij, h_ij) (i itself included), the part of it from other
    fluid phases, that part weighted by rho_j, and whether a body particle is listed.
    Serial sums per particle."""
    K = ti.static(pl.K)
    for i in range(n):
        s = ti.cast(0.0, ti.f64)
        o = ti.cast(0.0, ti.f64)
        orho = ti.cast(0.0, ti.f64)
        nb = 0
        pi = pl.phase[i]
        if pi >= 0:
            xi, hi = pl.x[i], pl.h[i]
            s = kernel.w(ti.cast(0.0, ti.f64), hi) * vol[i]
            nf = pl.ncount[i]
            for k in range(nf + pl.nbcount[i]):
                j = pl.nbr[i * K + ti.select(k < nf, k, K - 1 - (k - nf))]
                hij = 0.5 * (hi + pl.h[j])
                wj = kernel.w((xi - pl.x[j]).norm(), hij) * vol[j]
                s += wj
                if kind[j] == BODY:
                    nb = 1
                pj = pl.phase[j]
                if pj >= 0 and pj != pi:
                    o += wj
                    orho += wj * rho[j]
        tot[i] = s
        oth[i] = o
        othrho[i] = orho
        nearb[i] = nb


def _lattice_shepard(h_over_dx):
    """Shepard sum sum_j dx^2 W(|x_j|, h) of a full square lattice (the bulk value)."""
    n = int(math.ceil(2.0 * h_over_dx)) + 1
    k = np.arange(-n, n + 1, dtype=float)
    X, Y = np.meshgrid(k, k)
    return float(kernel.w_np(np.hypot(X, Y), h_over_dx).sum())


def detect_interface(position, phase, kind, dx, h=None, density=None,
                     surface_threshold=0.9, mix_threshold=0.1, side="heavier"):
    """Boolean mask of the fluid particles at a free surface or an interface between phases.

    dx: each particle's spacing s_i (an array, as fields.particle_sizes gives) or one spacing
    for all; h: the smoothing lengths (array or one value; default 1.33 s_i).  Over the kernel
    support of each fluid particle i, with V_j = s_j^2 (a kernel-weighted neighbour count:
    with V_j = m_j / rho_j the compressed air of an air cushion would read as deficient) and
    h_ij = (h_i + h_j) / 2:
      free surface: sum_j V_j W_ij < surface_threshold * (the same sum on a full lattice)
                    (a flat surface row has 0.76 at h = 1.33 dx, the row below it 0.99),
                    except within 2h of a body particle: bodies are sampled on their own
                    ring with a gap to the fluid lattice, which is not a free surface;
      interface:    the share of that sum carried by other fluid phases > mix_threshold
                    (0.24 on the first row of a flat interface, 0.01 on the second;
                    mix_threshold=0 marks every particle with another phase within 2h).
    side='heavier' marks only the denser side of an interface (the water surface, not the air
    above it: needs density); side='both' marks both sides.
    """
    x = np.ascontiguousarray(np.asarray(position, dtype=np.float64).reshape(-1, 2))
    n = len(x)
    phase = np.asarray(phase).astype(np.int32).reshape(-1)
    kind = np.asarray(kind).astype(np.int32).reshape(-1)
    if len(phase) != n or len(kind) != n:
        raise SceneError("phase/kind", (len(phase), len(kind)), f"arrays of length {n}")
    s = np.broadcast_to(np.asarray(dx, dtype=np.float64), (n,)).copy() if np.ndim(dx) else None
    if s is None:
        if not (isinstance(dx, (int, float, np.floating)) and math.isfinite(dx) and dx > 0):
            raise SceneError("dx", dx, "a particle spacing > 0 [m]")
        s = np.full(n, float(dx))
    elif len(s) != n or not (np.isfinite(s).all() and (s > 0).all()):
        raise SceneError("dx", f"{len(s)} spacings", f"{n} spacings > 0 [m]")
    hh = 1.33 * s if h is None else np.broadcast_to(np.asarray(h, np.float64), (n,)).copy()
    if len(hh) != n or not (np.isfinite(hh).all() and (hh > 0).all()):
        raise SceneError("h", h, "smoothing lengths > 0 [m]")
    if side not in ("heavier", "both"):
        raise SceneError("side", side, "'heavier' or 'both'")
    if n == 0:
        return np.zeros(0, bool)
    fluid = fluid_phases(kind, phase)[1]
    phase = np.where(fluid, phase, -1).astype(np.int32)
    vol = s * s
    rho = np.zeros(n)
    if density is not None:
        rho = np.asarray(density, dtype=np.float64).reshape(-1)
        if len(rho) != n:
            raise SceneError("density", f"{len(rho)} values", f"an array of length {n}")
    pl = lists_for(x, hh, phase)
    tot, oth, othrho = np.zeros(n), np.zeros(n), np.zeros(n)
    nearb = np.zeros(n, np.int32)
    _interface_sums(pl, n, vol, np.ascontiguousarray(kind), np.ascontiguousarray(rho), tot,
                    oth, othrho, nearb)
    ref = _lattice_shepard(float(np.median(hh[fluid] / s[fluid])) if fluid.any() else 1.33)
    surface = fluid & (tot < surface_threshold * ref) & (nearb == 0)
    share = np.where(tot > 0, oth / np.where(tot > 0, tot, 1.0), 0.0)
    mixed = fluid & (oth > 0) & (share > mix_threshold)
    if side == "heavier" and density is not None:
        other_rho = np.where(oth > 0, othrho / np.where(oth > 0, oth, 1.0), 0.0)
        mixed &= other_rho < rho
    return surface | mixed
