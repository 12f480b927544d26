"""Rigid bodies: a closed polygon filled with boundary particles, 3 degrees of freedom
(docs/theory.md section 10).

    M dV/dt = F + M g,      I dOmega/dt = tau      (I about the centre of gravity)

F and tau are the sums of the pair forces that the fluid particles (every phase) exert on
the body's particles (solver.Solver.body_loads).  The polygon is given in the body frame,
relative to the centre of gravity, at angle 0; `position` and `angle` place it in the tank.

Motion: "free" (x, y and angle), "vertical" (y only), "fixed", or "velocity" (prescribed
constant `velocity` and `angular_velocity`).
"""
import math
from dataclasses import dataclass, field

import numpy as np

from ..core.errors import SceneError

MOTIONS = {"free": (1, 1, 1), "vertical": (0, 1, 0), "fixed": (0, 0, 0), "velocity": (0, 0, 0)}
MAX_VERTICES = 16
MAX_SENSORS = 24  # core.solver.MAX_SENSORS


def finite_numbers(value, shape):
    """value as a float array of `shape` (None: any) with every entry finite, else None."""
    try:
        a = np.asarray(value)
        if a.dtype.kind not in "iuf":  # text ('1.5' too), bools, objects, ragged lists
            return None
        a = a.astype(float)
    except (TypeError, ValueError):
        return None
    if (shape is not None and a.shape != shape) or not np.all(np.isfinite(a)):
        return None
    return a


