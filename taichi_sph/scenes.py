"""Scenes as plain data.

A `Scene` holds everything a run needs: tank, fluid blocks, phases, bodies and the solver
settings.  Small builder functions (`hydrostatic_tank`, `dam_break`, ...) make one; a script
changes any field and re-runs:

    scene = dam_break(dx=0.02)
    scene.viscosity = 0.05
    taichi_sph.run(scene)

`SCENES` maps each scene name to its builder; `UNITS` gives each parameter's unit.
"""
import dataclasses
import inspect
import math
from dataclasses import dataclass, field

from .eos import Phase, air, water
from .errors import SceneError

FORMULATIONS = ("standard", "multiphase")
INTEGRATORS = ("symplectic", "predictor_corrector")
PRECISIONS = ("f32", "f64")


@dataclass
class Block:
    """A rectangle [lo, hi] filled with particles of one phase on a lattice of spacing dx."""
    phase: str
    lo: tuple
    hi: tuple


@dataclass
class Tank:
    """A closed rectangular tank [0, width] x [0, height], walls of boundary particles."""
    width: float
    height: float


@dataclass
class Scene:
    name: str
    tank: Tank
    blocks: list
    phases: list
    dx: float = 0.02                   # particle spacing [m]
    h_factor: float = 1.33             # h = h_factor * dx
    formulation: str = "multiphase"    # standard (eqs. 10-12) | multiphase (eqs. 15-17)
    integrator: str = "symplectic"     # symplectic | predictor_corrector
    precision: str = "f32"             # f32 | f64
    cfl: float = 0.25                  # Courant number
    viscosity: float = 0.02            # Monaghan artificial viscosity alpha
    delta: float = 0.0                 # delta-SPH coefficient (0: off)
    gravity: tuple = (0.0, -9.81)      # [m/s^2]
    gravity_ramp: float = 0.0          # gravity ramped in smoothly over this time [s]
    background_pressure: float = 0.0   # P_b shared by all phases [Pa]
    hydrostatic_init: bool = True      # start from hydrostatic pressure/density
    t_end: float = 1.0                 # [s]
    output_interval: float = 0.1       # snapshot interval [s]; 0: first and last only
    bodies: list = field(default_factory=list)
    info: dict = field(default_factory=dict)  # scene-specific numbers (for analysis)

    def phase(self, name):
        for ph in self.phases:
            if ph.name == name:
                return ph
        raise SceneError("phase", name, f"one of {[p.name for p in self.phases]}")

    @property
    def h(self):
        return self.h_factor * self.dx

    def validate(self):
        """Raise SceneError on bad input; called before any kernel runs."""
        _positive("dx", self.dx)
        if not (1.0 <= self.h_factor <= 2.0):
            raise SceneError("h_factor", self.h_factor, "between 1.0 and 2.0 (h = h_factor dx)")
        if not (0.0 < self.cfl <= 1.0):
            raise SceneError("cfl", self.cfl, "0 < cfl <= 1")
        for name, allowed in (("formulation", FORMULATIONS), ("integrator", INTEGRATORS),
                              ("precision", PRECISIONS)):
            if getattr(self, name) not in allowed:
                raise SceneError(name, getattr(self, name), f"one of {allowed}")
        if self.viscosity < 0 or self.viscosity > 1:
            raise SceneError("viscosity", self.viscosity, "0 <= viscosity (alpha) <= 1")
        if self.delta < 0 or self.delta > 1:
            raise SceneError("delta", self.delta, "0 <= delta <= 1")
        _positive("t_end", self.t_end)
        if self.output_interval < 0:
            raise SceneError("output_interval", self.output_interval, ">= 0")
        if self.gravity_ramp < 0:
            raise SceneError("gravity_ramp", self.gravity_ramp, ">= 0")
        if len(tuple(self.gravity)) != 2:
            raise SceneError("gravity", self.gravity, "two components (gx, gy)")
        _positive("tank.width", self.tank.width)
        _positive("tank.height", self.tank.height)
        names = [p.name for p in self.phases]
        if len(set(names)) != len(names):
            raise SceneError("phases", names, "distinct phase names")
        for ph in self.phases:
            _positive(f"{ph.name}.rho0", ph.rho0)
            _positive(f"{ph.name}.c0", ph.c0)
            _positive(f"{ph.name}.gamma", ph.gamma)
        if not self.blocks:
            raise SceneError("blocks", self.blocks, "at least one fluid block (the scene is empty)")
        W, H = self.tank.width, self.tank.height
        eps = 1e-9
        for k, b in enumerate(self.blocks):
            self.phase(b.phase) if b.phase in names else _unknown_phase(k, b, names)
            if not (b.hi[0] > b.lo[0] and b.hi[1] > b.lo[1]):
                raise SceneError(f"blocks[{k}]", (b.lo, b.hi), "hi > lo in x and y")
            if b.lo[0] < -eps or b.lo[1] < -eps or b.hi[0] > W + eps or b.hi[1] > H + eps:
                raise SceneError(f"blocks[{k}]", (b.lo, b.hi), f"inside the tank [0,{W}]x[0,{H}]")
            for m in range(k):
                o = self.blocks[m]
                if (min(b.hi[0], o.hi[0]) - max(b.lo[0], o.lo[0]) > eps
                        and min(b.hi[1], o.hi[1]) - max(b.lo[1], o.lo[1]) > eps):
                    raise SceneError(f"blocks[{k}]", (b.lo, b.hi),
                                     f"no overlap with blocks[{m}] {(o.lo, o.hi)}")
            if (b.hi[0] - b.lo[0]) < self.dx or (b.hi[1] - b.lo[1]) < self.dx:
                raise SceneError(f"blocks[{k}]", (b.lo, b.hi),
                                 f"at least one particle spacing dx = {self.dx} wide")
        if self.formulation == "standard" and len(self.phases) > 1:
            ratios = [p.rho0 for p in self.phases]
            if max(ratios) / min(ratios) > 10:
                import warnings
                warnings.warn(f"formulation='standard' with density ratio "
                              f"{max(ratios) / min(ratios):.0f}: eqs. 11-12 carry grad(rho) "
                              f"across the interface and are unstable at large density ratios "
                              f"(paper section 2); use formulation='multiphase'", stacklevel=2)
        for ph in self.phases:
            vmax = self.info.get("max_speed")
            if vmax and vmax / ph.c0 > 0.1:
                import warnings
                warnings.warn(f"phase {ph.name}: Mach number {vmax / ph.c0:.2f} > 0.1 "
                              f"(c0 = {ph.c0} m/s, expected speed {vmax:.2f} m/s): weak "
                              f"compressibility is not assured", stacklevel=2)
        return self


