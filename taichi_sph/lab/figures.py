"""Figures of the lab: the Panel description of a plot, drawn by matplotlib when installed
or by a built-in raster fallback (CI installs no matplotlib), the study's figure (error
against cost with the Pareto front, the convergence quantity against dx) and the Pareto
front itself.
"""
import math

import numpy as np

def group_key(r, keys, base=None):
    """Label of r's group (its settings other than dx): only those that differ from the
    base run's (the first), so that labels stay short."""
    diff = [k for k in keys if k not in ("dx", "resolution")
            and (base is None or r.get(k) != base.get(k))]
    return ", ".join(f"{k}={r[k]}" for k in diff)


def pareto_front(cost, error):
    """Indices of the runs no other run beats on both cost and error (finite only), by
    increasing cost."""
    idx = [i for i in range(len(cost)) if np.isfinite(cost[i]) and np.isfinite(error[i])]
    idx.sort(key=lambda i: (cost[i], error[i]))
    front, best = [], math.inf
    for i in idx:
        if error[i] < best:
            front.append(i)
            best = error[i]
    return front


class Panel:
    """One plot panel, drawn by matplotlib when it is installed, else by `_raster` (the
    package's PNG encoder and bitmap font: CI installs no matplotlib).
        p = Panel("title", "x label", "y label", logx=True)
        p.line(x, y, "label", "o-"); p.band(lo, hi, "theory"); p.hline(y, "ref")"""

    def __init__(self, title="", xlabel="", ylabel="", logx=False, logy=False,
                 invert_x=False):
        self.title, self.xlabel, self.ylabel = title, xlabel, ylabel
        self.logx, self.logy, self.invert_x = logx, logy, invert_x
        self.items, self.notes = [], []

    def line(self, x, y, label=None, style="-", colour=None, annotate=None):
        self.items.append(("line", np.asarray(x, float), np.asarray(y, float), label, style,
                           colour, annotate))
        return self

    def band(self, lo, hi, label=None, colour="tab:green"):
        self.items.append(("band", lo, hi, label, None, colour, None))
        return self

    def hline(self, y, label=None, style="--", colour="k"):
        self.items.append(("hline", y, None, label, style, colour, None))
        return self

    def vline(self, x, label=None, style="--", colour="k"):
        self.items.append(("vline", x, None, label, style, colour, None))
        return self

    def note(self, text):
        self.notes.append(text)
        return self


