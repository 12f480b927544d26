"""Refinement zones: a particle spacing that varies by region (docs/theory.md section 12).

A scene's `zones` is a list of boxes, each with its own particle spacing:

    scene.dx = 0.04                                   # far field: outside every zone
    scene.zones = [Zone("near", (0.4, 0.2), (1.6, 0.8), 0.02),
                   Zone("impact", (0.8, 0.4), (1.2, 0.8), 0.01)]    # nested in "near"

Zones nest (a zone inside another refines it further) but may not overlap otherwise.  The
region of a zone is its box less the boxes of the zones nested in it; the far field is the
tank less the top-level zones.  Each region is filled on its own lattice -- cell centres of
spacing dx_r anchored at the region box's lower corner -- so, because a zone's edges lie on
the lattice lines of the region around it and its sides are whole multiples of its own
spacing (both checked), the lattices of two regions meet at the zone edge with neither a gap
nor an overlap.  A fluid particle of spacing dx_i has mass rho_i dx_i^2 and smoothing length
h_i = h_factor dx_i; pairs interact with h_ij = (h_i + h_j) / 2 (formulation.pair).

Graded transition: the spacings of two regions that touch (a zone and the region around it,
two zones side by side, a zone and the far field where it shares an edge with its parent)
differ by at most a factor 2; zone spacings are at most the far-field dx.

Walls and bodies take the local spacing: the tank wall next to a zone that touches it is
that zone's lattice continued into the wall (the same thickness, wall_layers * scene.dx, as
everywhere, so the coarse fluid next to it still sees a full kernel support); elsewhere the
wall is at the far-field dx.  A body is seeded at the finest spacing of the zones its outline
(at the start) overlaps, with volume dx_b^2 and h = h_factor dx_b.  A body that leaves its
fine zone meets coarse fluid with a thin fine skin: make the zone cover the body's path.

What a transition needs (measured in a still tank with a 2:1 box, tests/test_zones.py):
the Wendland C2 kernel (Scene.kernel; the cubic spline pairs particles at the edges, where a
coarse particle sees the fine lattice at h_ij ~ 2 fine spacings), the relaxation at seeding
(`relax`: the two lattices as seeded are not zeroth-order consistent at the edge, a spurious
force ~ 2 P sum_j V_j grad W_ij), and delta-SPH less its hydrostatic part.  The neighbour
grid gives each particle its own reach (grid.py); `core.neighbours.neighbour_stats` measures
it.

Bad input (SceneError naming the zone): zones that overlap without nesting, a spacing ratio
above 2 between touching regions, a zone outside the tank, a zone not on its surroundings'
lattice.
"""
import math
from dataclasses import dataclass

import numpy as np

from ..core.errors import SceneError

TOL = 1e-6        # relative tolerance of "whole multiple" checks
MAX_RATIO = 2.0   # largest spacing ratio between touching regions


@dataclass
class Zone:
    """A refinement box [lo, hi] whose particles (fluid, and walls or bodies in it) have
    spacing dx [m]."""
    name: str
    lo: tuple
    hi: tuple
    dx: float


class Region:
    """A zone (or the far field) with its parent and nested children, in the zone tree."""

    def __init__(self, name, lo, hi, dx, parent=None, zone_index=None):
        self.name, self.dx = name, float(dx)
        self.lo = (float(lo[0]), float(lo[1]))
        self.hi = (float(hi[0]), float(hi[1]))
        self.parent, self.children, self.zone_index = parent, [], zone_index

    @property
    def area(self):
        return (self.hi[0] - self.lo[0]) * (self.hi[1] - self.lo[1])

    def contains(self, pts, strict=True):
        p = np.asarray(pts, float).reshape(-1, 2)
        if strict:
            return ((p[:, 0] > self.lo[0]) & (p[:, 0] < self.hi[0])
                    & (p[:, 1] > self.lo[1]) & (p[:, 1] < self.hi[1]))
        return ((p[:, 0] >= self.lo[0]) & (p[:, 0] <= self.hi[0])
                & (p[:, 1] >= self.lo[1]) & (p[:, 1] <= self.hi[1]))

    def walk(self):
        yield self
        for c in self.children:
            yield from c.walk()

    def __repr__(self):
        return f"Region({self.name!r}, {self.lo}, {self.hi}, dx={self.dx})"


