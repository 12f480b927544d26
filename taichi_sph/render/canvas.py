"""Canvas: one frame of a particle snapshot as an (H, W, 3) uint8 image, headless.

    img = Canvas(size=(1280, 720), field="pressure", roi=(0, 0, 2, 1)).render(
        particles, time=t, polygons=[wedge_xy])

What a frame shows (issue 14; the paper's Fig. 3):
  * the fluid as a smooth field: each pixel the Shepard interpolate of the field over the
    particles of its phase (kernels.py), every particle spread over its own smoothing length
    (the snapshot's smoothing_length and volume), so refinement zones are drawn at their own
    size and the fluid ends half a spacing beyond its last particles;
  * the free surface and the interface between two fluid phases as a thin black line (the
    edge of the fluid's pixels; `line_width` pixels, by default 1 per 360 rows of the image:
    a fraction of a spacing), on the heavier phase's side; interface="particles" draws the
    particles `detect_interface` finds as black points of their own size instead;
  * walls grey; bodies filled exactly inside their outline polygons (world coordinates),
    outlined in black (body particles are drawn only when no polygon is given); the pixels
    an outline covers are the body's (last_categories), and an automatic colour range is
    set by the fluid one sees, not by the splats that reach into a hull;
  * a colour bar per colour scale (colour.py): one per fluid phase (phases="separate",
    the default for pressure with several phases: the air's few hundred Pa and the water's
    hundreds of kPa each get the full map) or one for all; linear, symmetric about the
    reference (for pressure the default: overpressure red / purple, underpressure blue /
    green) or a symmetric logarithm;
  * axes in metres, the time, the field and its unit.
"""
import math

import numpy as np

from ..core.errors import SceneError
from ..core.kinds import BODY, WALL
from . import kernels as K
from .colour import SCALES, Scale, colormap, map_for
from .fields import (FIELDS, UNITS, ambient_phase, check_roi, check_size, check_vrange,
                     field_values, fluid_phases, fluid_range, particle_sizes)
from .interface import detect_interface, ensure_taichi
from .text import GLYPH_H, GLYPH_W, draw_text, format_value

WHITE = (255, 255, 255)
BLACK = (0, 0, 0)
WALL_GREY = (150, 150, 150)
BODY_COLOUR = (222, 96, 52)
FRAME_GREY = (200, 200, 200)
PHASE_MODES = ("auto", "separate", "together")
INTERFACE_MODES = ("line", "particles", "none")


# A fluid whose own Shepard sum at a pixel next to a body is at least this is in contact
# with the body there (kernels.classify): the body's particles complete its coverage up to
# the outline.  It is the sum at the outline of a fluid whose drawn edge stops 0.9 spacing
# short of it (0.116 at h = 1.5 spacings, 0.084 at 1.33): water pressing on a hull sits
# about a spacing off it (in the demo at t = 0.3649 s, dx = 0.02, the water loading the
# bottom at 20-70 kPa has its nearest particle 0.50-1.41 spacings from the outline).  A
# free surface further from a hull than about 1.3 spacings is drawn with its gap; one
# nearer is not resolved by the particles (two half-spaces a spacing apart still sum to
# 0.5 across the gap at h = 1.5 spacings).
CONTACT_SUM = 0.1


def _interface_mode(interface):
    if isinstance(interface, np.ndarray):
        return interface.astype(bool).reshape(-1)
    if interface is True or interface is None:
        return "line"
    if interface is False:
        return "none"
    if interface not in INTERFACE_MODES:
        raise SceneError("interface", interface, f"one of {INTERFACE_MODES}, True/False or a "
                         "boolean mask per particle")
    return interface


