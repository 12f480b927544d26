"""Scenes as plain data.

A `Scene` holds everything a run needs: tank, fluid blocks, phases, bodies and the solver
settings.  Small builder functions (`hydrostatic_tank`, `dam_break`, ...) make one; a script
changes any field and re-runs:

    scene = dam_break(dx=0.02)
    scene.viscosity = 0.05
    taichi_sph.run(scene)

`SCENES` maps each scene name to its builder; `UNITS` gives each parameter's unit.
"""
import ast
import inspect
import math
from dataclasses import dataclass, field

from ..core.eos import Phase, air, water
from ..core.errors import SceneError
from .zones import Zone  # noqa: F401  (refinement zones: Scene.zones)

FORMULATIONS = ("standard", "multiphase", "acoustic_interface")
INTEGRATORS = ("symplectic", "predictor_corrector")
PRECISIONS = ("f32", "f64")
PC_CFL_STABLE = 0.25  # predictor_corrector: largest cfl measured stable (tests/test_stability.py)
KERNELS = ("cubic_spline", "wendland_c2")  # kernel.KERNELS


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
    formulation: str = "acoustic_interface"  # | multiphase (eqs. 15-17) | standard (10-12)
    integrator: str = "symplectic"     # symplectic | predictor_corrector
    precision: str = "f32"             # f32 | f64
    cfl: float = 0.25                  # Courant number
    viscosity: float = 0.02            # Monaghan artificial viscosity alpha
    delta: float = 0.0                 # delta-SPH coefficient (0: off)
    delta_hydrostatic: bool = False    # delta-SPH on rho minus its hydrostatic part
    gravity: tuple = (0.0, -9.81)      # [m/s^2]
    gravity_ramp: float = 0.0          # gravity ramped in smoothly over this time [s]
    background_pressure: float = 0.0   # P_b shared by all phases [Pa]
    hydrostatic_init: bool = True      # start from hydrostatic pressure/density
    t_end: float = 1.0                 # [s]
    output_interval: float = 0.1       # snapshot interval [s]; 0: first and last only
    kernel: str = "cubic_spline"       # cubic_spline (eq. 4) | wendland_c2 (kernel.py)
    bodies: list = field(default_factory=list)
    zones: list = field(default_factory=list)  # refinement zones (zones.Zone); dx: far field
    info: dict = field(default_factory=dict)  # scene-specific numbers (for analysis)

    def phase_background_pressure(self, name):
        """P_b of phase `name`: its own, or the scene's shared one (the default)."""
        own = self.phase(name).background_pressure
        return float(self.background_pressure if own is None else own)

    def _check_background_pressures(self):
        """Blocks of different phases closer than the kernel support 2h touch: their
        background pressures must be equal (pressure continuous across the interface)."""
        if not math.isfinite(self.background_pressure):
            raise SceneError("background_pressure", self.background_pressure, "a finite number")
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

    def validate(self):
        """Raise SceneError on bad input; called before any kernel runs."""
        _positive("dx", self.dx)
        if not (1.0 <= self.h_factor <= 2.0):
            raise SceneError("h_factor", self.h_factor, "between 1.0 and 2.0 (h = h_factor dx)")
        if not (0.0 < self.cfl <= 1.0):
            raise SceneError("cfl", self.cfl, "0 < cfl <= 1")
        for name, allowed in (("formulation", FORMULATIONS), ("integrator", INTEGRATORS),
                              ("precision", PRECISIONS), ("kernel", KERNELS)):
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
        self._check_background_pressures()
        from . import zones as _zones
        _zones.validate(self)
        for body in self.bodies:
            body.validate(self)
        if len({b.name for b in self.bodies}) != len(self.bodies):
            raise SceneError("bodies", [b.name for b in self.bodies], "distinct body names")
        if self.formulation == "standard" and len(self.phases) > 1:
            ratios = [p.rho0 for p in self.phases]
            if max(ratios) / min(ratios) > 10:
                import warnings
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
    for name, value in (("depth", depth), ("width", width), ("sound_speed", sound_speed)):
        _positive(name, value)
    return Scene(
        name="hydrostatic_tank", tank=Tank(width, 1.5 * depth),
        blocks=[Block("water", (0.0, 0.0), (width, depth))], phases=[water(sound_speed)],
        dx=dx, t_end=t_end, gravity_ramp=gravity_ramp, hydrostatic_init=False,
        output_interval=0.1, viscosity=0.05,
        info={"depth": depth, "width": width,
              # the speed scale that sets c0 (free fall over the depth): still water at
              # c0 < 10 sqrt(2 g H) is compressed by more than ~1 % (g H / c0^2)
              "max_speed": math.sqrt(2 * 9.81 * depth)})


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
    if sound_speed:
        _positive("sound_speed", sound_speed)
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