def _label(z, k):
    return f"zones[{getattr(z, 'name', k)!s}]"


def _whole(v, d):
    q = v / d
    return abs(q - round(q)) <= TOL * max(1.0, abs(q))


def _box_overlap(a, b, eps):
    return (min(a.hi[0], b.hi[0]) - max(a.lo[0], b.lo[0]) > eps
            and min(a.hi[1], b.hi[1]) - max(a.lo[1], b.lo[1]) > eps)


def _box_in(a, b, eps):
    """Box a inside box b (edges may coincide)."""
    return (a.lo[0] >= b.lo[0] - eps and a.lo[1] >= b.lo[1] - eps
            and a.hi[0] <= b.hi[0] + eps and a.hi[1] <= b.hi[1] + eps)


def _finite_pair(v):
    try:
        t = tuple(float(a) for a in v)
    except (TypeError, ValueError):
        return None
    return t if len(t) == 2 and all(math.isfinite(a) for a in t) else None


def tree(scene):
    """The far-field Region (the tank) with the zones nested under it (validated input)."""
    W, H = scene.tank.width, scene.tank.height
    root = Region("far field", (0.0, 0.0), (W, H), scene.dx)
    regs = [Region(z.name, z.lo, z.hi, z.dx, zone_index=k) for k, z in enumerate(scene.zones)]
    eps = 1e-9 * max(W, H)
    for r in regs:
        holders = [o for o in regs if o is not r and _box_in(r, o, eps)]
        r.parent = min(holders, key=lambda o: o.area) if holders else root
        r.parent.children.append(r)
    return root


def validate(scene):
    """Raise SceneError (naming the zone) on bad zones; called by Scene.validate."""
    zones = scene.zones
    if zones is None:
        raise SceneError("zones", zones, "a list of Zone (empty: uniform spacing)")
    if not zones:
        return
    W, H, dx = scene.tank.width, scene.tank.height, scene.dx
    eps = 1e-9 * max(W, H)
    names = []
    for k, z in enumerate(zones):
        nm = _label(z, k)
        if not all(hasattr(z, a) for a in ("name", "lo", "hi", "dx")):
            raise SceneError(f"zones[{k}]", z, "a Zone(name, lo, hi, dx)")
        if not (isinstance(z.name, str) and z.name):
            raise SceneError(f"zones[{k}].name", z.name, "a non-empty string")
        names.append(z.name)
        lo, hi = _finite_pair(z.lo), _finite_pair(z.hi)
        if lo is None or hi is None:
            raise SceneError(f"{nm}.lo/hi", (z.lo, z.hi), "two finite numbers each")
        if not (hi[0] > lo[0] and hi[1] > lo[1]):
            raise SceneError(nm, (z.lo, z.hi), "hi > lo in x and y")
        if not (isinstance(z.dx, (int, float)) and math.isfinite(z.dx) and z.dx > 0):
            raise SceneError(f"{nm}.dx", z.dx, "a finite number > 0")
        if z.dx > dx * (1 + TOL):
            raise SceneError(f"{nm}.dx", z.dx, f"at most the far-field spacing dx = {dx} m "
                             f"(zones refine)")
        if lo[0] < -eps or lo[1] < -eps or hi[0] > W + eps or hi[1] > H + eps:
            raise SceneError(nm, (z.lo, z.hi), f"a zone inside the tank [0,{W}]x[0,{H}]")
    if len(set(names)) != len(names):
        raise SceneError("zones", names, "distinct zone names")
    for name, L in (("tank.width", W), ("tank.height", H)):
        if not _whole(L, dx):
            raise SceneError(name, L, f"a whole multiple of the far-field dx = {dx} m (a scene "
                             f"with zones needs every lattice to fit)")
    regs = [Region(z.name, z.lo, z.hi, z.dx, zone_index=k) for k, z in enumerate(zones)]
    for k, a in enumerate(regs):
        for m in range(k):
            b = regs[m]
            if not _box_overlap(a, b, eps):
                continue
            if _box_in(a, b, eps) and _box_in(b, a, eps):
                raise SceneError(_label(zones[k], k), (zones[k].lo, zones[k].hi),
                                 f"a box other than that of zone {b.name!r} (the same box)")
            if not (_box_in(a, b, eps) or _box_in(b, a, eps)):
                raise SceneError(_label(zones[k], k), (zones[k].lo, zones[k].hi),
                                 f"nested in, containing, or apart from zone {b.name!r} "
                                 f"{(zones[m].lo, zones[m].hi)} (they overlap without nesting)")
    root = tree(scene)
    for r in root.walk():
        if r is root:
            continue
        z, k = zones[r.zone_index], r.zone_index
        nm, p = _label(z, k), r.parent
        for axis, c in ((0, "x"), (1, "y")):
            for v in (r.lo[axis], r.hi[axis]):
                if not _whole(v - p.lo[axis], p.dx):
                    raise SceneError(nm, (z.lo, z.hi),
                                     f"edges on the lattice lines of {_where(p)} (its {c} edges "
                                     f"{p.lo[axis]:.6g} + whole multiples of {p.dx:.6g} m), so "
                                     f"the two lattices meet without gap or overlap")
            if not _whole(r.hi[axis] - r.lo[axis], r.dx):
                raise SceneError(nm, (z.lo, z.hi),
                                 f"a {c} extent {r.hi[axis] - r.lo[axis]:.6g} m that is a whole "
                                 f"multiple of its dx = {r.dx:.6g} m")
    _check_grading(scene, root)
    if getattr(scene, "kernel", "cubic_spline") == "cubic_spline":
        import warnings
        warnings.warn("zones with kernel='cubic_spline': where zones meet, a coarse particle "
                      "sees the fine lattice at h_ij ~ 2 fine spacings, where the cubic spline "
                      "pairs particles (clumping at the transition); kernel='wendland_c2' "
                      "does not", stacklevel=3)


