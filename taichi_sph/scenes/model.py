"""The scene model: `Scene`, `Tank`, `Block`, custom `FluidRegion`s and the field specs.

A `Scene` holds everything a run needs: tank, fluid (rectangular `Block`s and `FluidRegion`s
of any shape), phases, bodies and the solver settings.  Every user-settable Scene field
carries a `FieldSpec` (unit, allowed range or choices, help text) in its dataclass metadata:
the one place that `Scene.validate`, the CLI's `--set`, `taichi-sph scenes` and
docs/scenes.md (`specs_markdown`) all read, so no key can be documented and refused.

    from taichi_sph.scenes.model import SPECS
    SPECS["cfl"].unit, SPECS["cfl"].allowed(), SPECS["cfl"].help
"""
import math
import numbers
import warnings
from dataclasses import dataclass, field, fields

from ..core.errors import SceneError
from .body import finite_numbers
from .regions import FluidRegion, check_regions, regions_from_config

FORMULATIONS = ("standard", "multiphase", "acoustic_interface")
INTEGRATORS = ("symplectic", "predictor_corrector")
PRECISIONS = ("f32", "f64")
PC_CFL_STABLE = 0.25  # predictor_corrector: largest cfl measured stable (tests/test_stability.py)
KERNELS = ("cubic_spline", "wendland_c2")  # kernel.KERNELS


@dataclass(frozen=True)
class FieldSpec:
    """What a Scene field holds and allows.  low/high: numeric bounds (open when
    low_open/high_open); choices: the allowed values of a text field; kind: "number",
    "bool", "choice", "vector" (two finite numbers) or "text"; settable: a user may change
    it on any scene (CLI --set, study sweeps)."""
    unit: str
    help: str
    kind: str = "number"
    low: float = None
    high: float = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple = None
    settable: bool = True

    def allowed(self, name="value"):
        """The allowed values in words, e.g. '0 < cfl <= 1' or "one of ('f32', 'f64')"."""
        if self.kind == "choice":
            return f"one of {self.choices}"
        if self.kind == "bool":
            return "true or false"
        if self.kind == "vector":
            return "two finite numbers (x, y)"
        if self.kind == "text":
            return "a text"
        if self.low is None and self.high is None:
            return "a finite number"
        if self.high is None:
            return f"{name} {'>' if self.low_open else '>='} {self.low:g}"
        lo = "" if self.low is None else f"{self.low:g} {'<' if self.low_open else '<='} "
        hi = "" if self.high is None else f" {'<' if self.high_open else '<='} {self.high:g}"
        return f"{lo}{name}{hi}"

    def check(self, name, value):
        """SceneError(name, value, allowed) unless value is allowed."""
        ok = True
        if self.kind == "choice":
            ok = value in self.choices
        elif self.kind == "bool":
            ok = isinstance(value, bool)
        elif self.kind == "vector":
            try:
                ok = len(tuple(value)) == 2 and all(_finite(float(c)) for c in value)
            except (TypeError, ValueError):
                ok = False
        elif self.kind == "number":
            ok = (isinstance(value, numbers.Real) and not isinstance(value, bool)
                  and _finite(value)
                  and (self.low is None or (value > self.low if self.low_open
                                            else value >= self.low))
                  and (self.high is None or (value < self.high if self.high_open
                                             else value <= self.high)))
        if not ok:
            allowed = self.allowed(name)
            if (self.kind == "number" and isinstance(value, numbers.Real)
                    and not _finite(value) and self.low is not None and self.high is None):
                allowed = f"a finite number, {allowed}"  # (inf is >= 0: say why it is not)
            raise SceneError(name, value, allowed)


def _finite(v):
    return math.isfinite(v)


def spec(default, unit, help, **kw):
    """A dataclass field with its FieldSpec in the metadata."""
    return field(default=default, metadata={"spec": FieldSpec(unit, help, **kw)})


@dataclass
class Block:
    """A rectangle [lo, hi] filled with particles of one phase on a lattice of spacing dx."""
    phase: str
    lo: tuple
    hi: tuple


@dataclass
class Tank:
    """The domain [0, width] x [0, height].  walls=True: closed by layers of boundary
    particles (2h thick) outside it; walls=False: no walls at all (free fluid in open
    space), the box is then only the domain -- a fluid particle more than h outside it
    stops the run (SimulationError "left the domain"): make it large enough."""
    width: float
    height: float
    walls: bool = True


