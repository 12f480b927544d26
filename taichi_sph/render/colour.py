"""Colour maps and colour scales of the frames.

Maps (256-entry uint8 lookup tables):
  sequential, luminance strictly increasing: viridis (phase 0) and plasma (phase 1),
  33 samples each of van der Walt & Smith's maps (CC0), interpolated;
  diverging, luminance strictly increasing from each end to a light-grey centre (so that the
  white background and the black interface line stay distinct from every value): blue-red
  (phase 0, the end colours of Moreland's cool-warm) and green-purple (phase 1), straight lines
  in CIELAB from each end to the centre.

Scales map a value v to t in [0, 1] (the lookup table's position):
  linear     t = (v - lo) / (hi - lo)
  symmetric  t = 1/2 + (v - c) / (2 a)                           range c - a .. c + a
  log        t = 1/2 + sign(d) ln(1 + |d| / L) / (2 ln(1 + a / L)),  d = v - c
             (symmetric logarithm: linear within L of the centre, then one step per decade;
             L = linthresh, default a / 100: two decades below the largest |d|)
The centre c is the reference value (for pressure the scene's background pressure: an
overpressure is red / purple, an underpressure blue / green, whatever the phase).
"""
import math

import numpy as np

NAN_COLOUR = (255, 0, 255)

_VIRIDIS = ("440154 470d60 48186a 482374 472d7b 453781 424086 3e4989 3b528b 375b8d 33638d "
            "2f6b8e 2c728e 297a8e 26828e 23898e 21918c 1f988b 1fa088 22a785 28ae80 32b67a "
            "3fbc73 4ec36b 5ec962 70cf57 84d44b 98d83e addc30 c2df23 d8e219 ece51b fde725")
_PLASMA = ("0d0887 220690 310597 3f049c 4c02a1 5901a5 6600a7 7201a8 7e03a8 8a09a5 9511a1 "
           "a01a9c aa2395 b32c8e bc3587 c43e7f cc4778 d35171 da5a6a e06363 e66c5c eb7655 "
           "f0804e f58b47 f89540 fba139 fdac33 feb82c fdc527 fcd225 f8df25 f4ed27 f0f921")
# diverging maps: (low end, centre, high end)
_DIVERGING = {"blue_red": ("3b4cc0", "dcdcdc", "b40426"),
              "green_purple": ("1b7837", "dcdcdc", "762a83")}
SEQUENTIAL = ("viridis", "plasma")    # by phase index (cycled)
DIVERGING = ("blue_red", "green_purple")
SCALES = ("linear", "symmetric", "log")


def luminance(rgb):
    """Relative luminance (Rec. 709, linear light) of sRGB colours, shape (..., 3) in 0..255."""
    c = np.asarray(rgb, dtype=float) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return lin @ np.array([0.2126, 0.7152, 0.0722])


def _hex(h):
    return [int(h[k:k + 2], 16) for k in (0, 2, 4)]


def _strictly_increasing(lut):
    """8-bit rounding can make neighbouring entries' luminance tie or dip by a hair: lift the
    green of the later entry by one unit at a time until luminance strictly increases."""
    for i in range(1, len(lut)):
        while luminance(lut[i]) <= luminance(lut[i - 1]):
            lut[i, 1] += 1
    return lut


def _sequential(samples):
    anchors = np.array([_hex(h) for h in samples.split()], dtype=float)
    t = np.linspace(0.0, len(anchors) - 1.0, 256)
    lut = np.stack([np.interp(t, np.arange(len(anchors)), anchors[:, c]) for c in range(3)], 1)
    return _strictly_increasing(np.round(lut).astype(np.int64)).astype(np.uint8)


# sRGB <-> CIELAB (D65), for the diverging maps
_M = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
_WHITE = _M.sum(axis=1)


def _to_lab(rgb):
    c = np.asarray(rgb, float) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    xyz = (lin @ _M.T) / _WHITE
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]),
                     200 * (f[..., 1] - f[..., 2])], -1)


def _from_lab(lab):
    fy = (lab[..., 0] + 16) / 116
    f = np.stack([fy + lab[..., 1] / 500, fy, fy - lab[..., 2] / 200], -1)
    xyz = np.where(f > 6 / 29, f ** 3, 3 * (6 / 29) ** 2 * (f - 4 / 29)) * _WHITE
    lin = np.clip(xyz @ np.linalg.inv(_M).T, 0.0, 1.0)
    c = np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * lin ** (1 / 2.4) - 0.055)
    return np.clip(np.round(c * 255.0), 0, 255)


