"""The named scenes: small builder functions that each make a `Scene` (scenes/model.py).

A script changes any field and re-runs:

    scene = dam_break(dx=0.02)
    scene.viscosity = 0.05
    taichi_sph.run(scene)

`SCENES` maps each scene name to its builder; `PARAMS` (scenes/parameters.py) gives each
builder parameter's unit, meaning and range, checked before the builder runs (the Scene
fields' are in model.SPECS).  In every builder dx = 0 means the
scene's own default spacing ("auto", shown by `taichi-sph scenes`).
"""
import ast
import inspect
import math

from ..core.eos import Phase, air, water  # noqa: F401  (Phase: for scripts)
from .. import data
from ..core.errors import SceneError
from .model import (COMMON, DEFAULTS, FORMULATIONS, INTEGRATORS, KERNELS,  # noqa: F401
                    PC_CFL_STABLE, PHASE_SPECS, PRECISIONS, SPECS, Block, FluidRegion,
                    Scene, Tank, _positive)
from .parameters import DAM_BREAK_VARIANTS, OGER2005_RESOLUTIONS, PARAMS, checked  # noqa: F401
from .regions import Circle, Inside, Polygon  # noqa: F401
from .zones import Zone  # noqa: F401  (refinement zones: Scene.zones)


def _spacing(dx, default):
    """dx = 0 means the scene's default spacing (the same rule in every builder)."""
    if isinstance(dx, (int, float)) and not isinstance(dx, bool) and dx == 0:
        return default
    _positive("dx", dx)
    return dx


# ----------------------------------------------------------------------------- builders
@checked
def hydrostatic_tank(dx: float = 0.02, depth: float = 0.9, width: float = 2.0,
                     sound_speed: float = 80.0, t_end: float = 1.5,
                     gravity_ramp: float = 0.3) -> Scene:
    """Still water in a closed tank (Adami et al. 2012), gravity ramped in.

    Water starts at rest with uniform density and gravity is ramped in smoothly over
    `gravity_ramp` seconds; the pressure must settle to rho g (depth - y)."""
    dx = _spacing(dx, 0.02)
    max_speed = math.sqrt(2 * 9.81 * depth)  # free fall over the depth
    return Scene(
        name="hydrostatic_tank", tank=Tank(width, 1.5 * depth),
        blocks=[Block("water", (0.0, 0.0), (width, depth))],
        phases=[water(sound_speed or 10.0 * max_speed)],
        dx=dx, t_end=t_end, gravity_ramp=gravity_ramp, hydrostatic_init=False,
        output_interval=0.1, viscosity=0.05,
        info={"depth": depth, "width": width,
              # the speed scale that sets c0 (free fall over the depth): still water at
              # c0 < 10 sqrt(2 g H) is compressed by more than ~1 % (g H / c0^2)
              "max_speed": max_speed})


@checked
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
    dx = _spacing(dx, a / 40.0)
    length = 4.0 * a if variant == "koshizuka_oka" else 16.0 * a
    g = 9.81
    vmax = math.sqrt(2 * g * 2 * a)
    c0 = sound_speed or 10.0 * vmax
    tscale = math.sqrt(a / (2 * g))  # T = t / tscale
    return Scene(
        name="dam_break", tank=Tank(length, 4.0 * a),
        blocks=[Block("water", (0.0, 0.0), (a, 2.0 * a))], phases=[water(c0)],
        dx=dx, t_end=t_end or 6.0 * tscale, output_interval=0.25 * tscale,
        viscosity=0.02, delta=0.1,
        info={"variant": variant, "column_width": a, "time_scale": tscale, "max_speed": vmax,
              "auto": {"column_width": a, "sound_speed": c0}})


