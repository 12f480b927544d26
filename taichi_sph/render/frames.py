"""Offscreen frames: particles drawn by a Taichi kernel into a pixel buffer, headless (no
display, no GPU, no system fonts), saved as PNG; frame sequences during a run; GIF / MP4.

    img = Canvas(size=(1280, 720), field="pressure", roi=(0, 0, 2, 1), dx=0.02).render(
        sim.particles(), time=sim.time, polygons=[wedge_xy])       # (H, W, 3) uint8
    save_png(img, "frame.png")

    sim.run(out="runs/db", frames=0.01)           # runs/db/frames/frame_00000.png ... movie.gif
    sim.run(out="runs/db", frames=FrameRecorder("runs/db/frames", 0.01, roi=(...), ...))
    render_run("runs/db")                          # frames of every snapshot of runs/db/run.h5

What a frame shows: fluid particles coloured by a field through a perceptual colormap (viridis,
lookup table below, luminance strictly increasing) with a colour bar and its value range; the
time; fluid particles at a free surface or an interface between two fluid phases in black (the
paper's Fig. 3); wall particles grey; body particles orange-red; body outlines (polygons in world
coordinates) in black, filled with the body colour.  The region of interest (roi, world coordinates) keeps its aspect ratio
inside the image.  A particle is a disc of radius 0.75 dx in pixels (at least the pixel it lies
in); where discs overlap, the pixel goes to the highest layer (wall < fluid < free surface <
body), then to the nearest particle centre, then to the larger particle index: a rule decided
by an integer atomic_max, so the same input gives the same bytes whatever the thread schedule.
"""
import glob
import math
import os
import re
import shutil
import struct
import tempfile
import time as _time
import zlib

import numpy as np
import taichi as ti

from ..core import kernel, runtime
from ..core.errors import SceneError
from ..core.kinds import BODY, FLUID, WALL

# ----------------------------------------------------------------------------- colours
# viridis (van der Walt & Smith, CC0), 33 samples; interpolated to 256 entries below
_VIRIDIS = ("440154 470d60 48186a 482374 472d7b 453781 424086 3e4989 3b528b 375b8d 33638d "
            "2f6b8e 2c728e 297a8e 26828e 23898e 21918c 1f988b 1fa088 22a785 28ae80 32b67a "
            "3fbc73 4ec36b 5ec962 70cf57 84d44b 98d83e addc30 c2df23 d8e219 ece51b fde725")

WHITE = (255, 255, 255)
BLACK = (0, 0, 0)
WALL_GREY = (160, 160, 160)
BODY_COLOUR = (222, 96, 52)
NAN_COLOUR = (255, 0, 255)
FRAME_GREY = (200, 200, 200)

# draw layers, lowest first
LAYER_WALL, LAYER_FLUID, LAYER_SURFACE, LAYER_BODY = 0, 1, 2, 3


def luminance(rgb):
    """Relative luminance (Rec. 709, linear light) of sRGB colours, shape (..., 3) in 0..255."""
    c = np.asarray(rgb, dtype=float) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return lin @ np.array([0.2126, 0.7152, 0.0722])


def _build_lut():
    anchors = np.array([[int(h[k:k + 2], 16) for k in (0, 2, 4)] for h in _VIRIDIS.split()],
                       dtype=float)
    t = np.linspace(0.0, len(anchors) - 1.0, 256)
    lut = np.stack([np.interp(t, np.arange(len(anchors)), anchors[:, c]) for c in range(3)], 1)
    lut = np.round(lut).astype(np.int64)
    # 8-bit rounding can make neighbouring entries' luminance tie or dip by a hair: lift the
    # green of the later entry by one unit at a time until luminance strictly increases
    for i in range(1, len(lut)):
        while luminance(lut[i]) <= luminance(lut[i - 1]):
            lut[i, 1] += 1
    return lut.astype(np.uint8)


LUT = _build_lut()  # (256, 3) uint8: colormap(0) = LUT[0] ... colormap(1) = LUT[255]


def colormap(t):
    """Colours (..., 3) uint8 of values t in [0, 1] (clipped); NaN gives magenta."""
    t = np.asarray(t, dtype=float)
    bad = ~np.isfinite(t)
    idx = np.clip(np.round(np.nan_to_num(t) * 255.0), 0, 255).astype(np.int64)
    out = LUT[idx]
    out[bad] = NAN_COLOUR
    return out