@dataclass
class Scene:
    name: str
    tank: Tank
    blocks: list
    phases: list
    dx: float = spec(0.02, "m", "particle spacing (with zones: the far field's)",
                     low=0.0, low_open=True)
    h_factor: float = spec(1.33, "-", "smoothing length h = h_factor dx", low=1.0, high=2.0)
    formulation: str = spec("acoustic_interface", "-", "acoustic_interface (eqs. 15-17 with "
                            "the acoustic interface state between phases), multiphase "
                            "(eqs. 15-17) or standard (paper eqs. 10-12)", kind="choice",
                            choices=FORMULATIONS)
    integrator: str = spec("symplectic", "-", "time integrator (predictor_corrector: "
                           "cfl <= 0.25)", kind="choice", choices=INTEGRATORS)
    precision: str = spec("f32", "-", "floating-point precision of the particle fields",
                          kind="choice", choices=PRECISIONS)
    cfl: float = spec(0.25, "-", "Courant number of the time step", low=0.0, high=1.0,
                      low_open=True)
    viscosity: float = spec(0.02, "- (alpha)", "Monaghan artificial viscosity alpha",
                            low=0.0, high=1.0)
    delta: float = spec(0.0, "-", "delta-SPH density diffusion coefficient (0: off)",
                        low=0.0, high=1.0)
    delta_hydrostatic: bool = spec(False, "-", "delta-SPH on rho minus its hydrostatic part",
                                   kind="bool")
    gravity: tuple = spec((0.0, -9.81), "m/s^2", "gravity vector (gx, gy); any vector, "
                          "zero included", kind="vector")
    gravity_ramp: float = spec(0.0, "s", "gravity ramped in smoothly over this time (0: "
                               "from the start)", low=0.0)
    background_pressure: float = spec(0.0, "Pa", "background pressure P_b shared by all "
                                      "phases (eq. 3; 0: gauge pressures, the paper's)",
                                      low=0.0)
    hydrostatic_init: bool = spec(True, "-", "start blocks from the hydrostatic pressure "
                                  "of gy (needs gy <= 0)", kind="bool")
    t_end: float = spec(1.0, "s", "end time of the run (after the scene's start time "
                        "info['t0'])", low=0.0, low_open=True)
    output_interval: float = spec(0.1, "s", "snapshot interval (0: first and last only)",
                                  low=0.0)
    kernel: str = spec("cubic_spline", "-", "smoothing kernel: cubic_spline (eq. 4) or "
                       "wendland_c2", kind="choice", choices=KERNELS)
    neighbour_skin: float = spec(0.1, "-", "extra reach of the neighbour lists, as a fraction "
                                 "of the smallest kernel support 2 h_min: the lists are "
                                 "kept over steps until a pair they lack would be inside "
                                 "the support (0: rebuilt every step)", low=0.0, high=1.0)
    bodies: list = field(default_factory=list)
    zones: list = field(default_factory=list)  # refinement zones (zones.Zone); dx: far field
    regions: list = field(default_factory=list)  # FluidRegion: any shape, initial v and p
    info: dict = field(default_factory=dict)  # scene-specific numbers (for analysis)

    def __post_init__(self):
        # a scene read back from a run file (io.hdf5.scene_from_config) has its regions as
        # dicts: turn them back into FluidRegion records
        self.regions = regions_from_config(self.regions)
        if isinstance(self.tank, Tank) and not isinstance(self.tank.walls, bool):
            self.tank.walls = bool(self.tank.walls)

    def phase_background_pressure(self, name):
        """P_b of phase `name`: its own, or the scene's shared one (the default)."""
        own = self.phase(name).background_pressure
        return float(self.background_pressure if own is None else own)

    def _check_background_pressures(self):
        """Blocks of different phases closer than the kernel support 2h touch: their
        background pressures must be equal (pressure continuous across the interface)."""
        for ph in self.phases:
            if ph.background_pressure is not None and not (
                    isinstance(ph.background_pressure, (int, float))
                    and math.isfinite(ph.background_pressure)):
                raise SceneError(f"{ph.name}.background_pressure", ph.background_pressure,
                                 "a finite number, or None for the scene's shared one")
        for k, b in enumerate(self.blocks):
            for m in range(k):
                o = self.blocks[m]
                if o.phase == b.phase:
                    continue
                gx = max(0.0, max(b.lo[0], o.lo[0]) - min(b.hi[0], o.hi[0]))
                gy = max(0.0, max(b.lo[1], o.lo[1]) - min(b.hi[1], o.hi[1]))
                pk = self.phase_background_pressure(b.phase)
                pm = self.phase_background_pressure(o.phase)
                if math.hypot(gx, gy) < 2.0 * self.h and pk != pm:
                    raise SceneError(
                        f"{b.phase}.background_pressure", pk,
                        f"equal to that of phase {o.phase!r} ({pm} Pa), which it touches "
                        f"(blocks[{m}] and blocks[{k}] are closer than 2h = {2 * self.h:.4g} m): "
                        f"pressure must be continuous across an interface")

    def phase(self, name):
        for ph in self.phases:
            if ph.name == name:
                return ph
        raise SceneError("phase", name, f"one of {[p.name for p in self.phases]}")

    @property
    def h(self):
        return self.h_factor * self.dx

    @property
    def start_time(self):
        """The clock at the first step [s]: info['t0'] (a wedge released at t = 0 but
        started closer to the water begins later), else 0."""
        return float(self.info.get("t0", 0.0))

    def validate(self):
        """Raise SceneError on bad input; called before any kernel runs.  Each settable
        field is checked against its FieldSpec (SPECS), then the checks that tie fields
        together."""
        _check_parts(self)
        for name, s in SPECS.items():
            s.check(name, getattr(self, name))
        if self.t_end <= self.start_time:
            raise SceneError("t_end", self.t_end, f"a time after the scene's start time "
                             f"t0 = {self.start_time:.6g} s (the clock starts there)")
        g = tuple(float(c) for c in self.gravity)
        if self.hydrostatic_init and g[1] > 0.0 and self.blocks:
            raise SceneError("gravity", self.gravity, "a gravity with gy <= 0 with "
                             "hydrostatic_init=true (the initial pressure is the weight "
                             "rho |gy| of the fluid above each point); set "
                             "hydrostatic_init=false for an upward gravity")
        _positive("tank.width", self.tank.width)
        _positive("tank.height", self.tank.height)
        if not isinstance(self.tank.walls, bool):
            raise SceneError("tank.walls", self.tank.walls, "true or false")
        names = [p.name for p in self.phases]
        if len(set(names)) != len(names):
            raise SceneError("phases", names, "distinct phase names")
        for ph in self.phases:
            _positive(f"{ph.name}.rho0", ph.rho0)
            _positive(f"{ph.name}.c0", ph.c0)
            _positive(f"{ph.name}.gamma", ph.gamma)
        if not self.blocks and not self.regions:
            raise SceneError("blocks", self.blocks, "at least one fluid block or region "
                             "(the scene is empty)")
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
        check_regions(self)
        self._check_background_pressures()
        from . import zones as _zones
        _zones.validate(self)
        if self.zones and self.regions:
            raise SceneError("regions", f"{len(self.regions)} regions", "no regions in a "
                             "scene with refinement zones (regions are seeded on the "
                             "uniform lattice dx; use blocks with zones)")
        for body in self.bodies:
            body.validate(self)
        if len({b.name for b in self.bodies}) != len(self.bodies):
            raise SceneError("bodies", [b.name for b in self.bodies], "distinct body names")
        if self.formulation == "standard" and len(self.phases) > 1:
            ratios = [p.rho0 for p in self.phases]
            if max(ratios) / min(ratios) > 10:
                warnings.warn(f"formulation='standard' with density ratio "
                              f"{max(ratios) / min(ratios):.0f}: eqs. 11-12 carry grad(rho) "
                              f"across the interface and are unstable at large density ratios "
                              f"(paper section 2); use formulation='multiphase'", stacklevel=2)
        if self.integrator == "predictor_corrector" and self.cfl > PC_CFL_STABLE:
            # refused, not warned: above it the scheme drifts to garbage that no fault check
            # sees (measured, hydrostatic_tank dx = 0.1: pressure error 9 rho g H after 2 s at
            # cfl 0.4, 47 rho g H after 0.8 s at cfl 0.5, no NaN, no supersonic particle;
            # 2.5 % after 10 s at cfl 0.25; the dam break at cfl 1.0 ends with its front
            # 1.1 column widths off)
            raise SceneError("cfl", self.cfl,
                             f"0 < cfl <= {PC_CFL_STABLE} with integrator='predictor_corrector' "
                             f"(its measured stability limit: above it the run drifts to "
                             f"garbage with no NaN and no supersonic particle), or up to 1 "
                             f"with integrator='symplectic'")
        for ph in self.phases:
            vmax = self.info.get("max_speed")
            if vmax and vmax / ph.c0 > 0.1:
                warnings.warn(f"phase {ph.name}: Mach number {vmax / ph.c0:.2f} > 0.1 "
                              f"(c0 = {ph.c0} m/s, expected speed {vmax:.2f} m/s): weak "
                              f"compressibility is not assured", stacklevel=2)
        return self