def _wedge_tank(scene_name, breadth, deadrise_deg, side_height, cog_height, heel_deg, mass,
                inertia, motion, start_height, velocity, air, water_depth, tank_half_width,
                air_height, dx, t0, t_end, info):
    """Water (and air) in a tank 2 tank_half_width wide, a wedge whose lowest point starts
    `start_height` above the free surface, falling at `velocity`; clock starts at t0.
    air_height 0: auto, 0.9 m or, where the wedge starts higher than that leaves room for,
    its highest point at the start plus 0.1 m and 4 dx (the body check asks 2h = 2 h_factor
    dx <= 4 dx of the lid)."""
    from .body import RigidBody, wedge
    W = 2.0 * tank_half_width
    ring = wedge(breadth, deadrise_deg, side_height, cog_height)
    body = RigidBody("wedge", ring, mass, inertia, (0.5 * W, 0.0),
                     angle=-math.radians(heel_deg), velocity=(0.0, -velocity), motion=motion)
    top = 0.5 * breadth * math.tan(math.radians(deadrise_deg)) + side_height
    if cog_height > top:
        raise SceneError("cog_height", cog_height, f"0 <= cog_height <= the section's height "
                         f"{top:.4g} m (keel to the top of its sides)")
    xs, ys = body.world_vertices().T
    span = float(xs.max() - xs.min())
    if span > W - 8.0 * dx:
        raise SceneError("tank_half_width", tank_half_width,
                         f"tank_half_width >= {0.5 * span + 4.0 * dx:.4g} m (half the heeled "
                         f"wedge's width {span:.4g} m, plus 4 dx)")
    if not air_height:
        air_height = max(0.9, start_height + float(ys.max() - ys.min()) + 0.1 + 4.0 * dx)
        info = dict(info, auto={"air_height": air_height})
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
    body.position = (0.5 * W, water_depth + start_height - float(ys.min()))
    info = dict(info, water_level=water_depth, breadth=breadth, deadrise_deg=deadrise_deg,
                t0=t0, max_speed=1.2 * max(abs(velocity), info.get("entry_velocity", 0.0)))
    return Scene(name=scene_name, tank=Tank(W, H), blocks=blocks, phases=phases, dx=dx,
                 t_end=t_end, bodies=[body], background_pressure=pb, viscosity=0.02, delta=0.1,
                 cfl=0.15 if air else 0.25,
                 output_interval=0.002, info=info)


@checked
def wedge_entry(breadth: float = 0.5, deadrise_deg: float = 30.0, side_height: float = 0.1,
                velocity: float = 5.0, air: bool = False, dx: float = 0.01,
                t_end: float = 0.0, water_depth: float = 0.8, tank_half_width: float = 0.8,
                gap: float = 0.0) -> Scene:
    """A wedge driven into still water at constant velocity (theory: von Karman / Wagner).

    The keel starts `gap` (default 2 dx) above the water, so contact is at t = 0; t_end
    (0: auto) lets the wedge go 1.5 times its chine height into the water."""
    dx = _spacing(dx, 0.01)
    gap = gap or 2.0 * dx
    hc = 0.5 * breadth * math.tan(math.radians(deadrise_deg))
    t_end = t_end or 1.5 * hc / velocity
    air_height = hc + side_height + gap + 4.0 * dx + 0.1
    return _wedge_tank("wedge_entry", breadth, deadrise_deg, side_height, 0.5 * hc, 0.0, 1.0,
                       1.0, "velocity", gap, velocity, air, water_depth, tank_half_width,
                       air_height, dx, -gap / velocity, t_end,
                       {"velocity": velocity, "contact_time": 0.0, "chine_height": hc})


