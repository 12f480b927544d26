"""The paper's case with air under the default formulation (issue 13): hull pressure sensors
show the cushion before keel contact, and `medium` (39,270 particles) runs from release to
t = 0.40 s with no fault, no fluid in the body and the load peak in the theory band of the
section simulated (analysis.impact.section_theory: momentum theory per side, deadrise -/+
heel; peak within [0.85 von Karman, 1.15 Wagner], its time after contact within [0.7
t_Wagner, 1.3 t_von_Karman]).  Under eqs. 15-17 for every pair (formulation "multiphase")
medium stopped at t = 0.3596-0.3617 s (an air particle against the hull faster than sound)."""
import math

import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph import data
from taichi_sph.analysis import impact
from taichi_sph.io.hdf5 import open_run
from taichi_sph.scenes import library as scenes

from test_body import _check_oger_peak, fluid_inside  # tests/test_body.py's checks

KEEL = 0  # sensor index of the keel (oger2005 places it first)


def _keel_series(out):
    with open_run(out) as f:
        g = f["bodies/wedge"]
        return g["time"][()], g["sensors/pressure"][()], g["sensors/position"][()]


@pytest.mark.slow
def test_hull_sensors_are_written_and_read_the_keel_loading_before_contact(tmp_path):
    """oger2005 coarse with air to 1 ms after keel contact.  The sensors are written as
    /bodies/wedge/sensors/pressure (T x 9, one row per body row) with their body-frame
    positions (keel first, on the outline).  The keel's reading rises as the gap closes, 3,
    2 and 1 ms before contact, each above the one before, and 1 ms before contact the keel
    reads more than either chine (4-5 cm above the water then).  At coarse the sensor's
    support (2h = 37 mm) already reaches the water, so these are not the air's values: the
    same rise shows without air (20/47/103 kPa; 10/29/87 kPa with air), and taking only the
    phase of the fluid particle nearest the sensor (tried 2026-12-24) still reads water 1 ms
    before contact (87 kPa), the air film being thinner than a particle by then.  The air's
    own cushion (a few hundred Pa to a few kPa) is checked on the air particles under the
    keel (test_body.py) and shows at the sensor from `fine` on (docs/validation.md)."""
    sc = scenes.oger2005(resolution="coarse", air=True)
    tc = sc.info["contact_time"]
    sc.t_end = tc + 1e-3
    out = tmp_path / "air"
    ts.Simulation(sc).run(out=str(out), progress=False)
    t, p, pos = _keel_series(str(out / "run.h5"))
    assert p.shape == (len(t), len(sc.bodies[0].sensors)) == (len(t), 9)
    np.testing.assert_allclose(pos, sc.bodies[0].sensors)
    np.testing.assert_allclose(pos[KEEL], (0.0, -0.12))
    ov = impact.sensor_overpressure(t, p[:, KEEL], tc)
    a3, a2, a1 = [ov[tau] for tau in sorted(ov, reverse=True)]  # 3, 2, 1 ms before
    k1 = int(np.argmin(np.abs(t - (tc - 1e-3))))
    print(f"keel 3/2/1 ms before contact: {a3:.0f}/{a2:.0f}/{a1:.0f} Pa; chines at 1 ms: "
          f"{p[k1, 4]:.0f}, {p[k1, 8]:.0f} Pa")
    assert a3 < a2 < a1
    assert p[k1, KEEL] > max(p[k1, 4], p[k1, 8])


@pytest.mark.slow
def test_oger2005_medium_with_air_runs_to_0_40_s():
    scene = scenes.oger2005(resolution="medium")
    sim = ts.Simulation(scene)
    sim.advance_to(0.40)  # a SimulationError (fault) fails the test
    assert fluid_inside(sim, scene) == 0
    h = sim.bodies()["wedge"]
    print(f"oger2005 medium with air: {sim.info['n_total']} particles, {sim.steps} steps, "
          f"{sim.wall_seconds:.0f} s; put back {sim.corrections['kept_out']}")
    m = _check_oger_peak(scene, h, "oger2005 medium with air")  # band, time, righting
    assert math.isfinite(m["load_at_contact"])


def test_the_scene_uses_the_papers_phases_and_drop():
    """oger2005's water and air (core.eos.water(), air(): rho0, c0, gamma) and its drop
    height are the paper's, as the package's data file records them (data/oger2005_wedge.json,
    from_paper): the phases' constants are written in core/eos.py too, which may not read
    the data (it lies above core), so this is what keeps the two from drifting apart."""
    paper = data.load("oger2005_wedge")["from_paper"]
    sc = scenes.oger2005()
    assert [p.name for p in sc.phases] == ["water", "air"]
    for ph in sc.phases:
        ref = paper[ph.name]
        assert (ph.rho0, ph.c0, ph.gamma) == (ref["rho0"], ref["c0"], ref["gamma"]), ph
    assert sc.info["drop_height"] == paper["drop_height_m"]
    v = math.sqrt(2 * 9.81 * paper["drop_height_m"])
    assert sc.info["entry_velocity"] == pytest.approx(v, rel=1e-3)