def _wedge_tank(scene_name, breadth, deadrise_deg, side_height, cog_height, heel_deg, mass,
                inertia, motion, start_height, velocity, air, water_depth, tank_half_width,
                air_height, dx, t0, t_end, info):
    """Water (and air) in a tank 2 tank_half_width wide, a wedge whose lowest point starts
    `start_height` above the free surface, falling at `velocity`; clock starts at t0."""
    from .body import RigidBody, wedge
    W = 2.0 * tank_half_width
    H = water_depth + air_height
    phases = [water()]
    blocks = [Block("water", (0.0, 0.0), (W, water_depth))]
    pb = 0.0
    if air:
        phases.append(globals()["air"]())
        blocks.append(Block("air", (0.0, water_depth), (W, H)))
        # P_b = 0 (gauge) and cfl 0.15 with air, as the air-water scenes: any P_b > 0 makes
        # the air lattice unstable (with P_b = kappa_air this wedge's air goes faster than
        # sound at t = 0.3625 s, dx = 0.02), and cfl 0.25 is unstable at 775:1
    ring = wedge(breadth, deadrise_deg, side_height, cog_height)
    body = RigidBody("wedge", ring, mass, inertia, (0.5 * W, 0.0),
                     angle=-math.radians(heel_deg), velocity=(0.0, -velocity), motion=motion)
    low = body.lowest_point()
    body.position = (0.5 * W, water_depth + start_height - low)
    info = dict(info, water_level=water_depth, breadth=breadth, deadrise_deg=deadrise_deg,
                t0=t0, max_speed=1.2 * max(abs(velocity), info.get("entry_velocity", 0.0)))
    return Scene(name=scene_name, tank=Tank(W, H), blocks=blocks, phases=phases, dx=dx,
                 t_end=t_end, bodies=[body], background_pressure=pb, viscosity=0.02, delta=0.1,
                 cfl=0.15 if air else 0.25,
                 output_interval=0.002, info=info)


def wedge_entry(breadth: float = 0.5, deadrise_deg: float = 30.0, side_height: float = 0.1,
                velocity: float = 5.0, air: bool = False, dx: float = 0.01,
                t_end: float = 0.0, water_depth: float = 0.8, tank_half_width: float = 0.8,
                gap: float = 0.0) -> Scene:
    """A wedge driven into still water at constant velocity (theory: von Karman / Wagner).

    The keel starts `gap` (default 2 dx) above the water, so contact is at t = 0; t_end
    (0: auto) lets the wedge go 1.5 times its chine height into the water."""
    gap = gap or 2.0 * dx
    hc = 0.5 * breadth * math.tan(math.radians(deadrise_deg))
    t_end = t_end or 1.5 * hc / velocity
    air_height = hc + side_height + gap + 4.0 * dx + 0.1
    return _wedge_tank("wedge_entry", breadth, deadrise_deg, side_height, 0.5 * hc, 0.0, 1.0,
                       1.0, "velocity", gap, velocity, air, water_depth, tank_half_width,
                       air_height, dx, -gap / velocity, t_end,
                       {"velocity": velocity, "contact_time": 0.0, "chine_height": hc})