@checked
def wedge_drop(breadth: float = 0.8, deadrise_deg: float = 10.0, side_height: float = 0.2,
               mass: float = 990.0, inertia: float = 60.0, cog_height: float = 0.12,
               heel_deg: float = 0.0, drop_height: float = 0.61, entry_velocity: float = 0.0,
               gap: float = 0.0, air: bool = False, water_depth: float = 1.0,
               tank_half_width: float = 1.6, air_height: float = 0.0, dx: float = 0.01,
               t_end: float = 0.0, motion: str = "free") -> Scene:
    """A free wedge released above still water (heel_deg > 0: clockwise heel, as the paper).

    Released `drop_height` above the water (or with `entry_velocity` at contact, which sets
    drop_height = v^2 / 2g).  With `gap` > 0 the wedge starts only `gap` above the water with
    the free-fall speed of the remaining height, and the clock is set so that t = 0 is still
    the release (docs/theory.md section 13).  t_end (0: auto) is contact + 40 ms.
    air_height (0: auto) is 0.9 m, or, where the wedge starts higher than that leaves room
    for, its highest point at the start (heeled) plus 0.1 m and 4 dx (the released wedge's
    0.61 m)."""
    dx = _spacing(dx, 0.01)
    g = 9.81
    if entry_velocity:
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


@checked
def oger2005(dx: float = 0.0, resolution: str = "coarse", zones: bool = True,
             air: bool = True, gap: float = 0.04, heel_deg: float = 5.0,
             t_end: float = 0.40) -> Scene:
    """The paper's case: wedge dropped 0.61 m with a 5 deg heel, through air, onto water.

    Values from taichi_sph/data/oger2005_wedge.json (the section's breadth, deadrise,
    mass, inertia and centre of gravity are that file's defaults, not the paper's).  air=false
    gives the monophasic comparison.  dx is the finest spacing (0: that of `resolution`:
    coarse 0.0125, medium 0.00625, fine 0.003125, paper 0.0025 m).  zones (default): the
    paper's variable smoothing length -- dx around the wedge's path and the impact area,
    2 dx across the tank at the free surface, 4 dx towards the walls, the bottom and the top
    (zones.wedge_impact_zones), with the Wendland C2 kernel at h = 1.5 dx_i and delta-SPH
    less its hydrostatic part; the tank is then snapped to whole far-field spacings (water
    depth to 2 dx).  zones=false: one uniform spacing dx, cubic spline, h = 1.33 dx.
    cfl 0.40 with air too (the other air-water scenes keep 0.15): under the acoustic
    interface state it runs from release to 0.40 s at every preset with the peak unchanged
    within the spread between runs, in about a third of the steps of 0.15 (the runs:
    docs/design.md, "cfl in air-water scenes");
    predictor_corrector needs cfl <= 0.25 (set it with the integrator).
    gap 0 is the whole 0.61 m drop: a start too high for the file's air layer (0.9 m; gap
    0 or near it, or a heel of 60 deg and more) gets a taller one (info['auto'])."""
    if resolution not in OGER2005_RESOLUTIONS:
        raise SceneError("resolution", resolution, f"one of {sorted(OGER2005_RESOLUTIONS)}")
    d = _spacing(dx, OGER2005_RESOLUTIONS[resolution])
    ref = data.load("oger2005_wedge")
    paper, chosen = ref["from_paper"], ref["defaults_not_in_paper"]
    depth, half_width = chosen["water_depth_m"], chosen["tank_half_width_m"]
    air_height = chosen["air_height_above_water_m"]
    if zones:
        depth = _snap(depth, 2.0 * d)
        half_width = _snap(half_width, 2.0 * d)  # width: whole far-field spacings 4 dx
        air_height = _snap(depth + air_height, 4.0 * d) - depth
    breadth, deadrise, cog = (chosen["breadth_m"], chosen["deadrise_deg"],
                              chosen["centre_of_gravity_above_keel_m"])

    def make(air_height):
        scene = wedge_drop(breadth=breadth, deadrise_deg=deadrise,
                           side_height=chosen["side_height_m"], mass=chosen["mass_kg_per_m"],
                           inertia=chosen["inertia_kg_m2_per_m"], cog_height=cog,
                           heel_deg=heel_deg, drop_height=paper["drop_height_m"], gap=gap,
                           air=air, water_depth=depth, tank_half_width=half_width,
                           air_height=air_height, dx=d, t_end=t_end)
        if zones:
            from .zones import wedge_impact_zones
            wedge_impact_zones(scene, d)
            scene.kernel, scene.h_factor = "wendland_c2", 1.5
            scene.delta_hydrostatic = True
        return scene

    scene = make(air_height)
    try:
        scene.validate()
    except SceneError as e:  # any other refusal is left to the caller's own validate (which
        if str(e.parameter).startswith(("bodies[", "zones[")):  # names it in its terms)
            # a start too high for the data's air layer (the whole drop, gap = 0 or near
            # the drop height, or a large heel): the wedge would overlap the lid, or the
            # impact zone reach it.  Only then a taller layer: the wedge's top at the start
            # plus the impact zone's margin and six far-field spacings (what this preset's
            # dx allows; every scene the data's layer holds is built as before)
            far = 4.0 * d if zones else d
            top = float(scene.bodies[0].world_vertices()[:, 1].max()) - depth
            taller = _snap(depth + top + 0.06 + 6.0 * far, far) - depth
            if taller <= air_height:
                raise
            scene = make(taller)
            scene.info["auto"] = dict(scene.info.get("auto", {}), air_height=taller)
    scene.name = "oger2005"
    scene.t_end = t_end  # as given: 0 is no "auto" here (wedge_drop's), Scene.validate refuses it
    scene.cfl = 0.40
    from .body import wedge_bottom_sensors
    # hull pressure: keel, both bottoms every 0.1 m, both chines (keel first)
    scene.bodies[0].sensors = wedge_bottom_sensors(breadth, deadrise, cog, spacing=0.1)
    scene.info["paper_peak_time"] = paper["time_of_max_load_s"]
    scene.info["resolution"] = resolution if not dx else f"dx = {dx}"
    scene.info["auto"] = dict(scene.info.get("auto", {}), dx=d)  # dx: the finest spacing
    return scene


