"""Frames of zoned scenes (issue 14): a refinement zone's particles drawn at their own
smoothing length and volume, the free-surface detection with mixed spacings, and the
oger2005 scene's frame (flat as seeded, and with a wavy surface): a thin interface line,
the body inside its outline.  Helpers from test_render."""
import math

import numpy as np
import pytest

from taichi_sph import render as R
from test_render import DX, edge_distance, inside_polygon, lattice, pixel, pixel_world


def zone_blocks(fine=0.005, coarse=0.02):
    """A fine block (spacing 5 mm, x 0 .. 0.3, y 0 .. 0.2) beside a coarse one (20 mm,
    x 0.3 .. 0.6, y 0 .. 0.2) and a thin sheet of two fine rows (x 0.05 .. 0.25,
    y 0.25 .. 0.26) above the fine block; every particle of volume s^2 and smoothing length
    1.5 s of its own spacing s; the field 1 on 0.15 < x < 0.45, else 0 (a step inside each
    block)."""
    a = lattice(0, 60, 0, 40, fine)
    b = lattice(0, 15, 0, 10, coarse, x0=0.3)
    sheet = lattice(10, 50, 50, 52, fine)
    pos = np.concatenate([a, b, sheet])
    s = np.concatenate([np.full(len(a), fine), np.full(len(b), coarse),
                        np.full(len(sheet), fine)])
    n = len(pos)
    x = pos[:, 0]
    return dict(position=pos, kind=np.zeros(n, np.int32), phase=np.zeros(n, np.int32),
                pressure=((x > 0.15) & (x < 0.45)).astype(float), density=np.full(n, 1000.0),
                volume=s * s, smoothing_length=1.5 * s, mass=1000.0 * s * s)


def fluid_runs(cv, roi, x):
    """[(y_bottom, y_top)] of the runs of fluid pixels in the pixel column at x (the centres
    of their end pixels), top to bottom."""
    _, c = pixel(cv, roi, (x, roi[1]))
    col = cv.last_categories[:, c - cv.last_box[0]] >= 0
    d = np.diff(np.concatenate([[0], col.astype(int), [0]]))
    out = []
    for r0, r1 in zip(np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]):
        _, y_top = pixel_world(cv, roi, r0 + cv.last_box[1], c)
        _, y_bot = pixel_world(cv, roi, r1 - 1 + cv.last_box[1], c)
        out.append((float(y_bot), float(y_top)))
    return out