class Canvas:
    """Draws particle snapshots into (H, W, 3) uint8 images.

    size: (width, height) px; field: what colours the fluid (see FIELDS; any 1-D dataset of
    the snapshot too); roi: (x0, y0, x1, y1) m, None for the particles' bounding box;
    vrange: (vmin, vmax) for every scale, a dict {phase name or index: (vmin, vmax)}, or None
    for a range set on each frame from its pixels (see clip); scale: 'linear',
    'symmetric', 'log' (None: symmetric for pressure, else linear); centre: the reference of
    symmetric / log scales (None: the background pressure for pressure, else 0); linthresh: the
    log scale's linear part (None: 1/100 of its range); title: replaces the field's name at
    the top right (its unit is still added); phases: 'separate' (a colour bar per
    fluid phase), 'together', 'auto' (separate for pressure with two or more phases);
    phase_names: labels of the phases' colour bars; interface: 'line' (True), 'particles',
    'none' (False), or a boolean mask per particle (drawn as points); line_width: px of the
    interface line (None: 1 per 360 image rows); dx, h: spacing and smoothing length of
    particles whose snapshot holds no volume / smoothing_length; coverage: Shepard sum at
    which a pixel is fluid (1/2: the edge half a spacing beyond the last particle); clip:
    the fraction of a phase's visible area that an automatic range leaves outside (default
    1 %: the range follows the bulk of a slamming pressure or a cushion, not a spike; the
    fluid that the bodies' outlines cover is not counted, see _covered).
    """

    def __init__(self, size=(1280, 720), field="pressure", roi=None, vrange=None, dx=None,
                 h=None, interface=True, title=None, fill_bodies=True, scale=None, centre=None,
                 linthresh=None, phases="auto", phase_names=None, background_pressure=0.0,
                 line_width=None, coverage=0.5, h_factor=1.33, clip=0.01):
        self.width, self.height = check_size(size)
        if not isinstance(field, str) or not field:
            raise SceneError("field", field, f"a field name, e.g. one of {sorted(FIELDS)}")
        self.field = field
        self.roi = check_roi(roi)
        self.vrange = self._check_ranges(vrange)
        if dx is not None and not (isinstance(dx, (int, float)) and math.isfinite(dx) and dx > 0):
            raise SceneError("dx", dx, "a particle spacing > 0 [m]")
        if h is not None and not (isinstance(h, (int, float)) and math.isfinite(h) and h > 0):
            raise SceneError("h", h, "a smoothing length > 0 [m]")
        if not (isinstance(h_factor, (int, float)) and math.isfinite(h_factor) and h_factor > 0):
            raise SceneError("h_factor", h_factor, "a ratio h / spacing > 0")
        self.dx, self.h = dx, h
        self.interface = _interface_mode(interface)
        if scale is not None and scale not in SCALES:
            raise SceneError("scale", scale, f"one of {SCALES}")
        self.scale = scale
        if centre is not None and not (isinstance(centre, (int, float)) and math.isfinite(centre)):
            raise SceneError("centre", centre, "a finite reference value")
        self.centre = centre
        if linthresh is not None:
            Scale("log", -1.0, 1.0, 0.0, linthresh)  # checks it
        self.linthresh = linthresh
        if phases not in PHASE_MODES:
            raise SceneError("phases", phases, f"one of {PHASE_MODES}")
        self.phases = phases
        self.phase_names = list(phase_names) if phase_names is not None else None
        self.background_pressure = float(background_pressure or 0.0)
        if line_width is not None and not (isinstance(line_width, int) and 1 <= line_width <= 16):
            raise SceneError("line_width", line_width, "an integer 1..16 [px]")
        if not (isinstance(coverage, (int, float)) and 0 < coverage < 1):
            raise SceneError("coverage", coverage, "a Shepard sum in (0, 1)")
        self.coverage = float(coverage)
        if not (isinstance(clip, (int, float)) and 0 <= clip < 0.5):
            raise SceneError("clip", clip, "a fraction in [0, 0.5) of the visible pixels "
                             "allowed outside an automatic colour range")
        self.clip = float(clip)
        self.h_factor = float(h_factor)
        self.title = title
        self.fill_bodies = fill_bodies
        s = max(1, int(round(self.height / 360)))
        self.text_scale = s
        self.line_width = line_width or s
        self.char_w, self.char_h = (GLYPH_W + 1) * s, GLYPH_H * s
        self.pad = 4 * s
        self.tick = 3 * s
        self.top = self.char_h + 3 * self.pad
        self.left = self.pad + 7 * self.char_w + self.tick + self.pad
        self.bottom = self.tick + self.char_h + 2 * self.pad
        self.bar_w = 2 * self.char_w
        self.panel_w = self.pad + self.bar_w + 2 * s + 3 * s + 10 * self.char_w + self.pad
        if (self.width - self.panel_w - self.left < 64
                or self.height - self.top - self.bottom < 48):
            raise SceneError("size", size, f"at least {self.panel_w + self.left + 64} x "
                             f"{self.top + self.bottom + 48} pixels (room for the colour bar, "
                             "the axes and the labels)")
        self.last_scales = None
        self.last_seen = set()
        self.last_auto = {}

    def ranging_copy(self):
        """A Canvas that colours like this one (field, roi, scale, phases, sizes, clip) at half
        its size where that leaves room for the bars and axes (else at its size), without
        the interface line: it sets a run's automatic ranges ahead of its frames (a quarter
        of the pixels to splat; frames.run_ranges)."""
        kw = dict(field=self.field, roi=self.roi, dx=self.dx, h=self.h, interface="none",
                  fill_bodies=self.fill_bodies, scale=self.scale, centre=self.centre,
                  linthresh=self.linthresh, phases=self.phases, phase_names=self.phase_names,
                  background_pressure=self.background_pressure, coverage=self.coverage,
                  h_factor=self.h_factor, clip=self.clip)
        try:
            return Canvas((self.width // 2, self.height // 2), **kw)
        except SceneError:
            return Canvas((self.width, self.height), **kw)

    @staticmethod
    def _check_ranges(vrange):
        if isinstance(vrange, dict):
            return {k: check_vrange(v) for k, v in vrange.items()}
        return check_vrange(vrange)

    # -------------------------------------------------------------- geometry
    def viewport(self, roi):
        """(scale [px/m], ox, oy, (i0, j0, i1, j1)) for a roi: x_px = ox + (x - x0) scale,
        y_px = oy + (y1 - y) scale, inside the integer pixel box."""
        x0, y0, x1, y1 = roi
        ax0, ay0 = self.left, self.top
        aw = self.width - self.panel_w - self.left - self.pad
        ah = self.height - self.top - self.bottom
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

    def pixel_to_world(self, rows, cols, roi):
        """World (x, y) of the centres of pixels (rows, cols) for this roi: world_to_pixel's
        inverse."""
        scale, ox, oy, _ = self.viewport(roi)
        return (roi[0] + (np.asarray(cols) + 0.5 - ox) / scale,
                roi[3] - (np.asarray(rows) + 0.5 - oy) / scale)

    def auto_roi(self, position):
        x = np.asarray(position, dtype=float)
        lo, hi = x.min(axis=0), x.max(axis=0)
        span = np.maximum(hi - lo, 1e-9)
        m = 0.01 * span.max()
        return (float(lo[0] - m), float(lo[1] - m), float(hi[0] + m), float(hi[1] + m))

    # -------------------------------------------------------------- scales
    def _name(self, p):
        if self.phase_names is not None and 0 <= p < len(self.phase_names):
            return str(self.phase_names[p])
        return f"phase {p}"

    def _groups(self, phase_ids):
        """[(label, [phase ids])]: one colour scale per group."""
        separate = self.phases == "separate" or (
            self.phases == "auto" and self.field == "pressure" and len(phase_ids) > 1)
        if separate and phase_ids:
            return [(self._name(p), [p]) for p in phase_ids]
        return [("", list(phase_ids))]

    def kind_and_centre(self):
        """The scale's kind and centre (defaults: symmetric about the background pressure for
        pressure, linear about 0 otherwise)."""
        kind = self.scale or ("symmetric" if self.field == "pressure" else "linear")
        centre = self.centre
        if centre is None:
            centre = self.background_pressure if self.field == "pressure" else 0.0
        return kind, centre

    def phase_ranges(self, vrange, ids):
        """{phase id: (vmin, vmax)} of a per-phase vrange {phase name or index: range}, each key
        one of the fluid phases `ids` (by its name or index) or a colour bar's label ('' for
        the one bar of all phases); SceneError if not, or if a phase's range is asked for
        where one bar covers several phases (phases='together': one range for it)."""
        bars = dict(self._groups(ids))
        labels = {self._name(p): p for p in ids}
        out = {}
        for k, v in vrange.items():
            if isinstance(k, str) and k in bars and k not in labels:  # the one bar's ''
                phases = bars[k]
            else:
                index = isinstance(k, (int, np.integer)) and not isinstance(k, bool)
                p = labels.get(k, int(k) if index and k in ids else None)  # np.int64 too
                if p is None:
                    raise SceneError("vrange", k, "a phase of this run: " + ", ".join(
                        f"{name} ({p})" for name, p in labels.items()) + " (name or index)")
                if len(ids) > 1 and len(bars) == 1:
                    raise SceneError("vrange", vrange, "one (vmin, vmax) for the one colour "
                                     "bar of all phases (phases='together'); a range per "
                                     "phase needs a bar per phase")
                phases = [p]
            for p in phases:
                if p in out:  # by its name and its index (or bar): which would be drawn?
                    raise SceneError("vrange", vrange, f"one range for each phase (phase "
                                     f"{self._name(p)} ({p}) is given two)")
                out[p] = v
        return out

    def _scale_for(self, ids, values, pos, fluid, phase, roi, vrange):
        """The scale of the bar of phases `ids`: vrange (one range, or phase_ranges' {phase
        id: range}) where it gives one, else automatic (and then said so)."""
        kind, centre = self.kind_and_centre()
        vr = vrange
        if isinstance(vrange, dict):
            vr = next((vrange[p] for p in ids if p in vrange), None)
        auto = vr is None
        if auto:
            r = fluid_range(values, pos, fluid & np.isin(phase, ids), roi, self.clip,
                            None if kind == "linear" else centre)
            vr = r if r is not None else (centre - 1.0, centre + 1.0)
        return Scale(kind, vr[0], vr[1], centre, self.linthresh), auto

    def _pixel_range(self, scale, v):
        """An automatic range (lo, hi) from the visible pixels' values v: the fraction `clip`
        of the phase's area may lie outside it (not of its particles: a spike at a keel
        covers few pixels, and must not wash out the cushion around it); as the pixels give
        it, before a Scale widens a zero-width one (a uniform field: all at rest); None
        without finite values."""
        v = v[np.isfinite(v)]
        if not v.size:
            return None
        if scale.kind == "linear":
            lo, hi = np.quantile(v, [0.5 * self.clip, 1.0 - 0.5 * self.clip])
        else:
            a = float(np.quantile(np.abs(v - scale.centre), 1.0 - self.clip))
            lo, hi = scale.centre - a, scale.centre + a
        return float(lo), float(hi)

    # -------------------------------------------------------------- drawing
    def render(self, particles, time=None, polygons=None, roi=None, vrange=None):
        """The frame of a snapshot dict (position, kind, phase and the field; volume and
        smoothing_length size the particles; density tells the heavier side of an
        interface): (height, width, 3) uint8."""
        ensure_taichi()
        pos = np.asarray(particles["position"], dtype=np.float64).reshape(-1, 2)
        n = len(pos)
        kind = np.asarray(particles.get("kind", np.zeros(n, np.int32))).astype(np.int32)
        phase, fluid, ids = fluid_phases(kind, particles.get("phase"))
        phase = phase.astype(np.int32)
        values = field_values(particles, self.field)
        roi = check_roi(roi) if roi is not None else (self.roi or self.auto_roi(pos))
        vrange = self._check_ranges(vrange) if vrange is not None else self.vrange
        s, h = particle_sizes(particles, self.dx, self.h_factor)
        if self.h is not None and "smoothing_length" not in particles:
            h[:] = float(self.h)
        n_ph = (max(ids) + 1) if ids else 0
        groups = self._groups(ids)
        if isinstance(vrange, dict):  # by phase id: every key a phase here, one bar each
            vrange = self.phase_ranges(vrange, ids)
        made = [self._scale_for(g, values, pos, fluid, phase, roi, vrange) for _, g in groups]
        scales = [m[0] for m in made]

        W, H = self.width, self.height
        img = np.empty((H, W, 3), np.uint8)
        img[:] = WHITE
        sc, ox, oy, box = self.viewport(roi)
        i0, j0, i1, j1 = box
        bw, bh = i1 - i0, j1 - j0
        px = ox + (pos[:, 0] - roi[0]) * sc - i0
        py = oy + (roi[3] - pos[:, 1]) * sc - j0
        hpx = np.maximum(h * sc, 1.0)
        reach = 2.0 * hpx
        near = (px + reach >= 0) & (px - reach <= bw) & (py + reach >= 0) & (py - reach <= bh)
        chan = np.full(n, -1, np.int32)
        chan[fluid] = phase[fluid]
        chan[kind == WALL] = n_ph
        chan[kind == BODY] = n_ph + 1
        chan[~near] = -1
        # values normalised per group to [-1, 1] (sums of like magnitude in every phase)
        norm = np.zeros(n)
        centres, spans = np.zeros(max(n_ph, 1)), np.ones(max(n_ph, 1))
        for (_, g), scale in zip(groups, scales):
            c = scale.centre if scale.kind != "linear" else 0.5 * (scale.lo + scale.hi)
            sel = fluid & np.isin(phase, g) & (chan >= 0) & np.isfinite(values)
            S = float(np.abs(values[sel] - c).max()) if sel.any() else 1.0
            S = S if S > 0 else 1.0
            centres[g], spans[g] = c, S
            norm[sel] = (values[sel] - c) / S
        n_chan = n_ph + 2
        wsum = np.zeros((n_chan, bh, bw))
        fsum = np.zeros((max(n_ph, 1), bh, bw))
        cat = np.full((bh, bw), K.EMPTY, np.int32)
        val = np.zeros((bh, bw))
        own = np.zeros((bh, bw), np.int32)
        draw_bodies = int(not polygons)
        if n and bw > 0 and bh > 0:
            start, items = row_lists(py, reach, chan >= 0, bh)
            K.splat_rows(px, py, hpx, (s * sc) ** 2, chan, norm, start, items, wsum, fsum,
                         n_ph, bw)
            K.own_discs(px, py, (s * sc) ** 2, chan, wsum, n_ph, self.coverage, own)
            K.classify(wsum, fsum, own, n_ph, self.coverage, draw_bodies,
                       ambient_phase(particles, phase, fluid, ids), CONTACT_SUM, cat, val)
        segments = self._segments(polygons, roi, box) if polygons else []
        if segments and bw > 0 and bh > 0:     # what a body hides is the body's
            cover = self._covered(segments, box)
            cat[cover] = K.BODY_CAT
            # the body's side (COVERED) is so only inside an outline (drawn unfilled); out of
            # it, where the body's kernel tails reach, it is empty: a free surface there has
            # its line
            inside = cover if self.fill_bodies else self._covered(segments, box, fill=True)
            cat[(cat == K.COVERED) & ~inside] = K.EMPTY
        view = img[j0:j1, i0:i1]
        real = np.full(cat.shape, np.nan)
        for p in ids:
            m = cat == p
            real[m] = val[m] * spans[p] + centres[p]
        self.last_seen = set()  # the bars whose phases show at least one pixel
        self.last_auto = {}  # label: (lo, hi) of an automatic bar as its pixels give it,
        # before a zero-width one is widened (frames.run_ranges combines these)
        for k, (label, g) in enumerate(groups):
            mine = np.isin(cat, g)
            if mine.any():
                self.last_seen.add(label)
            if made[k][1]:  # automatic: ranged on the pixels seen (not under a body), the
                # spray discs left out: a few particles' values, like the spikes `clip` leaves
                r = self._pixel_range(scales[k], real[mine & (own == 0)])
                if r is not None:
                    self.last_auto[label] = r
                    scales[k] = Scale(scales[k].kind, *r, scales[k].centre, self.linthresh)
            view[mine] = colormap(scales[k].t(real[mine]), map_for(scales[k].kind, k))
        self.last_scales = list(zip([lab for lab, _ in groups], scales))
        # what the frame shows, for tests and analysis: per pixel of the view box (rows from
        # the top) its class (a phase id, kernels.EMPTY / COVERED / WALL_CAT / BODY_CAT) and
        # the interpolated field (NaN off the fluid)
        self.last_box, self.last_values = box, real
        view[cat == K.WALL_CAT] = WALL_GREY
        view[cat == K.BODY_CAT] = BODY_COLOUR
        self.last_categories = cat
        self._interface(view, img, cat, particles, pos, phase, kind, fluid, s, h, px, py, box,
                        sc)
        img[max(j0 - 1, 0), max(i0 - 1, 0):i1 + 1] = FRAME_GREY
        img[min(j1, H - 1), max(i0 - 1, 0):i1 + 1] = FRAME_GREY
        img[max(j0 - 1, 0):j1 + 1, max(i0 - 1, 0)] = FRAME_GREY
        img[max(j0 - 1, 0):j1 + 1, min(i1, W - 1)] = FRAME_GREY
        if segments:
            self._outline(img, segments)
        self._axes(img, roi, sc, ox, oy, box)
        self._annotate(img, time, self.last_scales)
        return img

    def _interface(self, view, img, cat, particles, pos, phase, kind, fluid, s, h, px, py, box,
                   sc):
        mode = self.interface
        if isinstance(mode, str) and mode == "none":
            return
        if isinstance(mode, str) and mode == "line":
            rho = np.asarray(particles.get("density", np.zeros(len(pos))), float)
            rank = {}
            for p in np.unique(phase[fluid]):
                rank[int(p)] = float(rho[fluid & (phase == p)].mean()) if len(rho) else 0.0
            view[interface_pixels(cat, rank, self.line_width)] = BLACK
            return
        if isinstance(mode, np.ndarray):
            if len(mode) != len(pos):
                raise SceneError("interface", f"mask of {len(mode)}", f"a mask of {len(pos)} "
                                 "particles")
            mask = mode
        else:
            mask = detect_interface(pos, phase, kind, s, h=h, density=particles.get("density"))
        if mask.any():
            i0, j0 = box[0], box[1]
            rad = np.maximum(0.5 * s[mask] * sc, 0.5)
            K.dots(img, px[mask] + i0, py[mask] + j0, rad, *box)

    def _segments(self, polygons, roi, box):
        """[(edges (E, 4) f32 in pixels, line half-width, pixel bbox)] of the body outlines
        (world coordinates), as kernels.polygon draws them; SceneError for a bad outline."""
        half = float(max(1.0, 0.75 * self.text_scale))
        i0, j0, i1, j1 = box
        out = []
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
                out.append((seg, half, (bi0, bj0, bi1, bj1)))
        return out

    def _covered(self, segments, box, fill=None):
        """Boolean mask of the view box's pixels that the bodies' outline and fill will cover
        (exactly those kernels.polygon paints): the fluid there is never seen.  Without it a
        phase's splats reaching into a hull (up to 2h: 6 cm at the demo's keel) would
        count in its automatic range: before keel contact these were 36-43 % of the air's
        pixels, holding the values of the most squeezed air, which set the air's bar."""
        i0, j0, i1, j1 = box
        cover = np.zeros((j1 - j0, i1 - i0), np.int32)
        for seg, half, bb in segments:
            fill_in = self.fill_bodies if fill is None else fill
            K.polygon_cover(cover, seg, half, int(bool(fill_in)), *bb, i0, j0)
        return cover.astype(bool)

    def _outline(self, img, segments):
        for seg, half, bb in segments:
            K.polygon(img, seg, half, int(bool(self.fill_bodies)), *BODY_COLOUR, *bb)

    def _axes(self, img, roi, sc, ox, oy, box):
        """Tick marks and labels in metres along the bottom and the left of the view."""
        from .colour import nice_step
        s, (i0, j0, i1, j1) = self.text_scale, box
        x0, y0, x1, y1 = roi
        step = nice_step(max(x1 - x0, y1 - y0), 8)
        for v in np.arange(math.ceil(x0 / step) * step, x1 + 1e-9 * step, step):
            c = int(round(ox + (v - x0) * sc))
            if i0 <= c < i1:
                img[j1 + 1:j1 + 1 + self.tick, max(c - s // 2, 0):c + s - s // 2] = BLACK
                lab = f"{v:.6g}"
                draw_text(img, lab, c - len(lab) * self.char_w // 2, j1 + 1 + self.tick + s,
                          scale=s)
        for v in np.arange(math.ceil(y0 / step) * step, y1 + 1e-9 * step, step):
            r = int(round(oy + (y1 - v) * sc))
            if j0 <= r < j1:
                img[max(r - s // 2, 0):r + s - s // 2, i0 - 1 - self.tick:i0 - 1] = BLACK
                draw_text(img, f"{v:.6g}", i0 - 2 - self.tick - s, r - self.char_h // 2,
                          scale=s, anchor="right")
        draw_text(img, "[m]", self.pad, j1 + 1 + self.tick + s, scale=s)

    def bar_boxes(self, n_bars=None):
        """[(x0, y0, x1, y1)] pixels of the colour bars, stacked top to bottom (vmax at the
        top row of each, vmin at the bottom), room for a label above each."""
        n = n_bars or (len(self.last_scales) if self.last_scales else 1)
        x0 = self.width - self.panel_w + self.pad
        top, bot = self.top, self.height - self.bottom
        slot = (bot - top) / n
        out = []
        for k in range(n):
            y0 = int(round(top + k * slot)) + self.char_h + self.pad + self.char_h // 2
            y1 = int(round(top + (k + 1) * slot)) - self.pad - self.char_h // 2
            out.append((x0, y0, x0 + self.bar_w, max(y1, y0 + 8)))
        return out

    def bar_box(self):
        return self.bar_boxes()[0]

    def _annotate(self, img, time, scales):
        s = self.text_scale
        unit = UNITS.get(self.field, "")
        units = []
        for k, ((label, scale), (bx0, by0, bx1, by1)) in enumerate(
                zip(scales, self.bar_boxes(len(scales)))):
            rows = np.arange(by0, by1)
            t = (by1 - 1 - rows) / max(by1 - 1 - by0, 1)
            img[by0:by1, bx0:bx1] = colormap(t, map_for(scale.kind, k))[:, None, :]
            img[by0 - 1, bx0 - 1:bx1 + 1] = BLACK
            img[by1, bx0 - 1:bx1 + 1] = BLACK
            img[by0 - 1:by1 + 1, bx0 - 1] = BLACK
            img[by0 - 1:by1 + 1, bx1] = BLACK
            # pressures of 10 kPa and more are labelled in kPa
            f, u = (1e-3, "kPa") if unit == "Pa" and max(abs(scale.lo), abs(scale.hi)) >= 1e4 \
                else (1.0, unit)
            units.append(u)
            text = (f"{label} [{u}]" if u else label) if len(scales) > 1 else label
            if text:
                draw_text(img, text, bx0 - 1, by0 - 1 - self.pad - self.char_h, scale=s)
            tx = bx1 + 2 * s + 3 * s
            ticks = sorted(scale.ticks())
            placed = []
            for v in [ticks[-1], ticks[0]] + ticks[1:-1]:   # the ends first
                y = int(round(by0 + (1.0 - float(scale.t(v))) * (by1 - 1 - by0)))
                if any(abs(y - q) < self.char_h + s for q in placed):  # labels must not overlap
                    continue
                placed.append(y)
                img[max(y - s // 2, 0):y + s - s // 2, bx1:bx1 + 2 * s + 1] = BLACK
                draw_text(img, format_value(v * f), tx, y - self.char_h // 2 + s // 2, scale=s)
        if time is not None:
            draw_text(img, f"t = {time:.4f} s", self.pad, self.pad, scale=s)
        u = units[0] if len(units) == 1 else ""
        title = self.title or self.field
        title = f"{title} [{u}]" if u else title
        draw_text(img, title, self.width - self.pad, self.pad, scale=s, anchor="right")


def row_lists(py, reach, use, n_rows):
    """CSR lists of the particles whose support (centre row py, half-height reach, pixels)
    crosses each pixel row 0 .. n_rows - 1: (start (n_rows + 1,), items), in index order."""
    k = np.nonzero(use)[0]
    j0 = np.clip(np.floor(py[k] - reach[k]).astype(np.int64), 0, n_rows)
    j1 = np.clip(np.floor(py[k] + reach[k]).astype(np.int64) + 1, 0, n_rows)
    cnt = np.maximum(j1 - j0, 0)
    rows = np.repeat(j0 - np.cumsum(cnt) + cnt, cnt) + np.arange(int(cnt.sum()))
    items = np.repeat(k, cnt)
    order = np.argsort(rows, kind="stable")
    start = np.searchsorted(rows[order], np.arange(n_rows + 1)).astype(np.int32)
    return start, np.ascontiguousarray(items[order].astype(np.int32))


def _dilate(mask, r):
    """Boolean dilation by a (2r + 1) square (separable: rows, then columns)."""
    out = mask.copy()
    for d in range(1, r + 1):
        out[d:] |= mask[:-d]
        out[:-d] |= mask[d:]
    res = out.copy()
    for d in range(1, r + 1):
        res[:, d:] |= out[:, :-d]
        res[:, :-d] |= out[:, d:]
    return res


def interface_pixels(cat, density_of_phase, width=1):
    """Boolean mask of the fluid pixels (cat >= 0, a phase id) within `width` pixels
    (Chebyshev) of an EMPTY pixel (the free surface) or of a pixel of a lighter phase (the
    interface, drawn on the heavier side)."""
    out = np.zeros(cat.shape, bool)
    empty = cat == K.EMPTY
    for p, rho in density_of_phase.items():
        mine = cat == p
        if not mine.any():
            continue
        near = empty.copy()
        for q, rq in density_of_phase.items():
            if q != p and rq < rho:
                near |= cat == q
        out |= mine & _dilate(near, width)
    return out


def render_frame(particles, field="pressure", roi=None, size=(1280, 720), time=None,
                 vrange=None, dx=None, h=None, polygons=None, interface=True, **kw):
    """One frame of a snapshot dict: (height, width, 3) uint8 (keywords: see Canvas)."""
    return Canvas(size, field, roi, vrange, dx, h, interface, **kw).render(particles, time,
                                                                            polygons)