@checked
def zhao1996(dx: float = 0.01, air: bool = False, gap: float = 0.0, t_end: float = 0.0,
             motion: str = "vertical") -> Scene:
    """Zhao, Faltinsen & Aarsnes (1996) drop: 30 deg wedge, 241 kg/m, 6.15 m/s at contact.

    Breadth 0.5 m, total height 0.29 m (taichi_sph/data/wedge_drops.json; the inertia and
    the centre of gravity, which a guided drop does not use, are this project's); guided
    vertical drop by default (motion="free" frees
    all three degrees of freedom).  Starts 2 dx above the water unless `gap` is given."""
    dx = _spacing(dx, 0.01)
    z = data.load("wedge_drops")["zhao_faltinsen_aarsnes_1996"]
    breadth, deadrise = z["breadth_m"], z["deadrise_deg"]
    hc = 0.5 * breadth * math.tan(math.radians(deadrise))  # keel to chine
    scene = wedge_drop(breadth=breadth, deadrise_deg=deadrise, side_height=z["height_m"] - hc,
                       mass=z["mass_kg_per_m"], inertia=5.0, cog_height=0.15,
                       heel_deg=z["heel_deg"], entry_velocity=z["velocity_at_contact_m_s"],
                       gap=gap or 2.0 * dx, air=air, water_depth=1.0, tank_half_width=1.2,
                       air_height=0.45, dx=dx, motion=motion)
    scene.t_end = t_end or scene.info["contact_time"] + 0.03
    scene.name = "zhao1996"
    return scene


# ----------------------------------------------------------------------------- air-water
def _air_water_phases(air_density, water_sound_speed, air_sound_speed):
    """water() and air() (docs/theory.md section 3) with the given sound speeds and air rho0."""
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


