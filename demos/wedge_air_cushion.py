"""Air cushion under a falling wedge: the paper's case (scene oger2005), with and without air.

    python demos/wedge_air_cushion.py [--dx 0.02] [--t-end 0.40] [--out out/wedge_air_cushion]
                                      [--arch cpu] [--no-frames]
                                      [--scale symmetric|log|linear] [--linthresh PA]
                                      [--phases auto|separate|together]

The heeled wedge of Oger, Ferrant & Alessandrini falls 0.61 m onto still water (it starts
`gap` = 4 cm above the water with the free-fall speed, the clock counting from the release),
once through air (biphasic, the paper's run) and once without air (monophasic).  Written to
--out:

    air/run.h5, no_air/run.h5     the two runs (and run.xdmf for ParaView)
    frames/frame_00000.png ...    the air run every 1 ms, zoomed on the keel (the paper's
    frames/movie.mp4              Fig. 3): pressure of the air and of the water, each with its
                                  own colour bar, symmetric about the atmosphere's (red /
                                  purple above it, blue / green below) and ranged on the
                                  frame (1 % of each phase's visible pixels may saturate;
                                  the air the hull covers is not counted; so a colour is
                                  not the same pressure from frame to frame: docs/frames.md
                                  says how to fix the range; --scale and --phases change
                                  the scale and the bars); the
                                  interface as a thin black line, the body filled inside its
                                  outline; movie.gif where imageio-ffmpeg is missing
    compare_0.3500.png            the same instant (t = 0.35 s, before contact, or the last
                                  one reached) with air (left) and without (right), the
                                  water on one scale
    sensors.png                   the hull sensors' pressure histories, both runs (when the
                                  runs record /bodies/<name>/sensors)
    accelerations.png             vertical acceleration (fluid force / mass) and angular
                                  acceleration against time, both runs, keel contact marked,
                                  von Karman / Wagner momentum theory per side of the
                                  heeled section (the paper's Fig. 2 compares its SPH with
                                  the experiment)
    summary.txt                   the summary printed at the end (summary.json: its
                                  figures per run, for scripts)

A re-run replaces all of an earlier run's output in --out; a folder that holds anything the
demo did not write is refused (exit code 2), so nothing of the user's is replaced.

The default (dx = 0.02 m zoned, to t = 0.40 s: 4771 particles and 896 steps with air, 2765
and 438 without; air's sound speed sets the step; 60 frames, at 0.3409 s and every 1 ms to
0.3999 s) takes about a minute on 2 CPU cores (docs/frames.md, "Cost").
Plotting needs matplotlib: pip install -e '.[plot]'.  Exit code 0; 2 for bad input; 3 if a
run went unstable (what it produced up to then is still plotted and summarised).
"""
import json
import math
import os
import re
import shutil
import sys
import time

import numpy as np

import taichi_sph as ts
from taichi_sph.cli import OneLineParser
from taichi_sph.preflight import check_memory
from taichi_sph.scenes import library as scenes
from taichi_sph.analysis import impact

GAP = 0.04            # start height of the keel above the water [m] (scene default)
FRAME_INTERVAL = 1e-3  # [s] of simulated time between frames
FRAME_SIZE = (1280, 540)
COMPARE_TIME = 0.35    # [s] the side-by-side frame, with and without air (before contact)
COMPARE_SIZE = (960, 540)
COMPARE_GAP = 40      # [px] white between the two panels of compare_<t>.png
SMOOTH = 1e-3          # [s] width of the moving average of the accelerations
RUNS = (("air", True), ("no_air", False))
# what the demo writes into --out: a re-run replaces exactly these (so --no-frames leaves no
# frames of an earlier run); a folder holding anything else is the user's and is refused
OWN_FILES = re.compile(r"compare_\d+\.\d{4}\.png|(sensors|accelerations)\.png(\.tmp\.png)?"
                       r"|summary\.(txt|json)|\.tmp-.*")  # (+ the temporary files a killed