def wedge_drop(breadth: float = 0.8, deadrise_deg: float = 10.0, side_height: float = 0.2,
               mass: float = 990.0, inertia: float = 60.0, cog_height: float = 0.12,
               heel_deg: float = 0.0, drop_height: float = 0.61, entry_velocity: float = 0.0,
               gap: float = 0.0, air: bool = False, water_depth: float = 1.0,
               tank_half_width: float = 1.6, air_height: float = 0.9, dx: float = 0.01,
               t_end: float = 0.0, motion: str = "free") -> Scene:
    """A free wedge released above still water (heel_deg > 0: clockwise heel, as the paper).

    Released `drop_height` above the water (or with `entry_velocity` at contact, which sets
    drop_height = v^2 / 2g).  With `gap` > 0 the wedge starts only `gap` above the water with
    the free-fall speed of the remaining height, and the clock is set so that t = 0 is still
    the release (PHYSICS.md section 8).  t_end (0: auto) is contact + 40 ms."""
    g = 9.81
    if entry_velocity:
        _positive("entry_velocity", entry_velocity)
        drop_height = entry_velocity**2 / (2 * g)
    _positive("drop_height", drop_height)
    if gap < 0 or gap > drop_height:
        raise SceneError("gap", gap, f"0 <= gap <= drop_height = {drop_height:.4g} m")
    start = gap if gap > 0 else drop_height
    fallen = drop_height - start
    v_start = math.sqrt(2 * g * fallen)
    t0 = math.sqrt(2 * fallen / g)
    t_contact = math.sqrt(2 * drop_height / g)
    return _wedge_tank("wedge_drop", breadth, deadrise_deg, side_height, cog_height, heel_deg,
                       mass, inertia, motion, start, v_start, air, water_depth,
                       tank_half_width, air_height, dx, t0, t_end or t_contact + 0.04,
                       {"contact_time": t_contact, "entry_velocity": math.sqrt(2 * g * drop_height),
                        "drop_height": drop_height, "mass": mass, "heel_deg": heel_deg})


# finest spacing dx [m] of each oger2005 resolution (zones: dx, 2 dx, 4 dx; particles with
# air): "coarse" a CPU run (~11k, to t_end in under a minute), "medium" (~39k), "fine"
# (~150k), "paper" the paper's ~230,000.  medium (with or without air) stops before t_end at
# a jet tip or the chine (particle faster than sound / into the body) -- as the uniform run
# at the coarse preset's finest spacing 0.0125 with air does: not a zone effect.
OGER2005_RESOLUTIONS = {"coarse": 0.0125, "medium": 0.00625, "fine": 0.003125, "paper": 0.0025}


def oger2005(dx: float = 0.0, resolution: str = "coarse", zones: bool = True,
             air: bool = True, gap: float = 0.04, heel_deg: float = 5.0,
             t_end: float = 0.40) -> Scene:
    """The paper's case: wedge dropped 0.61 m with a 5 deg heel, through air, onto water.

    Values from ../shared/reference/oger2005_wedge.json (the section's breadth, deadrise,
    mass, inertia and centre of gravity are that file's defaults, not the paper's).  air=false
    gives the monophasic comparison.  dx is the finest spacing (0: that of `resolution`:
    coarse 0.0125, medium 0.00625, fine 0.003125, paper 0.0025 m).  zones (default): the
    paper's variable smoothing length -- dx around the wedge's path and the impact area,
    2 dx across the tank at the free surface, 4 dx towards the walls, the bottom and the top
    (zones.wedge_impact_zones), with the Wendland C2 kernel at h = 1.5 dx_i and delta-SPH
    less its hydrostatic part; the tank is then snapped to whole far-field spacings (water
    depth to 2 dx).  zones=false: one uniform spacing dx, cubic spline, h = 1.33 dx."""
    if resolution not in OGER2005_RESOLUTIONS:
        raise SceneError("resolution", resolution, f"one of {sorted(OGER2005_RESOLUTIONS)}")
    d = dx or OGER2005_RESOLUTIONS[resolution]
    _positive("dx", d)
    depth, half_width, air_height = 1.0, 1.6, 0.9
    if zones:
        depth = _snap(depth, 2.0 * d)
        half_width = _snap(half_width, 2.0 * d)  # width: whole far-field spacings 4 dx
        air_height = _snap(depth + air_height, 4.0 * d) - depth
    scene = wedge_drop(breadth=0.8, deadrise_deg=10.0, side_height=0.2, mass=990.0,
                       inertia=60.0, cog_height=0.12, heel_deg=heel_deg, drop_height=0.61,
                       gap=gap, air=air, water_depth=depth, tank_half_width=half_width,
                       air_height=air_height, dx=d, t_end=t_end)
    scene.name = "oger2005"
    from .body import wedge_bottom_sensors
    # hull pressure: keel, both bottoms every 0.1 m, both chines (keel first)
    scene.bodies[0].sensors = wedge_bottom_sensors(0.8, 10.0, 0.12, spacing=0.1)
    scene.info["paper_peak_time"] = 0.365
    scene.info["resolution"] = resolution if not dx else f"dx = {dx}"
    scene.info["auto"] = {"dx": d}  # dx: the finest spacing (scene.dx: the far field's)
    if zones:
        from .zones import wedge_impact_zones
        wedge_impact_zones(scene, d)
        scene.kernel, scene.h_factor = "wendland_c2", 1.5
        scene.delta_hydrostatic = True
    return scene