@checked
def air_water_tank(dx: float = 0.025, width: float = 1.0, water_depth: float = 0.5,
                   tank_height: float = 1.0, air_density: float = 1.29,
                   water_sound_speed: float = 80.0, air_sound_speed: float = 150.0,
                   background_pressure: float = 0.0, t_end: float = 1.0) -> Scene:
    """Still water under air in a closed tank: hydrostatic in both phases, must stay at rest.

    Water fills [0, width] x [0, water_depth], air the rest up to tank_height; both start
    from the hydrostatic pressure summed down from the tank top (continuous at the
    interface), each particle's density from its own phase's EOS.  Lengths are rounded to
    whole multiples of dx.  background_pressure: the shared P_b (default 0, gauge pressures,
    as the paper's eq. 3; why not the air's kappa: docs/design.md, "Background pressure
    0").  delta-SPH 0.1 (same phase
    only, less its hydrostatic part) damps the checkerboard pressure mode that the start
    excites in the water without drifting; viscosity 0.1 (0.05 lets an air vortex at the
    contact lines reach 0.83 m/s at 1000:1); cfl 0.15 (0.25 blows up at 1000:1 within 100
    steps: a light particle against the stiff heavy phase).
    air_density changes the light phase's rho0 (density-ratio studies)."""
    dx = _spacing(dx, 0.025)
    for name, val in (("dx", dx), ("width", width), ("water_depth", water_depth),
                      ("tank_height", tank_height)):
        _positive(name, val)
    if water_depth > tank_height - dx:
        raise SceneError("water_depth", water_depth,
                         f"below the tank top tank_height = {tank_height} m by at least "
                         f"dx = {dx} m (the air layer)")
    width, water_depth, tank_height = (_snap(v, dx) for v in (width, water_depth, tank_height))
    w, a = _air_water_phases(air_density, water_sound_speed, air_sound_speed)
    pb = float(background_pressure)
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


@checked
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
    dx = _spacing(dx, 0.02)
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
    pb = float(background_pressure)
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

UNITS = {**{k: s.unit for k, s in SPECS.items()}, **{k: s.unit for k, s in PARAMS.items()},
         **{f"<phase>.{k}": s.unit for k, s in PHASE_SPECS.items()}}


def scene_parameters(name):
    """[(parameter, default, unit, where)] for a scene: builder parameters ("scene"), the
    settable Scene fields ("solver", model.COMMON) and its phases' rho0, c0, gamma
    ("phase").  A builder's 0 that means auto shows as 'auto (value)'."""
    return [(r["key"], r["default"], r["unit"], r["where"]) for r in parameter_table(name)]


def scene_builder(name):
    """The builder of scene `name` (SCENES); SceneError naming the scenes there are."""
    if name not in SCENES:
        raise SceneError("scene", name, f"one of {sorted(SCENES)}")
    return SCENES[name]


def parameter_table(name):
    """Rows {key, default, unit, allowed, help, where} of every key `--set` accepts for
    scene `name`: read from the builder's signature, PARAMS and model.SPECS (the one place
    the CLI, `taichi-sph scenes` and docs/scenes.md read)."""
    builder = scene_builder(name)
    sig = inspect.signature(builder)
    base = builder()
    auto = base.info.get("auto", {})  # a builder's own value of an auto parameter
    rows = []
    for p, par in sig.parameters.items():
        d = par.default
        is_auto = (d == 0 and not isinstance(d, bool)
                   and (p in auto or getattr(base, p, 0) != 0))  # 0 stands for another value
        if is_auto:
            v = auto.get(p, getattr(base, p, None))
            d = f"auto ({v:.6g})" if isinstance(v, float) else f"auto ({v!r})"
        sp = SPECS[p] if p in SPECS else PARAMS[p]
        unit, text = (PARAMS[p].unit, PARAMS[p].help) if p in PARAMS else (sp.unit, sp.help)
        allowed = sp.allowed(p)
        if p == "dx" or (p in SPECS and is_auto):
            allowed = SPECS[p].allowed(p) + ", or 0 for the scene's default"
        rows.append(dict(key=p, default=d, unit=unit, allowed=allowed, help=text,
                         where="scene", type_default=par.default))
    own = set(sig.parameters)
    for f in COMMON:
        if f not in own:
            sp = SPECS[f]
            rows.append(dict(key=f, default=getattr(base, f), unit=sp.unit,
                             allowed=sp.allowed(f), help=sp.help, where="solver",
                             type_default=DEFAULTS[f]))
    for ph in base.phases:
        for attr, sp in PHASE_SPECS.items():
            rows.append(dict(key=f"{ph.name}.{attr}", default=getattr(ph, attr), unit=sp.unit,
                             allowed=sp.allowed(attr), help=f"{ph.name}: {sp.help}",
                             where="phase", type_default=float(getattr(ph, attr))))
    return rows


