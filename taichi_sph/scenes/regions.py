"""Custom fluid regions: fluid of any shape, with an initial velocity and pressure.

    drop = FluidRegion("water", Circle((0.5, 0.6), 0.1), velocity=(0.0, -3.0))
    wave = FluidRegion("water", Polygon([(0, 0), (1, 0), (1, 0.3), (0, 0.5)]),
                       velocity=lambda x, y: (0.5 * y, 0 * y),
                       pressure=lambda x, y: 1000 * 9.81 * (0.5 - y))
    blob = FluidRegion("water", Inside(lambda x, y: x**2 + 4 * y**2 < 0.01,
                                       lo=(-0.1, -0.05), hi=(0.1, 0.05)))
    scene.regions = [drop, wave, blob]

A region is seeded on the scene's lattice -- cell centres ((i + 1/2) dx, (j + 1/2) dx)
anchored at the tank's origin, so regions line up with each other and with blocks whose
corners are whole multiples of dx -- keeping the cell centres inside the shape (seeding.
region_particles).  Each particle has mass rho dx^2, rho the phase's density at the
region's initial pressure (the inverse of eq. 3).  A region takes precedence over the
blocks and the earlier regions it overlaps: their particles there are removed (an air
bubble in a water block is a FluidRegion("air", Circle(...)) on top of the block).

velocity: (vx, vy) [m/s], or a function f(x, y) -> (vx, vy) of the NumPy arrays of the
particle positions.  pressure: None (the scene's initial pressure: with hydrostatic_init the
weight of the blocks above each point, else P_b), a number [Pa], or a function f(x, y) -> p.
"""
import math
from dataclasses import dataclass, field

import numpy as np

from ..core.errors import SceneError


@dataclass
class Circle:
    """A disc of the given centre [m] and radius [m]."""
    center: tuple
    radius: float
    kind: str = field(default="circle", init=False)

    def contains(self, x, y):
        cx, cy = self.center
        return (x - cx) ** 2 + (y - cy) ** 2 < self.radius ** 2

    def box(self):
        cx, cy, r = self.center[0], self.center[1], self.radius
        return (cx - r, cy - r), (cx + r, cy + r)

    def area(self):
        return math.pi * self.radius ** 2

    def check(self, name):
        if not _finite_pair(self.center):
            raise SceneError(f"{name}.center", self.center, "two finite numbers (x, y) [m]")
        if not (_number(self.radius) and self.radius > 0):
            raise SceneError(f"{name}.radius", self.radius, "a finite number > 0 [m]")


@dataclass
class Polygon:
    """A simple polygon: its vertices [(x, y), ...] [m], in order (either sense), the
    first not repeated."""
    points: list
    kind: str = field(default="polygon", init=False)

    def _v(self):
        return np.asarray(self.points, dtype=float)

    def contains(self, x, y):
        from .body import _inside
        return _inside(np.stack([x, y], axis=1), self._v())

    def box(self):
        v = self._v()
        return tuple(v.min(0)), tuple(v.max(0))

    def area(self):
        from .body import _signed_area
        return abs(_signed_area(self._v()))

    def check(self, name):
        from .body import _self_intersects
        try:
            v = self._v()
        except (TypeError, ValueError):
            v = None
        if v is None or v.ndim != 2 or v.shape[1] != 2 or len(v) < 3 \
                or not np.all(np.isfinite(v)):
            raise SceneError(f"{name}.points", self.points,
                             "at least 3 vertices (x, y) of finite numbers")
        if _self_intersects(v):
            raise SceneError(f"{name}.points", self.points, "a simple polygon (it "
                             "self-intersects)")
        if self.area() <= 0:
            raise SceneError(f"{name}.points", self.points, "a polygon of non-zero area")


