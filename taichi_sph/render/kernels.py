"""The offscreen drawing kernels (Taichi, CPU or GPU, no display): kernel splats of the
particles into per-channel pixel sums, their resolution into a category and an interpolated
value per pixel, polygons, and dots.

The smooth field (issue 14): the value at pixel centre x is the Shepard interpolate over the
fluid particles j of the pixel's phase,

    f(x) = sum_j f_j V_j W(|x - x_j|, h_j) / sum_j V_j W(|x - x_j|, h_j)

(Wendland C2 kernel, support 2 h_j, each particle with its own volume V_j and smoothing
length h_j: the scatter form, so a zone's particles spread over their own support; the
formula is the solver's, core.kernel.wendland_w, evaluated in float32 on pixel distances
and summed in float64).  The
denominator, the Shepard sum, is ~1 inside the fluid and falls to 1/2 at its edge: a pixel
belongs to the fluid (or a wall) where the sum over all particles reaches `coverage` (1/2),
or inside the disc of area V_j of a fluid particle that the sum leaves uncovered (spray: a
lone drop's sum peaks at 0.32; own_discs).
Each pixel row is summed by one thread over the particles whose support crosses it, in a
fixed order (a row list built in NumPy): no atomics, and the bytes of a frame do not depend
on the order the threads run in.
"""
import math

import taichi as ti

from ..core import kernel

EMPTY, COVERED = -1, -2     # no particle / only a body's particles (their polygon is drawn)
WALL_CAT, BODY_CAT = 1000, 1001


@ti.kernel
def splat_rows(px: ti.types.ndarray(dtype=ti.f64, ndim=1),
               py: ti.types.ndarray(dtype=ti.f64, ndim=1),
               hpx: ti.types.ndarray(dtype=ti.f64, ndim=1),
               vpx: ti.types.ndarray(dtype=ti.f64, ndim=1),
               chan: ti.types.ndarray(dtype=ti.i32, ndim=1),
               val: ti.types.ndarray(dtype=ti.f64, ndim=1),
               row_start: ti.types.ndarray(dtype=ti.i32, ndim=1),
               row_items: ti.types.ndarray(dtype=ti.i32, ndim=1),
               wsum: ti.types.ndarray(dtype=ti.f64, ndim=3),
               fsum: ti.types.ndarray(dtype=ti.f64, ndim=3),
               n_values: ti.i32, bw: ti.i32):
    """Pixel row j (box-relative) gathers every particle k of row_items[row_start[j] ..
    row_start[j + 1]] (those whose support 2 h crosses the row, in index order): V W(r, h)
    into wsum[chan] and V W f into fsum[chan] (chan < n_values), along the row's pixels
    within 2h.  px, py: centre, hpx, vpx: smoothing length and volume, in pixel units; val:
    the field.  One thread per row, particles in a fixed order: the same bytes whatever the
    thread schedule, no atomics."""
    for j in range(row_start.shape[0] - 1):
        yc = ti.cast(j, ti.f64) + 0.5
        for m in range(row_start[j], row_start[j + 1]):
            k = row_items[m]
            c = chan[k]
            h = hpx[k]
            R = 2.0 * h
            ey = yc - py[k]
            half2 = R * R - ey * ey
            if half2 > 0:
                half = ti.sqrt(half2)
                cx = px[k]
                i0 = ti.max(ti.cast(ti.floor(cx - half), ti.i32), 0)
                i1 = ti.min(ti.cast(ti.floor(cx + half), ti.i32), bw - 1)
                # W(r, h) V = a (1 - q/2)^4 (2 q + 1), q = r / h: kernel.wendland_w, the
                # solver's formula, in f32 along the row (pixel distances), summed in f64
                a = ti.cast(vpx[k] * kernel.WENDLAND / (h * h), ti.f32)
                inv_h = ti.cast(1.0 / h, ti.f32)
                ey2 = ti.cast(ey * ey, ti.f32)
                cx32 = ti.cast(cx - ti.floor(cx), ti.f32)
                base = ti.cast(ti.floor(cx), ti.i32)
                fv = val[k]
                for i in range(i0, i1 + 1):
                    ex = ti.cast(i - base, ti.f32) + 0.5 - cx32
                    q = ti.sqrt(ex * ex + ey2) * inv_h
                    if q < 2.0:
                        w = ti.cast(kernel.wendland_w(q, a, ti.max), ti.f64)
                        wsum[c, j, i] += w
                        if c < n_values:
                            fsum[c, j, i] += w * fv