def _unknown_phase(k, b, names):
    raise SceneError(f"blocks[{k}].phase", b.phase, f"one of the scene's phases {names}")


def _positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise SceneError(name, value, "a finite number > 0")


# ----------------------------------------------------------------------------- builders
def hydrostatic_tank(dx: float = 0.02, depth: float = 0.9, width: float = 2.0,
                     sound_speed: float = 80.0, t_end: float = 1.5,
                     gravity_ramp: float = 0.3) -> Scene:
    """Still water in a closed tank (Adami et al. 2012), gravity ramped in.

    Water starts at rest with uniform density and gravity is ramped in smoothly over
    `gravity_ramp` seconds; the pressure must settle to rho g (depth - y)."""
    return Scene(
        name="hydrostatic_tank", tank=Tank(width, 1.5 * depth),
        blocks=[Block("water", (0.0, 0.0), (width, depth))], phases=[water(sound_speed)],
        dx=dx, t_end=t_end, gravity_ramp=gravity_ramp, hydrostatic_init=False,
        output_interval=0.1, viscosity=0.05,
        info={"depth": depth, "width": width, "max_speed": 0.0})


DAM_BREAK_VARIANTS = ("koshizuka_oka", "martin_moyce")


def dam_break(variant: str = "koshizuka_oka", column_width: float = 0.0, dx: float = 0.0,
              sound_speed: float = 0.0, t_end: float = 0.0) -> Scene:
    """Collapse of a water column of width a and height 2a (Koshizuka & Oka, Martin & Moyce).

    koshizuka_oka: a = 1 m in a 4a x 4a closed tank (Koshizuka & Oka 1996).
    martin_moyce: a = 2.25 in (0.05715 m) in a 16a x 4a tank (Martin & Moyce 1952).
    Zero for column_width, dx, sound_speed or t_end means the variant's default:
    a, a/40, 10 sqrt(2 g 2a) (ten times the largest free-fall speed), T = t sqrt(2g/a) = 6.
    """
    if variant not in DAM_BREAK_VARIANTS:
        raise SceneError("variant", variant, f"one of {DAM_BREAK_VARIANTS}")
    a = column_width or (1.0 if variant == "koshizuka_oka" else 0.05715)
    _positive("column_width", a)
    length = 4.0 * a if variant == "koshizuka_oka" else 16.0 * a
    g = 9.81
    vmax = math.sqrt(2 * g * 2 * a)
    c0 = sound_speed or 10.0 * vmax
    tscale = math.sqrt(a / (2 * g))  # T = t / tscale
    return Scene(
        name="dam_break", tank=Tank(length, 4.0 * a),
        blocks=[Block("water", (0.0, 0.0), (a, 2.0 * a))], phases=[water(c0)],
        dx=dx or a / 40.0, t_end=t_end or 6.0 * tscale, output_interval=0.25 * tscale,
        viscosity=0.02, delta=0.1,
        info={"variant": variant, "column_width": a, "time_scale": tscale, "max_speed": vmax})