def build(name, **settings):
    """Build scene `name` with settings given as {key: value} (builder params, settable
    Scene fields model.COMMON, or 'phase.attr'); values already of the right type."""
    builder = scene_builder(name)
    own = set(inspect.signature(builder).parameters)
    for k, v in settings.items():  # unknown keys first: before the builder runs
        if k not in own and k not in COMMON and "." not in k:
            raise SceneError(k, v, f"a parameter of scene {name}: "
                             f"{sorted(own | set(COMMON))} or <phase>.rho0|c0|gamma")
    scene = builder(**{k: v for k, v in settings.items() if k in own})
    for k, v in settings.items():
        if k in own:
            continue
        if "." in k:
            pname, attr = k.split(".", 1)
            if pname not in [p.name for p in scene.phases]:
                raise SceneError(k, v, f"<phase>.{attr} with <phase> one of scene {name}'s "
                                 f"phases {[p.name for p in scene.phases]}")
            ph = scene.phase(pname)
            if attr not in PHASE_SPECS:
                raise SceneError(k, v, f"phase attributes are {', '.join(PHASE_SPECS)}")
            PHASE_SPECS[attr].check(k, v)
            setattr(ph, attr, v)
        else:
            if k == "dx":
                v = _spacing(v, scene.dx)
            setattr(scene, k, v)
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


def scenes_markdown():
    """docs/scenes.md, written from the field specs (model.SPECS), PARAMS and each builder's
    signature and docstring: `taichi-sph scenes --markdown > docs/scenes.md` regenerates it
    (tests/test_cli.py checks that the file is current)."""
    from .model import specs_markdown
    out = ["# Scenes and their parameters", "",
           "Generated by `taichi-sph scenes --markdown > docs/scenes.md` from the field specs "
           "in `taichi_sph/scenes/model.py` (Scene fields) and `PARAMS` in "
           "`taichi_sph/scenes/parameters.py` (builder parameters): the same table that "
           "`taichi-sph run --set KEY=VALUE` accepts and `taichi-sph scenes SCENE` prints. "
           "Do not edit by hand.", "",
           "## Keys every scene takes (`--set KEY=VALUE`)", "", specs_markdown().rstrip(), "",
           "In every scene `dx=0` means the scene's own default spacing (shown as "
           "`auto (value)` below).", ""]
    for name, builder in SCENES.items():
        doc = inspect.cleandoc(builder.__doc__ or "")
        out += [f"## `{name}`", "", doc, "", "| key | default | unit | allowed | meaning |",
                "|---|---|---|---|---|"]
        for r in parameter_table(name):
            if r["where"] != "scene":
                continue
            out.append(f"| `{r['key']}` | `{r['default']}` | {r['unit']} | {r['allowed']} "
                       f"| {r['help']} |")
        phases = ", ".join(sorted({r["key"].split(".")[0] for r in parameter_table(name)
                                   if r["where"] == "phase"}))
        out += ["", f"Also every key of the first table, and `<phase>.rho0|c0|gamma` for its "
                f"phases ({phases}).", ""]
    return "\n".join(out)