def zhao1996(dx: float = 0.01, air: bool = False, gap: float = 0.0, t_end: float = 0.0,
             motion: str = "vertical") -> Scene:
    """Zhao, Faltinsen & Aarsnes (1996) drop: 30 deg wedge, 241 kg/m, 6.15 m/s at contact.

    Breadth 0.5 m, total height 0.29 m; guided vertical drop by default (motion="free" frees
    all three degrees of freedom).  Starts 2 dx above the water unless `gap` is given."""
    hc = 0.25 * math.tan(math.radians(30.0))
    scene = wedge_drop(breadth=0.5, deadrise_deg=30.0, side_height=0.29 - hc, mass=241.0,
                       inertia=5.0, cog_height=0.15, heel_deg=0.0, entry_velocity=6.15,
                       gap=gap or 2.0 * dx, air=air, water_depth=1.0, tank_half_width=1.2,
                       air_height=0.45, dx=dx, motion=motion)
    scene.t_end = t_end or scene.info["contact_time"] + 0.03
    scene.name = "zhao1996"
    return scene


# ----------------------------------------------------------------------------- air-water
def _air_water_phases(air_density, water_sound_speed, air_sound_speed):
    """water() and air() (PHYSICS.md section 1) with the given sound speeds and air rho0."""
    _positive("air_density", air_density)
    _positive("water_sound_speed", water_sound_speed)
    _positive("air_sound_speed", air_sound_speed)
    a = air(air_sound_speed)
    a.rho0 = float(air_density)
    return water(water_sound_speed), a


def _snap(length, dx):
    """length rounded to a whole number of particle spacings (the lattice that seeding and
    the tank walls use): 3.22 m at dx = 0.04 becomes 3.24 m."""
    return max(1, int(math.floor(length / dx + 0.5))) * dx


def _air_background_pressure(background_pressure, a):
    """The shared P_b of an air-water scene (default 0: gauge pressures, as the paper's
    eq. 3).  Any P_b > 0 enters eqs. 16 and 11 as 2 P_b sum_j V_j grad W_ij, which vanishes
    on the initial square lattice but makes that lattice unstable: with P_b = kappa_air
    (20.7 kPa, the adiabatic ideal gas) the air rearranges within ~10 ms at up to ~10 m/s
    (e-folding ~1 ms, any cfl, f32 or f64; the saturated speed grows as sqrt(P_b / rho_air)),
    and the still tank fails.  With P_b = 0 the air's pressure at rest is its hydrostatic
    gauge pressure, >= 0; under strong expansion (dam break) it goes negative locally."""
    if not (isinstance(background_pressure, (int, float)) and math.isfinite(background_pressure)
            and background_pressure >= 0):
        raise SceneError("background_pressure", background_pressure,
                         f"a finite number >= 0 Pa (the air's kappa is {a.kappa:.4g} Pa)")
    return float(background_pressure)