def _where(region):
    return "the far field" if region.zone_index is None else f"zone {region.name!r}"


def innermost(root, pts):
    """For each point, the innermost Region containing it (strictly inside its box; the
    far field otherwise).  Returns an object array."""
    pts = np.asarray(pts, float).reshape(-1, 2)
    out = np.empty(len(pts), object)
    out[:] = root

    def descend(reg, mask):
        for c in reg.children:
            m = mask & c.contains(pts)
            if m.any():
                out[m] = c
                descend(c, m)
    descend(root, np.ones(len(pts), bool))
    return out


def _check_grading(scene, root):
    """Touching regions: spacing ratio <= 2.  Sampled just outside every edge and corner of
    every zone (a quarter of the finest spacing out), where the neighbouring region is:
    along an edge the region beyond it changes only where another region's box begins or
    ends, so the samples are the corners and the midpoints between those places (a few per
    zone, whatever the spacing).  Not the places themselves: a point on the line where two
    abutting regions meet is strictly inside neither (innermost gives their parent, which
    has no lattice there), and would name a region the zone does not touch."""
    W, H = scene.tank.width, scene.tank.height
    regions = list(root.walk())
    eps = 0.25 * min(r.dx for r in regions)
    for r in regions:
        if r is root:
            continue
        samples = []
        for axis in (0, 1):
            other = 1 - axis
            a, b = r.lo[other] - eps, r.hi[other] + eps
            cuts = sorted({a, b} | {c for q in regions for c in (q.lo[other], q.hi[other])
                                    if a < c < b})
            s = np.concatenate([[a, b], 0.5 * (np.array(cuts[:-1]) + np.array(cuts[1:]))])
            for side, v in ((-1, r.lo[axis] - eps), (1, r.hi[axis] + eps)):
                p = np.empty((len(s), 2))
                p[:, axis] = v
                p[:, other] = s
                samples.append(p)
        samples = np.concatenate(samples)
        inside_tank = ((samples[:, 0] > 0) & (samples[:, 0] < W)
                       & (samples[:, 1] > 0) & (samples[:, 1] < H))
        samples = samples[inside_tank]
        for nb in set(innermost(root, samples)):
            ratio = max(nb.dx, r.dx) / min(nb.dx, r.dx)
            if ratio > MAX_RATIO * (1 + TOL):
                z = scene.zones[r.zone_index]
                raise SceneError(f"{_label(z, r.zone_index)}.dx", z.dx,
                                 f"within a factor {MAX_RATIO:g} of the spacing of "
                                 f"{_where(nb)} (dx = {nb.dx:.6g} m) that it touches "
                                 f"(ratio {ratio:.3g}): a graded transition")