# ----------------------------------------------------------------------------- tiny font
# 5 x 8 bitmap glyphs drawn for this file (rows top to bottom; row 7 holds descenders)
_GLYPHS = {
    " ": "..... ..... ..... ..... ..... ..... .....",
    "0": ".###. #...# #..## #.#.# ##..# #...# .###.",
    "1": "..#.. .##.. ..#.. ..#.. ..#.. ..#.. .###.",
    "2": ".###. #...# ....# ...#. ..#.. .#... #####",
    "3": "####. ....# ....# .###. ....# ....# ####.",
    "4": "...#. ..##. .#.#. #..#. ##### ...#. ...#.",
    "5": "##### #.... ####. ....# ....# #...# .###.",
    "6": "..##. .#... #.... ####. #...# #...# .###.",
    "7": "##### ....# ...#. ..#.. .#... .#... .#...",
    "8": ".###. #...# #...# .###. #...# #...# .###.",
    "9": ".###. #...# #...# .#### ....# ...#. .##..",
    "a": "..... ..... .###. ....# .#### #...# .####",
    "b": "#.... #.... #.##. ##..# #...# #...# ####.",
    "c": "..... ..... .###. #.... #.... #...# .###.",
    "d": "....# ....# .##.# #..## #...# #...# .####",
    "e": "..... ..... .###. #...# ##### #.... .###.",
    "f": "..##. .#..# .#... ###.. .#... .#... .#...",
    "g": "..... ..... .#### #...# #...# .#### ....# .###.",
    "h": "#.... #.... #.##. ##..# #...# #...# #...#",
    "i": "..#.. ..... .##.. ..#.. ..#.. ..#.. .###.",
    "j": "...#. ..... ..##. ...#. ...#. ...#. #..#. .##..",
    "k": "#.... #.... #..#. #.#.. ##... #.#.. #..#.",
    "l": ".##.. ..#.. ..#.. ..#.. ..#.. ..#.. .###.",
    "m": "..... ..... ##.#. #.#.# #.#.# #...# #...#",
    "n": "..... ..... #.##. ##..# #...# #...# #...#",
    "o": "..... ..... .###. #...# #...# #...# .###.",
    "p": "..... ..... ####. #...# #...# ####. #.... #....",
    "q": "..... ..... .#### #...# #...# .#### ....# ....#",
    "r": "..... ..... #.##. ##..# #.... #.... #....",
    "s": "..... ..... .###. #.... .###. ....# ####.",
    "t": ".#... .#... ###.. .#... .#... .#..# ..##.",
    "u": "..... ..... #...# #...# #...# #..## .##.#",
    "v": "..... ..... #...# #...# #...# .#.#. ..#..",
    "w": "..... ..... #...# #...# #.#.# #.#.# .#.#.",
    "x": "..... ..... #...# .#.#. ..#.. .#.#. #...#",
    "y": "..... ..... #...# #...# #...# .#### ....# .###.",
    "z": "..... ..... ##### ...#. ..#.. .#... #####",
    "A": ".###. #...# #...# ##### #...# #...# #...#",
    "B": "####. #...# #...# ####. #...# #...# ####.",
    "C": ".###. #...# #.... #.... #.... #...# .###.",
    "D": "####. #...# #...# #...# #...# #...# ####.",
    "E": "##### #.... #.... ####. #.... #.... #####",
    "F": "##### #.... #.... ####. #.... #.... #....",
    "G": ".###. #...# #.... #.### #...# #...# .####",
    "H": "#...# #...# #...# ##### #...# #...# #...#",
    "I": ".###. ..#.. ..#.. ..#.. ..#.. ..#.. .###.",
    "J": "..### ...#. ...#. ...#. ...#. #..#. .##..",
    "K": "#...# #..#. #.#.. ##... #.#.. #..#. #...#",
    "L": "#.... #.... #.... #.... #.... #.... #####",
    "M": "#...# ##.## #.#.# #.#.# #...# #...# #...#",
    "N": "#...# #...# ##..# #.#.# #..## #...# #...#",
    "O": ".###. #...# #...# #...# #...# #...# .###.",
    "P": "####. #...# #...# ####. #.... #.... #....",
    "Q": ".###. #...# #...# #...# #.#.# #..#. .##.#",
    "R": "####. #...# #...# ####. #.#.. #..#. #...#",
    "S": ".#### #.... #.... .###. ....# ....# ####.",
    "T": "##### ..#.. ..#.. ..#.. ..#.. ..#.. ..#..",
    "U": "#...# #...# #...# #...# #...# #...# .###.",
    "V": "#...# #...# #...# #...# #...# .#.#. ..#..",
    "W": "#...# #...# #...# #.#.# #.#.# #.#.# .#.#.",
    "X": "#...# #...# .#.#. ..#.. .#.#. #...# #...#",
    "Y": "#...# #...# .#.#. ..#.. ..#.. ..#.. ..#..",
    "Z": "##### ....# ...#. ..#.. .#... #.... #####",
    ".": "..... ..... ..... ..... ..... .##.. .##..",
    ",": "..... ..... ..... ..... ..... .##.. ..#.. .#...",
    "-": "..... ..... ..... ##### ..... ..... .....",
    "+": "..... ..#.. ..#.. ##### ..#.. ..#.. .....",
    "=": "..... ..... ##### ..... ##### ..... .....",
    "/": "....# ....# ...#. ..#.. .#... #.... #....",
    "[": ".###. .#... .#... .#... .#... .#... .###.",
    "]": ".###. ...#. ...#. ...#. ...#. ...#. .###.",
    "(": "...#. ..#.. .#... .#... .#... ..#.. ...#.",
    ")": ".#... ..#.. ...#. ...#. ...#. ..#.. .#...",
    ":": "..... .##.. .##.. ..... .##.. .##.. .....",
    "^": "..#.. .#.#. #...# ..... ..... ..... .....",
    "_": "..... ..... ..... ..... ..... ..... .....  #####",
    "|": "..#.. ..#.. ..#.. ..#.. ..#.. ..#.. ..#..",
    "<": "...#. ..#.. .#... #.... .#... ..#.. ...#.",
    ">": ".#... ..#.. ...#. ....# ...#. ..#.. .#...",
    "*": "..... ..#.. #.#.# .###. #.#.# ..#.. .....",
    "%": "##..# ##.#. ...#. ..#.. .#... .#.## #..##",
    "?": ".###. #...# ....# ...#. ..#.. ..... ..#..",
}
GLYPH_W, GLYPH_H = 5, 8


def _glyph(ch):
    rows = _GLYPHS.get(ch, _GLYPHS["?"]).split()
    rows = rows + ["....."] * (GLYPH_H - len(rows))
    return np.array([[c == "#" for c in r] for r in rows], dtype=bool)


_GLYPH_CACHE = {}


def text_mask(text, scale=1):
    """Boolean mask (8 scale, 6 scale len(text)) of `text` in the built-in font."""
    cols = []
    for ch in text:
        if ch not in _GLYPH_CACHE:
            _GLYPH_CACHE[ch] = _glyph(ch)
        cols.append(_GLYPH_CACHE[ch])
        cols.append(np.zeros((GLYPH_H, 1), bool))
    m = np.concatenate(cols, axis=1) if cols else np.zeros((GLYPH_H, 0), bool)
    return np.kron(m, np.ones((scale, scale), bool)).astype(bool)


def draw_text(img, text, x, y, colour=BLACK, scale=1, anchor="left"):
    """Stamp `text` with its top-left corner at pixel (x, y) (anchor right: top-right)."""
    m = text_mask(text, scale)
    h, w = m.shape
    if anchor == "right":
        x -= w
    x, y = int(round(x)), int(round(y))
    H, W = img.shape[:2]
    x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + w, W), min(y + h, H)
    if x1 <= x0 or y1 <= y0:
        return
    sub = m[y0 - y:y1 - y, x0 - x:x1 - x]
    img[y0:y1, x0:x1][sub] = colour


def format_value(v):
    """Compact label for a colour-bar end: at most 10 characters."""
    if not math.isfinite(v):
        return str(v)
    a = abs(v)
    if a != 0 and (a >= 1e5 or a < 1e-3):
        return f"{v:.2e}"
    if a >= 1e3:
        return f"{v:.0f}"
    return f"{v:.4g}"


# ----------------------------------------------------------------------------- fields
UNITS = {"pressure": "Pa", "density": "kg/m^3", "velocity": "m/s", "speed": "m/s",
         "velocity_x": "m/s", "velocity_y": "m/s", "position": "m", "position_x": "m",
         "position_y": "m", "mass": "kg/m", "phase": "", "kind": ""}
FIELDS = ("pressure", "density", "speed", "velocity", "velocity_x", "velocity_y", "position",
          "position_x", "position_y", "mass", "phase", "kind")


def field_names(particles):
    """Field names one can colour by, for a particle dict (snapshot or Simulation.particles())."""
    names = []
    for k, a in particles.items():
        a = np.asarray(a)
        if a.ndim == 1:
            names.append(k)
        elif a.ndim == 2 and a.shape[1] == 2:
            names += [k, k + "_x", k + "_y"]
    if "velocity" in particles:
        names.append("speed")
    return names


