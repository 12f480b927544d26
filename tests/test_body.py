"""Free rigid bodies (issue 4): free fall, flotation, wedge entry against theory, the Zhao
drop, the heeled oger2005 wedge, and bad input.  Tolerances from docs/theory.md section 14."""

import math

import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph.scenes import library as scenes
from taichi_sph.analysis import impact, metrics, theory
from taichi_sph.scenes.body import RigidBody


def box(w, h):
    pts = [(-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2)]
    return pts + [pts[0]]


def pool_scene(bodies, depth=0.2, width=1.0, height=1.2, dx=0.02, t_end=0.3):
    return ts.Scene(name="pool", tank=ts.Tank(width, height),
                    blocks=[ts.Block("water", (0.0, 0.0), (width, depth))],
                    phases=[ts.water()], dx=dx, t_end=t_end, bodies=bodies)


def fluid_inside(sim, scene):
    """Fluid particles inside any body's outline now, from the public API (sim.particles(),
    the last row of sim.bodies(), the outline as a ts.Polygon).  The solver's contact
    (f_keep_out_of_bodies) leaves every fluid particle at least dx_min / 4 outside after each
    step, and faults only deeper than dx_min / 2 inside (dx_min: the finest spacing, not
    scene.dx, which is the far field's in a zoned scene): any particle inside at all is a
    contact that failed."""
    p = sim.particles()
    x = p["position"][p["kind"] == 0].astype(np.float64)
    series = sim.bodies()
    count = 0
    for body in scene.bodies:
        h = series[body.name]
        wv = body.world_vertices(h["position"][-1], h["angle"][-1])
        count += int(ts.Polygon(wv).contains(x[:, 0], x[:, 1]).sum())
    return count


class InsideCounter:
    """on_step: the largest fluid_inside count seen every `every` steps."""

    def __init__(self, scene, every=50):
        self.scene, self.every, self.worst = scene, every, 0

    def __call__(self, sim):
        if sim.steps % self.every == 0:
            self.worst = max(self.worst, fluid_inside(sim, self.scene))


def run_keeping_fluid_out(scene, t_end=None, every=50):
    """ts.Simulation(scene) advanced to t_end (default scene.t_end), asserting that no fluid
    particle is inside a body, every `every` steps (InsideCounter) and at the end."""
    sim = ts.Simulation(scene)
    inside = InsideCounter(scene, every)
    sim.advance_to(scene.t_end if t_end is None else t_end, on_step=inside)
    assert inside.worst == 0 and fluid_inside(sim, scene) == 0
    return sim


def test_free_fall_in_empty_tank():
    """A body above the water, touching nothing, falls as y0 - g t^2 / 2 (within 1 %)."""
    body = RigidBody("box", box(0.2, 0.1), mass=20.0, inertia=0.1, position=(0.5, 1.0))
    scene = pool_scene([body], t_end=0.3)
    sim = ts.Simulation(scene)
    sim.advance_to(0.3)
    h = sim.bodies()["box"]
    t = h["time"]
    drop = 1.0 - h["position"][:, 1]
    exact = 0.5 * 9.81 * t**2
    assert drop[-1] == pytest.approx(exact[-1], rel=0.01)
    assert h["velocity"][-1, 1] == pytest.approx(-9.81 * t[-1], rel=0.01)
    assert np.allclose(h["acceleration"][:, 1], -9.81, rtol=0.01)
    assert np.all(np.abs(h["force"]) < 1e-6)


@pytest.mark.slow
def test_floating_box_settles_at_archimedes_draft():
    """A box of density 500 in still water floats at half its height (within 5 %).  The
    draft is 8 dx; released at 80 % of it, the box heaves and settles; the mean draft over
    the last 1.5 s is compared (a 4 dx draft gave 0.094 instead of 0.1: resolution)."""
    w, hgt, rho_b, depth, W = 0.5, 0.4, 500.0, 0.6, 2.0
    draft = rho_b / 1000.0 * hgt
    body = RigidBody("box", box(w, hgt), mass=rho_b * w * hgt, inertia=1.0,
                     position=(W / 2, depth + hgt / 2 - 0.8 * draft), motion="vertical")
    scene = ts.Scene(name="float", tank=ts.Tank(W, 1.2),
                     blocks=[ts.Block("water", (0.0, 0.0), (W, depth))],
                     phases=[ts.water(20.0)], dx=0.025, t_end=3.0, bodies=[body],
                     viscosity=0.1, delta=0.1)
    sim = ts.Simulation(scene)
    drafts = []

    def record(s):
        if s.time < 1.5 or s.steps % 100:
            return
        p = s.particles()
        x = p["position"][p["kind"] == 0]
        far = np.abs(x[:, 0] - W / 2) > w / 2 + 0.3  # free surface away from the box
        level = np.percentile(x[far, 1], 99.5) + 0.5 * scene.dx
        y_box = s.bodies(start=s.steps - 1)["box"]["position"][-1, 1]
        drafts.append(level - (y_box - hgt / 2))

    sim.advance_to(3.0, on_step=record)
    print(f"floating box: draft {np.mean(drafts):.4f} m (Archimedes {draft:.4f} m)")
    assert np.mean(drafts) == pytest.approx(draft, rel=0.05)