# Every Scene field with a spec, in declaration order: {name: FieldSpec}.
SPECS = {f.name: f.metadata["spec"] for f in fields(Scene) if "spec" in f.metadata}
DEFAULTS = {f.name: f.default for f in fields(Scene) if "spec" in f.metadata}
# the fields a user may set on any scene (besides the builder's own parameters)
COMMON = tuple(name for name, s in SPECS.items() if s.settable)
# phase attributes a user may set as <phase>.<attr>
PHASE_SPECS = {"rho0": FieldSpec("kg/m^3", "reference density", low=0.0, low_open=True),
               "c0": FieldSpec("m/s", "numerical sound speed", low=0.0, low_open=True),
               "gamma": FieldSpec("-", "polytropic exponent of the Tait EOS (eq. 3)",
                                  low=0.0, low_open=True)}


def _unknown_phase(k, b, names):
    raise SceneError(f"blocks[{k}].phase", b.phase, f"one of the scene's phases {names}")


_PARTS = (  # field, what its items are, the attributes an item must have
    ("phases", "a Phase(name, rho0, c0, gamma) (ts.water(), ts.air())",
     ("name", "rho0", "c0", "gamma")),
    ("blocks", "a Block(phase, lo, hi)", ("phase", "lo", "hi")),
    ("bodies", "a RigidBody(name, polygon, mass, inertia, position, ...)",
     ("name", "polygon", "mass", "inertia", "position", "validate")))