# ------------------------------------------------------------------------------ seeding
def _grid(lo, d, kx, ky):
    xs = lo[0] + (np.arange(kx[0], kx[1]) + 0.5) * d
    ys = lo[1] + (np.arange(ky[0], ky[1]) + 0.5) * d
    X, Y = np.meshgrid(xs, ys, indexing="xy")
    return np.stack([X.ravel(), Y.ravel()], axis=1)


def _region_lattice(r):
    """Cell centres of region r's own box at its spacing, less its children's boxes."""
    nx = int(round((r.hi[0] - r.lo[0]) / r.dx))
    ny = int(round((r.hi[1] - r.lo[1]) / r.dx))
    pts = _grid(r.lo, r.dx, (0, nx), (0, ny))
    keep = np.ones(len(pts), bool)
    for c in r.children:
        keep &= ~c.contains(pts)
    return pts[keep]


def fluid_lattice(scene):
    """(x, phase index, spacing) of every fluid particle: each region's lattice, cut by the
    blocks (a cell belongs to the block holding its centre, lo <= x < hi)."""
    root = tree(scene)
    names = [p.name for p in scene.phases]
    xs, phs, ds = [], [], []
    for r in root.walk():
        pts = _region_lattice(r)
        for b in scene.blocks:
            m = ((pts[:, 0] >= b.lo[0]) & (pts[:, 0] < b.hi[0])
                 & (pts[:, 1] >= b.lo[1]) & (pts[:, 1] < b.hi[1]))
            xs.append(pts[m])
            phs.append(np.full(int(m.sum()), names.index(b.phase), np.int32))
            ds.append(np.full(int(m.sum()), r.dx))
    return np.concatenate(xs), np.concatenate(phs), np.concatenate(ds)


def _extended(r, W, H, T):
    """Region box pushed out by T through every tank wall it touches."""
    eps = 1e-9 * max(W, H)
    lo = [r.lo[0] - T if r.lo[0] <= eps else r.lo[0], r.lo[1] - T if r.lo[1] <= eps else r.lo[1]]
    hi = [r.hi[0] + T if r.hi[0] >= W - eps else r.hi[0],
          r.hi[1] + T if r.hi[1] >= H - eps else r.hi[1]]
    return Region(r.name, lo, hi, r.dx)


def tank_walls(scene, layers):
    """(x, spacing) of the tank's wall particles: `layers` far-field spacings thick outside
    [0, W] x [0, H]; each region's lattice continued through the walls it touches."""
    W, H = scene.tank.width, scene.tank.height
    T = layers * scene.dx
    tol = 1e-9 * max(W, H)
    root = tree(scene)
    xs, ds = [], []
    for r in root.walk():
        e = _extended(r, W, H, T)
        k0 = [int(math.floor((e.lo[a] - r.lo[a]) / r.dx + TOL)) for a in (0, 1)]
        k1 = [int(math.ceil((e.hi[a] - r.lo[a]) / r.dx - TOL)) for a in (0, 1)]
        pts = _grid(r.lo, r.dx, (k0[0], k1[0]), (k0[1], k1[1]))
        keep = ~((pts[:, 0] > 0) & (pts[:, 0] < W) & (pts[:, 1] > 0) & (pts[:, 1] < H))
        keep &= ((pts[:, 0] > -T + tol) & (pts[:, 0] < W + T - tol)
                 & (pts[:, 1] > -T + tol) & (pts[:, 1] < H + T - tol))
        keep &= e.contains(pts)
        for c in r.children:
            keep &= ~_extended(c, W, H, T).contains(pts)
        xs.append(pts[keep])
        ds.append(np.full(int(keep.sum()), r.dx))
    return np.concatenate(xs), np.concatenate(ds)