def save_figure(panels, path, width=6.0, height=4.6):
    """Panels side by side into one PNG at `path`; returns path."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return _raster(panels, path)
    fig, axes = plt.subplots(1, len(panels), figsize=(width * len(panels), height),
                             squeeze=False)
    for ax, p in zip(axes[0], panels):
        for kind, a, b, label, style, colour, ann in p.items:
            if kind == "line":
                ok = np.isfinite(a) & np.isfinite(b)
                kw = {"label": label}
                if colour:
                    kw["color"] = colour
                ax.plot(a[ok], b[ok], style, ms=5 if "o" in style else 7,
                        mfc="none" if style.startswith("s") else None, **kw)
                for xa, ya, t in zip(a, b, ann or []):
                    if np.isfinite(xa) and np.isfinite(ya):
                        ax.annotate(str(t), (xa, ya), fontsize=7, xytext=(3, 3),
                                    textcoords="offset points")
            elif kind == "band":
                ax.axhspan(a, b, color=colour, alpha=0.15, label=label)
            elif kind == "hline":
                ax.axhline(a, ls=style, color=colour, lw=0.9, label=label)
            elif kind == "vline":
                ax.axvline(a, ls=style, color=colour, lw=0.9, label=label)
        if p.logx:
            ax.set_xscale("log")
        if p.logy:
            ax.set_yscale("log")
        if p.invert_x:
            ax.invert_xaxis()
        ax.set_xlabel(p.xlabel)
        ax.set_ylabel(p.ylabel, fontsize=8)
        ax.set_title("\n".join([p.title] + p.notes), fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        if any(it[3] for it in p.items):
            ax.legend(fontsize=6, framealpha=0.7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


_RGB = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
        (140, 86, 75), (227, 119, 194), (127, 127, 127)]
_NAMED = {"k": (0, 0, 0), "tab:green": (44, 160, 44), "tab:red": (214, 39, 40),
          "tab:blue": (31, 119, 180), "tab:orange": (255, 127, 14), "grey": (127, 127, 127)}


def _raster(panels, path, size=(640, 460)):
    from ..render import draw_text, format_value, save_png
    W, H = size
    img = np.full((H, W * len(panels), 3), 255, np.uint8)
    for n, p in enumerate(panels):
        _raster_panel(img[:, n * W:(n + 1) * W], p, draw_text, format_value)
    save_png(img, path)
    return path


def _raster_panel(img, p, draw_text, fmt):
    H, W = img.shape[:2]
    L, R, T, B = 70, 20, 40 + 10 * len(p.notes), 50

    def tx(v, log):
        v = np.asarray(v, float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(v > 0, np.log10(np.where(v > 0, v, 1)), np.nan) if log else v
    xs, ys = [], []
    for kind, a, b, *_ in p.items:
        if kind == "line":
            xa, yb = tx(a, p.logx), tx(b, p.logy)
            ok = np.isfinite(xa) & np.isfinite(yb)
            xs.append(xa[ok])
            ys.append(yb[ok])
        elif kind == "vline":
            xs.append(tx([a], p.logx))
        elif kind in ("band", "hline"):
            ys.append(tx([a] + ([b] if b is not None else []), p.logy))
    xs = np.concatenate(xs) if xs else np.zeros(0)
    ys = np.concatenate(ys) if ys else np.zeros(0)
    ys = ys[np.isfinite(ys)]
    x0, x1 = (xs.min(), xs.max()) if xs.size else (0.0, 1.0)
    y0, y1 = (ys.min(), ys.max()) if ys.size else (0.0, 1.0)
    if x1 - x0 < 1e-12:
        x0, x1 = x0 - 0.5, x1 + 0.5
    if y1 - y0 < 1e-12:
        y0, y1 = y0 - 0.5, y1 + 0.5
    padx, pady = 0.05 * (x1 - x0), 0.08 * (y1 - y0)
    x0, x1, y0, y1 = x0 - padx, x1 + padx, y0 - pady, y1 + pady
    if p.invert_x:
        x0, x1 = x1, x0

    def px(xv, yv):
        return (L + (xv - x0) / (x1 - x0) * (W - L - R), H - B - (yv - y0) / (y1 - y0) * (H - T - B))

    def put(cx, cy, colour, r=0):
        cx, cy = int(round(cx)), int(round(cy))
        img[max(cy - r, 0):max(min(cy + r + 1, H), 0), max(cx - r, 0):max(min(cx + r + 1, W), 0)] = colour

    def seg(a, b, colour, dashed=False):
        n = int(max(abs(b[0] - a[0]), abs(b[1] - a[1]), 1))
        for k in range(n + 1):
            if dashed and (k // 4) % 2:
                continue
            s = k / n
            put(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), colour)
    img[T:H - B, L] = 0
    img[H - B, L:W - R] = 0
    for k in range(5):
        xv = x0 + k / 4 * (x1 - x0)
        yv = y0 + k / 4 * (y1 - y0)
        cx, _ = px(xv, y0)
        _, cy = px(x0, yv)
        img[H - B:H - B + 4, int(cx)] = 0
        img[int(cy), L - 4:L] = 0
        draw_text(img, fmt(10**xv if p.logx else xv), cx - 15, H - B + 6)
        draw_text(img, fmt(10**yv if p.logy else yv), L - 6, cy - 4, anchor="right")
    ci, legend = 0, []
    for kind, a, b, label, style, colour, ann in p.items:
        col = _NAMED.get(colour, None) if isinstance(colour, str) else colour
        if kind == "band":
            col = col or _RGB[2]
            lo_, hi_ = float(tx([a], p.logy)[0]), float(tx([b], p.logy)[0])
            ya, yb = px(x0, hi_)[1], px(x0, lo_)[1]
            sub = img[int(max(min(ya, yb), T)):int(min(max(ya, yb), H - B)), L + 1:W - R]
            sub[:] = (0.85 * sub + 0.15 * np.array(col)).astype(np.uint8)
        elif kind == "hline":
            col = col or (0, 0, 0)
            yv = float(tx([a], p.logy)[0])
            seg(px(x0, yv), px(x1, yv), col, dashed=True)
        elif kind == "vline":
            col = col or (0, 0, 0)
            xv = float(tx([a], p.logx)[0])
            seg(px(xv, y0), px(xv, y1), col, dashed=True)
        else:
            if col is None:
                col = _RGB[ci % len(_RGB)]
                ci += 1
            xa, yb = tx(a, p.logx), tx(b, p.logy)
            pts = [px(u, v) for u, v in zip(xa, yb) if np.isfinite(u) and np.isfinite(v)]
            if "-" in style:
                for q0, q1 in zip(pts, pts[1:]):
                    seg(q0, q1, col, dashed="--" in style)
            if any(m in style for m in "osx^"):
                for q in pts:
                    put(q[0], q[1], col, 2)
        if label:
            legend.append((label, col))
    for k, (label, col) in enumerate(legend):
        y = T + 4 + 11 * k
        img[y + 1:y + 7, W - R - 10:W - R - 4] = col
        draw_text(img, label[:60], W - R - 14, y, anchor="right")
    draw_text(img, p.title[:100], L, 6)
    for k, t in enumerate(p.notes):
        draw_text(img, t[:100], L, 18 + 10 * k)
    draw_text(img, p.xlabel[:90], L, H - 18)
    draw_text(img, p.ylabel[:60], 4, T - 12)


def plot_study(res, path, metric):
    """Error against wall time (time loop) with the Pareto front marked, and the
    convergence quantity against dx (the theory band where the reference is one).
    metric: the scene's Metric (labels)."""
    rows = res.rows
    keys = list(res.sweeps)
    cost = np.array([float(r["step_s"]) if r["status"] == "ok" else math.nan for r in rows])
    err = np.array([float(r["error"]) for r in rows])
    front = pareto_front(cost, err)
    finite = err[np.isfinite(err)]
    logy = finite.size > 0 and bool(np.all(finite > 0))
    p1 = Panel(f"{res.scene}: error against cost (Pareto front: squares)",
               "wall time of the time loop [s]", "error: " + metric.error_label,
               logx=True, logy=logy)
    groups = {}
    base = rows[0] if rows else {}
    for i, r in enumerate(rows):
        groups.setdefault(group_key(r, keys, base), []).append(i)
    for gname, idx in groups.items():
        ok = [i for i in idx if np.isfinite(cost[i]) and np.isfinite(err[i])]
        p1.line(cost[ok], err[ok], gname or "base", "o",
                annotate=[f"dx={rows[i]['dx_fine']:.4g}" for i in ok])
    if front:
        p1.line(cost[front], err[front], "Pareto front", "s-", colour="k")
    bad = [r for r in rows if r["status"] != "ok"]
    if bad:
        p1.note(f"{len(bad)} run(s) unstable (not shown): " + "; ".join(
            f"run {r['run']}" for r in bad)[:90])
    panels = [p1]
    if "dx" in keys or "resolution" in keys:
        p2 = Panel("convergence with dx", "dx [m] (fine spacing)", metric.quantity_label,
                   logx=True, invert_x=True)
        for gname, idx in groups.items():
            ok = sorted((i for i in idx if rows[i]["status"] == "ok"),
                        key=lambda i: -float(rows[i]["dx_fine"]))
            p2.line([float(rows[i]["dx_fine"]) for i in ok],
                    [float(rows[i]["quantity"]) for i in ok], gname or "base", "o-")
        if res.band:
            p2.band(res.band[0], res.band[1], "theory band (von Karman .. Wagner)")
        if getattr(res, "reference", None) and np.isfinite(res.reference[0]):
            p2.hline(res.reference[0], f"converged ({res.reference[1]})")
        for c in res.convergence:
            if c["key"] == "quantity":
                g = group_key(c["group"], list(c["group"]), base) or "base"
                p2.note(f"{g}: observed order {c['order_richardson_finest']:.2f} "
                        f"(Richardson, finest 3), {c['order_fit_finest']:.2f} (fit to finest)")
        panels.append(p2)
    return save_figure(panels, path)