def _diverging(low, centre, high):
    lo, mid, hi = (_to_lab(_hex(h)) for h in (low, centre, high))
    s = np.linspace(0.0, 1.0, 128)[:, None]
    lower = _from_lab(lo + s * (mid - lo)).astype(np.int64)            # low end -> centre
    upper = _from_lab(hi + s * (mid - hi)).astype(np.int64)            # high end -> centre
    lower, upper = _strictly_increasing(lower), _strictly_increasing(upper)
    return np.concatenate([lower, upper[::-1]]).astype(np.uint8)


MAPS = {"viridis": _sequential(_VIRIDIS), "plasma": _sequential(_PLASMA)}
MAPS.update({k: _diverging(*v) for k, v in _DIVERGING.items()})
LUT = MAPS["viridis"]  # (256, 3) uint8: colormap(0) = LUT[0] ... colormap(1) = LUT[255]


def colormap(t, lut=None):
    """Colours (..., 3) uint8 of values t in [0, 1] (clipped) through `lut` (default
    viridis); NaN gives magenta."""
    lut = LUT if lut is None else (MAPS[lut] if isinstance(lut, str) else lut)
    t = np.asarray(t, dtype=float)
    bad = ~np.isfinite(t)
    idx = np.clip(np.round(np.nan_to_num(t) * 255.0), 0, 255).astype(np.int64)
    out = lut[idx]
    out[bad] = NAN_COLOUR
    return out


def map_for(kind, index):
    """Name of the colour map for scale `kind` and phase `index` (cycling per phase)."""
    names = SEQUENTIAL if kind == "linear" else DIVERGING
    return names[index % len(names)]


def nice_step(span, target=6):
    """A step of 1, 2 or 5 x 10^k giving about `target` intervals over `span`."""
    if not (span > 0 and math.isfinite(span)):
        return 1.0
    raw = span / target
    e = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 5.0, 10.0):
        if raw <= m * e:
            return m * e
    return 10.0 * e


class Scale:
    """A colour scale (see the module docstring): kind, range and centre; `t(v)` in [0, 1].

    For symmetric and log the range is made symmetric about the centre: a = max(|lo - c|,
    |hi - c|).  A zero-width range is widened by 1/2 on each side (linear) or to a = 1."""

    def __init__(self, kind, lo, hi, centre=0.0, linthresh=None):
        from ..core.errors import SceneError
        if kind not in SCALES:
            raise SceneError("scale", kind, f"one of {SCALES}")
        lo, hi, c = float(lo), float(hi), float(centre)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            lo, hi = (0.0, 1.0) if kind == "linear" else (c - 1.0, c + 1.0)
        self.kind, self.centre = kind, c
        if kind == "linear":
            if not hi > lo:
                lo, hi = lo - 0.5, lo + 0.5
            self.lo, self.hi = lo, hi
            self.linthresh = None
            return
        a = max(abs(lo - c), abs(hi - c))
        if not a > 0:
            a = 1.0
        self.lo, self.hi, self.half = c - a, c + a, a
        if linthresh is not None and not (isinstance(linthresh, (int, float))
                                          and math.isfinite(linthresh) and linthresh > 0):
            raise SceneError("linthresh", linthresh, "a value > 0 (the log scale's linear part)")
        self.linthresh = float(linthresh) if linthresh is not None else a * 1e-2

    def t(self, v):
        v = np.asarray(v, dtype=float)
        if self.kind == "linear":
            return (v - self.lo) / (self.hi - self.lo)
        d = v - self.centre
        if self.kind == "symmetric":
            return 0.5 + 0.5 * d / self.half
        L = self.linthresh
        return 0.5 + 0.5 * np.sign(d) * np.log1p(np.abs(d) / L) / math.log1p(self.half / L)

    def ticks(self):
        """Values to label on the colour bar (both ends included)."""
        if self.kind == "linear":
            step = nice_step(self.hi - self.lo, 4)
            inner = np.arange(math.ceil(self.lo / step), math.floor(self.hi / step) + 1) * step
            return sorted({self.lo, self.hi} | {float(v) for v in inner
                                                if self.lo < v < self.hi})
        c, a = self.centre, self.half
        if self.kind == "symmetric":                  # the ends, the centre, round steps
            step = nice_step(a, 3)
            k = np.arange(1, math.floor(a / step) + 1) * step
            return sorted({c - a, c, c + a} | {float(c + d) for d in k if d < a}
                          | {float(c - d) for d in k if d < a})
        out = [c - a, c, c + a]
        top = math.floor(math.log10(a)) if a > 0 else 0
        for k in range(top, top - 3, -1):            # up to three decades inside the range
            d = 10.0 ** k
            if self.linthresh <= d < 0.8 * a:
                out += [c - d, c + d]
        return sorted(out)