def test_zone_particles_drawn_at_their_own_size():
    """zone_blocks, drawn with the coarse spacing as the scene's dx (as render_run passes the
    run's far-field dx): each particle is drawn with its own volume and smoothing length.

    * The volume sets where the fluid ends (the Shepard sum reaches 1/2 half a spacing past
      the last particles): each block's top within 1/4 of its own spacing (+ 1 px) of
      y = 0.2, and the two-row fine sheet from 0.25 to 0.26 m to the same tolerance (drawn
      0.2506 .. 0.2594).  With the fine particles' volume 2x, 4x or 16x too large the sheet
      is drawn 2.3, 3.8 or 6.7 mm beyond 0.25 (tolerance 2.0 mm) and the block 2.2, 3.7 or
      6.6 mm over 0.2.
    * The smoothing length sets the width of the field's step (and a two-row sheet
      vanishes under a too-wide kernel): a pixel row across the steps (y = 0.15) is the
      Shepard interpolate f(x) = sum f_j V_j W(|x - x_j|, h_j) / sum V_j W computed in
      NumPy from each particle's own V_j, h_j, to 0.01 (it is 2e-8 off); the 10 .. 90 % ramp
      is 1.17 h_fine (8.8 mm) and 1.25 h_coarse (37 mm) wide.  With the
      fine h 1.25x, 2x or 4x too large (right volume) the row is 0.06, 0.17 or 0.30 off and
      the ramp 1.56, 2.5 or 5.3 h_fine wide; 0.75x or 0.5x too small: 0.08 or 0.22 off,
      0.78 or 0.39 h_fine; at 2x and 4x the sheet's Shepard sum stays under 1/2, only the
      particles' own discs are drawn and its two rows come apart (three runs of fluid
      pixels in the column, not two).
    * Each block's top is flat (one pixel row within 1 px over its interior).
    * The scene's dx changes nothing: the frame is the same bytes without it."""
    from taichi_sph.core.kernel import w_np_wendland
    fine, coarse = 0.005, 0.02
    p = zone_blocks(fine, coarse)
    roi = (0.0, 0.1, 0.6, 0.3)
    kw = dict(roi=roi, interface="none", scale="linear", vrange=(0.0, 1.0))
    cv = R.Canvas((960, 420), "pressure", dx=coarse, **kw)
    img = cv.render(p)
    assert (R.Canvas((960, 420), "pressure", **kw).render(p) == img).all()
    sc = cv.viewport(roi)[0]
    tol = 0.25 * fine + 1.0 / sc
    runs = fluid_runs(cv, roi, 0.15)
    assert len(runs) == 2, runs                    # the sheet, then the block
    (sheet_lo, sheet_hi), (_, top) = runs
    assert abs(sheet_lo - 0.25) <= tol and abs(sheet_hi - 0.26) <= tol, (sheet_lo, sheet_hi)
    assert abs(top - 0.2) <= tol, top
    runs = fluid_runs(cv, roi, 0.45)
    assert len(runs) == 1 and abs(runs[0][1] - 0.2) <= 0.25 * coarse + 1.0 / sc, runs
    # each block's top is flat: the same pixel row within 1 px over its interior (0 px
    # here; a disc of area V drawn on every particle, as at 48fa727, scallops it: 1 and 2 px)
    fl = cv.last_categories >= 0
    i0, j0 = cv.last_box[:2]
    r_gap = pixel(cv, roi, (0.0, 0.235))[0] - j0      # between the blocks and the sheet
    for lo, hi in ((0.05, 0.25), (0.36, 0.54)):
        tops = [np.argmax(fl[r_gap:, c]) for c in range(pixel(cv, roi, (lo, 0.15))[1] - i0,
                                                          pixel(cv, roi, (hi, 0.15))[1] - i0)]
        assert max(tops) - min(tops) <= 1, (lo, hi, max(tops) - min(tops))
    # the field along the pixel row at y = 0.15: the Shepard interpolate, each particle
    # with its own h and V
    r, _ = pixel(cv, roi, (0.0, 0.15))
    i0, j0 = cv.last_box[:2]
    cols = np.arange(cv.last_box[2] - i0) + i0
    xs, ys = pixel_world(cv, roi, r, cols)
    got = cv.last_values[r - j0]
    pos, h, vol = p["position"], p["smoothing_length"], p["volume"]
    for lo, hi, s in ((0.12, 0.18, fine), (0.35, 0.55, coarse)):
        m = (xs > lo) & (xs < hi)
        rr = np.hypot(xs[m, None] - pos[None, :, 0], ys - pos[None, :, 1])
        w = vol * w_np_wendland(rr, h)
        want = (w * p["pressure"]).sum(axis=1) / w.sum(axis=1)
        assert np.abs(got[m] - want).max() <= 0.01, (s, np.abs(got[m] - want).max())
        ramp = xs[m][(got[m] > 0.1) & (got[m] < 0.9)]
        width = (ramp.max() - ramp.min()) / (1.5 * s)          # in units of the zone's h
        assert 1.0 <= width <= 1.35, (s, width)