def field_values(particles, name):
    """The scalar to colour by: a 1-D dataset, |v| of a vector one (velocity: its magnitude),
    one component (velocity_x, position_y, ...), or speed = |velocity|."""
    src = "velocity" if name == "speed" else name
    comp = None
    if src not in particles and re.fullmatch(r".+_[xy]", src) and src[:-2] in particles:
        src, comp = src[:-2], "xy".index(src[-1])
    if src not in particles:
        raise SceneError("field", name, f"one of {sorted(set(field_names(particles)))}")
    a = np.asarray(particles[src])
    if a.ndim == 1 and comp is None:
        return a.astype(np.float64)
    if a.ndim == 2 and a.shape[1] == 2:
        if comp is not None:
            return a[:, comp].astype(np.float64)
        return np.hypot(a[:, 0].astype(np.float64), a[:, 1].astype(np.float64))
    raise SceneError("field", name, f"one of {sorted(set(field_names(particles)))}")


def check_field(name, particles=None):
    """SceneError unless `name` can be drawn (from `particles`, or the snapshot's fields)."""
    if particles is not None:
        field_values({k: v[:1] for k, v in particles.items()}, name)
    elif not isinstance(name, str) or name not in FIELDS:
        raise SceneError("field", name, f"one of {sorted(FIELDS)}")


def check_roi(roi, positions=None):
    """SceneError unless roi = (x0, y0, x1, y1) has finite x0 < x1, y0 < y1 and (when
    positions are given) overlaps their bounding box (an roi may be empty of particles for a
    while, such as the air a jet will cross, but not lie outside the tank altogether)."""
    if roi is None:
        return None
    try:
        r = tuple(float(v) for v in roi)
    except (TypeError, ValueError):
        raise SceneError("roi", roi, "four numbers (x0, y0, x1, y1) [m]") from None
    if len(r) != 4 or not all(math.isfinite(v) for v in r):
        raise SceneError("roi", roi, "four finite numbers (x0, y0, x1, y1) [m]")
    if not (r[2] > r[0] and r[3] > r[1]):
        raise SceneError("roi", roi, "a region of non-zero area: x0 < x1 and y0 < y1 [m]")
    if positions is not None and len(positions):
        x = np.asarray(positions)
        lo, hi = x.min(axis=0), x.max(axis=0)
        if r[2] < lo[0] or r[0] > hi[0] or r[3] < lo[1] or r[1] > hi[1]:
            raise SceneError("roi", roi, "a region that overlaps the particles (this one is "
                             f"empty: they span x {lo[0]:.4g}..{hi[0]:.4g}, "
                             f"y {lo[1]:.4g}..{hi[1]:.4g} m)")
    return r


def check_size(size):
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise SceneError("size", size, "two integers (width, height) in pixels") from None
    if w < 160 or h < 90 or w > 16384 or h > 16384:
        raise SceneError("size", size, "width 160..16384 and height 90..16384 pixels")
    return w, h


def estimate_dx(particles):
    """Particle spacing from a snapshot: median sqrt(mass / density) of fluid particles."""
    kind = np.asarray(particles.get("kind", np.zeros(len(particles["position"]), int)))
    m = np.asarray(particles.get("mass", []), float)
    r = np.asarray(particles.get("density", []), float)
    if len(m) == len(kind) and len(r) == len(kind):
        ok = (kind == FLUID) & (m > 0) & (r > 0)
        if ok.any():
            return float(np.median(np.sqrt(m[ok] / r[ok])))
    raise SceneError("dx", None, "a particle spacing > 0 (the snapshot has no fluid mass and "
                     "density to estimate it from)")


# ----------------------------------------------------------------------------- kernels
@ti.kernel
def _interface_sums(x: ti.types.ndarray(dtype=ti.f64, ndim=2),
                    vol: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    phase: ti.types.ndarray(dtype=ti.i32, ndim=1),
                    kind: ti.types.ndarray(dtype=ti.i32, ndim=1),
                    rho: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    cstart: ti.types.ndarray(dtype=ti.i32, ndim=1),
                    cend: ti.types.ndarray(dtype=ti.i32, ndim=1),
                    nx: ti.i32, ny: ti.i32, lox: ti.f64, loy: ti.f64, cell: ti.f64, h: ti.f64,
                    tot: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    oth: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    othrho: ti.types.ndarray(dtype=ti.f64, ndim=1),
                    nearb: ti.types.ndarray(dtype=ti.i32, ndim=1)):
    """Per fluid particle (particles sorted by cell): Shepard sum sum_j V_j W_ij, the part of it
    from other fluid phases, that part weighted by rho_j, and whether a body particle lies
    within 2h.  Serial sums per particle."""
    for i in range(x.shape[0]):
        s = ti.cast(0.0, ti.f64)
        o = ti.cast(0.0, ti.f64)
        orho = ti.cast(0.0, ti.f64)
        nb = 0
        if phase[i] >= 0:
            xi, yi = x[i, 0], x[i, 1]
            cx = ti.min(ti.max(ti.cast(ti.floor((xi - lox) / cell), ti.i32), 0), nx - 1)
            cy = ti.min(ti.max(ti.cast(ti.floor((yi - loy) / cell), ti.i32), 0), ny - 1)
            for dy in range(-1, 2):
                for dxc in range(-1, 2):
                    ix, iy = cx + dxc, cy + dy
                    if 0 <= ix < nx and 0 <= iy < ny:
                        c = iy * nx + ix
                        for j in range(cstart[c], cend[c]):
                            rx, ry = xi - x[j, 0], yi - x[j, 1]
                            r = ti.sqrt(rx * rx + ry * ry)
                            if r < 2.0 * h:
                                if kind[j] == BODY:
                                    nb = 1
                                wj = kernel.w(r, h) * vol[j]
                                s += wj
                                if phase[j] >= 0 and phase[j] != phase[i]:
                                    o += wj
                                    orho += wj * rho[j]
        tot[i] = s
        oth[i] = o
        othrho[i] = orho
        nearb[i] = nb