@dataclass
class RigidBody:
    name: str
    polygon: list                  # closed ring [(x, y), ..., first vertex again], body frame [m]
    mass: float                    # [kg/m]
    inertia: float                 # about the centre of gravity [kg m^2/m]
    position: tuple                # centre of gravity at start [m]
    angle: float = 0.0             # [rad], counter-clockwise positive
    velocity: tuple = (0.0, 0.0)   # [m/s]
    angular_velocity: float = 0.0  # [rad/s]
    motion: str = "free"
    sensors: list = field(default_factory=list)  # hull pressure points [(x, y)], body frame

    # ------------------------------------------------------------------ geometry
    def vertices(self):
        """Open vertex list (N x 2), counter-clockwise, body frame."""
        v = np.asarray(self.polygon, dtype=float)[:-1]
        if _signed_area(v) < 0:
            v = v[::-1]
        return v

    def world_vertices(self, position=None, angle=None):
        p = np.asarray(self.position if position is None else position, float)
        a = self.angle if angle is None else angle
        return self.vertices() @ _rot(a).T + p

    def validate(self, scene):
        nm = f"bodies[{self.name}]"
        for key in ("mass", "inertia"):
            val = getattr(self, key)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0):
                raise SceneError(f"{nm}.{key}", val, "a finite number > 0")
        if self.motion not in MOTIONS:
            raise SceneError(f"{nm}.motion", self.motion, f"one of {sorted(MOTIONS)}")
        # the start state: a NaN position or an infinite speed passed the checks below (a
        # comparison with NaN is false) and the run started from it; a text raised TypeError
        for key in ("position", "velocity"):
            if finite_numbers(getattr(self, key), (2,)) is None:
                raise SceneError(f"{nm}.{key}", getattr(self, key), "two finite numbers (x, y)")
        for key in ("angle", "angular_velocity"):
            val = getattr(self, key)
            if finite_numbers(val, ()) is None:
                raise SceneError(f"{nm}.{key}", val, "a finite number")
        ring = finite_numbers(self.polygon, None)
        if ring is None:
            raise SceneError(f"{nm}.polygon", self.polygon,
                             "a closed ring of finite (x, y) vertices")
        if ring.ndim != 2 or ring.shape[1] != 2 or len(ring) < 4:
            raise SceneError(f"{nm}.polygon", self.polygon,
                             "a closed ring of at least 3 vertices plus the first one repeated")
        if not np.allclose(ring[0], ring[-1]):
            raise SceneError(f"{nm}.polygon", self.polygon,
                             "a closed ring: the last vertex must repeat the first")
        v = ring[:-1]
        if len(v) > MAX_VERTICES:
            raise SceneError(f"{nm}.polygon", len(v), f"at most {MAX_VERTICES} vertices")
        if _self_intersects(v):
            raise SceneError(f"{nm}.polygon", self.polygon, "a simple polygon (it self-intersects)")
        if abs(_signed_area(v)) < 1e-12:
            raise SceneError(f"{nm}.polygon", self.polygon, "a polygon with non-zero area")
        sens = finite_numbers(self.sensors, None) if len(self.sensors) else np.zeros((0, 2))
        if sens is None or sens.ndim != 2 or sens.shape[1] != 2:
            raise SceneError(f"{nm}.sensors", self.sensors, "a list of finite (x, y) points")
        if len(sens) > MAX_SENSORS:
            raise SceneError(f"{nm}.sensors", len(sens), f"at most {MAX_SENSORS} sensors")
        if len(sens):
            far = _distance_to_ring(sens, v).max()
            if far > 1e-6:
                raise SceneError(f"{nm}.sensors", self.sensors, "points on the body's outline "
                                 f"(body frame; one is {far:.3g} m off it)")
        w = self.world_vertices()
        L = scene.h * 2.0
        W, H = scene.tank.width, scene.tank.height
        if (w[:, 0].min() < 0 or w[:, 1].min() < 0 or w[:, 0].max() > W or w[:, 1].max() > H):
            raise SceneError(f"{nm}.position", tuple(self.position),
                             f"a body inside the tank [0,{W}]x[0,{H}] (it overlaps a wall)")
        if (w[:, 0].min() < L or w[:, 1].min() < L or w[:, 0].max() > W - L
                or w[:, 1].max() > H - L):
            raise SceneError(f"{nm}.position", tuple(self.position),
                             f"a body at least 2h = {L:.4g} m from every wall")

    # ------------------------------------------------------------------ particles
    def particles(self, dx, layers):
        """World positions and body-frame offsets of the boundary particles: `layers` layers
        (>= 2h thick) inside the outline, spaced dx along it (inward offsets of a convex
        outline; a lattice band for a non-convex one)."""
        v = self.vertices()
        if _is_convex(v):
            pts = []
            for k in range(layers):
                ring = _offset_convex(v, (k + 0.5) * dx)
                if ring is None:
                    break
                pts.append(_sample_ring(ring, dx))
            local = np.concatenate(pts)
        else:
            lo, hi = v.min(0), v.max(0)
            xs = np.arange(lo[0] + dx / 2, hi[0], dx)
            ys = np.arange(lo[1] + dx / 2, hi[1], dx)
            X, Y = np.meshgrid(xs, ys)
            cand = np.stack([X.ravel(), Y.ravel()], 1)
            inside = _inside(cand, v)
            d = _distance_to_ring(cand, v)
            local = cand[inside & (d < layers * dx)]
        world = local @ _rot(self.angle).T + np.asarray(self.position, float)
        return world, local

    def covers(self, pts, dx):
        """Fluid points the body covers at start: inside, or closer than dx/2 to its outline."""
        w = self.world_vertices()
        return _inside(pts, w) | (_distance_to_ring(pts, w) < 0.5 * dx)

    def initial_state(self, scene):
        free = MOTIONS[self.motion]
        vel = tuple(self.velocity)
        om = self.angular_velocity
        if self.motion == "fixed":
            vel, om = (0.0, 0.0), 0.0
        if self.motion == "vertical":
            vel, om = (0.0, vel[1]), 0.0
        return {"pos": tuple(self.position), "angle": float(self.angle), "vel": vel,
                "omega": float(om), "mass": float(self.mass), "inertia": float(self.inertia),
                "free": free, "vertices": self.vertices(),
                "sensors": [tuple(map(float, q)) for q in self.sensors]}

    def lowest_point(self, position=None, angle=None):
        return float(self.world_vertices(position, angle)[:, 1].min())