def test_lone_drops_and_one_particle_sheets_drawn_at_their_own_area():
    """Spray: a sheet one particle thick (40 particles, 5 mm, h = 1.5 s), a lone 5 mm drop
    and a lone 20 mm drop (h = 1.33 s).  Their Shepard sums peak at 0.50, 0.32 and 0.32,
    under the 1/2 that makes a pixel fluid in the bulk, so before the discs of area V of
    the particles the sum leaves uncovered (kernels.own_discs) nothing of them was drawn
    (0 fluid pixels).  Now each drop
    covers its own area V to 5 % (measured 1.01 and 1.01 V; the fine V of the coarse drop,
    or the coarse V of a fine one, is 16x off), the sheet 40 V to 5 % (0.97) in one run
    per pixel column, and a lone drop's pixels take its own value (the interpolate of one
    particle)."""
    fine, coarse = 0.005, 0.02
    xs = 0.05 + (np.arange(40) + 0.5) * fine
    pos = np.concatenate([np.stack([xs, np.full(40, 0.1)], 1), [[0.35, 0.1], [0.5, 0.1]]])
    s = np.concatenate([np.full(41, fine), [coarse]])
    n = len(pos)
    p = dict(position=pos, kind=np.zeros(n, np.int32), phase=np.zeros(n, np.int32),
             pressure=np.linspace(0.0, 1.0, n), volume=s * s, density=np.full(n, 1000.0),
             smoothing_length=np.concatenate([np.full(41, 1.5 * fine), [1.33 * coarse]]))
    roi = (0.0, 0.05, 0.6, 0.15)
    cv = R.Canvas((1280, 300), "pressure", roi=roi, interface="none", scale="linear",
                  vrange=(0.0, 1.0))
    cv.render(p)
    sc = cv.viewport(roi)[0]
    fluid = cv.last_categories >= 0
    i0, j0 = cv.last_box[:2]

    def cols(x0, x1):
        return slice(pixel(cv, roi, (x0, 0.1))[1] - i0, pixel(cv, roi, (x1, 0.1))[1] - i0 + 1)

    for (x0, x1), area in (((0.045, 0.255), 40 * fine ** 2), ((0.34, 0.36), fine ** 2),
                           ((0.47, 0.53), coarse ** 2)):
        got = fluid[:, cols(x0, x1)].sum() / (area * sc * sc)
        assert abs(got - 1.0) <= 0.05, ((x0, x1), got)
    sheet = fluid[:, cols(xs[0], xs[-1])]
    starts = (np.diff(sheet.astype(int), axis=0) == 1).sum(axis=0) + sheet[0]
    assert (starts == 1).all(), starts
    for x, k in ((0.35, 40), (0.5, 41)):
        r, c = pixel(cv, roi, (x, 0.1))
        assert cv.last_values[r - j0, c - i0] == pytest.approx(p["pressure"][k], abs=1e-9)


def test_drops_and_bubbles_in_another_phase_and_at_the_view_edge():
    """A water drop in air and an air bubble in water (one particle of 5 mm replacing one of
    a 30 x 10 lattice, h = 1.33 s): the surrounding phase's sum wins their pixels (0.68
    against 0.32), so the sums alone drew neither (0 pixels, as at 14d70d5); now each is
    the disc of its own area V to 5 % (0.997 V both).  The air's automatic bar stays at its
    300 Pa (to 2 %) beside the drop's 10 kPa (the drop is water: on the water's bar; that
    the discs are left out of their own phase's range is checked by
    test_render.py::test_spray_discs_do_not_set_an_automatic_range).  A lone 20 mm drop
    centred 1 mm outside the view's left edge is drawn where its disc enters the view (the
    segment, 0.444 V, to 0.05 V: 0.443 measured; it was dropped whole)."""
    s = 0.005
    a = lattice(0, 30, 0, 10, s)
    mid = np.argmin(np.hypot(a[:, 0] - 15.5 * s, a[:, 1] - 5.5 * s))
    roi = (0.0, 0.0, 30 * s, 10 * s)
    for inner, outer in ((0, 1), (1, 0)):
        phase = np.full(len(a), outer, np.int32)
        phase[mid] = inner
        n = len(a)
        p = dict(position=a, kind=np.zeros(n, np.int32), phase=phase,
                 pressure=np.where(phase == 0, 1e4, 300.0), volume=np.full(n, s * s),
                 smoothing_length=np.full(n, 1.33 * s),
                 density=np.where(phase == 0, 1000.0, 1.2))
        cv = R.Canvas((1280, 540), "pressure", roi=roi, interface="none",
                      phase_names=["water", "air"])
        cv.render(p)
        sc = cv.viewport(roi)[0]
        got = (cv.last_categories == inner).sum() / (s * s * sc * sc)
        assert abs(got - 1.0) <= 0.05, (inner, got)
        if inner == 0:
            assert dict(cv.last_scales)["air"].hi == pytest.approx(300.0, rel=0.02)
    d = 0.02
    p = dict(position=np.array([[0.05 - 0.001, 0.05]]), kind=np.zeros(1, np.int32),
             phase=np.zeros(1, np.int32), pressure=np.ones(1), volume=np.full(1, d * d),
             smoothing_length=np.full(1, 1.33 * d), density=np.full(1, 1000.0))
    roi = (0.05, 0.0, 0.15, 0.1)
    cv = R.Canvas((1280, 540), "pressure", roi=roi, interface="none", scale="linear",
                  vrange=(0.0, 2.0))
    cv.render(p)
    sc = cv.viewport(roi)[0]
    r = d / math.sqrt(math.pi)
    t = 0.001 / r
    segment = (math.acos(t) - t * math.sqrt(1.0 - t * t)) / math.pi        # 0.44
    got = (cv.last_categories == 0).sum() / (d * d * sc * sc)
    assert abs(got - segment) <= 0.05, (got, segment)

