"""The heeled wedge's impact (oger2005, Oger, Ferrant & Alessandrini 2005): keel contact,
the load peak against theory for the section simulated, the time to half the peak, the
load at keel contact, the keel sensor's overpressure before contact, and whether the load
rights the wedge.  Plain functions of a body's time series (Simulation.bodies()[name], or
the /bodies/<name> group of run.h5) so that tests feed them synthetic series with known
answers.

Loads are F_y / M, the fluid's vertical force per unit mass (gravity not included), as the
paper's Fig. 3 plots the vertical acceleration; the "1 ms mean" is metrics.smooth.

Why not the paper's 0.365 s: the paper does not give the section (breadth, deadrise, mass,
inertia; data/oger2005_wedge.json), so the simulated section is this project's choice,
whose symmetric Wagner peak was put at 0.365 s.  Heeled by 5 deg, its low side meets the
water at 5 deg deadrise and its chine wets first, so the load peaks earlier.  The peak is
judged against momentum theory per side for the section simulated
(theory.heeled_drop: each side at deadrise beta -/+ heel), the paper's time is shown for
reference only.
"""
import math

import numpy as np

from . import theory
from ..data import load
from .metrics import smooth

PAPER_PEAK_TIME = load("oger2005_wedge")["from_paper"]["time_of_max_load_s"]  # s, not judged
SENSOR_SMOOTH_S = 0.5e-3       # s, centred mean of the sensor pressure
BEFORE_CONTACT = (3e-3, 2e-3, 1e-3)


def keel_contact_time(t, lowest, water_level):
    """First time the body's lowest point reaches the still water level (linear
    interpolation between the two samples around the crossing); nan if it never does."""
    t, lowest = np.asarray(t, float), np.asarray(lowest, float)
    below = lowest <= water_level
    if not below.any():
        return math.nan
    k = int(np.argmax(below))
    if k == 0:
        return float(t[0])
    y0, y1 = lowest[k - 1] - water_level, lowest[k] - water_level
    return float(t[k - 1] + (t[k] - t[k - 1]) * y0 / (y0 - y1))


def lowest_points(body, position, angle):
    """The lowest point of the body's outline at every row (body.lowest_point)."""
    return np.array([body.lowest_point(p, a) for p, a in zip(position, angle)])


def load_peak(t, a, t_from=-math.inf):
    """(peak, time) of a (already the 1 ms mean) at t >= t_from; (nan, nan) if no sample."""
    t, a = np.asarray(t, float), np.asarray(a, float)
    if not (t >= t_from).any():
        return math.nan, math.nan
    sel = np.where(t >= t_from, a, -np.inf)
    k = int(np.argmax(sel))
    return float(a[k]), float(t[k])


def half_peak_time(t, a, peak, t_from=-math.inf):
    """First time (t >= t_from) that a reaches half of `peak`, interpolated; nan if never."""
    t, a = np.asarray(t, float), np.asarray(a, float)
    up = (a >= 0.5 * peak) & (t >= t_from)
    if not up.any():
        return math.nan
    k = int(np.argmax(up))
    if k == 0 or t[k - 1] < t_from:
        return float(t[k])
    a0, a1 = a[k - 1], a[k]
    return float(t[k - 1] + (t[k] - t[k - 1]) * (0.5 * peak - a0) / (a1 - a0))


def value_at(t, y, t0):
    """y at time t0 (linear interpolation); nan outside the series."""
    t = np.asarray(t, float)
    if not len(t) or not (t[0] <= t0 <= t[-1]):
        return math.nan
    return float(np.interp(t0, t, np.asarray(y, float)))


def sensor_overpressure(t, pressure, t_contact, ambient=0.0, before=BEFORE_CONTACT,
                        width=SENSOR_SMOOTH_S):
    """Overpressure of one sensor (its pressure series, Pa, on the body's time axis) at
    t_contact - tau for each tau in `before`: the centred `width` mean of the pressure less
    `ambient` (the still air's pressure at the sensor).  {tau: Pa}; nan where outside."""
    ps = smooth(t, pressure, width)
    return {tau: float(value_at(t, ps, t_contact - tau) - ambient) for tau in before}


def rights_the_wedge(h, t_contact=None, heel=None):
    """Does the fluid turn the heeled wedge back upright?  From keel contact (t_contact; the
    first row if None) to the end of the series h (Simulation.bodies()[name]), all three:
      - the fluid's angular impulse  J = integral tau dt  opposes the heel (J theta_0 < 0),
      - the angular velocity has changed in the righting sense (omega_end - omega_contact),
      - the heel is smaller at the end than at contact (|theta_end| < |theta_contact|).
    (Not only the first torque's sign: the paper's angular acceleration changes sign three
    times, and what rights the wedge is their sum.)  heel: the initial heel angle theta_0
    (rad; its sign is what matters; default the angle at contact).  Returns (passed,
    details) with details {'impulse', 'omega_change', 'heel_change'} (heel_change =
    |theta_end| - |theta_contact|, < 0 when righting)."""
    t = np.asarray(h["time"], float)
    if len(t) < 2:
        return False, {"impulse": math.nan, "omega_change": math.nan, "heel_change": math.nan}
    k = 0 if t_contact is None or not np.isfinite(t_contact) else \
        int(np.searchsorted(t, t_contact))
    k = min(k, len(t) - 2)
    ang = np.asarray(h["angle"], float)
    om = np.asarray(h["angular_velocity"], float)
    tau = np.asarray(h["torque"], float)
    th0 = ang[k] if heel is None else heel
    seg = slice(k, None)
    J = float(np.sum(0.5 * (tau[seg][1:] + tau[seg][:-1]) * np.diff(t[seg])))
    d_om = float(om[-1] - om[k])
    d_heel = float(abs(ang[-1]) - abs(ang[k]))
    s = -np.sign(th0)  # the righting sense
    passed = bool(th0 != 0 and J * s > 0 and d_om * s > 0 and d_heel < 0)
    return passed, {"impulse": J, "omega_change": d_om, "heel_change": d_heel}