@pytest.mark.slow
def test_constant_velocity_wedge_between_von_karman_and_wagner():
    """30 deg wedge at 5 m/s: vertical force within [von Karman - 15 %, Wagner + 15 %] from a
    penetration of 3 dx until the knuckles wet (Wagner's wetting, the earliest)."""
    dx = 0.01
    V = 5.0
    t_knuckle = 0.25 / theory.wetted_half_width(1.0, V, 30.0, "wagner")
    scene = scenes.wedge_entry(dx=dx, velocity=V, t_end=t_knuckle + 0.001)
    sim = run_keeping_fluid_out(scene)
    h = sim.bodies()["wedge"]
    t, F = h["time"], h["force"][:, 1]
    # the theory is the slowly varying load: average out the acoustic noise over 1 ms
    w = max(1, int(round(1e-3 / np.median(np.diff(t)))))
    F = np.convolve(F, np.ones(w) / w, mode="same")
    win = (V * t >= 3 * dx) & (t <= t_knuckle - 0.5e-3)
    assert win.sum() > 50
    lo = 0.85 * theory.von_karman_force(t[win], V, 30.0)
    hi = 1.15 * theory.wagner_force(t[win], V, 30.0)
    assert np.all(F[win] >= lo), (F[win] / lo).min()
    assert np.all(F[win] <= hi), (F[win] / hi).max()


@pytest.mark.slow
def test_zhao1996_peak_deceleration():
    """Zhao et al. drop: peak deceleration (fluid force / M) between 0.85 x von Karman and
    1.15 x Wagner momentum theory (86.6 .. 136 m/s^2), at a time after contact between
    0.7 x Wagner's and 1.3 x von Karman's (11.2 .. 17.5 ms; docs/theory.md section 14)."""
    scene = scenes.zhao1996(dx=0.01)
    (a_vk, a_w), (t_w, t_vk) = metrics.drop_bands(scene.info, scene.info["deadrise_deg"])
    sim = run_keeping_fluid_out(scene)
    h = sim.bodies()["wedge"]
    t = h["time"] - scene.info["contact_time"]
    a = h["force"][:, 1] / scene.info["mass"]
    k = int(np.argmax(a))
    print(f"zhao1996 dx=0.01: peak {a[k]:.1f} m/s^2 at {t[k] * 1e3:.2f} ms after contact, "
          f"{sim.info['n_total']} particles, {sim.wall_seconds:.1f} s")
    assert 0.85 * a_vk <= a[k] <= 1.15 * a_w
    assert 0.7 * t_w <= t[k] <= 1.3 * t_vk


def _check_oger_peak(scene, h, label):
    """The load peak (1 ms mean of F_y / M) and its time after keel contact against momentum
    theory for the section simulated, per side at its deadrise under the heel
    (impact.section_theory, impact.peak_bounds: [0.85 von Karman, 1.15 Wagner] and
    [0.7 t_Wagner, 1.3 t_von_Karman]); the fluid rights the wedge (angular impulse, angular
    velocity and heel from contact on: impact.rights_the_wedge).  Keel contact is set here
    by the free-fall start (gap 0.04 m); test_oger2005_keel_contact_after_an_integrated_fall
    judges it after a fall the code integrates."""
    m = impact.impact_metrics(h, scene.bodies[0], scene.info)
    th = impact.section_theory(scene.info, 0.5 * scene.info["breadth"])
    (alo, ahi), (tlo, thi) = impact.peak_bounds(th)
    print(f"{label}: peak {m['peak']:.1f} m/s^2 in [{alo:.1f}, {ahi:.1f}], "
          f"{m['peak_after_contact'] * 1e3:.2f} ms after contact in [{tlo * 1e3:.2f}, "
          f"{thi * 1e3:.2f}]; righting impulse {m['righting_impulse']:.2f} N m s, heel "
          f"change {m['heel_change']:+.4f} rad")
    assert alo <= m["peak"] <= ahi
    assert tlo <= m["peak_after_contact"] <= thi
    assert m["rights"]
    return m


