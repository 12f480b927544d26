"""Custom cases from Python (issue 16 item 4): fluid regions of any shape (Circle, Polygon,
Inside) with an initial velocity (constant or a function of position) and pressure, any
gravity vector including zero, a tank without walls.  scenes/regions.py, seeding.py."""
import dataclasses
import math

import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph.io.hdf5 import scene_config, scene_from_config
from taichi_sph.scenes.seeding import build_particles, estimate_particles


def _space(regions, blocks=(), dx=0.01, gravity=(0.0, 0.0), walls=False, phases=None, **kw):
    """A 1 m x 0.6 m domain, no walls by default, water at c0 = 40 m/s."""
    return ts.Scene(name="custom", tank=ts.Tank(1.0, 0.6, walls=walls), blocks=list(blocks),
                    phases=phases or [ts.water(40.0)], dx=dx, gravity=gravity,
                    hydrostatic_init=False, t_end=0.02, output_interval=0.0,
                    regions=list(regions), **kw)


def _fluid(arrays):
    return arrays["phase"] >= 0


def test_circle_mass_and_shape():
    """A circle R = 10 dx seeded on the lattice: mass within 2 % of rho0 pi R^2 (lattice
    counting error; measured 0.59 %), every particle inside R, none missing inside R - dx."""
    R, dx, c = 0.1, 0.01, (0.3, 0.3)
    arrays, info = build_particles(_space([ts.FluidRegion("water", ts.Circle(c, R))], dx=dx))
    f = _fluid(arrays)
    assert info["n_wall"] == 0  # walls=False
    mass = arrays["mass"][f].sum()
    assert mass == pytest.approx(1000.0 * math.pi * R**2, rel=0.02)
    r = np.hypot(arrays["x"][f, 0] - c[0], arrays["x"][f, 1] - c[1])
    assert r.max() < R
    k = np.arange(-12, 12)
    X, Y = np.meshgrid(c[0] + (k + 0.5) * dx, c[1] + (k + 0.5) * dx)
    inner = np.hypot(X - c[0], Y - c[1]) < R - dx
    assert f.sum() >= inner.sum() + 1
    # nearest neighbour at dx: a lattice, no two particles on top of each other
    d = np.hypot(*(arrays["x"][f][:, None, :] - arrays["x"][f][None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    assert d.min() == pytest.approx(dx, rel=1e-9)


@pytest.mark.parametrize("shape,area", [
    (ts.Polygon([(0.2, 0.1), (0.8, 0.1), (0.5, 0.5)]), 0.5 * 0.6 * 0.4),    # triangle
    (ts.Polygon([(0.1, 0.1), (0.5, 0.1), (0.5, 0.2), (0.2, 0.2), (0.2, 0.5), (0.1, 0.5)]),
     0.4 * 0.1 + 0.1 * 0.3),                                               # L shape
    (ts.Inside(lambda x, y: ((x - 0.5) / 0.2) ** 2 + ((y - 0.3) / 0.1) ** 2 < 1.0,
               lo=(0.3, 0.2), hi=(0.7, 0.4)), math.pi * 0.2 * 0.1),         # ellipse
])
def test_polygon_and_callable_areas(shape, area):
    """Seeded mass = rho0 x the shape's area within 3 % at dx = 0.01 (the lattice's
    counting error along the outline)."""
    arrays, _ = build_particles(_space([ts.FluidRegion("water", shape)]))
    assert arrays["mass"][_fluid(arrays)].sum() == pytest.approx(1000.0 * area, rel=0.03)
    pts = arrays["x"][_fluid(arrays)]
    assert np.all(shape.contains(pts[:, 0], pts[:, 1]))


def test_velocity_and_pressure_functions():
    """velocity f(x, y) and pressure f(x, y) reach every particle; the density is the
    inverse of eq. 3 at that pressure."""
    w = ts.water(40.0)

    def swirl(x, y):
        return -(y - 0.3), x - 0.5

    def pressure(x, y):
        return 500.0 * (0.4 - y)
    reg = ts.FluidRegion("water", ts.Circle((0.5, 0.3), 0.1), velocity=swirl,
                         pressure=pressure)
    arrays, _ = build_particles(_space([reg], phases=[w]))
    f = _fluid(arrays)
    x, y = arrays["x"][f, 0], arrays["x"][f, 1]
    np.testing.assert_allclose(arrays["v"][f], np.stack(swirl(x, y), 1), rtol=1e-12)
    np.testing.assert_allclose(arrays["rho"][f], w.density(pressure(x, y)), rtol=1e-12)
    assert arrays["rho"][f].max() > 1000.0 * (1 + 1e-5)  # the pressure was applied
    np.testing.assert_allclose(w.pressure(arrays["rho"][f]), pressure(x, y), rtol=1e-9)
    # a constant velocity and pressure
    reg = ts.FluidRegion("water", ts.Circle((0.5, 0.3), 0.1), velocity=(1.0, -2.0),
                         pressure=300.0)
    arrays, _ = build_particles(_space([reg], phases=[w]))
    f = _fluid(arrays)
    assert np.all(arrays["v"][f] == [1.0, -2.0])
    np.testing.assert_allclose(w.pressure(arrays["rho"][f]), 300.0, rtol=1e-9)


def test_region_replaces_the_block_it_overlaps():
    """An air bubble in a water block: the water inside the circle is gone, the bubble is on
    the same lattice (no pair closer than dx), the water is still hydrostatic (its own
    weight) and the air gets the water's hydrostatic pressure at its depth."""
    dx = 0.02
    scene = ts.Scene(name="bubble", tank=ts.Tank(0.6, 0.6), phases=[ts.water(40.0), ts.air()],
                     blocks=[ts.Block("water", (0.0, 0.0), (0.6, 0.4))], dx=dx,
                     regions=[ts.FluidRegion("air", ts.Circle((0.3, 0.2), 0.1))])
    arrays, info = build_particles(scene)
    f = _fluid(arrays)
    n_block = round(0.6 / dx) * round(0.4 / dx)
    assert info["per_phase"]["water"] + info["per_phase"]["air"] == n_block
    assert info["per_phase"]["air"] > 0.9 * math.pi * 0.1**2 / dx**2
    x = arrays["x"][f]
    d = np.hypot(*(x[:, None, :] - x[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    assert d.min() == pytest.approx(dx, rel=1e-9)
    air = arrays["phase"] == 1
    p_air = ts.air().pressure(arrays["rho"][air])
    depth = 0.4 - arrays["x"][air, 1]
    np.testing.assert_allclose(p_air, 1000.0 * 9.81 * depth, rtol=1e-6)


def test_thrown_drop_moves_at_its_velocity_under_zero_gravity():
    """A drop thrown at 3 m/s with no gravity and no walls: its centre of mass moves at
    exactly that velocity (momentum conserved to 1e-4; measured 2e-5 over 0.05 s)."""
    R, v = 0.08, (3.0, -1.0)
    scene = _space([ts.FluidRegion("water", ts.Circle((0.3, 0.35), R), velocity=v)])
    scene.t_end = 0.03
    sim = ts.Simulation(scene)
    p0 = sim.particles()
    f = p0["kind"] == 0
    m = p0["mass"][f]
    x0 = (p0["position"][f] * m[:, None]).sum(0) / m.sum()
    sim.run(progress=False)
    p = sim.particles()
    x1 = (p["position"][f] * m[:, None]).sum(0) / m.sum()
    np.testing.assert_allclose((x1 - x0) / (sim.time - sim.t0), v, rtol=1e-3, atol=1e-3)
    momentum = (p["velocity"][f] * m[:, None]).sum(0)
    np.testing.assert_allclose(momentum, np.array(v) * m.sum(), rtol=1e-4, atol=1e-4 * m.sum())
    assert p["mass"][f].sum() == pytest.approx(m.sum())


def test_sideways_gravity_accelerates_a_free_drop():
    """gravity = (4, 0), hydrostatic_init off, no walls: the centre of mass of a drop at
    rest moves g t^2 / 2 along x and not at all along y."""
    scene = _space([ts.FluidRegion("water", ts.Circle((0.3, 0.3), 0.06))], gravity=(4.0, 0.0))
    scene.t_end = 0.05
    sim = ts.Simulation(scene)
    p0 = sim.particles()
    f = p0["kind"] == 0
    x0 = p0["position"][f].mean(0)
    sim.run(progress=False)
    x1 = sim.particles()["position"][f].mean(0)
    t = sim.time - sim.t0
    assert x1[0] - x0[0] == pytest.approx(0.5 * 4.0 * t * t, rel=2e-3)
    assert abs(x1[1] - x0[1]) < 1e-6


DROP_EXAMPLE = "docs/user-guide.md"


def _guide_example(marker):
    """The Python block that follows `<!-- example: MARKER -->` in the user guide."""
    import os
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    with open(os.path.join(here, DROP_EXAMPLE), encoding="utf-8") as f:
        text = f.read()
    return text.split(f"<!-- example: {marker} -->")[1].split("```python")[1].split("```")[0]


def test_user_guide_example_drop_onto_a_pool(tmp_path, monkeypatch):
    """The user guide's complete example (a circular drop thrown at 3 m/s onto a pool), run
    as written there but to 0.12 s: the drop reaches the pool, whose water then moves."""
    import os
    code = _guide_example("drop onto a pool")
    monkeypatch.chdir(tmp_path)
    code = code.replace("t_end=0.3", "t_end=0.12")
    assert "t_end=0.12" in code
    env = {}
    exec(compile(code, DROP_EXAMPLE, "exec"), env)
    sim = env["sim"]
    assert sim.time >= 0.12 - 1e-9
    p = sim.particles()
    fluid = p["kind"] == 0
    pool = fluid & (sim.arrays["x"][:, 1] < env["depth"])  # where it started
    drop = fluid & ~pool
    assert drop.sum() == 112
    v0 = np.hypot(*sim.arrays["v"][drop].T)
    np.testing.assert_allclose(v0, 3.0, rtol=1e-12)  # thrown at 3 m/s
    # by 0.12 s the drop (keel at 0.49 m, falling ~2.3 m/s) has entered the pool: its
    # lowest particle is below the surface and the pool water under it moves
    assert p["position"][drop, 1].min() < env["depth"]
    assert np.hypot(*p["velocity"][pool].T).max() > 0.5
    assert os.path.exists(tmp_path / "runs" / "drop" / "run.h5")


def test_regions_in_the_run_file_come_back_for_a_restart():
    """scene_config -> scene_from_config: circle, polygon and velocity come back; a function
    comes back as its text (the region is marked restored: it describes the run but is not
    seeded again)."""
    scene = _space([ts.FluidRegion("water", ts.Circle((0.3, 0.3), 0.1), velocity=(3.0, 0.0)),
                    ts.FluidRegion("water", ts.Polygon([(0.6, 0.1), (0.9, 0.1), (0.75, 0.3)]),
                                   velocity=lambda x, y: (0 * x, 0 * y), pressure=10.0)])
    back = scene_from_config(scene_config(scene))
    back.validate()
    assert isinstance(back.regions[0].shape, ts.Circle)
    assert back.regions[0].shape.center == (0.3, 0.3) and back.regions[0].velocity == (3.0, 0.0)
    assert isinstance(back.regions[1].shape, ts.Polygon)
    assert back.regions[1].pressure == 10.0 and isinstance(back.regions[1].velocity, str)
    assert back.regions[1].restored and not back.tank.walls
    with pytest.raises(ts.SceneError) as e:
        build_particles(back)
    assert e.value.parameter == "regions[0]"


def test_estimate_counts_regions():
    scene = _space([ts.FluidRegion("water", ts.Circle((0.3, 0.3), 0.1))])
    n = len(build_particles(scene)[0]["x"])
    assert estimate_particles(scene) == pytest.approx(n, rel=0.02)
    walled = dataclasses.replace(scene, tank=ts.Tank(1.0, 0.6, walls=True))
    n = len(build_particles(walled)[0]["x"])
    assert estimate_particles(walled) == pytest.approx(n, rel=0.05)


BAD = [
    (lambda: ts.FluidRegion("oil", ts.Circle((0.3, 0.3), 0.1)), "regions[0].phase"),
    (lambda: ts.FluidRegion("water", ts.Circle((0.3, 0.3), -0.1)), "regions[0].shape.radius"),
    (lambda: ts.FluidRegion("water", ts.Circle((0.3, 0.3), 0.4)), "regions[0].shape"),
    (lambda: ts.FluidRegion("water", ts.Polygon([(0.1, 0.1), (0.2, 0.2)])),
     "regions[0].shape.points"),
    (lambda: ts.FluidRegion("water", ts.Polygon([(0.1, 0.1), (0.3, 0.3), (0.3, 0.1),
                                                 (0.1, 0.3)])), "regions[0].shape.points"),
    (lambda: ts.FluidRegion("water", ts.Inside(lambda x, y: x > 0, (0.5, 0.1), (0.2, 0.3))),
     "regions[0].shape.lo/hi"),
    (lambda: ts.FluidRegion("water", ts.Circle((0.3, 0.3), 0.1), velocity=3.0),
     "regions[0].velocity"),
    (lambda: ts.FluidRegion("water", ts.Circle((0.3, 0.3), 0.1), pressure="high"),
     "regions[0].pressure"),
    (lambda: ts.FluidRegion("water", (0.3, 0.3, 0.1)), "regions[0].shape"),
]


@pytest.mark.parametrize("make,parameter", BAD, ids=[p for _, p in BAD])
def test_bad_region_is_refused_before_any_kernel(no_kernels, make, parameter):
    with pytest.raises(ts.SceneError) as e:
        ts.Simulation(_space([make()]))
    assert e.value.parameter == parameter, str(e.value)


@pytest.mark.parametrize("velocity,pressure,shape,parameter", [
    (lambda x, y: (x, y, x), None, None, "regions[0].velocity"),        # three components
    (lambda x, y: (x / 0.0, y), None, None, "regions[0].velocity"),     # not finite
    (None, lambda x, y: 1 / 0, None, "regions[0].pressure"),            # raises
    (None, None, ts.Circle((0.3, 0.3), 0.001), "regions[0].shape"),     # no lattice point
])
def test_bad_region_function_is_refused_at_seeding(no_kernels, velocity, pressure, shape,
                                                   parameter):
    reg = ts.FluidRegion("water", shape or ts.Circle((0.3, 0.3), 0.1),
                         velocity=velocity or (0.0, 0.0), pressure=pressure)
    with np.errstate(divide="ignore", invalid="ignore"):
        with pytest.raises(ts.SceneError) as e:
            ts.Simulation(_space([reg]))
    assert e.value.parameter == parameter, str(e.value)


def test_region_with_zones_is_refused(no_kernels):
    scene = ts.build("oger2005", resolution="coarse")
    scene.regions = [ts.FluidRegion("water", ts.Circle((1.0, 1.5), 0.05))]
    with pytest.raises(ts.SceneError) as e:
        ts.Simulation(scene)
    assert e.value.parameter == "regions"


def test_user_guide_floating_box_example_runs_as_written(tmp_path, monkeypatch):
    """docs/user-guide.md's body-and-zone example, as written there, for 0.02 s (not 2 s):
    the zone's particles are seeded at dx/2 (their mass a quarter of the far field's), the
    box's own particles too, and the box starts where the example puts it."""
    code = _guide_example("a floating box").replace("t_end=2.0", "t_end=0.02")
    assert "t_end=0.02" in code
    monkeypatch.chdir(tmp_path)
    env = {}
    exec(compile(code, DROP_EXAMPLE, "exec"), env)
    sim, dx = env["sim"], env["dx"]
    assert sim.time >= 0.02 - 1e-9 and sim.solver.n == 1756
    p = sim.particles()
    x, m, kind = p["position"], p["mass"], p["kind"]
    fluid = kind == 0
    inside = fluid & (x[:, 0] > 0.6) & (x[:, 0] < 1.4) & (x[:, 1] > 0.36) & (x[:, 1] < 1.0)
    far = fluid & (x[:, 0] < 0.5)
    assert inside.sum() > 0 and far.sum() > 0
    np.testing.assert_allclose(m[inside], 1000.0 * (dx / 2) ** 2, rtol=0.02)
    np.testing.assert_allclose(m[far], 1000.0 * dx ** 2, rtol=0.02)
    assert abs(sim.bodies()["box"]["position"][0, 1] - 0.72) < 1e-3