def oger_initial(dx=0.04):
    """The oger2005 scene's particles (zoned: 4 cm at the keel, 8 and 16 cm away) as seeded,
    hydrostatic pressure in the water, and the body's outline."""
    from taichi_sph.scenes import library
    from taichi_sph.scenes.seeding import build_particles
    scene = library.oger2005(dx=dx)
    scene.validate()
    a, _ = build_particles(scene)
    lvl = scene.info["water_level"]
    y = a["x"][:, 1]
    p = np.where((a["kind"] == 0) & (a["phase"] == 0), 1000 * 9.81 * (lvl - y), 0.0)
    parts = dict(position=a["x"], kind=a["kind"], phase=a["phase"], density=a["rho"],
                 mass=a["mass"], volume=a["vol"], smoothing_length=a["h"], pressure=p)
    b = scene.bodies[0]
    return scene, parts, b.world_vertices(np.asarray(b.position, float), float(b.angle))


def test_zoned_scene_frame_thin_interface_and_body_inside_its_outline():
    """The demo's view of the oger2005 scene (zoned, with air) as seeded: the black pixels
    off the body's outline are a thin fraction of the view (a ~2 px line; sized by the
    far-field dx they covered over a quarter), the water's interface line is at most 1.5
    of the local spacing thick and at the water level, the body colour lies within its
    outline (+-1 px) and fills it."""
    scene, p, poly = oger_initial()
    x0, lvl = scene.tank.width / 2, scene.info["water_level"]
    roi = (x0 - 0.5, lvl - 0.16, x0 + 0.5, lvl + 0.24)
    cv = R.Canvas((1280, 540), "pressure", roi=roi, phase_names=["water", "air"])
    img = cv.render(p, time=0.0, polygons=[poly])
    sc, _, _, (i0, j0, i1, j1) = cv.viewport(roi)
    rows, cols = np.mgrid[j0:j1, i0:i1]
    wx, wy = pixel_world(cv, roi, rows, cols)
    view = img[j0:j1, i0:i1]
    black = (view == 0).all(axis=2)
    off_outline = edge_distance(wx, wy, poly) > 2.0 / sc
    frac = (black & off_outline).sum() / black.size
    assert frac < 0.02, frac
    body = (view == R.BODY_COLOUR).all(axis=2)
    inside = inside_polygon(wx, wy, poly)
    near = edge_distance(wx, wy, poly) <= 1.0 / sc
    assert not (body & ~inside & ~near).any()                      # within the outline
    deep = inside & (edge_distance(wx, wy, poly) > 2.0 / sc)       # off the outline's line
    assert body[deep].all()                                        # ... and filled
    for x in (x0 - 0.47, x0 + 0.46):                               # clear of the hull
        r, c = pixel(cv, roi, (x, lvl))
        col = black[:, c - i0]
        run = np.nonzero(col)[0]
        assert len(run) >= 1
        assert len(run) <= 1.5 * 0.04 * sc                         # <= 1.5 local spacings
        _, y_line = pixel_world(cv, roi, run + j0, c)
        assert np.all(np.abs(y_line - lvl) <= 0.5 * 0.04 + 2.0 / sc), y_line


def wavy(p, scene, amplitude=0.02, wavelength=0.25, depth=0.2):
    """The oger2005 particles p with the water surface and the air over it moved to a sine:
    every fluid particle up by eta(x) (1 - |y - level| / depth) (zero beyond `depth`),
    eta = amplitude sin(2 pi (x - x_keel) / wavelength).  Returns the moved particles and
    the interface y(x) = level + (1 - s / (2 depth)) eta(x) at local spacing s (midway
    between the first water and air rows, each half a spacing off the level)."""
    x0, lvl = scene.tank.width / 2, scene.info["water_level"]
    x, y = p["position"].T

    def eta(x):
        return amplitude * np.sin(2 * np.pi * (np.asarray(x) - x0) / wavelength)
    move = np.where(p["kind"] == 0, eta(x) * np.clip(1 - np.abs(y - lvl) / depth, 0, None), 0)
    q = dict(p, position=np.stack([x, y + move], 1))
    return q, lambda x, s: lvl + (1 - s / (2 * depth)) * eta(x)