def air_water_tank(dx: float = 0.025, width: float = 1.0, water_depth: float = 0.5,
                   tank_height: float = 1.0, air_density: float = 1.29,
                   water_sound_speed: float = 80.0, air_sound_speed: float = 150.0,
                   background_pressure: float = 0.0, t_end: float = 1.0) -> Scene:
    """Still water under air in a closed tank: hydrostatic in both phases, must stay at rest.

    Water fills [0, width] x [0, water_depth], air the rest up to tank_height; both start
    from the hydrostatic pressure summed down from the tank top (continuous at the
    interface), each particle's density from its own phase's EOS.  Lengths are rounded to
    whole multiples of dx.  background_pressure: the shared P_b (default 0, gauge pressures;
    see _air_background_pressure for why not the air's kappa).  delta-SPH 0.1 (same phase
    only, less its hydrostatic part) damps the checkerboard pressure mode that the start
    excites in the water without drifting; viscosity 0.1 (0.05 lets an air vortex at the
    contact lines reach 0.83 m/s at 1000:1); cfl 0.15 (0.25 blows up at 1000:1 within 100
    steps: a light particle against the stiff heavy phase).
    air_density changes the light phase's rho0 (density-ratio studies)."""
    for name, val in (("dx", dx), ("width", width), ("water_depth", water_depth),
                      ("tank_height", tank_height)):
        _positive(name, val)
    if water_depth > tank_height - dx:
        raise SceneError("water_depth", water_depth,
                         f"below the tank top tank_height = {tank_height} m by at least "
                         f"dx = {dx} m (the air layer)")
    width, water_depth, tank_height = (_snap(v, dx) for v in (width, water_depth, tank_height))
    w, a = _air_water_phases(air_density, water_sound_speed, air_sound_speed)
    pb = _air_background_pressure(background_pressure, a)
    return Scene(
        name="air_water_tank", tank=Tank(width, tank_height),
        blocks=[Block("water", (0.0, 0.0), (width, water_depth)),
                Block("air", (0.0, water_depth), (width, tank_height))],
        phases=[w, a], dx=dx, t_end=t_end, background_pressure=pb, hydrostatic_init=True,
        gravity_ramp=0.0, viscosity=0.1, delta=0.1, delta_hydrostatic=True, cfl=0.15,
        output_interval=0.1, info={"interface": water_depth, "water_depth": water_depth,
              "air_height": tank_height - water_depth, "width": width,
              "density_ratio": w.rho0 / a.rho0,
              "max_speed": math.sqrt(2 * 9.81 * water_depth)})  # c0 scale (hydrostatic_tank)


def air_water_dam_break(dx: float = 0.02, column_width: float = 1.2,
                        column_height: float = 0.6, tank_width: float = 3.22,
                        tank_height: float = 1.8, air: bool = True, air_density: float = 1.29,
                        water_sound_speed: float = 80.0, air_sound_speed: float = 150.0,
                        background_pressure: float = 0.0, t_end: float = 0.0) -> Scene:
    """Dam break in air (Colagrossi & Landrini 2003): water column 1.2 x 0.6 in a 3.22 x 1.8
    closed tank, air filling the rest.

    air=false removes the air (single-phase run of the same geometry).  Lengths are
    rounded to whole multiples of dx (3.22 m is 3.24 m at dx = 0.04).  The water column starts
    from the incompressible pressure at gate removal (zero on its face and top), not from a
    hydrostatic one, which would hit the air at the face with a jump of rho g H.
    background_pressure: the shared P_b (default 0, gauge pressures).  cfl 0.15: at 775:1 the
    air next to the accelerating water face goes unstable with cfl = 0.25 (measured at
    dx = 0.04).  t_end 0: auto, T = t sqrt(g / H) = 5 with H = column_height;
    info["time_scale"] = sqrt(H / g)."""
    for name, val in (("dx", dx), ("column_width", column_width),
                      ("column_height", column_height), ("tank_width", tank_width),
                      ("tank_height", tank_height)):
        _positive(name, val)
    if column_width > tank_width - dx:
        raise SceneError("column_width", column_width,
                         f"narrower than the tank (tank_width = {tank_width} m) by dx")
    if column_height > tank_height - dx:
        raise SceneError("column_height", column_height,
                         f"below the tank top tank_height = {tank_height} m by at least dx")
    column_width, column_height, tank_width, tank_height = (
        _snap(v, dx) for v in (column_width, column_height, tank_width, tank_height))
    g = 9.81
    tscale = math.sqrt(column_height / g)
    w, a = _air_water_phases(air_density, water_sound_speed, air_sound_speed)
    blocks = [Block("water", (0.0, 0.0), (column_width, column_height))]
    phases = [w]
    pb = _air_background_pressure(background_pressure, a)
    if air:
        phases.append(a)
        blocks += [Block("air", (column_width, 0.0), (tank_width, column_height)),
                   Block("air", (0.0, column_height), (tank_width, tank_height))]
    return Scene(
        name="air_water_dam_break", tank=Tank(tank_width, tank_height), blocks=blocks,
        phases=phases, dx=dx, t_end=t_end or 5.0 * tscale, background_pressure=pb,
        hydrostatic_init=True, viscosity=0.02, delta=0.1, delta_hydrostatic=True, cfl=0.15,
        output_interval=0.25 * tscale,
        info={"column_width": column_width, "column_height": column_height,
              "time_scale": tscale, "air": bool(air), "initial_pressure": "dam_break_column",
              "max_speed": 2.0 * math.sqrt(g * column_height)})