@ti.kernel
def own_discs(px: ti.types.ndarray(dtype=ti.f64, ndim=1),
              py: ti.types.ndarray(dtype=ti.f64, ndim=1),
              vpx: ti.types.ndarray(dtype=ti.f64, ndim=1),
              chan: ti.types.ndarray(dtype=ti.i32, ndim=1),
              wsum: ti.types.ndarray(dtype=ti.f64, ndim=3),
              n_values: ti.i32, coverage: ti.f64,
              own: ti.types.ndarray(dtype=ti.i32, ndim=2)):
    """own[j, i] = 1 + the phase, inside the disc of area V (radius sqrt(V / pi)) of each
    fluid particle (chan < n_values) whose own phase's Shepard sum at its pixel is under
    `coverage` while the pixel would not be drawn (all sums under `coverage`) or would go
    to another fluid phase: spray and bubbles, which the sums alone would not draw or would
    give to the phase around them (a lone drop's sum peaks at 0.32 for h = 1.33 s, a sheet
    one particle thick at 0.50 for h = 1.5 s; a water drop in air has the air's 0.68 around
    it).  A particle its phase covers (a surface row: 0.76), or that wins its own pixel,
    keeps the sums' smooth edge.  A particle centred
    outside the view is judged at the nearest pixel of the view.  Where discs of two phases
    meet, the higher phase index wins (atomic max: the same bytes whatever the thread
    schedule)."""
    bh, bw = own.shape[0], own.shape[1]
    for k in range(px.shape[0]):
        c = chan[k]
        r = ti.sqrt(vpx[k] / math.pi)
        if (0 <= c < n_values and px[k] + r >= 0.0 and px[k] - r <= bw and py[k] + r >= 0.0
                and py[k] - r <= bh):
            ic = ti.min(ti.max(ti.cast(ti.floor(px[k]), ti.i32), 0), bw - 1)
            jc = ti.min(ti.max(ti.cast(ti.floor(py[k]), ti.i32), 0), bh - 1)
            own_w = wsum[c, jc, ic]
            total = ti.cast(0.0, ti.f64)
            beaten = 0  # another fluid phase has more weight at the particle's pixel
            for m in range(wsum.shape[0]):
                total += wsum[m, jc, ic]
                if m < n_values and m != c and wsum[m, jc, ic] > own_w:
                    beaten = 1
            if own_w < coverage and (total < coverage or beaten == 1):
                for j in range(ti.max(ti.cast(ti.floor(py[k] - r), ti.i32), 0),
                               ti.min(ti.cast(ti.floor(py[k] + r), ti.i32), bh - 1) + 1):
                    for i in range(ti.max(ti.cast(ti.floor(px[k] - r), ti.i32), 0),
                                   ti.min(ti.cast(ti.floor(px[k] + r), ti.i32), bw - 1) + 1):
                        ex = ti.cast(i, ti.f64) + 0.5 - px[k]
                        ey = ti.cast(j, ti.f64) + 0.5 - py[k]
                        if ex * ex + ey * ey <= r * r:
                            ti.atomic_max(own[j, i], c + 1)


@ti.kernel
def classify(wsum: ti.types.ndarray(dtype=ti.f64, ndim=3),
             fsum: ti.types.ndarray(dtype=ti.f64, ndim=3),
             own: ti.types.ndarray(dtype=ti.i32, ndim=2),
             n_values: ti.i32, coverage: ti.f64, draw_bodies: ti.i32, ambient: ti.i32,
             contact: ti.f64,
             cat: ti.types.ndarray(dtype=ti.i32, ndim=2),
             value: ti.types.ndarray(dtype=ti.f64, ndim=2)):
    """Per pixel: inside a spray disc (own_discs) that disc's phase; else EMPTY where the
    Shepard sum of the channels drawn from particles is below `coverage`; else the
    channel of largest sum among the fluid phases (0 .. n_values - 1) and the wall (next
    channel), or the body (last channel, when draw_bodies; else its pixels are COVERED unless
    a fluid or wall sum is there); value = fsum / wsum of the phase (the Shepard
    interpolate, normalised units).  A body drawn from its outline (draw_bodies 0) does not
    make a fluid by itself: its particles' kernel tails reach 2 h past the hull, and where
    the body's sum completed the coverage the pixel went to any fluid with weight there,
    painting the gap between a hovering hull and the water as water (1.6 mm left of a gap
    of 1.5 spacings; before contact the water reached the keel through the cushion).  Where
    it completes the coverage now, the pixel is the best fluid only if that fluid is in
    contact (its own sum at least `contact`: canvas.CONTACT_SUM) or is the `ambient` phase
    (>= 0 in a scene with a gas over its liquids: fields.ambient_phase, the air, which fills
    what the particles next to a hull leave unresolved); else COVERED where the body's sum
    is the largest (the body's side: Canvas.render makes it EMPTY outside the outline),
    EMPTY on the fluid's.
    """
    for j, i in ti.ndrange(cat.shape[0], cat.shape[1]):
        total = ti.cast(0.0, ti.f64)
        for c in range(n_values + 1 + draw_bodies):
            total += wsum[c, j, i]
        best = -1
        bestw = ti.cast(0.0, ti.f64)
        for c in range(n_values + 1):
            if wsum[c, j, i] > bestw:
                bestw = wsum[c, j, i]
                best = c
        body = wsum[n_values + 1, j, i]
        out = EMPTY
        v = ti.cast(0.0, ti.f64)
        if own[j, i] > 0:
            out = own[j, i] - 1
            v = fsum[out, j, i] / ti.max(wsum[out, j, i], 1e-300)
        elif draw_bodies == 0 and total < coverage and total + body >= coverage:
            if 0 <= best < n_values and (best == ambient or bestw >= contact):
                out = best              # a fluid the body's particles complete: in contact
                v = fsum[best, j, i] / bestw
            elif body >= bestw:
                out = COVERED           # the body's side (inside an outline drawn unfilled)
        elif total >= coverage:
            if draw_bodies == 1 and body >= bestw:
                out = BODY_CAT
            elif best < 0:
                out = COVERED
            elif best == n_values:
                out = WALL_CAT
            else:
                out = best
                v = fsum[best, j, i] / bestw
        cat[j, i] = out
        value[j, i] = v