@pytest.mark.slow
def test_oger2005_monophasic_peak_and_self_righting():
    """The paper's heeled wedge, zoned coarse (finest dx 0.0125), without air, to 0.39 s:
    no fluid in the body, the peak load against theory for the section simulated and the
    wedge righted (_check_oger_peak)."""
    scene = scenes.oger2005(air=False, t_end=0.39)
    sim = run_keeping_fluid_out(scene)
    _check_oger_peak(scene, sim.bodies()["wedge"], "oger2005 coarse, water only")


# keel contact of an integrated fall: within KEEL_CONTACT_TOL of free fall (docs/validation-cases.md,
# oger2005).  Kick-drift-kick integrates a constant g exactly; the contact, interpolated
# between steps (dt = 0.094 ms), errs by (a dt^2 / 8) / v ~ 1e-8 s; the one real departure
# is the water's load on the body particles within the kernel support (2h = 0.0375 m)
# before the keel arrives (F/M 16.8 m/s^2 at contact): ~0.005 ms.  A constant error da in
# the body's acceleration over the 0.3 m fall moves contact by 1.5 ms per m/s^2 (10 % of g:
# 1.5 ms, 1 %: 0.15 ms), so 0.05 ms catches one of 0.034 m/s^2 (0.35 % of g).
KEEL_CONTACT_TOL = 5e-5  # s


@pytest.mark.slow
def test_oger2005_keel_contact_after_an_integrated_fall():
    """Keel contact when the code integrates the fall itself.  The scene starts the wedge
    `gap` above the water in the analytic free-fall state of the 0.61 m drop, so at the
    default gap (0.04 m) contact holds by construction; here gap = 0.3 m without air, so
    the solver integrates a 0.3 m fall (0.101 s, ~1,100 steps, the water's load included),
    and keel contact as validate measures it (impact.impact_metrics: the lowest point at the
    still water level) must be free fall's sqrt(2 drop / g) within KEEL_CONTACT_TOL."""
    from taichi_sph import data
    drop = data.load("oger2005_wedge")["from_paper"]["drop_height_m"]
    t_free = math.sqrt(2.0 * drop / 9.81)
    scene = scenes.oger2005(resolution="coarse", air=False, gap=0.3)
    assert t_free - scene.info["t0"] > 0.1  # the fall is integrated, not set
    sim = ts.Simulation(scene)
    sim.advance_to(t_free + 0.002)
    m = impact.impact_metrics(sim.bodies()["wedge"], scene.bodies[0], scene.info)
    print(f"keel contact {m['contact_time']:.6f} s, free fall {t_free:.6f} s: "
          f"{(m['contact_time'] - t_free) * 1e3:+.4f} ms ({sim.steps} steps)")
    assert abs(m["contact_time"] - t_free) < KEEL_CONTACT_TOL


# ------------------------------------------------------------------------------ bad input
def test_bad_body_input():
    with pytest.raises(ts.SceneError, match="mass"):
        pool_scene([RigidBody("b", box(0.2, 0.1), mass=0.0, inertia=1.0,
                              position=(0.5, 0.8))]).validate()
    with pytest.raises(ts.SceneError, match="inertia"):
        pool_scene([RigidBody("b", box(0.2, 0.1), mass=1.0, inertia=-1.0,
                              position=(0.5, 0.8))]).validate()
    with pytest.raises(ts.SceneError, match="overlaps a wall"):
        pool_scene([RigidBody("b", box(0.2, 0.1), mass=1.0, inertia=1.0,
                              position=(0.05, 0.8))]).validate()
    with pytest.raises(ts.SceneError, match="closed ring"):
        pool_scene([RigidBody("b", box(0.2, 0.1)[:-1], mass=1.0, inertia=1.0,
                              position=(0.5, 0.8))]).validate()
    bow = [(0, 0), (0.1, 0.1), (0.1, 0), (0, 0.1), (0, 0)]
    with pytest.raises(ts.SceneError, match="self-intersects"):
        pool_scene([RigidBody("b", bow, mass=1.0, inertia=1.0, position=(0.5, 0.8))]).validate()
    with pytest.raises(ts.SceneError, match="gap"):
        scenes.wedge_drop(drop_height=0.1, gap=0.2)


