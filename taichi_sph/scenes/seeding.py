"""Particles from a scene: fluid lattices, wall layers, hydrostatic initial state.

Fluid particles sit on a square lattice of spacing dx at cell centres of each block, with mass
m = rho dx^2.  Tank walls are n_layers = ceil(2 h / dx) layers of boundary particles outside
[0, W] x [0, H] (so a fluid particle never sees an empty kernel support near a wall), each of
volume dx^2.  With `hydrostatic_init`, the pressure of a fluid particle is the weight of the
fluid columns above it, P = P_b + sum_blocks rho0 |g| (overlap above y), and its density is
its own phase's inverse EOS of that pressure (continuous pressure across interfaces).

With refinement zones (Scene.zones, zones.py) each region is seeded on its own lattice of
spacing dx_i (m = rho dx_i^2, h = h_factor dx_i), walls and bodies at the local spacing, and
the fluid next to zone edges is relaxed (zones.relax) before the hydrostatic state is set.
"""
import math

import numpy as np

from . import zones
from ..core.kinds import BODY, FLUID, WALL


def wall_layers(scene):
    return int(math.ceil(2.0 * scene.h_factor - 1e-9))


def lattice(lo, hi, dx):
    nx = int(round((hi[0] - lo[0]) / dx))
    ny = int(round((hi[1] - lo[1]) / dx))
    xs = lo[0] + (np.arange(nx) + 0.5) * dx
    ys = lo[1] + (np.arange(ny) + 0.5) * dx
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    return np.stack([X.ravel(), Y.ravel()], axis=1)


def tank_walls(scene):
    W, H, dx = scene.tank.width, scene.tank.height, scene.dx
    L = wall_layers(scene)
    nx = int(round(W / dx))
    ny = int(round(H / dx))
    xs = (np.arange(-L, nx + L) + 0.5) * dx
    ys = (np.arange(-L, ny + L) + 0.5) * dx
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    inside = (X > 0) & (X < nx * dx) & (Y > 0) & (Y < ny * dx)
    return np.stack([X[~inside], Y[~inside]], axis=1)


def hydrostatic_pressure(scene, pts):
    """P(x, y) = P_b + sum over blocks of rho0 |g_y| * (height of block above y at x)."""
    g = abs(scene.gravity[1])
    p = np.full(len(pts), float(scene.background_pressure))
    for b in scene.blocks:
        rho0 = scene.phase(b.phase).rho0
        inx = (pts[:, 0] >= b.lo[0]) & (pts[:, 0] < b.hi[0])
        above = np.clip(b.hi[1] - np.maximum(pts[:, 1], b.lo[1]), 0.0, None)
        p += np.where(inx, rho0 * g * above, 0.0)
    return p


def dam_break_column_pressure(scene, pts):
    """`hydrostatic_pressure`, except inside the water column [0, a] x [0, H] of a dam break
    (scene.info column_width a, column_height H): there the incompressible pressure at
    t = 0+, once the gate at x = a is gone (P harmonic, P = 0 on the top and on the face
    x = a, dP/dy = -rho g on the bottom, dP/dx = 0 on the wall x = 0):

        P = rho g (H - y) - (2 rho g / H) sum_m cosh(k_m x) / cosh(k_m a) cos(k_m y) / k_m^2,
        k_m = (2m + 1) pi / (2H)

    plus the weight of what lies above the column (the air).  With air against the face, a
    hydrostatic column would meet the air with a pressure jump of rho g H (an air shock)."""
    p = hydrostatic_pressure(scene, pts)
    a, H = scene.info["column_width"], scene.info["column_height"]
    rho = scene.phase("water").rho0
    g = abs(scene.gravity[1])
    inside = (pts[:, 0] < a) & (pts[:, 1] < H)
    x, y = pts[inside, 0], pts[inside, 1]
    correction = np.zeros(len(x))
    for m in range(400):  # terms fall off as 1/m^2 (at the face) or exponentially
        k = (2 * m + 1) * math.pi / (2 * H)
        ratio = (np.exp(k * (x - a)) + np.exp(-k * (x + a))) / (1.0 + math.exp(-2 * k * a))
        correction += ratio * np.cos(k * y) / k**2
    p[inside] -= (2 * rho * g / H) * correction
    return p


INITIAL_PRESSURES = {"hydrostatic": hydrostatic_pressure,
                     "dam_break_column": dam_break_column_pressure}