@ti.kernel
def _splat(px: ti.types.ndarray(dtype=ti.f32, ndim=1), py: ti.types.ndarray(dtype=ti.f32, ndim=1),
           layer: ti.types.ndarray(dtype=ti.i32, ndim=1), rad: ti.f32,
           keys: ti.types.ndarray(dtype=ti.i64, ndim=2),
           x0: ti.i32, y0: ti.i32, x1: ti.i32, y1: ti.i32):
    """Each particle writes key = layer | closeness | index into the pixels of its disc, by
    atomic_max: the winner of a pixel does not depend on the order the threads run in."""
    r2 = rad * rad
    for k in range(px.shape[0]):
        if layer[k] >= 0:
            cx, cy = px[k], py[k]
            ic = ti.cast(ti.floor(cx), ti.i32)
            jc = ti.cast(ti.floor(cy), ti.i32)
            i0 = ti.max(ti.cast(ti.floor(cx - rad), ti.i32), x0)
            i1 = ti.min(ti.cast(ti.floor(cx + rad), ti.i32), x1 - 1)
            j0 = ti.max(ti.cast(ti.floor(cy - rad), ti.i32), y0)
            j1 = ti.min(ti.cast(ti.floor(cy + rad), ti.i32), y1 - 1)
            for j in range(j0, j1 + 1):
                for i in range(i0, i1 + 1):
                    ex = ti.cast(i, ti.f32) + 0.5 - cx
                    ey = ti.cast(j, ti.f32) + 0.5 - cy
                    d2 = ex * ex + ey * ey
                    if d2 <= r2 or (i == ic and j == jc):
                        close = ti.max(0, 65535 - ti.cast(ti.min(d2 / r2, 1.0) * 65535.0, ti.i32))
                        key = ((ti.cast(layer[k], ti.i64) << 56) | (ti.cast(close, ti.i64) << 40)
                               | ti.cast(k, ti.i64))
                        ti.atomic_max(keys[j, i], key)


@ti.kernel
def _resolve(keys: ti.types.ndarray(dtype=ti.i64, ndim=2),
             colours: ti.types.ndarray(dtype=ti.u8, ndim=2),
             img: ti.types.ndarray(dtype=ti.u8, ndim=3),
             x0: ti.i32, y0: ti.i32, x1: ti.i32, y1: ti.i32):
    """Pixel colour = colour of the particle that won the pixel (background where none)."""
    for j, i in ti.ndrange((y0, y1), (x0, x1)):
        key = keys[j, i]
        if key >= 0:
            k = ti.cast(key - ((key >> 40) << 40), ti.i32)
            for c in ti.static(range(3)):
                img[j, i, c] = colours[k, c]


@ti.kernel
def _polygon(img: ti.types.ndarray(dtype=ti.u8, ndim=3),
             seg: ti.types.ndarray(dtype=ti.f32, ndim=2), half: ti.f32, fill: ti.i32,
             fr: ti.i32, fg: ti.i32, fb: ti.i32,
             x0: ti.i32, y0: ti.i32, x1: ti.i32, y1: ti.i32):
    """One closed polygon given by its edges (ax, ay, bx, by) in pixels: pixels whose centre
    lies within `half` of an edge turn black; with fill, those inside (even-odd rule) take
    the fill colour."""
    h2 = half * half
    for j, i in ti.ndrange((y0, y1), (x0, x1)):
        qx = ti.cast(i, ti.f32) + 0.5
        qy = ti.cast(j, ti.f32) + 0.5
        edge = 0
        inside = 0
        for s in range(seg.shape[0]):
            ax, ay, bx, by = seg[s, 0], seg[s, 1], seg[s, 2], seg[s, 3]
            ux, uy = bx - ax, by - ay
            l2 = ux * ux + uy * uy
            t = 0.0
            if l2 > 0:
                t = ti.min(ti.max(((qx - ax) * ux + (qy - ay) * uy) / l2, 0.0), 1.0)
            ex, ey = qx - ax - t * ux, qy - ay - t * uy
            if ex * ex + ey * ey <= h2:
                edge = 1
            if (ay > qy) != (by > qy):
                if qx < ax + (qy - ay) / (by - ay) * ux:
                    inside = 1 - inside
        if edge == 1:
            for c in ti.static(range(3)):
                img[j, i, c] = ti.cast(0, ti.u8)
        elif fill == 1 and inside == 1:
            img[j, i, 0] = ti.cast(fr, ti.u8)
            img[j, i, 1] = ti.cast(fg, ti.u8)
            img[j, i, 2] = ti.cast(fb, ti.u8)


def _ensure_taichi():
    if runtime.initialised_arch() is None:
        runtime.init("cpu")


# ----------------------------------------------------------------------------- interface
def _lattice_shepard(h_over_dx):
    """Shepard sum sum_j dx^2 W(|x_j|, h) of a full square lattice (the bulk value)."""
    n = int(math.ceil(2.0 * h_over_dx)) + 1
    k = np.arange(-n, n + 1, dtype=float)
    X, Y = np.meshgrid(k, k)
    return float(kernel.w_np(np.hypot(X, Y), h_over_dx).sum())


def detect_interface(position, phase, kind, dx, h=None, density=None,
                     surface_threshold=0.9, mix_threshold=0.1, side="heavier"):
    """Boolean mask of the fluid particles at a free surface or an interface between phases.

    Over the kernel support (2h) of each fluid particle i, with V_j = dx^2 for every particle
    (a kernel-weighted neighbour count: with V_j = m_j / rho_j the compressed air of an air
    cushion would read as deficient):
      free surface: sum_j V_j W_ij < surface_threshold * (the same sum on a full lattice)
                    (a flat surface row has 0.76 at h = 1.33 dx, the row below it 0.99),
                    except within 2h of a body particle: bodies are sampled on their own
                    ring with a gap to the fluid lattice, which is not a free surface;
      interface:    the share of that sum carried by other fluid phases > mix_threshold
                    (0.24 on the first row of a flat interface, 0.01 on the second;
                    mix_threshold=0 marks every particle with another phase within 2h).
    side='heavier' marks only the denser side of an interface (the water surface, not the air
    above it: needs density); side='both' marks both sides.
    """
    x = np.ascontiguousarray(np.asarray(position, dtype=np.float64).reshape(-1, 2))
    n = len(x)
    phase = np.asarray(phase).astype(np.int32).reshape(-1)
    kind = np.asarray(kind).astype(np.int32).reshape(-1)
    if len(phase) != n or len(kind) != n:
        raise SceneError("phase/kind", (len(phase), len(kind)), f"arrays of length {n}")
    if not (isinstance(dx, (int, float, np.floating)) and math.isfinite(dx) and dx > 0):
        raise SceneError("dx", dx, "a particle spacing > 0 [m]")
    h = 1.33 * dx if h is None else float(h)
    if not (math.isfinite(h) and h > 0):
        raise SceneError("h", h, "a smoothing length > 0 [m]")
    if side not in ("heavier", "both"):
        raise SceneError("side", side, "'heavier' or 'both'")
    if n == 0:
        return np.zeros(0, bool)
    fluid = (kind == FLUID) & (phase >= 0)
    phase = np.where(fluid, phase, -1).astype(np.int32)
    vol = np.full(n, dx * dx)
    rho = np.zeros(n)
    if density is not None:
        rho = np.asarray(density, dtype=np.float64).reshape(-1)
        if len(rho) != n:
            raise SceneError("density", f"{len(rho)} values", f"an array of length {n}")
    _ensure_taichi()
    cell = 2.0 * h
    lo = x.min(axis=0) - 1e-9
    nxy = np.maximum(np.ceil((x.max(axis=0) - lo) / cell).astype(np.int64), 1)
    nx, ny = int(nxy[0]), int(nxy[1])
    if nx * ny > 64 * n + 1024:  # very sparse: coarser cells keep the cell arrays small
        cell *= math.sqrt(nx * ny / (64.0 * n + 1024))
        nxy = np.maximum(np.ceil((x.max(axis=0) - lo) / cell).astype(np.int64), 1)
        nx, ny = int(nxy[0]), int(nxy[1])
    ij = np.minimum(((x - lo) / cell).astype(np.int64), [nx - 1, ny - 1])
    cid = ij[:, 1] * nx + ij[:, 0]
    order = np.argsort(cid, kind="stable")
    cs = np.searchsorted(cid[order], np.arange(nx * ny), side="left").astype(np.int32)
    ce = np.searchsorted(cid[order], np.arange(nx * ny), side="right").astype(np.int32)
    tot, oth, othrho = np.zeros(n), np.zeros(n), np.zeros(n)
    nearb = np.zeros(n, np.int32)
    _interface_sums(np.ascontiguousarray(x[order]), np.ascontiguousarray(vol[order]),
                    np.ascontiguousarray(phase[order]), np.ascontiguousarray(kind[order]),
                    np.ascontiguousarray(rho[order]), cs, ce, nx, ny, float(lo[0]),
                    float(lo[1]), float(cell), h, tot, oth, othrho, nearb)
    inv = np.empty(n, np.int64)
    inv[order] = np.arange(n)
    tot, oth, othrho, nearb = tot[inv], oth[inv], othrho[inv], nearb[inv]
    ref = _lattice_shepard(h / dx)
    surface = fluid & (tot < surface_threshold * ref) & (nearb == 0)
    share = np.where(tot > 0, oth / np.where(tot > 0, tot, 1.0), 0.0)
    mixed = fluid & (oth > 0) & (share > mix_threshold)
    if side == "heavier" and density is not None:
        other_rho = np.where(oth > 0, othrho / np.where(oth > 0, oth, 1.0), 0.0)
        mixed &= other_rho < rho
    return surface | mixed