# run leaves: the plots' <name>.tmp.png, io/files.atomic_path's .tmp-* of the frames, movie)
OWN_RUN = re.compile(r"run\.h5|run\.xdmf|status\.json|\..*")  # (+ temporary files)
OWN_SNAPSHOTS = re.compile(r"snapshot_\d{5}\.h5|\..*")  # a run's snapshots/ (io/hdf5.py)
OWN_FRAMES = re.compile(r"frame_\d{5}\.png|movie\.(mp4|gif)|\.tmp-.*")
# the folders it writes: name -> (the pattern of their files, their own folders)
OWN_FOLDERS = {"frames": (OWN_FRAMES, {}),
               **{key: (OWN_RUN, {"snapshots": (OWN_SNAPSHOTS, {})}) for key, _ in RUNS}}


def _not_written(path, pattern, folders, rel=""):
    """The paths under the folder `path` (relative to --out) that the demo did not write:
    all but plain files whose names match `pattern`, and the folders of `folders` holding
    only what it wrote.  A link is never the demo's (it writes none; its target may be the
    user's, and removing it would not remove what the name showed)."""
    other = []
    for name in sorted(os.listdir(path)):
        p, r = os.path.join(path, name), rel + name
        if os.path.islink(p):
            other.append(r)
        elif name in folders and os.path.isdir(p):
            other += _not_written(p, *folders[name], rel=r + "/")
        elif not (os.path.isfile(p) and pattern.fullmatch(name)):
            other.append(r)
    return other


def earlier_output(out):
    """The names in `out` that an earlier run of the demo wrote (to be replaced); SceneError
    naming --out and what is there, before anything is written, if the folder holds
    anything else (a link included)."""
    if not os.path.isdir(out):
        return []
    other = _not_written(out, OWN_FILES, OWN_FOLDERS)
    if other:
        listed = ", ".join(other[:3]) + (", ..." if len(other) > 3 else "")
        raise ts.SceneError("--out", out, f"an empty folder or one this demo wrote (this one "
                            f"holds {listed}, which the demo did not write: move them or "
                            f"choose another --out)")
    return sorted(os.listdir(out))


def parse(argv):
    ap = OneLineParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.02, help="particle spacing [m] (default 0.02)")
    ap.add_argument("--t-end", type=float, default=0.40,
                    help="end of the runs [s] from the release (keel contact at 0.3527 s; "
                         "default 0.40)")
    ap.add_argument("--out", default=os.path.join("out", "wedge_air_cushion"),
                    help="output folder (default out/wedge_air_cushion)")
    ap.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "vulkan"])
    ap.add_argument("--no-frames", action="store_true",
                    help="skip the PNG frames, the movie and the side-by-side frame")
    ap.add_argument("--scale", metavar="symmetric|log|linear",
                    help="the frames' colour scale (default symmetric about the atmosphere's "
                         "pressure; log: a symmetric logarithm, linear: min to max)")
    ap.add_argument("--linthresh", type=float, metavar="VALUE",
                    help="with --scale log: the linear part about the centre, in Pa (default "
                         "1/100 of each bar)")
    ap.add_argument("--phases", default="auto", metavar="auto|separate|together",
                    help="a colour bar per phase (auto, separate: air and water each ranged on "
                         "its own) or one for both (together)")
    return ap.parse_args(argv)


def need_matplotlib():
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        return plt
    except ImportError:
        raise SystemExit("wedge_air_cushion: the acceleration plot needs matplotlib, the "
                         "optional extra 'plot': pip install -e '.[plot]' (or pip install "
                         "matplotlib)") from None


