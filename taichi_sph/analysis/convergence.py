"""Convergence with resolution: observed order and Richardson extrapolation.

For a quantity q computed at spacings d1 > d2 > d3 with q(d) = q* + C d^p + o(d^p):
    (q1 - q2) / (q2 - q3) = (d1^p - d2^p) / (d2^p - d3^p)        (solved for p)
    q* = q3 - (q2 - q3) d3^p / (d2^p - d3^p)                       (Richardson extrapolation)
(Roache, "Verification and validation in computational science and engineering", 1998,
ch. 5, for any refinement ratios).  Where the differences change sign the sequence is not
monotone (not in the asymptotic range): no order, and the finest value stands for q*
(`reference_value`).
"""
import math

import numpy as np

def richardson_order(d, q):
    """Observed order p from three resolutions d1 > d2 > d3 (any ratios) and values q:
    (q1 - q2) / (q2 - q3) = (d1^p - d2^p) / (d2^p - d3^p).  Returns (p, q extrapolated to
    d = 0), (nan, nan) when the differences change sign (oscillatory, not in the asymptotic
    range) or vanish."""
    d = np.asarray(d, float)
    q = np.asarray(q, float)
    o = np.argsort(-d)
    d, q = d[o], q[o]
    e12, e23 = q[0] - q[1], q[1] - q[2]
    if not (np.all(np.isfinite(q)) and e12 * e23 > 0):
        return math.nan, math.nan
    ratio = e12 / e23

    def f(p):
        return (d[0]**p - d[1]**p) / (d[1]**p - d[2]**p) - ratio
    lo, hi = 1e-3, 12.0
    flo, fhi = f(lo), f(hi)
    if flo * fhi > 0:
        return math.nan, math.nan
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        fm = f(mid)
        if flo * fm <= 0:
            hi = mid
        else:
            lo, flo = mid, fm
    p = 0.5 * (lo + hi)
    c = e23 / (d[1]**p - d[2]**p)
    return p, q[2] - c * d[2]**p


def fit_order(d, e):
    """Slope of log e against log d (least squares), e > 0; nan with fewer than 2 points."""
    d, e = np.asarray(d, float), np.asarray(e, float)
    ok = np.isfinite(e) & (e > 0) & np.isfinite(d) & (d > 0)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(d[ok]), np.log(e[ok]), 1)[0])


def convergence(rows, keys, quantities=("quantity",), resolution_keys=("dx", "resolution")):
    """Observed orders with dx, for every group of runs that differ only in dx (>= 3 ok
    runs) and every convergence quantity (a row key): Richardson on each successive triple
    (`richardson`) and on the finest three (`order_richardson_finest`, with the
    extrapolated value), the fit of log |q - q_extrapolated| against log dx
    (`order_fit_quantity`), the fit of log |q - q_finest| over the coarser runs
    (`order_fit_finest`: a self-convergence order that exists even when Richardson finds
    the convergence oscillatory) and the fit of the error against the reference
    (`order_fit_error`, errors > 0 only).  rows: dicts with 'status', 'dx_fine' (the finest
    spacing of the run), 'error' and the quantities; keys: the swept settings, of which
    `resolution_keys` set the resolution."""
    if not any(k in keys for k in resolution_keys):
        return []
    others = [k for k in keys if k not in resolution_keys]
    groups = {}
    for r in rows:
        groups.setdefault(tuple(r.get(k) for k in others), []).append(r)
    out = []
    for gk, rs0 in groups.items():
        for key in quantities:
            rs = [r for r in rs0 if r["status"] == "ok"
                  and np.isfinite(float(r.get(key, math.nan)))]
            rs.sort(key=lambda r: -float(r["dx_fine"]))
            if len(rs) < 3:
                continue
            d = np.array([float(r["dx_fine"]) for r in rs])
            q = np.array([float(r[key]) for r in rs])
            e = np.array([float(r["error"]) for r in rs])
            triples = []
            for k in range(len(rs) - 2):
                p, qinf = richardson_order(d[k:k + 3], q[k:k + 3])
                triples.append({"dx": d[k:k + 3].tolist(), "order": p, "extrapolated": qinf})
            p3, q3 = richardson_order(d[-3:], q[-3:])
            out.append({"group": dict(zip(others, gk)), "key": key, "dx": d.tolist(),
                        "quantity": q.tolist(), "error": e.tolist(), "richardson": triples,
                        "order_richardson_finest": p3, "extrapolated": q3,
                        "order_fit_quantity": fit_order(d, np.abs(q - q3))
                        if np.isfinite(q3) else math.nan,
                        "order_fit_finest": fit_order(d[:-1], np.abs(q[:-1] - q[-1])),
                        "order_fit_error": fit_order(d, e)})
    return out



def reference_value(d, q):
    """What a run at spacing d is judged against in a convergence study: (value, how) with
    how = "extrapolated" (Richardson on the three finest, monotone) or "finest" (the finest
    run's own value: fewer than three runs, or not monotone); (nan, "none") without a finite
    value.  d, q: spacings and values, any order; non-finite values are left out."""
    d, q = np.asarray(d, float), np.asarray(q, float)
    ok = np.isfinite(d) & np.isfinite(q)
    d, q = d[ok], q[ok]
    if not len(d):
        return math.nan, "none"
    o = np.argsort(-d)
    d, q = d[o], q[o]
    if len(d) >= 3:
        p, q_inf = richardson_order(d[-3:], q[-3:])
        if np.isfinite(q_inf):
            return float(q_inf), "extrapolated"
    return float(q[-1]), "finest"


def relative_distance(value, reference):
    """|value - reference| / |reference| (inf where value is not finite)."""
    if not (np.isfinite(value) and np.isfinite(reference)):
        return math.inf
    return abs(value - reference) / max(abs(reference), 1e-300)