SCENES = {
    "hydrostatic_tank": hydrostatic_tank,
    "dam_break": dam_break,
}

UNITS = {
    "dx": "m", "depth": "m", "width": "m", "column_width": "m", "sound_speed": "m/s",
    "t_end": "s", "gravity_ramp": "s", "variant": "-", "h_factor": "-", "cfl": "-",
    "viscosity": "- (alpha)", "delta": "-", "gravity": "m/s^2", "background_pressure": "Pa",
    "output_interval": "s", "formulation": "-", "integrator": "-", "precision": "-",
    "hydrostatic_init": "-",
}

# Scene fields a user may set on any scene (besides the builder's own parameters).
COMMON = ("dx", "h_factor", "formulation", "integrator", "precision", "cfl", "viscosity",
          "delta", "gravity", "gravity_ramp", "background_pressure", "hydrostatic_init",
          "t_end", "output_interval")


def scene_parameters(name):
    """[(parameter, default, unit, where)] for a scene: builder parameters, then common ones."""
    if name not in SCENES:
        raise SceneError("scene", name, f"one of {sorted(SCENES)}")
    builder = SCENES[name]
    sig = inspect.signature(builder)
    out = [(p, v.default, UNITS.get(p, "-"), "scene") for p, v in sig.parameters.items()]
    base = builder()
    out = [(p, (f"auto ({getattr(base, p)!r})" if (d == 0 and not isinstance(d, bool)
                and hasattr(base, p)) else d), u, w) for p, d, u, w in out]
    own = {p for p, *_ in out}
    for f in COMMON:
        if f not in own:
            out.append((f, getattr(base, f), UNITS.get(f, "-"), "solver"))
    for ph in base.phases:
        for attr, unit in (("rho0", "kg/m^3"), ("c0", "m/s"), ("gamma", "-")):
            out.append((f"{ph.name}.{attr}", getattr(ph, attr), unit, "phase"))
    return out


def build(name, **settings):
    """Build scene `name` with settings given as {key: value} (builder params, common scene
    fields, or 'phase.attr'); values already of the right type."""
    if name not in SCENES:
        raise SceneError("scene", name, f"one of {sorted(SCENES)}")
    builder = SCENES[name]
    own = set(inspect.signature(builder).parameters)
    scene = builder(**{k: v for k, v in settings.items() if k in own})
    for k, v in settings.items():
        if k in own:
            continue
        if "." in k:
            pname, attr = k.split(".", 1)
            ph = scene.phase(pname)
            if attr not in ("rho0", "c0", "gamma"):
                raise SceneError(k, v, "phase attributes are rho0, c0, gamma")
            setattr(ph, attr, v)
        elif k in COMMON:
            setattr(scene, k, v)
        else:
            raise SceneError(k, v, f"a parameter of scene {name}: "
                             f"{sorted(own | set(COMMON))} or <phase>.rho0|c0|gamma")
    return scene