@pytest.mark.parametrize("key, value", [
    ("position", (math.nan, 0.8)),       # passed: every comparison with NaN is false
    ("position", ("0.5", "0.8")),
    ("position", (0.5, 0.8, 0.0)),
    ("velocity", (math.inf, 0.0)),       # passed, and the run started from it
    ("velocity", (0.0,)),
    ("angle", math.nan),
    ("angle", "x"),                      # TypeError in initial_state
    ("angular_velocity", math.inf),
    ("polygon", [(0, 0), (0.1, math.nan), (0.1, 0.1), (0, 0)]),
    ("polygon", [("a", 0), (0.1, 0), (0.1, 0.1), ("a", 0)]),  # ValueError from NumPy
    ("sensors", ["x"]),                  # ValueError from NumPy
    ("sensors", [(0.1, 0.05, 0.0)]),
])
def test_body_start_state_must_be_finite_numbers(key, value):
    """A body's position, velocity, angle, angular velocity, outline and sensors: finite
    numbers of the right shape, refused naming bodies[NAME].KEY (not a TypeError, not a
    run started from NaN)."""
    kw = dict(mass=1.0, inertia=1.0, position=(0.5, 0.8))
    kw[key] = value
    body = RigidBody("b", kw.pop("polygon", box(0.2, 0.1)), **kw)
    with pytest.raises(ts.SceneError) as e:
        pool_scene([body]).validate()
    assert e.value.parameter == f"bodies[b].{key}", str(e.value)
    pool_scene([RigidBody("b", box(0.2, 0.1), mass=1.0, inertia=1.0, position=(0.5, 0.8),
                          angle=0, velocity=np.array([0.0, -1.0]),
                          sensors=[(0.1, 0.0)])]).validate()  # ints, arrays: fine


def test_body_leaving_the_tank_stops_the_run():
    body = RigidBody("b", box(0.1, 0.1), mass=1.0, inertia=1.0, position=(0.5, 0.8),
                     velocity=(30.0, 0.0), motion="velocity")
    scene = pool_scene([body], t_end=0.1)
    sim = ts.Simulation(scene)
    with pytest.raises(ts.SimulationError, match="left the tank"):
        sim.advance_to(0.1)


def test_covered_fluid_removed_and_counted():
    body = RigidBody("b", box(0.2, 0.2), mass=1.0, inertia=1.0, position=(0.5, 0.2),
                     motion="fixed")
    scene = pool_scene([body], depth=0.3)
    sim = ts.Simulation(scene)
    # a 0.2 x 0.2 box, half-covered water (and a dx/2 clearance): about 0.2 * 0.2 / dx^2
    assert sim.info["removed_by_bodies"] == pytest.approx(0.2 * 0.2 / 0.02**2, rel=0.3)
    assert fluid_inside(sim, scene) == 0


def _oger_run(air, dx=0.02, t_end=0.364):
    scene = scenes.oger2005(dx=dx, air=air, gap=0.04, t_end=t_end)
    sim = ts.Simulation(scene)
    snaps = {}

    def grab(s):
        # the air pressure field 3 ms and 1 ms before keel contact
        for before in (3e-3, 1e-3):
            if before not in snaps and s.time >= scene.info["contact_time"] - before:
                h = s.bodies(start=s.steps - 1)["wedge"]
                snaps[before] = dict(s.particles(), body=(h["position"][-1], h["angle"][-1]))

    sim.advance_to(scene.t_end, on_step=grab)
    return scene, sim, snaps


def _keel_air_pressure(scene, snap):
    """Mean pressure of the air under the hull within 0.25 m of the keel, and the free-stream
    mean and standard deviation (air at the same height, > 0.8 m from the keel)."""
    body = scene.bodies[0]
    wv = body.world_vertices(*snap["body"])
    k = int(np.argmin(wv[:, 1]))
    chain = wv[[k - 1, k, (k + 1) % len(wv)]]           # chine, keel, chine
    chain = chain[np.argsort(chain[:, 0])]
    x, p, ph = snap["position"], snap["pressure"], snap["phase"]
    level = scene.info["water_level"]
    hull = np.interp(x[:, 0], chain[:, 0], chain[:, 1], left=-np.inf, right=-np.inf)
    air = ph == 1
    keel = wv[k]
    # 0.25 m: with the interface state the air leaves the last 0.1 m (a gap under dx = 0.02
    # 1 ms before contact) instead of staying stuck there
    under = air & (x[:, 1] > level) & (x[:, 1] < hull) & (np.abs(x[:, 0] - keel[0]) < 0.25)
    free = air & (x[:, 1] < keel[1] + 2 * scene.dx) & (x[:, 1] > level) \
        & (np.abs(x[:, 0] - keel[0]) > 0.8)
    assert under.sum() >= 3 and free.sum() >= 10, (under.sum(), free.sum())
    return p[under].mean(), p[free].mean(), p[free].std()