def wedge_bottom_sensors(breadth, deadrise_deg, cog_height, spacing=0.1):
    """Sensor points on a wedge's bottom (body frame, as `wedge`): the keel first, then the
    right bottom every `spacing` from the keel to the right chine (included), then the left
    bottom likewise: where the cushion's overpressure (before keel contact) and the
    slamming pressure are read."""
    b2 = 0.5 * breadth
    tb = math.tan(math.radians(deadrise_deg))
    xs = list(np.arange(spacing, b2 - 1e-9, spacing)) + [b2]
    pts = [(0.0, -cog_height)]
    for sgn in (1.0, -1.0):
        pts += [(sgn * x, x * tb - cog_height) for x in xs]
    return [(float(x), float(y)) for x, y in pts]


def wedge(breadth, deadrise_deg, side_height, cog_height):
    """Closed ring of a wedge with vertical knuckle sides, body frame (origin at the centre of
    gravity, `cog_height` above the keel): keel, right chine, right top, left top, left chine."""
    b2 = 0.5 * breadth
    hc = b2 * math.tan(math.radians(deadrise_deg))
    pts = [(0.0, 0.0), (b2, hc), (b2, hc + side_height), (-b2, hc + side_height), (-b2, hc)]
    pts = [(x, y - cog_height) for x, y in pts]
    return pts + [pts[0]]


# ---------------------------------------------------------------------- polygon helpers
def _rot(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def _signed_area(v):
    x, y = v[:, 0], v[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _is_convex(v):
    d1 = np.roll(v, -1, 0) - v
    d2 = np.roll(d1, -1, 0)
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    return bool(np.all(cross >= -1e-12) or np.all(cross <= 1e-12))


def _segments_cross(p1, p2, q1, q2):
    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    return (d1 * d2 < 0) and (d3 * d4 < 0)


def _self_intersects(v):
    n = len(v)
    for i in range(n):
        a1, a2 = v[i], v[(i + 1) % n]
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            if _segments_cross(a1, a2, v[j], v[(j + 1) % n]):
                return True
    return False


def _inside(pts, v):
    """Even-odd point-in-polygon test for many points."""
    x, y = pts[:, 0], pts[:, 1]
    inside = np.zeros(len(pts), bool)
    n = len(v)
    for i in range(n):
        x1, y1 = v[i]
        x2, y2 = v[(i + 1) % n]
        cond = (y1 > y) != (y2 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        inside ^= cond & (x < xc)
    return inside


def _distance_to_ring(pts, v):
    d = np.full(len(pts), np.inf)
    n = len(v)
    for i in range(n):
        a, b = v[i], v[(i + 1) % n]
        ab = b - a
        t = np.clip(((pts - a) @ ab) / max(ab @ ab, 1e-30), 0.0, 1.0)
        proj = a + t[:, None] * ab
        d = np.minimum(d, np.linalg.norm(pts - proj, axis=1))
    return d


def _offset_convex(v, d):
    """Counter-clockwise convex polygon offset inward by d (None if it vanishes)."""
    n = len(v)
    lines = []
    for i in range(n):
        a, b = v[i], v[(i + 1) % n]
        t = (b - a) / np.linalg.norm(b - a)
        nrm = np.array([-t[1], t[0]])  # inward for counter-clockwise
        lines.append((nrm, nrm @ a + d))
    out = []
    for i in range(n):
        n1, c1 = lines[i - 1]
        n2, c2 = lines[i]
        A = np.array([n1, n2])
        if abs(np.linalg.det(A)) < 1e-12:
            continue
        out.append(np.linalg.solve(A, [c1, c2]))
    out = np.array(out)
    if len(out) < 3 or _signed_area(out) <= 0 or abs(_signed_area(out)) < (d * d * 1e-3):
        return None
    # an inward offset can invert short edges: keep it only if it stays inside the original
    if not np.all(_inside(out, v)):
        return None
    return out


def _sample_ring(v, dx):
    pts = []
    n = len(v)
    for i in range(n):
        a, b = v[i], v[(i + 1) % n]
        L = float(np.linalg.norm(b - a))
        m = max(1, int(round(L / dx)))
        s = np.arange(m) / m  # includes the vertex: corners (knuckles) covered
        pts.append(a + s[:, None] * (b - a))
    return np.concatenate(pts)