def test_zoned_scene_frame_thin_interface_on_a_wavy_surface():
    """The zoned oger2005 scene (dx = 0.04) with its water surface a sine (wavy: 2 cm, 0.25 m
    long, slopes up to 0.5), drawn in the demo's view (all at the 4 cm spacing, under the
    hull) and in a view across the zone edge at x = 0.8 m (8 cm spacing to its left): the
    black pixels off the hull's outline are under 2 % of the view (0.60 % and 0.56 %), all
    the frame's black pixels (text and outline too) under 3 % of the frame; every 4 cm
    across the view the column crosses one black run, at most 1.5 local spacings thick
    (2-3 px; up to 0.075 spacing) and within half a local spacing + 2 px of the sine.  With
    line_width=16 the black is 4.8 % and 4.5 % of the views."""
    scene, p, poly = oger_initial()
    x0, lvl = scene.tank.width / 2, scene.info["water_level"]
    q, surface = wavy(p, scene)
    fluid = p["kind"] == 0
    spacing = np.sqrt(p["mass"] / np.where(fluid, p["density"], 1.0))
    for roi in ((x0 - 0.5, lvl - 0.16, x0 + 0.5, lvl + 0.24), (0.3, lvl - 0.2, 1.3, lvl + 0.2)):
        cv = R.Canvas((1280, 540), "pressure", roi=roi, phase_names=["water", "air"])
        img = cv.render(q, time=0.0, polygons=[poly])
        assert (img == 0).all(axis=2).mean() < 0.03
        sc, _, _, (i0, j0, i1, j1) = cv.viewport(roi)
        wx, wy = pixel_world(cv, roi, *np.mgrid[j0:j1, i0:i1])
        black = (img[j0:j1, i0:i1] == 0).all(axis=2) & (edge_distance(wx, wy, poly) > 2.0 / sc)
        assert black.mean() < 0.02, (roi, black.mean())
        for x in np.arange(roi[0] + 0.02, roi[2] - 0.01, 0.04):
            near = np.argsort(np.where(fluid, np.hypot(q["position"][:, 0] - x,
                                                       q["position"][:, 1] - lvl), np.inf))
            s = float(np.median(spacing[near[:4]]))               # the local spacing
            _, c = pixel(cv, roi, (x, lvl))
            run = np.nonzero(black[:, c - i0])[0]
            assert len(run) >= 1 and (np.diff(run) == 1).all(), (x, run)   # one line
            assert len(run) <= 1.5 * s * sc, (x, len(run), s)
            _, y_line = pixel_world(cv, roi, run + j0, c)
            off = np.abs(y_line - surface(x, s)).max()
            assert off <= 0.5 * s + 2.0 / sc, (x, off, s)


def mixed_tank(ny=8):
    """A fine block (spacing DX/2, x 0 .. 8 DX) beside a coarse one (DX, x 8 DX .. 16 DX),
    both ny DX deep, on walls of 3 layers (left wall and floor under the fine block at the
    fine spacing, the rest at the coarse one: a zoned scene's walls follow its zones).
    Returns position, spacing, kind, phase."""
    d = DX / 2
    fine, coarse = lattice(0, 16, 0, 2 * ny, d), lattice(0, 8, 0, ny, DX, x0=8 * DX)
    wf = np.concatenate([lattice(-6, 16, -6, 0, d), lattice(-6, 0, 0, 2 * ny + 4, d)])
    wc = np.concatenate([lattice(0, 11, -3, 0, DX, x0=8 * DX), lattice(0, 3, 0, ny + 2, DX,
                                                                       x0=16 * DX)])
    parts = (fine, coarse, wf, wc)
    pos = np.concatenate(parts)
    s = np.concatenate([np.full(len(a), sp) for a, sp in zip(parts, (d, DX, d, DX))])
    kind = np.repeat(np.array([0, 0, 1, 1], np.int32), [len(a) for a in parts])
    return pos, s, kind, np.where(kind == 0, 0, -1).astype(np.int32)