# ----------------------------------------------------------------------------- canvas
class Canvas:
    """Draws particle snapshots into (H, W, 3) uint8 images.

    size: (width, height) in pixels; field: what colours the fluid (see FIELDS; any 1-D
    dataset of the snapshot works too); roi: (x0, y0, x1, y1) in metres, None for the
    particles' bounding box; vrange: (vmin, vmax), None for min..max of the fluid particles in
    the roi at each frame; dx: particle spacing (None: estimated from mass / density); h:
    smoothing length for the interface detection (None: 1.33 dx); interface: draw free-surface /
    interface particles in black (True) or not (False), or a boolean mask per particle;
    fill_bodies: polygons given to render() are filled with the body colour (else outline only).
    """

    def __init__(self, size=(1280, 720), field="pressure", roi=None, vrange=None, dx=None,
                 h=None, interface=True, title=None, fill_bodies=True):
        self.width, self.height = check_size(size)
        if not isinstance(field, str) or not field:
            raise SceneError("field", field, f"a field name, e.g. one of {sorted(FIELDS)}")
        self.field = field
        self.roi = check_roi(roi)
        self.vrange = _check_vrange(vrange)
        if dx is not None and not (isinstance(dx, (int, float)) and math.isfinite(dx) and dx > 0):
            raise SceneError("dx", dx, "a particle spacing > 0 [m]")
        self.dx, self.h = dx, h
        self.interface = interface
        self.title = title
        self.fill_bodies = fill_bodies
        s = max(1, int(round(self.height / 360)))
        self.text_scale = s
        self.char_w, self.char_h = (GLYPH_W + 1) * s, GLYPH_H * s
        self.pad = 4 * s
        self.top = self.char_h + 3 * self.pad
        self.bar_w = 2 * self.char_w
        self.panel_w = self.pad + self.bar_w + 2 * s + 3 * s + 10 * self.char_w + self.pad
        if self.width - self.panel_w < 64 or self.height - self.top < 48:
            raise SceneError("size", size, f"at least {self.panel_w + 64} x {self.top + 48} "
                             "pixels (room for the colour bar and the labels)")
        self.last_range = None

    # -------------------------------------------------------------- geometry
    def viewport(self, roi):
        """(scale [px/m], ox, oy, (i0, j0, i1, j1)) for a roi: x_px = ox + (x - x0) scale,
        y_px = oy + (y1 - y) scale, inside the integer pixel box."""
        x0, y0, x1, y1 = roi
        ax0, ay0 = self.pad, self.top
        aw = self.width - self.panel_w - 2 * self.pad
        ah = self.height - self.top - self.pad
        scale = min(aw / (x1 - x0), ah / (y1 - y0))
        vw, vh = (x1 - x0) * scale, (y1 - y0) * scale
        ox = ax0 + 0.5 * (aw - vw)
        oy = ay0 + 0.5 * (ah - vh)
        box = (int(math.floor(ox)), int(math.floor(oy)),
               min(int(math.ceil(ox + vw)), self.width), min(int(math.ceil(oy + vh)), self.height))
        return scale, ox, oy, box

    def world_to_pixel(self, xy, roi):
        """Pixel coordinates (column, row; floats) of world points (..., 2) for this roi."""
        scale, ox, oy, _ = self.viewport(roi)
        xy = np.asarray(xy, dtype=float)
        return np.stack([ox + (xy[..., 0] - roi[0]) * scale,
                         oy + (roi[3] - xy[..., 1]) * scale], axis=-1)

    def auto_roi(self, position):
        x = np.asarray(position, dtype=float)
        lo, hi = x.min(axis=0), x.max(axis=0)
        span = np.maximum(hi - lo, 1e-9)
        m = 0.01 * span.max()
        return (float(lo[0] - m), float(lo[1] - m), float(hi[0] + m), float(hi[1] + m))

    # -------------------------------------------------------------- drawing
    def render(self, particles, time=None, polygons=None, roi=None, vrange=None):
        """The frame of a snapshot dict (position, kind, phase and the field; density tells
        the heavier side of an interface): (height, width, 3) uint8."""
        _ensure_taichi()
        pos = np.asarray(particles["position"], dtype=np.float64).reshape(-1, 2)
        n = len(pos)
        kind = np.asarray(particles.get("kind", np.zeros(n, np.int32))).astype(np.int32)
        phase = np.asarray(particles.get("phase", np.where(kind == FLUID, 0, -1))).astype(np.int32)
        values = field_values(particles, self.field)
        roi = check_roi(roi) if roi is not None else (self.roi or self.auto_roi(pos))
        vr = _check_vrange(vrange) if vrange is not None else self.vrange
        fluid = kind == FLUID
        if vr is None:
            r = fluid_range(values, pos, fluid, roi)
            vr = _widen(*r) if r is not None else (0.0, 1.0)
        self.last_range = vr
        dx = self.dx if self.dx is not None else estimate_dx(particles)
        if isinstance(self.interface, np.ndarray):
            surf = np.asarray(self.interface, bool).reshape(-1)
            if len(surf) != n:
                raise SceneError("interface", f"mask of {len(surf)}", f"a mask of {n} particles")
        elif self.interface:
            surf = detect_interface(pos, phase, kind, dx, h=self.h,
                                    density=particles.get("density"))
        else:
            surf = np.zeros(n, bool)

        W, H = self.width, self.height
        img = np.empty((H, W, 3), np.uint8)
        img[:] = WHITE
        scale, ox, oy, box = self.viewport(roi)
        # per-particle layer and colour
        layer = np.full(n, -1, np.int32)
        layer[kind == WALL] = LAYER_WALL
        layer[fluid] = LAYER_FLUID
        layer[fluid & surf] = LAYER_SURFACE
        layer[kind == BODY] = LAYER_BODY
        lo, hi = vr
        t = (values - lo) / (hi - lo)
        colours = np.empty((n, 3), np.uint8)
        colours[:] = WALL_GREY
        colours[fluid] = colormap(t[fluid])
        colours[fluid & surf] = BLACK
        colours[kind == BODY] = BODY_COLOUR
        px = (ox + (pos[:, 0] - roi[0]) * scale).astype(np.float32)
        py = (oy + (roi[3] - pos[:, 1]) * scale).astype(np.float32)
        rad = max(0.75 * dx * scale, 0.5)
        keys = np.full((H, W), -1, np.int64)
        if n:
            _splat(px, py, layer, float(rad), keys, *box)
            _resolve(keys, colours, img, *box)
        # frame around the region of interest
        i0, j0, i1, j1 = box
        img[max(j0 - 1, 0), max(i0 - 1, 0):i1 + 1] = FRAME_GREY
        img[min(j1, H - 1), max(i0 - 1, 0):i1 + 1] = FRAME_GREY
        img[max(j0 - 1, 0):j1 + 1, max(i0 - 1, 0)] = FRAME_GREY
        img[max(j0 - 1, 0):j1 + 1, min(i1, W - 1)] = FRAME_GREY
        if polygons:
            self._outline(img, polygons, roi, box)
        self._annotate(img, time, vr)
        return img

    def _outline(self, img, polygons, roi, box):
        half = float(max(1.0, 0.75 * self.text_scale))
        i0, j0, i1, j1 = box
        for k, poly in enumerate(polygons):
            p = np.asarray(poly, dtype=float)
            if p.ndim != 2 or p.shape[1] != 2 or len(p) < 2 or not np.isfinite(p).all():
                raise SceneError(f"polygons[{k}]", poly, "a list of at least two (x, y) vertices")
            q = self.world_to_pixel(p, roi)
            seg = np.ascontiguousarray(np.concatenate([q, np.roll(q, -1, axis=0)], axis=1)
                                       .astype(np.float32))
            bi0 = max(i0, int(math.floor(q[:, 0].min() - half - 1)))
            bj0 = max(j0, int(math.floor(q[:, 1].min() - half - 1)))
            bi1 = min(i1, int(math.ceil(q[:, 0].max() + half + 1)))
            bj1 = min(j1, int(math.ceil(q[:, 1].max() + half + 1)))
            if bi1 > bi0 and bj1 > bj0:
                _polygon(img, seg, half, int(bool(self.fill_bodies)), *BODY_COLOUR,
                         bi0, bj0, bi1, bj1)

    def bar_box(self):
        """(x0, y0, x1, y1) pixels of the colour bar (vmax at the top row, vmin at the bottom)."""
        x0 = self.width - self.panel_w + self.pad
        y0 = self.top + self.char_h // 2
        y1 = self.height - self.pad - self.char_h // 2
        return x0, y0, x0 + self.bar_w, y1

    def _annotate(self, img, time, vr):
        s = self.text_scale
        bx0, by0, bx1, by1 = self.bar_box()
        rows = np.arange(by0, by1)
        t = (by1 - 1 - rows) / max(by1 - 1 - by0, 1)
        img[by0:by1, bx0:bx1] = colormap(t)[:, None, :]
        img[by0 - 1, bx0 - 1:bx1 + 1] = BLACK
        img[by1, bx0 - 1:bx1 + 1] = BLACK
        img[by0 - 1:by1 + 1, bx0 - 1] = BLACK
        img[by0 - 1:by1 + 1, bx1] = BLACK
        lo, hi = vr
        tx = bx1 + 2 * s + 3 * s
        for frac, v in ((0.0, hi), (0.5, 0.5 * (lo + hi)), (1.0, lo)):
            y = int(round(by0 + frac * (by1 - 1 - by0)))
            img[max(y - s // 2, 0):y + s - s // 2, bx1:bx1 + 2 * s + 1] = BLACK
            draw_text(img, format_value(v), tx, y - self.char_h // 2 + s // 2, scale=s)
        if time is not None:
            draw_text(img, f"t = {time:.4f} s", self.pad, self.pad, scale=s)
        unit = UNITS.get(self.field, "")
        title = self.title or (f"{self.field} [{unit}]" if unit else self.field)
        draw_text(img, title, self.width - self.pad, self.pad, scale=s, anchor="right")


def _check_vrange(vrange):
    if vrange is None:
        return None
    try:
        lo, hi = (float(v) for v in vrange)
    except (TypeError, ValueError):
        raise SceneError("vrange", vrange, "two numbers (vmin, vmax)") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise SceneError("vrange", vrange, "finite vmin < vmax")
    return lo, hi


def fluid_range(values, position, fluid, roi):
    """(min, max) of the finite values of fluid particles inside roi; None if there are none."""
    x = np.asarray(position)
    inside = (fluid & (x[:, 0] >= roi[0]) & (x[:, 0] <= roi[2]) & (x[:, 1] >= roi[1])
              & (x[:, 1] <= roi[3]) & np.isfinite(values))
    if not inside.any():
        return None
    v = values[inside]
    return float(v.min()), float(v.max())


def _widen(lo, hi):
    """A usable colour range from min..max: (0, 1) if empty, +-0.5 around a single value."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return 0.0, 1.0
    if hi > lo:
        return lo, hi
    return lo - 0.5, lo + 0.5


def _sources(field):
    """The snapshot datasets a field may be computed from."""
    src = {field}
    if field == "speed":
        src.add("velocity")
    if re.fullmatch(r".+_[xy]", field):
        src.add(field[:-2])
    return src


def render_frame(particles, field="pressure", roi=None, size=(1280, 720), time=None,
                 vrange=None, dx=None, h=None, polygons=None, interface=True):
    """One frame of a snapshot dict: (height, width, 3) uint8."""
    return Canvas(size, field, roi, vrange, dx, h, interface).render(particles, time, polygons)


# ----------------------------------------------------------------------------- files
def encode_png(img, level=1):
    """PNG bytes of an (H, W, 3) uint8 image: 8-bit RGB, filter type 0 on every row, zlib at
    `level`.  Three times faster than Pillow's adaptive filters for frames like ours (which
    makes the PNG, not the drawing, the larger part of a frame's cost), files ~1.4 x larger."""
    a = np.ascontiguousarray(img, dtype=np.uint8)
    if a.ndim != 3 or a.shape[2] != 3:
        raise SceneError("img", a.shape, "an (height, width, 3) image")
    h, w = a.shape[:2]
    raw = np.zeros((h, 1 + 3 * w), np.uint8)
    raw[:, 1:] = a.reshape(h, 3 * w)

    def chunk(tag, data):
        return (struct.pack(">I", len(data)) + tag + data
                + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF))
    return (b"\x89PNG\r\n\x1a\n"
            + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw.tobytes(), level))
            + chunk(b"IEND", b""))