def smooth(t, y, width):
    """Centred moving average over `width` seconds (the step is nearly uniform)."""
    if len(t) < 3:
        return y.copy()
    k = max(1, int(round(width / np.median(np.diff(t)))))
    if k <= 1:
        return y.copy()
    ker = np.ones(k) / k
    pad = np.concatenate([np.full(k // 2, y[0]), y, np.full(k - 1 - k // 2, y[-1])])
    return np.convolve(pad, ker, mode="valid")


def keel_crossing(series, body, level):
    """Time at which the body's lowest point first reaches the water level (interpolated);
    None if it never does."""
    v = body.vertices()
    ang, pos = series["angle"], series["position"]
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    y = pos[:, 1:2] + s * v[None, :, 0] + c * v[None, :, 1]
    low = y.min(axis=1)
    below = np.nonzero(low <= level)[0]
    if len(below) == 0:
        return None
    i = below[0]
    if i == 0:
        return float(series["time"][0])
    t0, t1, y0, y1 = series["time"][i - 1], series["time"][i], low[i - 1], low[i]
    return float(t0 + (level - y0) / (y1 - y0) * (t1 - t0))


def analyse(sim, scene):
    """Accelerations of the wedge and the numbers of the summary."""
    body = scene.bodies[0]
    ser = sim.bodies()[body.name]
    t = ser["time"]
    acc = ser["force"][:, 1] / body.mass            # fluid force / mass: upward deceleration
    alpha = ser["angular_acceleration"]
    acc_s = smooth(t, acc, SMOOTH)
    alpha_s = smooth(t, alpha, SMOOTH)
    out = {"time": t, "acc": acc, "alpha": alpha, "acc_s": acc_s, "alpha_s": alpha_s,
           "contact": keel_crossing(ser, body, scene.info["water_level"])}
    if len(t):
        k = int(np.argmax(acc_s))
        out["peak"], out["peak_time"] = float(acc_s[k]), float(t[k])
        out["peak_raw"] = float(acc.max())
        half = np.nonzero(acc_s >= 0.5 * acc_s[k])[0]
        out["half_time"] = float(t[half[0]]) if len(half) else None
        pre = t < scene.info["contact_time"]
        out["pre_contact_max"] = float(acc_s[pre].max()) if pre.any() else None
        out["alpha_peak"] = float(alpha_s[np.argmax(np.abs(alpha_s))])
    return out


def theory_curves(info):
    """Momentum theory for the heeled section simulated, each side at its own deadrise
    (10 -/+ 5 deg) up to its chine's wetting (analysis.impact.section_theory; docs/
    validation-cases.md, "oger2005: theory for the section simulated"): deceleration against
    time for von Karman and Wagner, and their peaks.  It is the band `taichi-sph validate`
    judges the peak against; the symmetric section's Wagner peak is what put the section's
    defaults at the paper's 0.365 s."""
    tc = info["contact_time"]
    return {name: {"t": tc + r["t"], "a": r["a"], "peak": r["peak_deceleration"],
                   "peak_time": tc + r["peak_time"]}
            for name, r in impact.section_theory(info, 0.5 * info["breadth"]).items()}


def plot(path, results, th, info, t_end, plt):
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(12, 7.5), sharex=True)
    tc = info["contact_time"]
    t_lo = max(tc - 0.008, min((r["an"]["time"][0] for r in results.values()
                                if len(r["an"]["time"])), default=tc - 0.008))
    # theory band: between von Karman and Wagner on a common time grid
    vk, wa = th["von_karman"], th["wagner"]
    tg = np.linspace(tc, min(t_end, max(vk["t"][-1], wa["t"][-1])), 400)
    a_vk = np.interp(tg, vk["t"], vk["a"], right=np.nan)
    a_wa = np.interp(tg, wa["t"], wa["a"], right=np.nan)
    ok = np.isfinite(a_vk) & np.isfinite(a_wa)
    ax1.fill_between(tg[ok], np.minimum(a_vk, a_wa)[ok], np.maximum(a_vk, a_wa)[ok],
                     color="0.85", label="momentum theory band (von Kármán – Wagner)")
    ax1.plot(vk["t"], vk["a"], color="0.55", lw=1, ls="--")
    ax1.plot(wa["t"], wa["a"], color="0.35", lw=1, ls="-.")
    for name, mk, lab in (("von_karman", "v", "von Kármán"), ("wagner", "^", "Wagner")):
        ax1.plot(th[name]["peak_time"], th[name]["peak"], mk, color="0.2", ms=8,
                 label=f"{lab} peak {th[name]['peak']:.1f} m/s² at {th[name]['peak_time']:.4f} s")
    colours = {"air": "tab:blue", "no_air": "tab:red"}
    names = {"air": "SPH, air + water", "no_air": "SPH, water only"}
    for key, r in results.items():
        an = r["an"]
        if not len(an["time"]):
            continue
        c = colours[key]
        ax1.plot(an["time"], an["acc"], color=c, lw=0.5, alpha=0.35)
        ax1.plot(an["time"], an["acc_s"], color=c, lw=1.8,
                 label=f"{names[key]} (thin: raw, thick: {SMOOTH * 1e3:.0f} ms average)")
        ax2.plot(an["time"], an["alpha"], color=c, lw=0.5, alpha=0.35)
        ax2.plot(an["time"], an["alpha_s"], color=c, lw=1.8, label=names[key])
        if an.get("half_time") is not None:
            ax1.plot(an["half_time"], 0.5 * an["peak"], "o", color=c, mfc="white", ms=6)
        if r.get("error"):
            for ax, y in ((ax1, an["acc_s"]), (ax2, an["alpha_s"])):
                ax.plot(an["time"][-1], y[-1], "x", color=c, ms=9, mew=2)
    ax1.plot([], [], "o", color="0.3", mfc="white", label="half of the run's peak (the delay "
             "is measured between these)")
    if any(r.get("error") for r in results.values()):
        ax1.plot([], [], "x", color="0.3", mew=2, label="run stopped (unstable)")
    for ax in (ax1, ax2):
        ax.axvline(tc, color="k", lw=1, ls=":")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.grid(alpha=0.3)
    ax1.text(tc, 0.02, f"keel contact {tc:.4f} s ", transform=ax1.get_xaxis_transform(),
             va="bottom", ha="right", fontsize=9)  # left of the line, clear of the band
    ax1.set_ylabel("vertical acceleration  F$_y$ / M  [m/s²]")
    ax2.set_ylabel("angular acceleration  [rad/s²]")
    ax2.set_xlabel("time from release  t  [s]")
    ax1.set_xlim(t_lo, t_end)
    ax1.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax2.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax1.set_title(f"oger2005 wedge drop (0.61 m, 5° heel), dx = {info['dx']:g} m: "
                  "accelerations with and without air", fontsize=10)
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def summary_text(results, th, info, args, wall, sensors=False):
    L = []
    tc = info["contact_time"]
    L.append(f"wedge_air_cushion: scene oger2005, dx = {args.dx:g} m, t = "
             f"{info['t0']:.4f} .. {args.t_end:.4f} s (start {GAP * 100:.0f} cm above the "
             f"water at {info['start_velocity']:.3f} m/s)")
    L.append(f"keel contact (free fall from {info['drop_height']:g} m): t = {tc:.4f} s at "
             f"{info['entry_velocity']:.3f} m/s; paper's load peak at "
             f"{info['paper_peak_time']:g} s (its section is not given)")
    L.append(f"theory (momentum, per side of the heeled section, M = {info['mass']:g} kg/m): peak "
             f"deceleration {th['von_karman']['peak']:.1f} (von Karman) .. "
             f"{th['wagner']['peak']:.1f} (Wagner) m/s^2 at t = "
             f"{th['von_karman']['peak_time']:.4f} .. {th['wagner']['peak_time']:.4f} s")
    L.append("")
    L.append(f"{'run':<8}{'particles':>10}{'steps':>8}{'wall [s]':>10}{'keel at water':>15}"
             f"{'peak F/M':>10}{'at t':>9}{'half peak':>11}{'max alpha':>11}")
    L.append(f"{'':<8}{'':>10}{'':>8}{'':>10}{'[s]':>15}{'[m/s^2]':>10}{'[s]':>9}"
             f"{'at t [s]':>11}{'[rad/s^2]':>11}")
    for key, r in results.items():
        an = r["an"]
        f = (lambda v, fmt: format(v, fmt) if v is not None else "-")
        L.append(f"{key:<8}{r['n']:>10}{r['steps']:>8}{r['wall']:>10.1f}"
                 f"{f(an.get('contact'), '.4f'):>15}{f(an.get('peak'), '.1f'):>10}"
                 f"{f(an.get('peak_time'), '.4f'):>9}{f(an.get('half_time'), '.4f'):>11}"
                 f"{f(an.get('alpha_peak'), '.0f'):>11}")
    L.append(f"(accelerations averaged over {SMOOTH * 1e3:.0f} ms; the raw peak is "
             + ", ".join(f"{k} {r['an']['peak_raw']:.1f}" for k, r in results.items()
                         if "peak_raw" in r["an"]) + " m/s^2)")
    a, m = results.get("air", {}).get("an", {}), results.get("no_air", {}).get("an", {})
    stopped = [k for k, r in results.items() if r.get("error")]
    if stopped:
        L.append("")
        L.append(f"no air-cushion delay: run {', '.join(stopped)} stopped before t_end, so "
                 f"its peak is only the largest load before it stopped")
    elif a.get("half_time") is not None and m.get("half_time") is not None:
        d = a["half_time"] - m["half_time"]
        L.append("")
        L.append(f"air-cushion delay (time to half the peak deceleration, air minus no air): "
                 f"{d * 1e3:+.2f} ms   (paper: order 1 ms, load starts later and gentler)")
        if a.get("pre_contact_max") is not None and m.get("pre_contact_max") is not None:
            pa, pm = a["pre_contact_max"], m["pre_contact_max"]
            line = f"largest load before keel contact: {pa:.2f} m/s^2 with air, {pm:.2f} without"
            if pm > 0:
                line += (f" ({(pa / pm - 1) * 100:+.0f} % with air; in both the water within "
                         f"2h of the keel loads it)")
            L.append(line)
        L.append(f"peak deceleration: {a['peak']:.1f} m/s^2 with air, {m['peak']:.1f} without "
                 f"({(a['peak'] / m['peak'] - 1) * 100:+.0f} %)")
    for key, r in results.items():
        if r.get("error"):
            L.append(f"!! run {key} stopped: {r['error']}")
    L.append("")
    L.append(f"wrote {args.out}: air/run.h5, no_air/run.h5, accelerations.png, summary.txt, "
             "summary.json"
             + ("" if args.no_frames else ", frames/ (PNG + movie), compare_*.png")
             + (", sensors.png" if sensors else "")
             + f"; total {wall:.0f} s wall")
    return "\n".join(L) + "\n"


def frame_view(scene, scale=None, phases="auto", linthresh=None):
    """The frames' view (render.Canvas keywords): 1 m x 0.4 m around the keel, pressure per
    phase (the defaults: symmetric about the background pressure, ranged on each frame);
    scale, phases and linthresh as --scale, --phases and --linthresh (render.Canvas checks
    them)."""
    x0, lvl = scene.tank.width / 2, scene.info["water_level"]
    return dict(field="pressure", roi=(x0 - 0.5, lvl - 0.16, x0 + 0.5, lvl + 0.24),
                scale=scale, phases=phases, linthresh=linthresh)


def cushion_contrast(canvas, polygons, scene):
    """How the air cushion shows on a frame just drawn by `canvas` (render.Canvas, the
    demo's frame_view): the median air pressure within 2 cm below the hull's low side (the
    5 deg heel puts one chine lower: from the keel 0.3 m towards it, the pixels one sees)
    and of the far air (0.45 m or more across, 10 cm or more above the water), their
    difference [Pa], and the difference of their colours as a fraction of the air's bar
    (1/4: over half-way from the bar's grey centre towards its purple end).  None where
    fewer than 100 pixels of either are air (after contact the gap closes)."""
    _, _, _, (i0, j0, i1, j1) = canvas.viewport(canvas.roi)
    x, y = canvas.pixel_to_world(*np.mgrid[j0:j1, i0:i1], canvas.roi)
    hull = polygons[0][:-1] if np.allclose(polygons[0][0], polygons[0][-1]) else polygons[0]
    k = int(np.argmin(hull[:, 1]))                      # the keel and its lower neighbour
    (kx, ky), chine = hull[k], min(hull[k - 1], hull[(k + 1) % len(hull)], key=lambda v: v[1])
    side = np.sign(chine[0] - kx)
    y_hull = ky + (x - kx) * (chine[1] - ky) / (chine[0] - kx)
    air = canvas.last_categories == 1                   # (pixels the hull covers are not air)
    gap = air & ((x - kx) * side > 0) & ((x - kx) * side < 0.3) & (y < y_hull) \
        & (y > y_hull - 0.02)
    far = air & (np.abs(x - kx) > 0.45) & (y > scene.info["water_level"] + 0.1)
    if gap.sum() < 100 or far.sum() < 100:
        return None
    p_gap, p_far = np.median(canvas.last_values[gap]), np.median(canvas.last_values[far])
    bar = dict(canvas.last_scales).get("air", canvas.last_scales[-1][1])  # (or the one bar)
    return {"gap": float(p_gap), "far": float(p_far), "over": float(p_gap - p_far),
            "fraction": float(bar.t(p_gap) - bar.t(p_far)), "bar": float(bar.hi),
            "gap_pixels": int(gap.sum()), "far_pixels": int(far.sum())}


def beyond_bar(canvas, phase=0):
    """The share of the visible pixels of fluid phase `phase` in the frame just drawn by
    `canvas` (render.Canvas) whose value lies beyond the ends of that phase's colour bar
    (drawn in the bar's end colour: saturated).  With the demo's ranges, set on each frame
    from its pixels, it is about the canvas's clip (1 %); a fixed range shows as more
    (after contact, the -2 .. +10 kPa the demo had before issue 14: 86 % of the water)."""
    scales = canvas.last_scales
    names = canvas.phase_names or []
    label = names[phase] if len(scales) > 1 and phase < len(names) else None
    scale = dict(scales).get(label, scales[min(phase, len(scales) - 1)][1])
    v = canvas.last_values[canvas.last_categories == phase]
    t = scale.t(v[np.isfinite(v)])
    return float(np.mean((t < 0) | (t > 1))) if t.size else 0.0


class Grab:
    """Keeps the particles (each with its volume and smoothing length), the time and the
    body outlines of the first step at or after time t (a Simulation.run frames= callable)."""

    def __init__(self, t):
        self.t, self.state = t, None

    def __call__(self, sim):
        if self.state is None and sim.time >= self.t - 1e-12:
            self._keep(sim)
        self.last = sim

    def finish(self):
        """The run ended before t: keep its last state."""
        if self.state is None and getattr(self, "last", None) is not None:
            self._keep(self.last)

    def _keep(self, sim):
        from taichi_sph.render import body_polygons, sim_particles
        self.state = (sim_particles(sim), float(sim.time), body_polygons(sim))


class Both:
    """Two frames= callables in one (bind, call, finish forwarded)."""

    def __init__(self, *parts):
        self.parts = parts

    def bind(self, sim):
        for p in self.parts:
            if hasattr(p, "bind"):
                p.bind(sim)

    def __call__(self, sim):
        for p in self.parts:
            p(sim)

    def finish(self):
        for p in self.parts:
            if hasattr(p, "finish"):
                p.finish()


def compare_frame(out, grabs, made, scale=None, phases="auto", linthresh=None):
    """compare_<t>.png: the grabbed instant with air (left) and without (right), side by
    side, the water on one colour scale (the wider of the two automatic ranges; with
    phases='together', the one bar)."""
    from taichi_sph.render import Canvas, save_png
    panels, states = [], {k: g.state for k, g in grabs.items() if g.state is not None}
    if not states:
        return None
    names = {k: [p.name for p in made[k].phases] for k in states}
    lo, hi = np.inf, -np.inf
    for key, (parts, t, polys) in states.items():   # first pass: each run's water range
        cv = Canvas(COMPARE_SIZE, phase_names=names[key],
                    **frame_view(made[key], scale, phases, linthresh))
        cv.render(parts, time=t, polygons=polys)
        a = cv.last_scales[0][1]                     # the water's (the first phase's) bar
        lo, hi = min(lo, a.lo), max(hi, a.hi)
    for key in ("air", "no_air"):
        if key not in states:
            continue
        parts, t, polys = states[key]
        together = phases == "together"  # one bar for all phases: its range, not water's
        cv = Canvas(COMPARE_SIZE, phase_names=names[key],
                    vrange=(lo, hi) if together else {0: (lo, hi)},
                    title="pressure, with air" if key == "air" else "pressure, without air",
                    **frame_view(made[key], scale, phases, linthresh))
        panels.append(cv.render(parts, time=t, polygons=polys))
    path = os.path.join(out, f"compare_{COMPARE_TIME:.4f}.png")
    gap = np.full((COMPARE_SIZE[1], COMPARE_GAP, 3), 255, np.uint8)  # the left panel's title
    save_png(np.concatenate(sum(([p, gap] for p in panels), [])[:-1], axis=1), path)  # apart
    # from the right one's time
    return path


def read_sensors(h5_path):
    """{body: (time (T,), pressure (T, S) Pa, position (S, 2) m, body frame)} of the hull
    sensors a run recorded (/bodies/<name>/sensors/pressure and position); {} if none."""
    from taichi_sph.render.frames import open_run
    out = {}
    if not os.path.isfile(h5_path):
        return out
    with open_run(h5_path) as f:
        for name, g in (f["bodies"].items() if "bodies" in f else []):
            if "sensors" in g and "pressure" in g["sensors"] and "time" in g:
                p = g["sensors"]["pressure"][()]
                pos = g["sensors"]["position"][()] if "position" in g["sensors"] else None
                t = g["time"][()][:len(p)]
                out[name] = (t, p[:len(t)], pos)
    return out


def plot_sensors(path, sensors, info, plt):
    """sensors.png: each hull sensor's pressure against time, with air (solid) and without
    (dashed), keel contact marked."""
    fig, ax = plt.subplots(figsize=(11, 5))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for key, style in (("air", "-"), ("no_air", "--")):
        for name, (t, p, pos) in sensors.get(key, {}).items():
            for k in range(p.shape[1]):
                where = f" at ({pos[k, 0]:+.2f}, {pos[k, 1]:+.2f}) m" if pos is not None else ""
                ax.plot(t, p[:, k] / 1e3, style, color=colours[k % len(colours)], lw=1.2,
                        label=f"{name} sensor {k}{where}" if key == "air" or
                        not sensors.get("air") else None)
    ax.plot([], [], "-", color="0.3", label="with air")
    ax.plot([], [], "--", color="0.3", label="without air")
    ax.axvline(info["contact_time"], color="k", lw=1, ls=":",
               label=f"keel contact (free fall) {info['contact_time']:.4f} s")
    ax.set_xlabel("time from release  t  [s]")
    ax.set_ylabel("hull pressure  [kPa]")
    ax.set_title("hull pressure sensors (body frame positions)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def main(argv=None):
    args = parse(argv)
    t_wall = time.perf_counter()
    plt = need_matplotlib()
    from taichi_sph.render import FrameRecorder, prepare_folder
    try:  # all input checked before anything is written
        if not (math.isfinite(args.dx) and args.dx > 0):  # oger2005's 0 would be its preset
            raise ts.SceneError("--dx", args.dx, "a finite spacing > 0 [m]")
        try:
            made = {key: scenes.oger2005(dx=args.dx, air=air, gap=GAP, t_end=args.t_end)
                    for key, air in RUNS}
            for sc in made.values():
                if not (math.isfinite(args.t_end) and args.t_end > sc.info["t0"]):  # named
                    raise ts.SceneError("--t-end", args.t_end,  # as the demo's flag
                                        f"a finite time after the start t0 = "
                                        f"{sc.info['t0']:.4f} s")
                sc.validate()
                check_memory(sc)    # a spacing the memory holds, before anything is written
        except ts.SceneError as e:  # a scene the spacing does not fit (too coarse, or too
            if e.parameter.startswith(("bodies", "dx", "tank", "zones")):  # fine for the
                raise ts.SceneError("--dx", args.dx, f"a spacing the scene fits ({e})") \
                    from None  # memory; --dx 0.2 named zones[impact].dx)
            raise
        from taichi_sph.render import Canvas
        try:
            if args.linthresh is not None and args.scale != "log":
                raise ts.SceneError("--linthresh", args.linthresh, "a value with --scale log "
                                    "(the log scale's linear part; the other scales have none)")
            Canvas(FRAME_SIZE, **frame_view(made["air"], args.scale, args.phases,
                                            args.linthresh))  # checks them, named as the
        except ts.SceneError as e:  # demo's flags
            if e.parameter in ("scale", "phases", "linthresh"):
                raise ts.SceneError("--" + e.parameter, e.value, e.allowed) from None
            raise
        try:  # an arch the machine lacks (cuda without a CUDA device): before --out is made
            ts.init(args.arch)
        except ts.SceneError as e:
            raise ts.SceneError("--arch", e.value, e.allowed) from None
        replaced = earlier_output(args.out)  # a folder of the user's: refused
        prepare_folder(args.out, "--out")
    except ts.SceneError as e:
        print(f"wedge_air_cushion: error: {e}", file=sys.stderr)
        return 2
    for name in replaced:  # an earlier run's output, all of it: nothing stale stays
        path = os.path.join(args.out, name)
        shutil.rmtree(path) if os.path.isdir(path) else os.remove(path)
    results, grabs = {}, {}
    progress = sys.stderr.isatty()
    for key, air in RUNS:
        scene = made[key]
        sim = ts.Simulation(scene, arch=args.arch)
        frames = None
        if not args.no_frames:
            grab = Grab(COMPARE_TIME)
            frames = grab if not air else Both(grab, FrameRecorder(
                os.path.join(args.out, "frames"), FRAME_INTERVAL, size=FRAME_SIZE,
                **frame_view(scene, args.scale, args.phases, args.linthresh)))
            grabs[key] = grab
        print(f"{key}: {sim.solver.n} particles "
              f"({', '.join(f'{v} {k}' for k, v in sim.info['per_phase'].items())}), "
              f"t = {sim.time:.4f} .. {args.t_end:.4f} s", flush=True)
        err = None
        try:
            sim.run(out=os.path.join(args.out, key), frames=frames, progress=progress,
                    overwrite=True)  # a demo re-run replaces its own output
        except ts.SimulationError as e:
            err = str(e)
            print(f"{key}: run stopped: {e}", file=sys.stderr)
        if key in grabs:
            grabs[key].finish()  # (again: a no-op unless the run stopped early)
        results[key] = {"an": analyse(sim, scene), "n": sim.solver.n, "steps": sim.steps,
                        "wall": sim.wall_seconds, "error": err}
    info = dict(made["air"].info, dx=args.dx, mass=made["air"].bodies[0].mass,
                start_velocity=-made["air"].bodies[0].velocity[1])
    th = theory_curves(info)
    if grabs:
        compare_frame(args.out, grabs, made, args.scale, args.phases, args.linthresh)
    sensors = {key: read_sensors(os.path.join(args.out, key, "run.h5")) for key, _ in RUNS}
    if any(sensors.values()):
        plot_sensors(os.path.join(args.out, "sensors.png"), sensors, info, plt)
        results_sensors = True
    else:
        results_sensors = False
    plot(os.path.join(args.out, "accelerations.png"), results, th, info, args.t_end, plt)
    text = summary_text(results, th, info, args, time.perf_counter() - t_wall,
                        sensors=results_sensors)
    with open(os.path.join(args.out, "summary.txt"), "w") as f:
        f.write(text)
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump({k: {n: v for n, v in r["an"].items() if not isinstance(v, np.ndarray)}
                   | {"error": r["error"], "steps": r["steps"], "particles": r["n"]}
                   for k, r in results.items()}, f, indent=1)
    print(text, end="")
    return 3 if any(r["error"] for r in results.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