def section_theory(info, half_breadth):
    """Momentum theory for the heeled section simulated (theory.heeled_drop, per side):
    {'wagner': ..., 'von_karman': ...} each with peak_deceleration, peak_time (after
    contact), chine_wetting_times.  info: the scene's info (entry_velocity, mass,
    deadrise_deg, heel_deg)."""
    return {th: theory.heeled_drop(info["entry_velocity"], info["mass"], info["deadrise_deg"],
                                   info.get("heel_deg", 0.0), half_breadth, theory=th)
            for th in ("wagner", "von_karman")}


def impact_metrics(h, body, info, sensor_pressure=None, ambient=0.0):
    """The headline numbers of one run of a dropped wedge (issue 13 item 6):
      contact_time     keel contact (lowest point at the still water level) [s]
      peak             peak of the 1 ms mean F_y / M after contact [m/s^2] (nan without
                       contact or when it is within 1 ms of the series' end: not reached)
      peak_time        its time [s];  peak_after_contact = peak_time - contact_time [s]
      half_peak_time   first time the 1 ms mean reaches half the peak [s]
      load_at_contact  the 1 ms mean F_y / M at keel contact [m/s^2]
      keel_overpressure_3ms/_2ms/_1ms  the keel sensor's (index 0) overpressure 3, 2, 1 ms
                       before contact [Pa] (sensor_pressure: T x S, on h's time axis;
                       ambient: the still air's pressure there); nan without sensors
      rights, righting_impulse   rights_the_wedge from contact
    h: the body's series; body: its RigidBody (for the outline); info: the scene's info."""
    t = np.asarray(h["time"], float)
    if len(t) < 3:  # a run that has not started (or an empty series): nothing to measure
        keys = ("contact_time", "peak", "peak_time", "peak_after_contact", "half_peak_time",
                "load_at_contact", *(f"keel_overpressure_{tau * 1e3:.0f}ms"
                                     for tau in BEFORE_CONTACT), "righting_impulse",
                "heel_change")
        return dict({k: math.nan for k in keys}, rights=False)
    low = lowest_points(body, h["position"], h["angle"])
    tc = keel_contact_time(t, low, info["water_level"])
    a = smooth(t, np.asarray(h["force"], float)[:, 1]) / info["mass"]
    # no contact yet, or the largest load within 1 ms of the series' end (a run still going
    # or stopped early): no peak to report
    peak, tp = load_peak(t, a, tc) if np.isfinite(tc) else (math.nan, math.nan)
    if np.isfinite(tp) and tp > t[-1] - 1e-3:
        peak, tp = math.nan, math.nan
    out = {"contact_time": tc, "peak": peak, "peak_time": tp,
           "peak_after_contact": tp - tc,
           "half_peak_time": half_peak_time(t, a, peak) if np.isfinite(peak) else math.nan,
           "load_at_contact": value_at(t, a, tc) if np.isfinite(tc) else math.nan}
    ov = {tau: math.nan for tau in BEFORE_CONTACT}
    if sensor_pressure is not None and np.size(sensor_pressure) and np.isfinite(tc):
        sp = np.asarray(sensor_pressure, float)
        ov = sensor_overpressure(t, sp[:, 0] if sp.ndim == 2 else sp, tc, ambient)
    for tau, v in ov.items():
        out[f"keel_overpressure_{tau * 1e3:.0f}ms"] = v
    ok, det = rights_the_wedge(h, tc, heel=-math.radians(info.get("heel_deg", 0.0)))
    out["rights"] = ok
    out["righting_impulse"] = det["impulse"]
    out["heel_change"] = det["heel_change"]
    return out


# tolerances around the theory band, as the Zhao drop's (tests/test_body.py): the peak
# within [0.85 von Karman, 1.15 Wagner], its time after contact within [0.7 t_Wagner,
# 1.3 t_von_Karman] (the band's bounds are themselves approximations: 2D, no gravity,
# constant heel, uncoupled sides).  Both bands are two-sided because the theory bounds the
# peak from both sides: the wetted width grows with the pile-up factor, 1 for von Karman
# (no pile-up: the smallest added mass, the lowest peak, the latest chine wetting) and
# pi/2 for Wagner (the largest: the highest peak, the earliest wetting), and the real
# flow's pile-up lies between the two; the peak is where the low side's chine wets (the
# capped added mass of heeled_drop), so its time is bounded the same way.
PEAK_TOLERANCE = (0.85, 1.15)
TIME_TOLERANCE = (0.7, 1.3)


def peak_bounds(th):
    """((a_lo, a_hi), (t_lo, t_hi)) within which the peak and its time after contact must
    lie, from section_theory's result th and the tolerances above."""
    a = (PEAK_TOLERANCE[0] * th["von_karman"]["peak_deceleration"],
         PEAK_TOLERANCE[1] * th["wagner"]["peak_deceleration"])
    t = (TIME_TOLERANCE[0] * th["wagner"]["peak_time"],
         TIME_TOLERANCE[1] * th["von_karman"]["peak_time"])
    return a, t