def save_png(img, path, level=1):
    """Write a PNG atomically (a temporary file in the same folder, then renamed)."""
    from ..io.files import write_atomic
    return write_atomic(path, encode_png(img, level))


MOVIES = ("gif", "mp4", "none")


def check_movie(movie):
    if movie is None:
        return "none"
    if movie not in MOVIES:
        raise SceneError("movie", movie, f"one of {MOVIES}")
    if movie == "mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise SceneError("movie", movie, "gif or none: mp4 needs the imageio-ffmpeg package "
                             "(pip install imageio-ffmpeg)") from None
    return movie


def assemble_movie(paths, out_path, fps=10, max_width=640):
    """GIF (frames box-filtered down to at most max_width pixels wide) or MP4 (full size,
    needs imageio-ffmpeg) of PNG frames, by imageio.  Returns out_path, or None if no frames."""
    import imageio.v2 as iio2
    import imageio.v3 as iio
    if not paths:
        return None
    from ..io.files import atomic_path
    ext = os.path.splitext(out_path)[1].lower()
    with atomic_path(out_path) as tmp:
        if ext == ".gif":
            from PIL import Image
            frames = []
            for p in paths:
                im = iio.imread(p)[..., :3]
                f = int(math.ceil(im.shape[1] / max_width))
                if f > 1:  # box filter f x f
                    im = np.asarray(Image.fromarray(im).reduce(f))
                frames.append(im)
            iio.imwrite(tmp, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
        else:
            with iio2.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                 macro_block_size=2, pixelformat="yuv420p") as w:
                for p in paths:
                    w.append_data(iio.imread(p)[..., :3])
    return out_path