def body_spacing(scene, body):
    """Spacing of a body's particles: the finest of the zones its outline overlaps at the
    start (the far-field dx if none)."""
    zones = getattr(scene, "zones", None) or []
    w = body.world_vertices()
    lo, hi = w.min(axis=0), w.max(axis=0)
    d = scene.dx
    for z in zones:
        if (min(hi[0], z.hi[0]) > max(lo[0], z.lo[0])
                and min(hi[1], z.hi[1]) > max(lo[1], z.lo[1])):
            d = min(d, float(z.dx))
    return d


def finest(scene):
    zones = getattr(scene, "zones", None) or []
    return min([scene.dx] + [float(z.dx) for z in zones])


def spacing_at(scene, pts):
    """The spacing of the region holding each point (far field outside every zone)."""
    regs = innermost(tree(scene), pts)
    return np.array([r.dx for r in regs])


def snap_box(lo, hi, anchor, d, bounds=None):
    """A box grown outward to the lattice lines anchor + k d (clipped to bounds = (lo, hi))."""
    lo2 = [anchor[a] + math.floor((lo[a] - anchor[a]) / d + TOL) * d for a in (0, 1)]
    hi2 = [anchor[a] + math.ceil((hi[a] - anchor[a]) / d - TOL) * d for a in (0, 1)]
    if bounds is not None:
        lo2 = [max(lo2[a], bounds[0][a]) for a in (0, 1)]
        hi2 = [min(hi2[a], bounds[1][a]) for a in (0, 1)]
    return tuple(round(v, 12) for v in lo2), tuple(round(v, 12) for v in hi2)


# ------------------------------------------------------------------------------ relaxation
def relax(scene, xf, dxf, xb, dxb, iterations=150, step=0.2):
    """Move the fluid particles next to zone edges so that sum_j V_j grad W_ij = 0 (the
    zeroth-order consistency that a (P_i + P_j) pressure term needs: on the two lattices as
    seeded it is up to 0.18 / h at a 2:1 edge, i.e. a spurious 2 P * 0.18 / (rho h) force).

    Gradient flow x_i -= step h_i^2 sum_j V_j grad_i W(r_ij, h_ij), V_j = dx_j^2, over the fluid
    particles within 2 h_max of a zone edge whose kernel support is all one phase and complete
    (farther than h_i + h_max from every block edge that is not a tank wall: free surfaces,
    other phases); walls, bodies and everything else fixed.  Each move is capped at dx_i / 20
    (measured: no particle moves more than 2 dx_i in all).  xf, dxf: fluid positions and
    spacings; xb, dxb: the boundary particles'.  Returns the new fluid positions (a copy)."""
    if not scene.zones:
        return xf
    from ..core.kernel import NUMPY
    from ..core.point_lists import lists_for
    hf = scene.h_factor
    grad = NUMPY[getattr(scene, "kernel", "cubic_spline")][1]  # (1/r) dW/dr, kernel.py
    xa = np.concatenate([xf, xb])
    da = np.concatenate([dxf, dxb])
    ha = hf * da
    va = da * da
    nf = len(xf)
    hmax = float(ha.max())
    # near a zone edge: within 2 h_max of one
    near = np.zeros(nf, bool)
    for z in scene.zones:
        ox = np.maximum(np.maximum(z.lo[0] - xf[:, 0], xf[:, 0] - z.hi[0]), 0.0)
        oy = np.maximum(np.maximum(z.lo[1] - xf[:, 1], xf[:, 1] - z.hi[1]), 0.0)
        out = np.hypot(ox, oy)
        inn = np.minimum.reduce([xf[:, 0] - z.lo[0], z.hi[0] - xf[:, 0],
                                 xf[:, 1] - z.lo[1], z.hi[1] - xf[:, 1]])
        near |= np.where(out > 0, out, inn) < 2.0 * hmax
    if not near.any():
        return xf
    # a complete, single-phase support: no free surface or other phase within h_i + h_max,
    # i.e. that far from every edge of the particle's block that is not a tank wall
    W, H = scene.tank.width, scene.tank.height
    eps = 1e-9 * max(W, H)
    dfree = np.full(nf, np.inf)
    for b in scene.blocks:
        inb = ((xf[:, 0] >= b.lo[0]) & (xf[:, 0] < b.hi[0])
               & (xf[:, 1] >= b.lo[1]) & (xf[:, 1] < b.hi[1]))
        for axis, v, wall in ((0, b.lo[0], 0.0), (0, b.hi[0], W), (1, b.lo[1], 0.0),
                              (1, b.hi[1], H)):
            if abs(v - wall) > eps:
                dfree[inb] = np.minimum(dfree[inb], np.abs(xf[inb, axis] - v))
    mov = np.nonzero(near & (dfree >= hf * dxf + hmax))[0]
    if len(mov) == 0:
        return xf
    x = xa.copy()
    phase = np.where(np.arange(len(xa)) < nf, 0, -1)  # fluid, then walls and bodies
    row_of = np.full(len(xa), -1)
    row_of[mov] = np.arange(len(mov))
    skin = 2.0 * float(da.min())
    moved_since = np.full(len(mov), np.inf)
    for it in range(iterations):
        if moved_since.max() > 0.5 * skin:
            # pairs closer than h_i + h_j + skin: the solver's cell list and scan of it
            gi, gj = lists_for(x, ha, phase, skin).pairs(mov)
            pi_ = row_of[gi]
            hp = 0.5 * (ha[gi] + ha[gj])
            moved_since[:] = 0.0
        rv = x[gi] - x[gj]
        rr = np.hypot(*rv.T)
        f = (va[gj] * grad(rr, hp))[:, None] * rv
        G = np.stack([np.bincount(pi_, f[:, 0], minlength=len(mov)),
                      np.bincount(pi_, f[:, 1], minlength=len(mov))], 1)
        dxm = -step * ha[mov, None] ** 2 * G
        cap = 0.05 * da[mov]
        nrm = np.hypot(*dxm.T)
        dxm *= np.minimum(1.0, cap / np.maximum(nrm, 1e-300))[:, None]
        x[mov] += dxm
        moved_since += np.hypot(*dxm.T)
    return x[:nf].copy()