def build_particles(scene):
    """Dict of NumPy arrays (x, v, rho, mass, vol, h, phase, kind, body_id, local), and the
    bookkeeping the run reports (counts per phase, removed particles)."""
    dx = scene.dx
    names = [p.name for p in scene.phases]
    if scene.zones:  # refinement zones: each region on its own lattice (zones.py)
        xf, phf, dxf = zones.fluid_lattice(scene)
    else:
        xs, phs = [], []
        for b in scene.blocks:
            pts = lattice(b.lo, b.hi, dx)
            xs.append(pts)
            phs.append(np.full(len(pts), names.index(b.phase), np.int32))
        xf = np.concatenate(xs)
        phf = np.concatenate(phs)
        dxf = np.full(len(xf), dx)
    removed = 0
    bodies_parts = []
    for bi, body in enumerate(scene.bodies):
        keep = ~body.covers(xf, dxf)
        removed += int((~keep).sum())
        xf, phf, dxf = xf[keep], phf[keep], dxf[keep]
        db = zones.body_spacing(scene, body)
        pts, loc = body.particles(db, wall_layers(scene))
        bodies_parts.append((pts, loc, np.full(len(pts), db)))
    if scene.zones and scene.info.get("relax_zones", True):  # sum_j V_j grad W_ij -> 0
        xw_, dxw_ = zones.tank_walls(scene, wall_layers(scene))
        xb_ = np.concatenate([xw_] + [p[0] for p in bodies_parts])
        db_ = np.concatenate([dxw_] + [p[2] for p in bodies_parts])
        xf = zones.relax(scene, xf, dxf, xb_, db_)
    nf = len(xf)
    rho0 = np.array([scene.phases[k].rho0 for k in phf])
    if scene.hydrostatic_init:
        init = scene.info.get("initial_pressure", "hydrostatic")
        if init not in INITIAL_PRESSURES:
            from ..core.errors import SceneError
            raise SceneError("info['initial_pressure']", init,
                             f"one of {sorted(INITIAL_PRESSURES)}")
        p = INITIAL_PRESSURES[init](scene, xf)
        if any(ph.background_pressure is not None for ph in scene.phases):
            own = np.array([scene.phase_background_pressure(ph.name) for ph in scene.phases])
            p = p - scene.background_pressure + own[phf]  # each phase on its own P_b
        rho = _density_vec(scene, phf, p)
    else:
        rho = rho0.copy()
    if scene.zones:
        xw, dxw = zones.tank_walls(scene, wall_layers(scene))
    else:
        xw = tank_walls(scene)
        dxw = np.full(len(xw), dx)
    nw = len(xw)
    parts_x = [xf, xw]
    spacing = [dxw]
    kind = [np.full(nf, FLUID), np.full(nw, WALL)]
    body_id = [np.full(nf, -1), np.full(nw, -1)]
    local = [np.zeros((nf, 2)), np.zeros((nw, 2))]
    for bi, (pts, loc, dxb) in enumerate(bodies_parts):
        parts_x.append(pts)
        spacing.append(dxb)
        kind.append(np.full(len(pts), BODY))
        body_id.append(np.full(len(pts), bi))
        local.append(loc)
    x = np.concatenate(parts_x)
    n = len(x)
    nb = n - nf
    dxb = np.concatenate(spacing)  # boundary particles' spacing: volume dx^2
    arrays = {
        "x": x,
        "v": np.zeros((n, 2)),
        "rho": np.concatenate([rho, np.zeros(nb)]),
        "mass": np.concatenate([rho * dxf * dxf, np.zeros(nb)]),
        "vol": np.concatenate([np.zeros(nf), dxb * dxb]),
        "h": scene.h_factor * np.concatenate([dxf, dxb]),
        "phase": np.concatenate([phf, np.full(nb, -1)]).astype(np.int32),
        "kind": np.concatenate(kind).astype(np.int32),
        "body_id": np.concatenate(body_id).astype(np.int32),
        "local": np.concatenate(local),
    }
    counts = {name: int((phf == k).sum()) for k, name in enumerate(names)}
    info = {"n_fluid": nf, "n_wall": nw, "n_body": nb - nw, "n_total": n,
            "per_phase": counts, "removed_by_bodies": removed,
            "dx_min": float(min(dxf.min(), dxb.min()))}
    if scene.zones:
        info["per_spacing"] = {f"{d:.6g}": int((dxf == d).sum()) for d in np.unique(dxf)}
    return arrays, info


def _density_vec(scene, phf, p):
    rho = np.empty(len(p))
    for k, ph in enumerate(scene.phases):
        m = phf == k
        rho[m] = ph.density(p[m], scene.phase_background_pressure(ph.name))
    return rho