@dataclass
class Inside:
    """Any shape: test(x, y) -> bool array (True inside) over NumPy arrays of points, looked
    at within the box [lo, hi] [m] that holds the shape."""
    test: object
    lo: tuple
    hi: tuple
    kind: str = field(default="inside", init=False)

    def contains(self, x, y):
        return self.test(x, y)

    def box(self):
        return tuple(self.lo), tuple(self.hi)

    def area(self):
        return (self.hi[0] - self.lo[0]) * (self.hi[1] - self.lo[1])  # at most

    def check(self, name):
        if not callable(self.test) and not isinstance(self.test, str):
            raise SceneError(f"{name}.test", self.test, "a function test(x, y) -> bool array")
        if not (_finite_pair(self.lo) and _finite_pair(self.hi)
                and self.hi[0] > self.lo[0] and self.hi[1] > self.lo[1]):
            raise SceneError(f"{name}.lo/hi", (self.lo, self.hi), "a box with hi > lo in x "
                             "and y, finite numbers [m]")


SHAPES = {"circle": Circle, "polygon": Polygon, "inside": Inside}


@dataclass
class FluidRegion:
    """Fluid of phase `phase` filling `shape` (Circle, Polygon or Inside), moving at
    `velocity` (a constant (vx, vy) or a function of position) with initial `pressure`
    (None: the scene's rule; a number or a function of position)."""
    phase: str
    shape: object
    velocity: object = (0.0, 0.0)
    pressure: object = None

    @property
    def restored(self):
        """True if read back from a run file whose functions were saved as text: it
        describes the run but cannot be seeded again (continue it with restart)."""
        return getattr(self, "_restored", False)


def _number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _finite_pair(v):
    try:
        return len(tuple(v)) == 2 and all(_number(float(c)) for c in v)
    except (TypeError, ValueError):
        return False


def check_regions(scene):
    """SceneError naming regions[k] for a bad region; called by Scene.validate."""
    names = [p.name for p in scene.phases]
    W, H = scene.tank.width, scene.tank.height
    eps = 1e-9 * max(W, H)
    for k, r in enumerate(scene.regions):
        nm = f"regions[{k}]"
        if not isinstance(r, FluidRegion):
            raise SceneError(nm, r, "a FluidRegion(phase, shape, velocity, pressure)")
        if r.phase not in names:
            raise SceneError(f"{nm}.phase", r.phase, f"one of the scene's phases {names}")
        if not isinstance(r.shape, tuple(SHAPES.values())):
            raise SceneError(f"{nm}.shape", r.shape, "a Circle, Polygon or Inside")
        r.shape.check(f"{nm}.shape")
        lo, hi = r.shape.box()
        if lo[0] < -eps or lo[1] < -eps or hi[0] > W + eps or hi[1] > H + eps:
            raise SceneError(f"{nm}.shape", r.shape, f"a shape inside the tank "
                             f"[0,{W}]x[0,{H}] (its box is {_fmt(lo)}..{_fmt(hi)})")
        text = isinstance(r.velocity, str) and r.restored
        if not (callable(r.velocity) or text or _finite_pair(r.velocity)):
            raise SceneError(f"{nm}.velocity", r.velocity, "(vx, vy) finite numbers [m/s], "
                             "or a function f(x, y) -> (vx, vy)")
        text = isinstance(r.pressure, str) and r.restored
        if not (r.pressure is None or callable(r.pressure) or text or _number(r.pressure)):
            raise SceneError(f"{nm}.pressure", r.pressure, "None (the scene's initial "
                             "pressure), a finite number [Pa], or a function f(x, y) -> p")


def _fmt(p):
    return f"({p[0]:.4g}, {p[1]:.4g})"


def regions_from_config(regions):
    """FluidRegions from what a run file's config holds (dicts; functions saved as their
    text), or the list itself when it already holds FluidRegions."""
    out = []
    for r in regions or []:
        if isinstance(r, dict):
            d = dict(r.get("shape") or {})
            cls = SHAPES.get(d.pop("kind", None))
            shape = cls(**d) if cls is not None else d
            if isinstance(shape, Circle):
                shape.center = tuple(shape.center)
            if isinstance(shape, Polygon):
                shape.points = [tuple(p) for p in shape.points]
            if isinstance(shape, Inside):
                shape.lo, shape.hi = tuple(shape.lo), tuple(shape.hi)
            v = r.get("velocity", (0.0, 0.0))
            reg = FluidRegion(r["phase"], shape, tuple(v) if isinstance(v, list) else v,
                              r.get("pressure"))
            reg._restored = True
            out.append(reg)
        else:
            out.append(r)
    return out
