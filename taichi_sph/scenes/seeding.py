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

Custom fluid regions (Scene.regions, regions.py) are seeded on the lattice of cell centres
((i + 1/2) dx, (j + 1/2) dx) anchored at the tank's origin, keeping the centres inside the
shape; a region replaces the fluid of the blocks and earlier regions it overlaps.  Their
particles start with the region's velocity and, where given, its pressure (density from the
inverse of eq. 3).  A tank with walls=False has no wall particles.
"""
import math
import sys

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
    if not scene.tank.walls:
        return np.zeros((0, 2))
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


def region_particles(scene, k):
    """(positions, velocities, pressures or None) of the particles of scene.regions[k]: the
    lattice cell centres inside its shape.  SceneError naming regions[k] if the shape holds
    no lattice point or a function returns the wrong shape or a non-finite value."""
    from ..core.errors import SceneError
    r, dx, nm = scene.regions[k], scene.dx, f"regions[{k}]"
    if r.restored:
        raise SceneError(nm, r, "a region that can be seeded (this one was read back from a "
                         "run file, its functions saved as text: continue that run with "
                         "restart instead)")
    lo, hi = r.shape.box()
    i = np.arange(int(math.floor(lo[0] / dx)), int(math.ceil(hi[0] / dx)) + 1)
    j = np.arange(int(math.floor(lo[1] / dx)), int(math.ceil(hi[1] / dx)) + 1)
    X, Y = np.meshgrid((i + 0.5) * dx, (j + 0.5) * dx, indexing="xy")
    x, y = X.ravel(), Y.ravel()
    inside = (x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1])
    x, y = x[inside], y[inside]
    m = _evaluate(r.shape.contains, x, y, f"{nm}.shape", "a bool array (True inside)")
    pts = np.stack([x[m != 0], y[m != 0]], axis=1)
    if len(pts) == 0:
        raise SceneError(f"{nm}.shape", r.shape, f"a shape holding at least one lattice point "
                         f"at dx = {dx} m (cell centres (i + 1/2) dx)")
    px, py = pts[:, 0], pts[:, 1]
    if callable(r.velocity):
        vel = _evaluate(r.velocity, px, py, f"{nm}.velocity", "(vx, vy) arrays", pair=True)
    else:
        vel = np.tile(np.asarray(r.velocity, float), (len(pts), 1))
    p = None
    if callable(r.pressure):
        p = _evaluate(r.pressure, px, py, f"{nm}.pressure", "a pressure array [Pa]")
    elif r.pressure is not None:
        p = np.full(len(pts), float(r.pressure))
    return pts, vel, p


def _evaluate(f, x, y, name, what, pair=False):
    """f(x, y) as a float array of len(x) values (pairs: len(x) x 2), all finite."""
    from ..core.errors import SceneError
    try:
        out = f(x, y)
        if pair:
            a = np.stack([np.broadcast_to(np.asarray(c, float), x.shape) for c in out], 1)
            if a.shape != (len(x), 2):
                raise ValueError(f"shape {a.shape}")
        else:
            a = np.broadcast_to(np.asarray(out, float), x.shape).copy()
    except Exception as e:  # a user function: say which one failed and how
        raise SceneError(name, f"{getattr(f, '__name__', f)!s}", f"a function f(x, y) of "
                         f"the particle coordinate arrays returning {what} ({type(e).__name__}"
                         f": {e})") from None
    if not np.all(np.isfinite(a)):
        raise SceneError(name, f"{getattr(f, '__name__', f)!s}", f"a function returning "
                         f"finite values ({what}); it returned {int((~np.isfinite(a)).sum())} "
                         f"non-finite ones")
    return a


def estimate_particles(scene):
    """About how many particles the scene seeds (fluid, walls, bodies), counted from areas
    before any lattice is made: fluid area / dx_r^2 per refinement region, tank walls
    perimeter x layers / dx.  Used to refuse a resolution that cannot fit in memory."""
    W, H, dx = scene.tank.width, scene.tank.height, scene.dx

    def per_area(d):  # 1 / d^2, finite for any d > 0 (d^2 underflows below 1e-162)
        return 1.0 / max(d * d, 1e-300)
    fluid = sum((b.hi[0] - b.lo[0]) * (b.hi[1] - b.lo[1]) for b in scene.blocks)
    fluid += sum(r.shape.area() for r in scene.regions)
    if scene.zones:  # each zone's own area at its spacing, in proportion to the fluid there
        root = zones.tree(scene)
        n = 0.0
        for r in root.walk():
            own = r.area - sum(c.area for c in r.children)
            n += own * per_area(r.dx)
        n *= min(1.0, fluid / (W * H))
    else:
        n = fluid * per_area(dx)
    L = wall_layers(scene)
    if scene.tank.walls:  # mostly at the far-field spacing (a zone's walls are finer)
        n += 2.0 * (W + H + 2.0 * L * dx) * L * dx * per_area(dx)
    return int(n) if math.isfinite(n) else sys.maxsize  # (a tank of 1e300 m: no count)


def build_particles(scene):
    """Dict of NumPy arrays (x, v, rho, mass, vol, h, phase, kind, body_id, local), and the
    bookkeeping the run reports (counts per phase, removed particles)."""
    dx = scene.dx
    names = [p.name for p in scene.phases]
    if scene.zones:  # refinement zones: each region on its own lattice (zones.py)
        xf, phf, dxf = zones.fluid_lattice(scene)
    else:
        xs, phs = [np.zeros((0, 2))], [np.zeros(0, np.int32)]
        for b in scene.blocks:
            pts = lattice(b.lo, b.hi, dx)
            xs.append(pts)
            phs.append(np.full(len(pts), names.index(b.phase), np.int32))
        xf = np.concatenate(xs)
        phf = np.concatenate(phs)
        dxf = np.full(len(xf), dx)
    vf = np.zeros((len(xf), 2))
    pf = np.full(len(xf), np.nan)  # a region's own initial pressure (NaN: the scene's rule)
    for k, r in enumerate(scene.regions):  # later regions replace what they overlap
        pts, vel, p = region_particles(scene, k)
        keep = ~np.asarray(r.shape.contains(xf[:, 0], xf[:, 1]), bool)
        xf = np.concatenate([xf[keep], pts])
        phf = np.concatenate([phf[keep], np.full(len(pts), names.index(r.phase), np.int32)])
        dxf = np.concatenate([dxf[keep], np.full(len(pts), dx)])
        vf = np.concatenate([vf[keep], vel])
        pf = np.concatenate([pf[keep], np.full(len(pts), np.nan) if p is None else p])
    removed = 0
    bodies_parts = []
    for bi, body in enumerate(scene.bodies):
        keep = ~body.covers(xf, dxf)
        removed += int((~keep).sum())
        xf, phf, dxf, vf, pf = xf[keep], phf[keep], dxf[keep], vf[keep], pf[keep]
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
    else:
        p = np.array([scene.phase_background_pressure(ph.name) for ph in scene.phases])[phf] \
            if nf else np.zeros(0)
    own_p = np.isfinite(pf)
    p = np.where(own_p, pf, p)
    rho = _density_vec(scene, phf, p) if (scene.hydrostatic_init or own_p.any()) else rho0.copy()
    if scene.zones and scene.tank.walls:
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
        "v": np.concatenate([vf, np.zeros((nb, 2))]),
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
            "dx_min": float(np.concatenate([dxf, dxb]).min())}
    if scene.zones:
        info["per_spacing"] = {f"{d:.6g}": int((dxf == d).sum()) for d in np.unique(dxf)}
    return arrays, info


def _density_vec(scene, phf, p):
    rho = np.empty(len(p))
    for k, ph in enumerate(scene.phases):
        m = phf == k
        rho[m] = ph.density(p[m], scene.phase_background_pressure(ph.name))
    return rho