def prepare_folder(folder, parameter="folder"):
    """Create `folder` if needed and check a file can be written there; SceneError if not
    (a folder this call created is removed again).  Returns the folders it created."""
    folder = os.fspath(folder)
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise SceneError(parameter, folder, "a folder (this is a file)")
    created = []
    p = os.path.abspath(folder)
    while not os.path.exists(p):
        created.append(p)
        p = os.path.dirname(p)
    try:
        os.makedirs(folder, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".probe-", dir=folder)
        os.close(fd)
        os.remove(probe)
    except OSError as e:
        for d in created:
            shutil.rmtree(d, ignore_errors=True)
        raise SceneError(parameter, folder, f"a folder that can be written ({e.strerror})") \
            from None
    return created


FRAME_RE = re.compile(r"frame_\d{5}\.png")


def _frame_files(folder):
    return sorted(p for p in glob.glob(os.path.join(glob.escape(folder), "frame_*.png"))
                  if FRAME_RE.fullmatch(os.path.basename(p)))


class FrameRecorder:
    """Frames of a running Simulation, every `interval` seconds of simulated time:
    folder/frame_00000.png, frame_00001.png, ... and, at the end, folder/movie.gif (or .mp4).

        sim.run(out=DIR, frames=FrameRecorder(DIR + "/frames", 0.01, roi=(0, 0, 1, 0.5)))

    Simulation.run calls it after every step (and at every snapshot); it can be called from
    any loop of one's own (recorder(sim) after each step, recorder.finish() at the end).
    polygons: body outlines in world coordinates: "bodies" (the scene's bodies, where they
    have a polygon), a list, a function sim -> list, or None.  Frames
    of an earlier recording in the folder (frame_NNNNN.png) are removed when recording starts.
    """

    def __init__(self, folder, interval, field="pressure", roi=None, size=(1280, 720),
                 vrange=None, polygons="bodies", movie="gif", fps=10, interface=True):
        if not (isinstance(interval, (int, float)) and math.isfinite(interval) and interval > 0):
            raise SceneError("frames interval", interval, "a time > 0 [s]")
        self.interval = float(interval)
        self.canvas = Canvas(size, field, roi, vrange, interface=interface)
        self.movie = check_movie(movie)
        if not (isinstance(fps, (int, float)) and fps > 0):
            raise SceneError("fps", fps, "a frame rate > 0")
        self.fps = fps
        self.polygons = polygons
        self.folder = os.fspath(folder)
        self._created = prepare_folder(self.folder, "frames folder")
        self.paths = []
        self.bound = False
        self.next_t = None
        self.movie_path = None
        self.seconds = 0.0  # wall time spent drawing and saving frames

    @classmethod
    def from_option(cls, option, out):
        """frames= of Simulation.run: an interval [s] or a dict of FrameRecorder arguments
        (folder defaults to out/frames)."""
        kw = dict(option) if isinstance(option, dict) else {"interval": option}
        if "folder" not in kw:
            if out is None:
                raise SceneError("frames", option, "a FrameRecorder, or an interval with out= "
                                 "set (frames go to out/frames)")
            kw["folder"] = os.path.join(out, "frames")
        return cls(**kw)

    def bind(self, sim):
        """Check field and roi against the simulation's particles; start the clock."""
        p = sim.particles()
        try:
            check_field(self.canvas.field, p)
            if self.canvas.roi is not None:
                check_roi(self.canvas.roi, p["position"])
        except SceneError:
            for d in self._created:  # leave nothing behind
                shutil.rmtree(d, ignore_errors=True)
            raise
        if self.canvas.dx is None:
            self.canvas.dx = float(sim.scene.dx)
            self.canvas.h = float(sim.scene.h)
        for old in _frame_files(self.folder):
            os.remove(old)
        self.paths, self.movie_path = [], None
        self.t0 = float(sim.time)
        self.next_t = self.t0
        self.bound = True

    def __call__(self, sim):
        if not self.bound:
            self.bind(sim)
        tol = 1e-9 * max(1.0, abs(sim.time))
        if sim.time >= self.next_t - tol:
            self.frame(sim)
            k = math.floor((sim.time - self.t0) / self.interval + 1e-9) + 1
            self.next_t = self.t0 + k * self.interval

    def frame(self, sim):
        t_wall = _time.perf_counter()
        polys = self.polygons
        if isinstance(polys, str) and polys == "bodies":
            polys = body_polygons(sim)
        elif callable(polys):
            polys = polys(sim)
        img = self.canvas.render(sim.particles(), time=sim.time, polygons=polys)
        path = os.path.join(self.folder, f"frame_{len(self.paths):05d}.png")
        save_png(img, path)
        self.paths.append(path)
        self.seconds += _time.perf_counter() - t_wall
        return path

    def finish(self):
        """Assemble the movie (folder/movie.gif or movie.mp4) from the frames written."""
        if self.movie != "none" and self.paths:
            self.movie_path = assemble_movie(self.paths, os.path.join(
                self.folder, "movie." + self.movie), self.fps)
        return self.movie_path


