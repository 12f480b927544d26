"""What a run is scored by: smoothing of body loads, the hydrostatic pressure error, the dam
break's surge front against MPS, the wedge drop's peak deceleration and the constant-velocity
entry force against momentum theory (docs/theory.md section 14).  Plain functions of arrays (no
simulation here): lab/scoring.py drives the runs and calls them; tests feed them synthetic
series with known answers.  The oger2005 impact (heeled wedge, keel sensor, righting) is in
analysis/impact.py.
"""
import math

import numpy as np

from ..data import load as load_reference
from . import theory

SMOOTH_S = 1e-3      # moving average of body loads [s] (acoustic noise)
# ------------------------------------------------------------------------------ helpers
def smooth(t, y, width=SMOOTH_S):
    """Centred moving average of y over `width` seconds (time series with ~uniform steps):
    an odd number of samples, 2 round(width / 2 dt) + 1, so that the mean is centred on each
    sample (an even count would shift it by half a step); shorter at the ends."""
    y = np.asarray(y, float)
    if len(t) < 3:
        return y
    half = int(round(0.5 * width / max(float(np.median(np.diff(t))), 1e-15)))
    if half < 1:
        return y
    k = np.ones(2 * half + 1)
    num = np.convolve(y, k, mode="same")
    den = np.convolve(np.ones_like(y), k, mode="same")
    return num / den


def integral(t, y):
    """Trapezoidal integral of y over t."""
    t, y = np.asarray(t, float), np.asarray(y, float)
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))) if len(t) > 1 else 0.0


def band_distance(value, lo, hi):
    """0 inside [lo, hi]; else the distance to the bound passed, relative to that bound."""
    if not np.isfinite(value):
        return math.inf
    if value < lo:
        return (lo - value) / abs(lo)
    if value > hi:
        return (value - hi) / abs(hi)
    return 0.0


def hydrostatic_rows(x, p, depth, rho0, g, dx, h):
    """Rows of height dx at least 3 h below the free surface: (mean y, (mean P - rho g
    (H - y)) / (rho g H)) for each, bottom first."""
    y_surface = x[:, 1].max()
    rows = np.floor(x[:, 1] / dx).astype(int)
    out = []
    for r in np.unique(rows):
        sel = rows == r
        y = x[sel, 1].mean()
        if y <= y_surface - 3.0 * h:
            out.append((y, (p[sel].mean() - rho0 * g * (depth - y)) / (rho0 * g * depth)))
    return out


def hydrostatic_error(x, p, depth, rho0, g, dx, h):
    """Depth-binned |mean P - rho g (H - y)| / (rho g H), rows >= 3 h below the surface
    (`hydrostatic_rows`), the worst row."""
    return max((abs(e) for _, e in hydrostatic_rows(x, p, depth, rho0, g, dx, h)), default=0.0)


def dam_break_front_error(T, Z, lo=0.5, hi=2.5):
    """Surge front Z = x_front / a at dimensionless times T = t sqrt(2 g / a) against
    Koshizuka & Oka's MPS curve (linear interpolation): the largest |Z - Z_MPS| over
    lo <= T <= hi ('error'), the mean Z over the window ('quantity'), Z at T = 2."""
    ref = load_reference("dam_break")["koshizuka_oka_1996_mps"]
    win = (T >= lo - 1e-9) & (T <= hi + 1e-9)
    dev = Z[win] - np.interp(T[win], ref["T"], ref["Z"])
    k = int(np.abs(dev).argmax())
    return {"error": float(np.abs(dev).max()), "quantity": float(Z[win].mean()),
            "front_T2": float(np.interp(2.0, T, Z)), "worst_T": float(T[win][k])}


def drop_bands(info, deadrise=30.0):
    """((a_von_Karman, a_Wagner), (t_Wagner, t_von_Karman)): momentum theory's peak
    deceleration and its time after contact for a symmetric wedge dropped with
    info['entry_velocity'] and info['mass'] (docs/theory.md section 14)."""
    v0, M = info["entry_velocity"], info["mass"]
    acc = (theory.peak_deceleration(v0, M, deadrise, theory="von_karman"),
           theory.peak_deceleration(v0, M, deadrise, theory="wagner"))
    tim = (theory.peak_time(v0, M, deadrise, theory="wagner"),
           theory.peak_time(v0, M, deadrise, theory="von_karman"))
    return acc, tim


def wedge_drop_peak(t, fy, info, deadrise):
    """Peak of the 1 ms mean of F_y / M after contact (info['contact_time']) against the
    momentum-theory band [von Karman, Wagner] (`drop_bands`): its distance outside the band
    ('error', relative, 0 inside), the peak itself ('quantity'), its time after contact, and
    the speed lost in the first 20 ms (the integral of F_y / M, a smooth convergent
    quantity)."""
    (alo, ahi), (tlo, thi) = drop_bands(info, deadrise)
    t = np.asarray(t) - info["contact_time"]
    a_raw = np.asarray(fy) / info["mass"]
    a = smooth(t, a_raw)
    after = t >= 0
    k = int(np.argmax(np.where(after, a, -np.inf)))
    return {"error": band_distance(a[k], alo, ahi), "quantity": float(a[k]),
            "peak_deceleration": float(a[k]),
            "peak_deceleration_raw": float(np.max(np.where(after, a_raw, -np.inf))),
            "peak_time_ms": float(t[k] * 1e3),
            # speed lost to the fluid in the first 20 ms (a smooth, convergent integral)
            "velocity_drop": integral(t, np.where((t >= 0) & (t <= 0.02), a_raw, 0.0)),
            "peak_time_error": band_distance(t[k], tlo, thi),
            "band": (alo, ahi), "time_band_ms": (tlo * 1e3, thi * 1e3)}


def wedge_entry_band(t, fy, V, deadrise, lo, hi):
    """Constant-velocity entry: the 1 ms mean of F_y over lo <= t <= hi against
    [F_von_Karman(t), F_Wagner(t)] (docs/theory.md section 14): the largest relative distance
    outside ('error'), the mean F / F_Wagner over the window ('quantity')."""
    t = np.asarray(t)
    F = smooth(t, fy)
    win = (t >= lo) & (t <= hi)
    if win.sum() < 5:
        return {"error": math.inf, "quantity": math.nan, "note": "empty window"}
    fk = theory.von_karman_force(t[win], V, deadrise)
    fw = theory.wagner_force(t[win], V, deadrise)
    d = np.maximum(np.maximum((fk - F[win]) / fk, (F[win] - fw) / fw), 0.0)
    return {"error": float(d.max()), "quantity": float(np.mean(F[win] / fw)),
            "peak_force": float(F[win].max()),
            "ratio_min": float((F[win] / fw).min()), "ratio_max": float((F[win] / fw).max())}