SCENES = {
    "air_water_tank": air_water_tank,
    "air_water_dam_break": air_water_dam_break,
    "hydrostatic_tank": hydrostatic_tank,
    "dam_break": dam_break,
    "wedge_entry": wedge_entry,
    "wedge_drop": wedge_drop,
    "oger2005": oger2005,
    "zhao1996": zhao1996,
}

UNITS = {
    "dx": "m", "depth": "m", "width": "m", "column_width": "m", "sound_speed": "m/s",
    "t_end": "s", "gravity_ramp": "s", "variant": "-", "h_factor": "-", "cfl": "-",
    "viscosity": "- (alpha)", "delta": "-", "gravity": "m/s^2", "background_pressure": "Pa",
    "output_interval": "s", "formulation": "-", "integrator": "-", "precision": "-",
    "hydrostatic_init": "-", "kernel": "-", "resolution": "-", "zones": "-",
    "tank_height": "m", "tank_width": "m", "column_height": "m", "air_density": "kg/m^3",
    "water_sound_speed": "m/s", "air_sound_speed": "m/s", "delta_hydrostatic": "-",
    "breadth": "m", "deadrise_deg": "deg", "side_height": "m", "velocity": "m/s", "air": "-",
    "water_depth": "m", "tank_half_width": "m", "gap": "m", "mass": "kg/m",
    "inertia": "kg m^2/m", "cog_height": "m (above keel)", "heel_deg": "deg (clockwise)",
    "drop_height": "m", "entry_velocity": "m/s", "air_height": "m", "motion": "-",
}

# Scene fields a user may set on any scene (besides the builder's own parameters).
COMMON = ("dx", "h_factor", "formulation", "integrator", "precision", "cfl", "viscosity",
          "delta", "delta_hydrostatic", "gravity", "gravity_ramp", "background_pressure",
          "hydrostatic_init", "t_end", "output_interval", "kernel")


def scene_parameters(name):
    """[(parameter, default, unit, where)] for a scene: builder parameters, then common ones."""
    if name not in SCENES:
        raise SceneError("scene", name, f"one of {sorted(SCENES)}")
    builder = SCENES[name]
    sig = inspect.signature(builder)
    out = [(p, v.default, UNITS.get(p, "-"), "scene") for p, v in sig.parameters.items()]
    base = builder()
    auto = base.info.get("auto", {})  # a builder's own value of an auto parameter
    out = [(p, (f"auto ({auto.get(p, getattr(base, p, None))!r})"
                if (d == 0 and not isinstance(d, bool) and (hasattr(base, p) or p in auto))
                else d), u, w) for p, d, u, w in out]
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


def parse_value(key, text, default):
    """Convert `text` to the type of `default` (bool, int, float, str, tuple)."""
    try:
        if isinstance(default, bool):
            low = text.lower()
            if low in ("1", "true", "yes", "on"):
                return True
            if low in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if isinstance(default, int):
            return int(text)
        if isinstance(default, float):
            return float(text)
        if isinstance(default, (tuple, list)):
            v = ast.literal_eval(text)
            if not isinstance(v, (tuple, list)) or len(v) != len(default):
                raise ValueError
            return tuple(float(a) for a in v)
        return text
    except (ValueError, SyntaxError):
        kind = type(default).__name__
        raise SceneError(key, text, f"a value of type {kind} (default {default!r})") from None