@ti.kernel
def dots(img: ti.types.ndarray(dtype=ti.u8, ndim=3),
         px: ti.types.ndarray(dtype=ti.f64, ndim=1), py: ti.types.ndarray(dtype=ti.f64, ndim=1),
         rad: ti.types.ndarray(dtype=ti.f64, ndim=1),
         x0: ti.i32, y0: ti.i32, x1: ti.i32, y1: ti.i32):
    """Black discs of radius rad (pixels; at least the pixel of the centre) at px, py."""
    for k in range(px.shape[0]):
        cx, cy, r = px[k], py[k], rad[k]
        ic = ti.cast(ti.floor(cx), ti.i32)
        jc = ti.cast(ti.floor(cy), ti.i32)
        for j in range(ti.max(ti.cast(ti.floor(cy - r), ti.i32), y0),
                       ti.min(ti.cast(ti.floor(cy + r), ti.i32), y1 - 1) + 1):
            for i in range(ti.max(ti.cast(ti.floor(cx - r), ti.i32), x0),
                           ti.min(ti.cast(ti.floor(cx + r), ti.i32), x1 - 1) + 1):
                ex = ti.cast(i, ti.f64) + 0.5 - cx
                ey = ti.cast(j, ti.f64) + 0.5 - cy
                if ex * ex + ey * ey <= r * r or (i == ic and j == jc):
                    for c in ti.static(range(3)):
                        img[j, i, c] = ti.cast(0, ti.u8)


@ti.func
def _polygon_hit(seg: ti.types.ndarray(dtype=ti.f32, ndim=2), h2: ti.f32, qx: ti.f32,
                 qy: ti.f32) -> ti.i32:
    """For the pixel centre (qx, qy): 2 if it lies within sqrt(h2) of an edge of the polygon
    `seg` (edges ax, ay, bx, by in pixels), else 1 if inside it (even-odd rule), else 0."""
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
    out = inside
    if edge == 1:
        out = 2
    return out


@ti.kernel
def polygon(img: ti.types.ndarray(dtype=ti.u8, ndim=3),
            seg: ti.types.ndarray(dtype=ti.f32, ndim=2), half: ti.f32, fill: ti.i32,
            fr: ti.i32, fg: ti.i32, fb: ti.i32,
            x0: ti.i32, y0: ti.i32, x1: ti.i32, y1: ti.i32):
    """One closed polygon given by its edges (ax, ay, bx, by) in pixels: pixels whose centre
    lies within `half` of an edge turn black; with fill, those inside (even-odd rule) take
    the fill colour."""
    h2 = half * half
    for j, i in ti.ndrange((y0, y1), (x0, x1)):
        hit = _polygon_hit(seg, h2, ti.cast(i, ti.f32) + 0.5, ti.cast(j, ti.f32) + 0.5)
        if hit == 2:
            for c in ti.static(range(3)):
                img[j, i, c] = ti.cast(0, ti.u8)
        elif fill == 1 and hit == 1:
            img[j, i, 0] = ti.cast(fr, ti.u8)
            img[j, i, 1] = ti.cast(fg, ti.u8)
            img[j, i, 2] = ti.cast(fb, ti.u8)


@ti.kernel
def polygon_cover(cover: ti.types.ndarray(dtype=ti.i32, ndim=2),
                  seg: ti.types.ndarray(dtype=ti.f32, ndim=2), half: ti.f32, fill: ti.i32,
                  x0: ti.i32, y0: ti.i32, x1: ti.i32, y1: ti.i32, i0: ti.i32, j0: ti.i32):
    """cover[j - j0, i - i0] = 1 at the pixels `polygon` (same arguments) turns black or
    fills: what a body hides of the fluid, so that a colour range is not set by it."""
    h2 = half * half
    for j, i in ti.ndrange((y0, y1), (x0, x1)):
        hit = _polygon_hit(seg, h2, ti.cast(i, ti.f32) + 0.5, ti.cast(j, ti.f32) + 0.5)
        if hit == 2 or (fill == 1 and hit == 1):
            cover[j - j0, i - i0] = 1