def body_polygons(sim):
    """World outlines of a Simulation's bodies at its current state (for polygons=)."""
    out = []
    for b, body in enumerate(getattr(sim.scene, "bodies", None) or []):
        if hasattr(body, "world_vertices"):
            out.append(body.world_vertices(np.array(sim.solver.bpos[b], dtype=float),
                                           float(sim.solver.bang[b])))
    return out


def h5_body_polygons(f, t):
    """World outlines at time t of the bodies of an open run.h5: the body-frame polygon from
    the config, placed by the /bodies/<name> position and angle series (interpolated)."""
    import json
    out = []
    try:
        bodies = json.loads(f.attrs.get("config", "{}")).get("bodies") or []
    except (TypeError, ValueError):
        return out
    for body in bodies:
        try:
            ring = np.asarray(body["polygon"], dtype=float)
            pos, ang = np.asarray(body["position"], float), float(body.get("angle", 0.0))
            g = f["bodies"][body["name"]] if "bodies" in f else None
            if g is not None and g["time"].shape[0] > 0:
                ts = g["time"][()]
                p = g["position"][()]
                pos = np.array([np.interp(t, ts, p[:, 0]), np.interp(t, ts, p[:, 1])])
                ang = float(np.interp(t, ts, g["angle"][()]))
        except (KeyError, TypeError, ValueError, IndexError):
            continue
        if ring.ndim == 2 and ring.shape[1] == 2 and len(ring) >= 2:
            c, sn = math.cos(ang), math.sin(ang)
            out.append(ring @ np.array([[c, -sn], [sn, c]]).T + pos)
    return out


def _snapshot(group):
    return {k: group[k][()] for k in group.keys()}


def render_run(run_dir, field="pressure", roi=None, size=(1280, 720), every=1, vrange=None,
               movie="gif", fps=10, out=None, polygons="bodies", interface=True):
    """Frames of every `every`-th snapshot of run_dir/run.h5 into out (default
    run_dir/frames): frame_00000.png ... and movie.gif.  The colour range defaults to min..max
    over all those frames (fluid in the roi), so colours mean the same in every frame.
    polygons: "bodies" (outlines of the run's bodies, from its config and body series), a
    list of outlines, a function (snapshot index, time) -> list, or None.
    All input is checked before anything is written; frames are drawn into a temporary folder
    that replaces the old frames only once every frame is done.  Returns the frame paths."""
    import json

    import h5py
    h5_path = os.path.join(os.fspath(run_dir), "run.h5")
    if not os.path.isfile(h5_path):
        raise SceneError("DIR", run_dir, "a run folder containing run.h5")
    if not (isinstance(every, int) and every >= 1):
        raise SceneError("every", every, "an integer >= 1")
    canvas = Canvas(size, field, roi, vrange, interface=interface)
    movie = check_movie(movie)
    if not (isinstance(fps, (int, float)) and fps > 0):
        raise SceneError("fps", fps, "a frame rate > 0")
    out = os.fspath(out) if out is not None else os.path.join(os.fspath(run_dir), "frames")
    parent = os.path.dirname(os.path.abspath(out))
    if os.path.exists(out) and not os.path.isdir(out):
        raise SceneError("out", out, "a folder (this is a file)")
    if not os.path.isdir(parent):
        why = "is a file" if os.path.exists(parent) else "does not exist"
        raise SceneError("out", out, f"a folder that can be written (its parent {parent} {why})")
    try:
        f = h5py.File(h5_path, "r")
    except OSError as e:
        raise SceneError("DIR", run_dir, f"a run folder with a readable run.h5 ({e})") from None
    with f:
        keys = sorted(f["particles"].keys(), key=int)[::every]
        if not keys:
            raise SceneError("DIR", run_dir, "a run whose run.h5 holds at least one snapshot")
        cfg = json.loads(f.attrs.get("config", "{}"))
        first = f["particles"][keys[0]]
        check_field(field, {k: first[k] for k in first.keys()})
        pos0 = first["position"][()]
        if canvas.roi is not None:
            check_roi(canvas.roi, pos0)
        else:
            canvas.roi = canvas.auto_roi(pos0)
        dx = cfg.get("dx")
        if isinstance(dx, (int, float)) and dx > 0:
            canvas.dx = float(dx)
            canvas.h = float(cfg.get("h_factor", 1.33)) * canvas.dx
        if canvas.vrange is None:
            src = {"position", "kind"} | _sources(field)
            lo, hi = math.inf, -math.inf
            for k in keys:
                g = f["particles"][k]
                part = {n: g[n][()] for n in src if n in g}
                r = fluid_range(field_values(part, field), part["position"],
                                part["kind"] == FLUID, canvas.roi)
                if r is not None:
                    lo, hi = min(lo, r[0]), max(hi, r[1])
            canvas.vrange = _widen(lo, hi)
        _ensure_taichi()
        try:
            tmp = tempfile.mkdtemp(prefix=".frames-partial-", dir=parent)
        except OSError as e:
            raise SceneError("out", out, f"a folder that can be written ({e.strerror})") from None
        try:
            paths = []
            for n, k in enumerate(keys):
                g = f["particles"][k]
                t = float(g.attrs.get("time", 0.0))
                if isinstance(polygons, str) and polygons == "bodies":
                    polys = h5_body_polygons(f, t)
                else:
                    polys = polygons(int(k), t) if callable(polygons) else polygons
                img = canvas.render(_snapshot(g), time=t, polygons=polys)
                p = os.path.join(tmp, f"frame_{n:05d}.png")
                save_png(img, p)
                paths.append(p)
            if movie != "none":
                assemble_movie(paths, os.path.join(tmp, "movie." + movie), fps)
            # swap in: old frames and movies of ours go, the new ones move in
            os.makedirs(out, exist_ok=True)
            for old in _frame_files(out) + [os.path.join(out, "movie." + m) for m in MOVIES]:
                if os.path.isfile(old):
                    os.remove(old)
            for name in sorted(os.listdir(tmp)):
                os.replace(os.path.join(tmp, name), os.path.join(out, name))
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    return [os.path.join(out, os.path.basename(p)) for p in paths]