def test_interface_particles_with_mixed_spacings():
    """mixed_tank: with each particle's own spacing the free-surface particles are exactly
    the top row of each block (16 fine, 8 coarse), none at the seam between the blocks nor
    in the bulk.  One spacing for all is wrong on one side: DX marks 0 of the fine block's
    16 (its sums read 4x too full) and 7 of the coarse block's 8; DX/2 marks all 64 coarse
    particles (4x too empty) and 31 fine ones.  One h for all (spacings right): 1.33 DX
    marks the fine block's second row too, 1.33 DX/2 none of the coarse block's top row;
    neighbours counted at the particle's own volume V_i instead of V_j: 15 fine particles
    along the seam marked, 1 of the top row missed."""
    pos, s, kind, phase = mixed_tank()
    rho = np.where(kind == 0, 1000.0, 0.0)
    fluid, y = kind == 0, pos[:, 1]
    top = fluid & np.isclose(y, 8 * DX - 0.5 * s)
    assert top.sum() == 24
    m = R.detect_interface(pos, phase, kind, s, density=rho)
    assert (m == top).all(), (np.round(pos[m & ~top] / DX, 2), np.round(pos[top & ~m] / DX, 2))
    assert (R.detect_interface(pos, phase, kind, s, h=1.33 * s, density=rho) == m).all()
    one = R.detect_interface(pos, phase, kind, DX, density=rho)      # the far field's dx
    assert not one[top & (s < DX)].any()


def test_the_recorder_and_render_run_size_each_particle_from_the_run(tmp_path):
    """The two paths real frames take keep each particle's own size.  FrameRecorder (the
    demo's frames) draws render.sim_particles(sim): for the zoned oger2005 scene (dx = 0.04:
    4, 8 and 16 cm) every particle's volume is the solver's (m / rho for the fluid, as
    seeded for walls and body) and its smoothing length the seeded one, three spacings in
    the fluid.  render_run (`taichi-sph render`) draws zone_blocks saved in a run.h5 whose
    config dx is the coarse spacing to the same bytes as Canvas.render of the snapshot, and
    not to those of the particles sized from that dx (the bug of issue 14).  With
    sim_particles giving every particle the scene's dx, only the demo's side-by-side check
    (a slow test) failed before."""
    import imageio.v3 as iio
    import taichi_sph as ts
    from taichi_sph.io.hdf5 import RunWriter
    from taichi_sph.scenes import library
    from taichi_sph.scenes.seeding import build_particles
    scene = library.oger2005(dx=0.04)
    p = R.sim_particles(ts.Simulation(scene))
    a, _ = build_particles(scene)
    fluid = a["kind"] == 0
    assert np.allclose(p["position"], a["x"]) and (p["kind"] == a["kind"]).all()
    assert np.allclose(p["volume"][fluid], a["mass"][fluid] / a["rho"][fluid], rtol=1e-5)
    assert np.allclose(p["volume"][~fluid], a["vol"][~fluid], rtol=1e-5)
    assert np.allclose(p["smoothing_length"], a["h"], rtol=1e-5)
    assert np.allclose(np.unique(np.round(np.sqrt(p["volume"][fluid]), 4)), [0.04, 0.08, 0.16])
    fine, coarse = 0.005, 0.02
    snap = zone_blocks(fine, coarse)
    w = RunWriter(str(tmp_path / "run.h5"), {"dx": coarse})
    w.write_snapshot(0.1, 10, snap)
    w.close()
    roi = (0.0, 0.1, 0.6, 0.3)
    kw = dict(roi=roi, interface="none", scale="linear", vrange=(0.0, 1.0))
    (path,) = R.render_run(str(tmp_path), size=(960, 420), movie="none", **kw)
    got = iio.imread(path)
    cv = R.Canvas((960, 420), "pressure", **kw)
    assert (got == cv.render(snap, time=0.1)).all()
    n = len(snap["position"])
    by_dx = dict(snap, volume=np.full(n, coarse ** 2), smoothing_length=np.full(n, 1.5 * coarse))
    assert (got != cv.render(by_dx, time=0.1)).any(axis=2).mean() > 0.01