# ------------------------------------------------------------------------------ layouts
def wedge_impact_zones(scene, dx_fine, half_width_margin=0.35, below=0.22, above=0.06,
                       band_below=0.4, band_above=0.3):
    """Two nested zones for a wedge falling onto water (scene from scenes._wedge_tank):

        "impact" (dx_fine):       the wedge's path and the impact area -- the wedge's breadth
                                  plus `half_width_margin` on each side, from `below` under
                                  the free surface to `above` over the wedge's top at start;
        "surface" (2 dx_fine):    the full tank width from `band_below` under the free
                                  surface to `band_above` over it (and at least one far-field
                                  spacing over the impact zone): the free surface, the jets
                                  and the pressure wave near the body;
        far field (4 dx_fine):    the rest (bottom, walls, upper air): scene.dx.

    Edges are snapped outward to the lattice lines of the region around them.  The tank
    width and height must be whole multiples of 4 dx_fine and the water depth of 2 dx_fine
    (scenes.oger2005 snaps them).  Sets scene.dx = 4 dx_fine and scene.zones; returns
    scene."""
    d1, d2, d4 = dx_fine, 2.0 * dx_fine, 4.0 * dx_fine
    W, H = scene.tank.width, scene.tank.height
    level = scene.info["water_level"]
    body = scene.bodies[0]
    w = body.world_vertices()
    top = float(w[:, 1].max())
    xmid = 0.5 * float(w[:, 0].min() + w[:, 0].max())
    half = 0.5 * float(w[:, 0].max() - w[:, 0].min()) + half_width_margin
    tank = ((0.0, 0.0), (W, H))
    f_lo = (xmid - half, level - below)
    f_hi = (xmid + half, top + above)
    b_lo, b_hi = snap_box((0.0, level - band_below), (W, max(level + band_above, f_hi[1])),
                          (0.0, 0.0), d4, tank)
    f_lo, f_hi = snap_box(f_lo, f_hi, b_lo, d2, (b_lo, b_hi))
    if b_hi[1] < H - 1e-9 and b_hi[1] - f_hi[1] < d4 - 1e-9:  # impact zone off the far field
        b_hi = (b_hi[0], min(H, b_hi[1] + d4))
    scene.dx = d4
    scene.zones = [Zone("surface", b_lo, b_hi, d2), Zone("impact", f_lo, f_hi, d1)]
    return scene