def _check_parts(scene):
    """The scene's containers before anything reads them: tank a Tank, phases, blocks and
    bodies lists of their kind, a block's corners two finite numbers each (a None or a
    text there raised TypeError or AttributeError from the checks below)."""
    t = scene.tank
    if not all(hasattr(t, a) for a in ("width", "height", "walls")):
        raise SceneError("tank", t, "a Tank(width, height, walls=True)")
    for name, what, attrs in _PARTS:
        items = getattr(scene, name)
        if not isinstance(items, (list, tuple)):
            raise SceneError(name, items, f"a list, each item {what}")
        for k, item in enumerate(items):
            if not all(hasattr(item, a) for a in attrs):
                raise SceneError(f"{name}[{k}]", item, what)
    for k, b in enumerate(scene.blocks):
        for corner in ("lo", "hi"):
            v = getattr(b, corner)
            if finite_numbers(v, (2,)) is None:
                raise SceneError(f"blocks[{k}].{corner}", v, "two finite numbers (x, y)")


def _positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise SceneError(name, value, "a finite number > 0")


def specs_markdown():
    """docs/scenes.md's table of the settable Scene fields, written from SPECS."""
    rows = ["| key | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
    for name in COMMON:
        s = SPECS[name]
        rows.append(f"| `{name}` | `{DEFAULTS[name]!r}` | {s.unit} | {s.allowed(name)} | {s.help} |")
    for attr, s in PHASE_SPECS.items():
        rows.append(f"| `<phase>.{attr}` | the phase's | {s.unit} | {s.allowed(attr)} | {s.help} |")
    return "\n".join(rows) + "\n"


__all__ = ["Block", "FieldSpec", "FluidRegion", "Scene", "Tank", "SPECS", "COMMON",
           "DEFAULTS", "PHASE_SPECS", "specs_markdown"]