def _half_peak_time(sim):
    h = sim.bodies()["wedge"]
    a = h["force"][:, 1] / 990.0
    return h["time"][int(np.argmax(a >= 0.5 * a.max()))], h


@pytest.mark.slow
def test_oger2005_air_cushion_delays_and_softens_the_impact():
    """Paper Fig. 3: with air the load starts later (the half-peak time of the deceleration
    is later than without air), an overpressure builds in the air under the keel before
    contact, and the first angular acceleration still rights the wedge.  Coarse dx = 0.02
    (chine 3.5 dx above the keel) is enough to show it."""
    scene_w, sim_w, _ = _oger_run(False)
    scene_a, sim_a, snap = _oger_run(True)
    assert fluid_inside(sim_a, scene_a) == 0
    t_w, _ = _half_peak_time(sim_w)
    t_a, h = _half_peak_time(sim_a)
    print(f"half-peak deceleration: water only {t_w:.5f} s, with air {t_a:.5f} s")
    assert t_a > t_w
    assert impact.rights_the_wedge(h, impact.keel_contact_time(
        h["time"], impact.lowest_points(scene_a.bodies[0], h["position"], h["angle"]),
        scene_a.info["water_level"]))[0]
    # the cushion: under the keel the air pressure rises above the free stream as the gap
    # closes (3 ms before contact the start transient -- air at rest around a body already
    # falling at 3.3 m/s -- has decayed; 1 ms before, the cushion builds)
    p3, _, _ = _keel_air_pressure(scene_a, snap[3e-3])
    p1, free, std = _keel_air_pressure(scene_a, snap[1e-3])
    print(f"air under the keel: {p3:.0f} Pa 3 ms and {p1:.0f} Pa 1 ms before contact; "
          f"free stream {free:.0f} +- {std:.0f} Pa")
    assert p1 > free + 3 * std
    # the keel sensor rises 3 -> 2 -> 1 ms (the air particles' mean within 0.25 m goes
    # 1368 -> 960 Pa at this dx under the interface state: the film near the keel empties
    # below one particle spacing before contact); at this dx the sensor's support reaches
    # the water, which the hull loads through the kernel before contact, so the rise shows
    # without air too (53/87/127 kPa against 39/75/116 with air): the cushion is p1 above
    ov = impact.sensor_overpressure(h["time"], h["sensor_pressure"][:, 0],
                                    scene_a.info["contact_time"])
    assert ov[3e-3] < ov[2e-3] < ov[1e-3], ov
    assert p1 - free > 0.5 * 1.29 * 3.46**2  # above the stagnation pressure of the fall


@pytest.mark.slow
def test_oger2005_default_with_air_runs_to_0_40_s():
    """The paper's case as the benchmark runs it (default: zoned coarse, with air) goes from
    release to t = 0.40 s without a fault and no fluid inside the body; the load peak against
    theory for the section simulated and the wedge righted (_check_oger_peak; the measured
    peak and its time: docs/validation-cases.md, oger2005).  The paper's 0.365 s is printed
    for reference, not judged: its section is not known."""
    scene = scenes.oger2005()
    sim = run_keeping_fluid_out(scene, 0.40, every=100)  # a SimulationError fails the test
    m = _check_oger_peak(scene, sim.bodies()["wedge"], "oger2005 default with air")
    print(f"oger2005 default: {sim.info['n_total']} particles, {sim.steps} steps, corrections "
          f"{sim.corrections}; peak at {m['peak_time']:.4f} s (the paper's 0.365 s)")


def test_momentum_theory_refuses_a_deadrise_it_has_no_answer_for():
    """Flat bottom (deadrise 0: cot = inf, ZeroDivisionError before) and 90 deg or more:
    one ValueError naming deadrise_deg; a numpy deadrise is taken as a number."""
    import numpy as np
    from taichi_sph.analysis import theory
    for bad in (0.0, 0, 90.0, -5.0, float("nan")):
        for f in (lambda b: theory.wagner_force(0.01, 5.0, b),
                  lambda b: theory.peak_deceleration(5.0, 100.0, b),
                  lambda b: theory.drop_velocity(0.01, 5.0, 100.0, b)):
            with pytest.raises(ValueError, match="deadrise_deg"):
                f(bad)
    assert theory.wagner_force(0.01, 5.0, np.int64(30)) == pytest.approx(
        theory.wagner_force(0.01, 5.0, 30.0))
