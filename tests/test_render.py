"""Offscreen frames (issue 14): each particle drawn at its own size, a smooth (Shepard) field,
a thin free-surface / interface line, bodies filled exactly inside their outline, colour
scales per phase; frames during a run, `taichi-sph render`, the movie, XDMF."""
import builtins
import json
import os
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph import render as R
from taichi_sph.cli import main
from taichi_sph.core.errors import SceneError
from taichi_sph.io.hdf5 import RunWriter
from taichi_sph.io.xdmf import write_xdmf

DX = 0.02


def lattice(i0, i1, j0, j1, d=DX, x0=0.0):
    X, Y = np.meshgrid(x0 + (np.arange(i0, i1) + 0.5) * d, (np.arange(j0, j1) + 0.5) * d)
    return np.stack([X.ravel(), Y.ravel()], 1)


def tank(nx=20, ny=10, air_rows=0, layers=3, lid=False, body=None):
    """Water on a lattice [0, nx dx] x [0, ny dx] (air rows above it if asked), walls of
    `layers` rows left, right and below (and above with lid); pressure linear in x, 0..1000;
    every particle of volume dx^2 and smoothing length 1.33 dx."""
    top = ny + air_rows
    water = lattice(0, nx, 0, ny)
    air = lattice(0, nx, ny, top)
    walls = [lattice(-layers, nx + layers, -layers, 0), lattice(-layers, 0, 0, top + 2),
             lattice(nx, nx + layers, 0, top + 2)]
    if lid:
        walls.append(lattice(0, nx, top, top + layers))
    wall = np.concatenate(walls)
    parts = [water, air, wall] + ([body] if body is not None else [])
    pos = np.concatenate(parts)
    n, nw, na = len(pos), len(water), len(air)
    kind = np.full(n, 1, np.int32)
    kind[:nw + na] = 0
    if body is not None:
        kind[-len(body):] = 2
    phase = np.full(n, -1, np.int32)
    phase[:nw] = 0
    phase[nw:nw + na] = 1
    rho = np.zeros(n)
    rho[:nw], rho[nw:nw + na] = 1000.0, 1.2
    xf = pos[:, 0]
    pressure = np.where(kind == 0, 1000.0 * (xf - 0.5 * DX) / ((nx - 1) * DX), 0.0)
    return dict(position=pos, velocity=np.zeros((n, 2)), density=rho, pressure=pressure,
                mass=rho * DX * DX, phase=phase, kind=kind, volume=np.full(n, DX * DX),
                smoothing_length=np.full(n, 1.33 * DX))


def pixel(canvas, roi, xy):
    c, r = np.floor(canvas.world_to_pixel(np.asarray(xy, float), roi)).astype(int)
    return r, c


def pixel_world(canvas, roi, rows, cols):
    """World (x, y) of pixel centres."""
    return canvas.pixel_to_world(rows, cols, roi)


def lut_index(rgb, lut=None):
    lut = R.LUT if lut is None else lut
    d = ((lut[None, :, :].astype(int) - np.asarray(rgb, int).reshape(-1, 1, 3)) ** 2).sum(-1)
    return d.argmin(axis=1)


# ----------------------------------------------------------------------------- colours
def test_colour_maps_luminance_orders_the_values():
    for name in ("viridis", "plasma"):                  # sequential: increasing
        assert np.all(np.diff(R.luminance(R.MAPS[name])) > 0), name
    for name in ("blue_red", "green_purple"):           # diverging: light centre
        lum = R.luminance(R.MAPS[name])
        assert np.all(np.diff(lum[:128]) > 0) and np.all(np.diff(lum[128:]) < 0), name
        assert lum[127] < R.luminance(R.WHITE) - 0.2    # centre tells from the background
    assert tuple(R.colormap(0.0)) == tuple(R.LUT[0]) and tuple(R.colormap(1.0)) == tuple(R.LUT[255])
    assert tuple(R.colormap(np.nan)) == (255, 0, 255)
    assert tuple(R.colormap(2.0)) == tuple(R.LUT[255])


def test_scales():
    lin = R.Scale("linear", 2.0, 6.0)
    assert lin.t(2.0) == 0.0 and lin.t(6.0) == 1.0 and lin.t(3.0) == 0.25
    sym = R.Scale("symmetric", -1.0, 4.0, centre=1.0)        # a = 3 about 1
    assert (sym.lo, sym.hi) == (-2.0, 4.0) and sym.t(1.0) == 0.5 and sym.t(2.5) == 0.75
    log = R.Scale("log", -1e5, 2e5, linthresh=100.0)         # a = 2e5
    assert log.t(0.0) == 0.5 and log.t(2e5) == 1.0 and log.t(-2e5) == 0.0
    # one decade is the same step anywhere above the linear part: t(1e4) - t(1e3)
    step = np.log1p(1e4 / 100) - np.log1p(1e3 / 100)
    assert log.t(1e4) - log.t(1e3) == pytest.approx(0.5 * step / np.log1p(2e3))
    assert log.t(-1e3) == pytest.approx(1.0 - log.t(1e3))
    assert {-1e4, -1e3, 0.0, 1e3, 1e4, 1e5} <= set(log.ticks())
    with pytest.raises(SceneError) as e:
        R.Scale("cubic", 0, 1)
    assert e.value.parameter == "scale"


def test_a_canvas_refuses_a_phase_range_it_cannot_draw():
    """Canvas.render with a per-phase vrange: a key that names no phase of the snapshot, or
    a phase's range where one bar covers every phase (phases='together'), is a SceneError
    naming vrange (before, the range was dropped without a word and the bar ranged
    itself); a phase's own range on its own bar is drawn."""
    p = tank(nx=20, ny=10, air_rows=4)
    names = ["water", "air"]
    for kw, key in (({"vrange": {"Water": (0.0, 1e3)}}, "Water"),
                    ({"vrange": {"water": (0.0, 1e3), "air": (-5.0, 5.0)},
                      "phases": "together"}, None)):
        cv = R.Canvas((400, 300), "pressure", phase_names=names, **kw)
        with pytest.raises(SceneError) as e:
            cv.render(p)
        assert e.value.parameter == "vrange" and (key is None or e.value.value == key)
    cv = R.Canvas((400, 300), "pressure", phase_names=names, vrange={"water": (-2e3, 2e3)})
    cv.render(p)
    bars = dict(cv.last_scales)
    assert (bars["water"].lo, bars["water"].hi) == (-2e3, 2e3)
    # a phase by a NumPy index (np.unique's) is drawn as by its int; a phase given two
    # ranges (by its name and its index) is refused: which one would be drawn is not said
    cv = R.Canvas((400, 300), "pressure", phase_names=names, vrange={np.int64(1): (-5.0, 5.0)})
    cv.render(p)
    assert (dict(cv.last_scales)["air"].lo, dict(cv.last_scales)["air"].hi) == (-5.0, 5.0)
    cv = R.Canvas((400, 300), "pressure", phase_names=names,
                  vrange={0: (-1e3, 1e3), "water": (-2e3, 2e3)})
    with pytest.raises(SceneError, match="given two") as e:
        cv.render(p)
    assert e.value.parameter == "vrange"


def test_the_log_scale_is_linear_within_a_hundredth_of_its_range_by_default():
    """colour.py's log scale without linthresh: L = a / 100 (two decades below the largest
    |d|, the default frames.md and --linthresh's help state), so t(c + L) = 1/2 + ln 2 /
    (2 ln 101), whatever the centre."""
    log = R.Scale("log", 1e5 - 2e5, 1e5 + 3e5, centre=1e5)      # a = 3e5 about 1e5
    assert log.linthresh == pytest.approx(3e3)
    assert log.t(1e5 + 3e3) == pytest.approx(0.5 + 0.5 * np.log(2.0) / np.log(101.0))
    assert log.t(1e5 - 3e3) == pytest.approx(0.5 - 0.5 * np.log(2.0) / np.log(101.0))


@pytest.mark.parametrize("background", [0.0, 1e5])
def test_pressure_is_centred_on_the_background_pressure(background):
    """The default pressure scale is symmetric about the scene's background pressure P_b
    (Canvas background_pressure; FrameRecorder and render_run pass the scene's): with
    p = P_b + rho g (H - y), the water just under the free surface is the diverging map's
    light centre and the bottom its red end, for P_b = 0 and for 1e5 Pa alike (centred on 0,
    the water at 1e5 Pa would all be red)."""
    nx, ny = 40, 20
    p = tank(nx=nx, ny=ny)
    H, g = ny * DX, 9.81
    fluid = p["kind"] == 0
    p["pressure"] = np.where(fluid, background + 1000.0 * g * (H - p["position"][:, 1]), 0.0)
    roi = (0.0, 0.0, nx * DX, ny * DX)
    cv = R.Canvas((800, 480), "pressure", roi=roi, clip=0.0, interface="none",
                  background_pressure=background)
    assert cv.kind_and_centre() == ("symmetric", background)
    img = cv.render(p)
    lut = R.MAPS["blue_red"]
    top = lut_index(img[pixel(cv, roi, (0.4, H - 1.5 * DX))], lut)[0]
    bottom = lut_index(img[pixel(cv, roi, (0.4, 0.5 * DX))], lut)[0]
    assert abs(int(top) - 128) <= 12, top           # 1.5 dx under the surface: 0.075 of a
    assert bottom >= 245, bottom


# ----------------------------------------------------------------------------- the field
def test_hydrostatic_field_renders_its_colour_between_the_particles():
    """p = rho g (H - y) on a lattice (linear scale 0 .. rho g H): interior pixels, on the
    particle rows and midway between them, show colormap(p(y) / p_max) to one LUT step;
    tiles of the nearest particle would be up to half a row = 6 steps off."""
    nx, ny = 40, 20
    p = tank(nx=nx, ny=ny)
    H, g = ny * DX, 9.81
    fluid = p["kind"] == 0
    p["pressure"] = np.where(fluid, 1000.0 * g * (H - p["position"][:, 1]), 0.0)
    pmax = 1000.0 * g * H
    roi = (0.0, 0.0, nx * DX, ny * DX)
    cv = R.Canvas((800, 480), "pressure", roi=roi, vrange=(0.0, pmax), scale="linear",
                  interface="none")
    img = cv.render(p)
    errors = []
    for y in np.arange(5.0, 15.01, 0.25) * DX:           # on rows (k + 1/2) and between
        for x in (0.2, 0.37, 0.55):
            r, c = pixel(cv, roi, (x, y))
            _, yc = pixel_world(cv, roi, r, c)
            want = np.clip(np.round(1000.0 * g * (H - yc) / pmax * 255), 0, 255)
            errors.append(int(lut_index(img[r, c])[0]) - int(want))
    assert max(abs(e) for e in errors) <= 1, errors


def inside_polygon(px, py, poly):
    """Even-odd rule for points (px, py) against a closed polygon (N x 2)."""
    inside = np.zeros(np.shape(px), bool)
    for (ax, ay), (bx, by) in zip(poly, np.roll(poly, -1, axis=0)):
        cross = (ay > py) != (by > py)
        with np.errstate(divide="ignore", invalid="ignore"):
            xs = ax + (py - ay) / (by - ay) * (bx - ax)
        inside ^= cross & (px < xs)
    return inside


def edge_distance(px, py, poly):
    d = np.full(np.shape(px), np.inf)
    for (ax, ay), (bx, by) in zip(poly, np.roll(poly, -1, axis=0)):
        ux, uy = bx - ax, by - ay
        t = np.clip(((px - ax) * ux + (py - ay) * uy) / (ux * ux + uy * uy), 0, 1)
        d = np.minimum(d, np.hypot(px - ax - t * ux, py - ay - t * uy))
    return d


def test_interface_line_on_the_water_side_only():
    """Water under air (lid on top): the line is line_width pixels on the water side of
    y = ny dx, none in the bulk of either phase; side by side with the free surface of a
    tank without air the line is in the same place."""
    nx, ny = 16, 8
    roi = (0.0, 0.0, nx * DX, 2 * ny * DX)
    for air_rows in (0, 8):
        p = tank(nx=nx, ny=ny, air_rows=air_rows, lid=bool(air_rows))
        cv = R.Canvas((640, 400), "pressure", roi=roi, line_width=2)
        img = cv.render(p)
        r, c = pixel(cv, roi, (nx * DX / 2, ny * DX))         # first pixel above the water
        col = (img[:, c] == 0).all(axis=1)
        run = np.nonzero(col[cv.last_box[1]:cv.last_box[3]])[0] + cv.last_box[1]
        assert list(run) == [r, r + 1] or list(run) == [r + 1, r + 2], (air_rows, run, r)


def test_interface_particles_free_surface():
    p = tank(nx=16, ny=12)
    m = R.detect_interface(p["position"], p["phase"], p["kind"], DX, density=p["density"])
    y, fluid = p["position"][:, 1], p["kind"] == 0
    assert m[fluid & np.isclose(y, 11.5 * DX)].all()              # the surface row
    assert not m[fluid & (y < 10.0 * DX)].any()                  # the bulk
    assert not m[~fluid].any()
    s = np.full(len(y), DX)                                       # spacings as an array
    assert (R.detect_interface(p["position"], p["phase"], p["kind"], s,
                               density=p["density"]) == m).all()


def test_interface_particles_two_phases():
    p = tank(nx=16, ny=8, air_rows=8, lid=True)
    args = (p["position"], p["phase"], p["kind"], DX)
    kw = dict(density=p["density"])
    y, ph = p["position"][:, 1], p["phase"]
    m = R.detect_interface(*args, **kw)
    assert m[(ph == 0) & np.isclose(y, 7.5 * DX)].all()          # water side of the interface
    assert not m[(ph == 0) & (y < 7 * DX)].any()                 # water bulk
    assert not m[ph == 1].any()                                  # air: heavier side only
    both = R.detect_interface(*args, side="both", **kw)
    assert both[(ph == 1) & np.isclose(y, 8.5 * DX)].all()
    assert not both[(ph == 1) & (y > 9 * DX)].any()
    wide = R.detect_interface(*args, mix_threshold=0.0, **kw)    # "another phase within 2h"
    assert wide[(ph == 0) & (y > 6 * DX)].all() and not wide[(ph == 0) & (y < 6 * DX)].any()


def test_separate_phase_scales_show_each_phase():
    """Pressure in a water + air tank: the air (0 .. 300 Pa) and the water (0 .. 100 kPa)
    each get their own symmetric scale and colour bar: the air's 300 Pa is the air map's top
    colour, the water's 100 kPa the water map's."""
    p = tank(nx=20, ny=8, air_rows=8, lid=True)
    x, ph = p["position"], p["phase"]
    xr = x[:, 0] / (19.5 * DX)                                   # 0 .. 1 across the tank
    p["pressure"] = np.where(ph == 0, 1e5 * xr, np.where(ph == 1, 300.0 * xr, 0.0))
    roi = (0.0, 0.0, 20 * DX, 16 * DX)
    cv = R.Canvas((640, 400), "pressure", roi=roi, phase_names=["water", "air"], clip=0.0)
    img = cv.render(p)
    (la, sa), (lb, sb) = cv.last_scales
    assert (la, lb) == ("water", "air") and sa.kind == sb.kind == "symmetric"
    for ph, scale, top in ((0, sa, 1e5), (1, sb, 300.0)):      # ranged on the drawn pixels
        drawn = cv.last_values[cv.last_categories == ph]
        assert scale.hi == pytest.approx(np.abs(drawn).max())
        assert scale.hi == pytest.approx(top, rel=0.05)         # the phase's own maximum
    r, c = pixel(cv, roi, (19.5 * DX, 12 * DX))                  # the air's right end
    assert lut_index(img[r, c], R.MAPS["green_purple"])[0] >= 250
    r, c = pixel(cv, roi, (19.5 * DX, 4 * DX))
    assert lut_index(img[r, c], R.MAPS["blue_red"])[0] >= 250
    for x in (5 * DX, 10 * DX):                                  # inside: p(x) to one step
        r, c = pixel(cv, roi, (x, 12 * DX))
        xc, _ = pixel_world(cv, roi, r, c)
        want = round((0.5 + 0.5 * xc / (19.5 * DX)) * 255)
        assert abs(int(lut_index(img[r, c], R.MAPS["green_purple"])[0]) - want) <= 1
    assert len(cv.bar_boxes()) == 2


def test_automatic_range_ignores_the_fluid_a_body_hides():
    """A body's outline covers air at 20 kPa (and 2.5 spacings around it, beyond the splats'
    reach) in a tank whose visible air is at 300 Pa: the air's automatic bar follows the
    visible 300 Pa, and the covered pixels are the body's in last_categories.  Counting the
    hidden air (as before) set the bar at ~20 kPa: in the demo, 36-43 % of the air's pixels lay
    inside the hull just before contact, holding the most squeezed air's values."""
    from taichi_sph.render.kernels import BODY_CAT
    p = tank(nx=20, ny=8, air_rows=8, lid=True)
    x, ph = p["position"], p["phase"]
    spike = (ph == 1) & (np.abs(x[:, 0] - 10 * DX) < 1.1 * DX) & (x[:, 1] > 13 * DX)
    p["pressure"] = np.where(ph == 0, 1e4, np.where(spike, 2e4, np.where(ph == 1, 300.0, 0.0)))
    poly = np.array([[6.0, 10.0], [14.0, 10.0], [14.0, 19.0], [6.0, 19.0]]) * DX
    roi = (0.0, 0.0, 20 * DX, 16 * DX)
    cv = R.Canvas((640, 400), "pressure", roi=roi, phase_names=["water", "air"])
    img = cv.render(p, polygons=[poly])
    air = dict(cv.last_scales)["air"]
    assert air.hi == pytest.approx(300.0, rel=0.02), air.hi
    sc, _, _, (i0, j0, i1, j1) = cv.viewport(roi)
    wx, wy = pixel_world(cv, roi, *np.mgrid[j0:j1, i0:i1])
    inside = inside_polygon(wx, wy, poly)
    deep = inside & (edge_distance(wx, wy, poly) > 1.0 / sc)
    assert (cv.last_categories[deep] == BODY_CAT).all()
    assert (cv.last_categories[~inside & (edge_distance(wx, wy, poly) > 1.0 / sc)]
            != BODY_CAT).all()                              # nothing else is the body's
    assert (img[j0:j1, i0:i1][deep] == R.BODY_COLOUR).all()
    assert np.nanmax(cv.last_values[cv.last_categories == 1]) < 1e3   # no 20 kPa in sight


def hovering_body(gap):
    """Water on a lattice with its surface at y = 0, and a body 20 x 5 spacings (its
    particles and outline) with its bottom `gap` above it; h = 1.5 dx.  Returns the
    particles and the outline."""
    water = lattice(0, 50, -10, 0)
    body = lattice(15, 35, 0, 5) + [0.0, gap]
    pos = np.concatenate([water, body])
    n = len(pos)
    kind = np.where(np.arange(n) < len(water), 0, 2).astype(np.int32)
    p = dict(position=pos, kind=kind, phase=np.where(kind == 0, 0, -1).astype(np.int32),
             pressure=np.zeros(n), density=np.where(kind == 0, 1000.0, 0.0),
             volume=np.full(n, DX * DX), smoothing_length=np.full(n, 1.5 * DX))
    return p, np.array([[15, 0], [35, 0], [35, 5], [15, 5]]) * DX + [0.0, gap]


def water_top_under_the_body(gap):
    """The drawn water's top (y) in three columns under the body, the categories of those
    columns and their pixels' y."""
    p, poly = hovering_body(gap)
    roi = (0.0, -0.1, 1.0, 0.2)
    cv = R.Canvas((1280, 540), "pressure", roi=roi)
    cv.render(p, polygons=[poly])
    sc, _, _, (i0, j0, i1, j1) = cv.viewport(roi)
    out = []
    for x in (0.4, 0.5, 0.6):
        c = int(cv.world_to_pixel(np.array([x, 0.0]), roi)[0]) - i0
        col = cv.last_categories[:, c]
        _, top = pixel_world(cv, roi, np.nonzero(col == 0)[0].min() + j0, c + i0)
        _, ys = pixel_world(cv, roi, np.arange(j0, j1), np.full(j1 - j0, c + i0))
        out.append((top, col, ys))
    return out, sc


@pytest.mark.parametrize("gap_spacings", [1.2, 1.3, 1.5, 2.0])
def test_the_gap_under_a_hovering_body_stays_empty(gap_spacings):
    """A body hovering 1.3 to 2 spacings (h = 1.5 spacings) above still water without air:
    the water is drawn up to its surface (within a quarter spacing) and the gap above it is
    empty.  Where the body's particles completed the coverage any fluid with weight there
    took the pixel (as before): under a hull 1.1-1.3 spacings up, a strip of water along
    its bottom, apart from the water below (1.22 spacings up at a gap of 1.3)."""
    from taichi_sph.render.kernels import COVERED, EMPTY
    gap = gap_spacings * DX
    cols, sc = water_top_under_the_body(gap)
    for top, col, ys in cols:
        assert abs(top) <= 0.25 * DX, top
        between = (ys > 0.25 * DX) & (ys < gap - 1.5 / sc)  # white: empty, or the body's
        assert between.any() and np.isin(col[between], [EMPTY, COVERED]).all(), col[between]


@pytest.mark.parametrize("gap_spacings", [0.25, 0.5, 0.9])
def test_a_gap_under_a_spacing_is_closed(gap_spacings):
    """Water up to 0.9 spacing short of the hull (as after contact: the water pressing on
    the hull sits 0.5-1.4 spacings from the outline) is in contact, drawn up to the outline
    (canvas.CONTACT_SUM): the particles do not resolve a narrower gap.  With the body's
    particles left out of the coverage, a white sliver with a black line ran along the
    hull's wetted bottom in the demo's post-contact frames."""
    from taichi_sph.render.kernels import BODY_CAT
    cols, sc = water_top_under_the_body(gap_spacings * DX)
    for top, col, ys in cols:
        k = int(np.nonzero(col == 0)[0].min())  # the top water pixel: the body right above
        assert col[k - 1] == BODY_CAT and top > (gap_spacings - 0.1) * DX, (col[k - 3:k + 1],
                                                                            top)


def test_run_range_ignores_the_fluid_a_body_hides(tmp_path):
    """The same tank in a run of two snapshots (visible air 300 and 600 Pa, the hidden air
    20 and 40 kPa): the run's automatic air bar (frames.run_ranges, what `taichi-sph render`
    fixes over the frames) is the widest frame's own, 600 Pa to 2 % (measured 600.0).  The
    rule before (1 % of the air particles in view beyond the bar, hidden ones counted: the
    hidden 3.75 % of the air) gave 40 kPa (measured at 460d0a8)."""
    from taichi_sph.render import frames
    p = tank(nx=20, ny=8, air_rows=8, lid=True)
    x, ph = p["position"], p["phase"]
    spike = (ph == 1) & (np.abs(x[:, 0] - 10 * DX) < 1.1 * DX) & (x[:, 1] > 13 * DX)
    w = RunWriter(str(tmp_path / "run.h5"), {"dx": DX, "phases": [{"name": "water"},
                                                                   {"name": "air"}]})
    for k in (1, 2):
        w.write_snapshot(0.1 * k, 10 * k, dict(p, pressure=k * np.where(
            ph == 0, 1e4, np.where(spike, 2e4, np.where(ph == 1, 300.0, 0.0)))))
    w.close()
    poly = np.array([[6.0, 10.0], [14.0, 10.0], [14.0, 19.0], [6.0, 19.0]]) * DX
    cv = R.Canvas((640, 400), "pressure", roi=(0.0, 0.0, 20 * DX, 16 * DX),
                  phase_names=["water", "air"])
    with h5py.File(tmp_path / "run.h5", "r") as f:
        got = frames.run_ranges(f, sorted(f["particles"].keys()), cv, [poly])
    assert got["air"][1] == pytest.approx(600.0, rel=0.02), got
    assert got["air"][0] == pytest.approx(-got["air"][1])       # symmetric about 0

def test_run_range_skips_a_snapshot_with_nothing_in_view(tmp_path):
    """A run whose second snapshot has left the view: its bars come from the first alone
    (density, linear: water 999.5 .. 1000.5, all particles at 1000), not widened by the
    fallback range of an empty frame (centre -+ 1: -1 .. 1000.5 before the fix)."""
    from taichi_sph.render import frames
    p = tank(nx=20, ny=8, air_rows=8, lid=True)
    p["density"] = np.where(p["phase"] == 0, 1000.0, np.where(p["phase"] == 1, 1.2, 0.0))
    w = RunWriter(str(tmp_path / "run.h5"), {"dx": DX, "phases": [{"name": "water"},
                                                                   {"name": "air"}]})
    w.write_snapshot(0.0, 0, p)
    w.write_snapshot(0.1, 10, dict(p, position=p["position"] + 10.0))
    w.close()
    cv = R.Canvas((640, 400), "density", roi=(0.0, 0.0, 20 * DX, 16 * DX),
                  phase_names=["water", "air"], phases="separate")
    with h5py.File(tmp_path / "run.h5", "r") as f:
        got = frames.run_ranges(f, sorted(f["particles"].keys()), cv, None)
    assert got["water"] == pytest.approx((999.5, 1000.5)), got
    assert got["air"] == pytest.approx((0.7, 1.7)), got

def test_run_range_is_not_widened_by_a_frame_of_uniform_field(tmp_path):
    """A run that starts at rest (speed 0 everywhere in its first snapshot, as every run's
    first) and then flows at up to 0.2 m/s: the run's speed bar is 0 .. 0.17 m/s (the
    pixels' largest, measured), not widened by the first frame's placeholder range (0 -+ 1/2,
    which the Scale gives a zero-width range: -0.5 .. 0.17 m/s before the fix, the flow in
    the top quarter of the colours)."""
    from taichi_sph.render import frames
    p = tank()
    w = RunWriter(str(tmp_path / "run.h5"), {"dx": DX})
    w.write_snapshot(0.0, 0, dict(p, velocity=np.zeros_like(p["velocity"])))
    v = np.zeros_like(p["velocity"])
    v[:, 0] = 0.2 * p["position"][:, 0] / p["position"][:, 0].max()
    w.write_snapshot(0.1, 10, dict(p, velocity=v))
    w.close()
    cv = R.Canvas((640, 400), "speed", roi=(0.0, 0.0, 20 * DX, 10 * DX), clip=0.0)
    with h5py.File(tmp_path / "run.h5", "r") as f:
        got = frames.run_ranges(f, sorted(f["particles"].keys()), cv, None)
    lo, hi = got[""]
    assert 0.0 <= lo < 0.01 and 0.15 < hi <= 0.2, got


def test_synthetic_frame_walls_body_background_and_text():
    body = np.array([[0.2, 0.32], [0.22, 0.32], [0.2, 0.34]])
    p = tank(body=body)
    roi = (-0.08, -0.08, 0.48, 0.4)
    poly = [(0.1, 0.3), (0.3, 0.3), (0.3, 0.36), (0.1, 0.36)]
    cv = R.Canvas((400, 240), "pressure", roi=roi, vrange=(0.0, 1000.0), scale="linear")
    img = cv.render(p, time=0.25, polygons=[poly])
    assert img.shape == (240, 400, 3) and img.dtype == np.uint8
    wall = np.nonzero(p["kind"] == 1)[0][0]
    assert tuple(img[pixel(cv, roi, p["position"][wall])]) == R.WALL_GREY
    assert tuple(img[pixel(cv, roi, (0.3, 0.33))]) == R.BLACK    # polygon outline
    assert tuple(img[pixel(cv, roi, (0.15, 0.33))]) == R.BODY_COLOUR  # ... filled
    assert tuple(img[pixel(cv, roi, (0.25, 0.27))]) == R.WHITE   # empty space in the roi
    bx0, by0, bx1, by1 = cv.bar_box()                            # colour bar: vmax on top
    assert tuple(img[by0, (bx0 + bx1) // 2]) == tuple(R.LUT[255])
    assert tuple(img[by1 - 1, (bx0 + bx1) // 2]) == tuple(R.LUT[0])
    assert (img[:cv.top, :cv.width // 3] == 0).all(axis=2).any()  # the time is printed
    sc, _, _, (i0, j0, i1, j1) = cv.viewport(roi)
    assert (img[j1 + 1:, i0:i1] == 0).all(axis=2).any()          # x axis labels below
    assert (img[j0:j1, :i0 - 1] == 0).all(axis=2).any()          # y axis labels left


def test_frames_are_deterministic(tmp_path):
    p = tank(nx=30, ny=15)
    p["pressure"] = p["pressure"] + np.sin(p["position"][:, 1] * 40.0)
    a = R.save_png(R.render_frame(p, size=(320, 200), time=0.1), tmp_path / "a.png")
    b = R.save_png(R.render_frame(p, size=(320, 200), time=0.1), tmp_path / "b.png")
    assert open(a, "rb").read() == open(b, "rb").read()


def test_movie_falls_back_to_gif_without_imageio_ffmpeg(monkeypatch, tmp_path):
    assert R.check_movie("auto") == ("mp4" if R.have_ffmpeg() else "gif")
    real = builtins.__import__

    def no_ffmpeg(name, *a, **k):
        if name == "imageio_ffmpeg" or name.startswith("imageio_ffmpeg."):
            raise ImportError("No module named 'imageio_ffmpeg'")
        return real(name, *a, **k)
    monkeypatch.setattr(builtins, "__import__", no_ffmpeg)
    assert R.check_movie("auto") == "gif"
    with pytest.raises(SceneError) as e:
        R.check_movie("mp4")
    assert e.value.parameter == "movie" and "imageio-ffmpeg" in str(e.value)
    d = saved_run(str(tmp_path / "run"), n_snap=2)
    R.render_run(d, size=(320, 180))
    assert sorted(os.listdir(os.path.join(d, "frames"))) == [
        "frame_00000.png", "frame_00001.png", "movie.gif"]


def saved_run(folder, n_snap=2, air=False):
    """A run.h5 of n_snap snapshots of tank() (air: water under air with a lid, phases named
    water and air), the pressure scaled by 1, 2, ... from one to the next."""
    os.makedirs(folder, exist_ok=True)
    cfg = {"dx": DX, "h_factor": 1.33}
    if air:
        cfg["phases"] = [{"name": "water"}, {"name": "air"}]
    w = RunWriter(os.path.join(folder, "run.h5"), cfg)
    p = tank(air_rows=8, lid=True) if air else tank()
    for k in range(n_snap):
        q = {key: (v.astype(np.float32) if v.dtype == np.float64 else v) for key, v in p.items()}
        q["pressure"] = q["pressure"] * (1 + k)
        w.write_snapshot(0.1 * k, 10 * k, q)
    w.close()
    return folder


def check_xdmf(xdmf_path, h5_path, n_snap):
    root = ET.parse(xdmf_path).getroot()
    grids = root.findall("./Domain/Grid/Grid")
    assert len(grids) == n_snap
    with h5py.File(h5_path, "r") as f:
        for k, g in enumerate(grids):
            assert float(g.find("Time").get("Value")) == f["particles"][str(k)].attrs["time"]
            assert g.find("Topology").get("TopologyType") == "Polyvertex"
            seen = set()
            for item in g.iter("DataItem"):
                if item.get("Format") != "HDF":
                    continue
                name, path = item.text.strip().split(":", 1)
                assert os.path.join(os.path.dirname(xdmf_path), name) == h5_path
                assert path in f, path
                dims = tuple(int(d) for d in item.get("Dimensions").split())
                assert dims == f[path].shape
                seen.add(path)
            # every field of the snapshot but the restart-only arrays (io/xdmf.py), and the
            # Polyvertex connectivity /vertices
            from taichi_sph.io.hdf5 import RESTART_ONLY
            fields = set(f["particles"][str(k)].keys()) - set(RESTART_ONLY)
            assert seen == {f"/particles/{k}/{d}" for d in fields} | {"/vertices"}
        attrs = {a.get("Name") for a in grids[0].findall("Attribute")}
        assert {"pressure", "density", "velocity", "phase", "kind", "mass"} <= attrs


def test_xdmf_references_existing_datasets(tmp_path):
    d = saved_run(str(tmp_path / "run"))
    h5, xd = os.path.join(d, "run.h5"), os.path.join(d, "run.xdmf")
    check_xdmf(xd, h5, 2)                            # written by RunWriter
    text = open(xd).read()
    os.remove(xd)
    assert write_xdmf(h5) == xd and open(xd).read() == text
    with pytest.raises(SceneError) as e:
        write_xdmf(str(tmp_path / "nope.h5"))
    assert e.value.parameter == "h5_path"



def test_cli_render_writes_frames(tmp_path, capsys):
    pytest.importorskip("imageio_ffmpeg")
    d = saved_run(str(tmp_path / "run"), n_snap=3)
    assert main(["render", d, "--size", "320", "180", "--every", "2", "--field", "speed"]) == 0
    files = sorted(os.listdir(os.path.join(d, "frames")))
    assert files == ["frame_00000.png", "frame_00001.png", "movie.mp4"]
    assert "wrote 2 frames and movie.mp4" in capsys.readouterr().out
    import imageio.v3 as iio
    assert iio.imread(os.path.join(d, "frames", "frame_00000.png")).shape == (180, 320, 3)
    import imageio.v2 as iio2
    movie = iio2.mimread(os.path.join(d, "frames", "movie.mp4"), format="FFMPEG")
    assert len(movie) == 2 and movie[0].shape == (180, 320, 3)
    assert main(["render", d, "--size", "320", "180", "--scale", "log", "--phases",
                 "together", "--interface", "particles", "--movie", "gif"]) == 0
    assert "movie.gif" in os.listdir(os.path.join(d, "frames"))


def test_cli_render_bad_input_writes_nothing(tmp_path, capsys):
    d = saved_run(str(tmp_path / "run"), n_snap=1)
    before = sorted(os.listdir(d))
    (tmp_path / "afile").write_text("x")
    os.symlink(tmp_path / "nowhere", tmp_path / "dangling")
    for argv, word in ((["--roi", "0", "0", "0", "1"], "roi"),
                       (["--roi", "5", "5", "6", "6"], "roi"),
                       (["--field", "nope"], "field"),
                       (["--out", str(tmp_path / "afile" / "frames")], "out"),
                       (["--scale", "cubic"], "scale"), (["--phases", "some"], "phases"),
                       (["--interface", "dots"], "interface"),
                       # a link to nothing (was a FileExistsError traceback from
                       # os.makedirs once every frame was drawn)
                       (["--out", str(tmp_path / "dangling")], "out")):
        assert main(["render", d, "--size", "320", "180"] + argv) == 2
        err = capsys.readouterr().err
        assert f"error: {word} = " in err and len(err.strip().splitlines()) == 1, err
        assert sorted(os.listdir(d)) == before
    assert sorted(os.listdir(tmp_path)) == ["afile", "dangling", "run"]
    assert os.readlink(tmp_path / "dangling") == str(tmp_path / "nowhere")
    assert main(["render", str(tmp_path / "empty")]) == 2
    assert "DIR" in capsys.readouterr().err


BAD_VIEW = [  # render options: (argv, the error line's start, a word of what is allowed)
    (["--range", "5", "1"], "range = '5 1'", "VMIN < VMAX"),
    (["--range", "0", "abc"], "range = '0 abc'", "VMIN VMAX"),
    (["--range", "0", "1", "2"], "range = '0 1 2'", "PHASE=VMIN:VMAX"),
    (["--range", "0", "1", "--range", "2", "3"], "range = '0 1 2 3'", "VMIN VMAX"),
    (["--range", "water=5:1"], "range = 'water=5:1'", "VMIN < VMAX"),
    (["--range", "water=-1e3"], "range = 'water=-1e3'", "PHASE=VMIN:VMAX"),
    (["--range", "water=0:1", "2", "3"], "range = '2'", "PHASE=VMIN:VMAX"),
    (["--range", "oil=0:1"], "range = 'oil'", "water (0), air (1)"),
    (["--range", "7=0:1"], "range = 7", "water (0), air (1)"),
    (["--range", "water=0:1", "--phases", "together"], "range = ", "a bar per phase"),
    (["--range", "air=0:1", "--range", "air=-2:2"], "range = 'air=-2:2'", "given two"),
    (["--clip", "0.7"], "clip = 0.7", "[0, 0.5)"),
    (["--clip", "abc"], "clip = 'abc'", "[0, 0.5)"),
    (["--clip", "nan"], "clip = 'nan'", "[0, 0.5)"),
    (["--linthresh", "-1", "--scale", "log"], "linthresh = -1.0", "> 0"),
    (["--linthresh", "abc", "--scale", "log"], "linthresh = 'abc'", "> 0"),
    (["--linthresh", "100"], "linthresh = 100.0", "--scale log"),
    # a rate no movie holds: refused before any frame is drawn (inf was an OverflowError
    # traceback from imageio once every frame was drawn, 1e-9 an ffmpeg error)
    (["--fps", "inf"], "fps = inf", "from 0.01 to 100"),
    (["--fps", "1e-9"], "fps = 1e-09", "from 0.01 to 100"),
    (["--fps", "0"], "fps = 0.0", "from 0.01 to 100"),
]


@pytest.mark.parametrize("argv,line,word", BAD_VIEW, ids=[" ".join(a) for a, _, _ in BAD_VIEW])
def test_cli_render_bad_view_options_exit_2(tmp_path, capsys, argv, line, word):
    """A bad --range, --clip, --linthresh: exit code 2, one line naming the option, its value
    and what is allowed, nothing written (the run folder as it was)."""
    d = saved_run(str(tmp_path / "run"), n_snap=1, air=True)
    before = sorted(os.listdir(d))
    assert main(["render", d, "--size", "320", "180"] + argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"taichi-sph: error: {line}") and word in err, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert sorted(os.listdir(d)) == before


def test_cli_render_view_options_reach_the_renderer(tmp_path, capsys, monkeypatch):
    """--range PHASE=VMIN:VMAX sets that phase's bar in every frame, the other bar keeps its
    automatic range over the run (render.frames.run_ranges); --range VMIN VMAX sets every
    bar; --scale log --linthresh and --clip reach the Canvas."""
    from taichi_sph.render import frames
    seen = []

    class Spy(R.Canvas):
        def render(self, *a, **k):
            img = super().render(*a, **k)
            seen.append((self, dict(self.last_scales)))
            return img
    monkeypatch.setattr(frames, "Canvas", Spy)
    d = saved_run(str(tmp_path / "run"), n_snap=2, air=True)
    base = ["render", d, "--size", "320", "180", "--movie", "none", "--quiet"]
    assert main(base + ["--range", "water=-500:2000"]) == 0, capsys.readouterr().err
    assert len(seen) == 2
    with h5py.File(os.path.join(d, "run.h5"), "r") as f:
        auto = frames.run_ranges(f, sorted(f["particles"].keys()), seen[0][0])
    for cv, bars in seen:
        assert (bars["water"].lo, bars["water"].hi) == (-2000.0, 2000.0)  # symmetric about 0
        assert (bars["air"].lo, bars["air"].hi) == pytest.approx(auto["air"])
    seen.clear()
    assert main(base + ["--range", "1=-3:3", "--range", "water=-1e4:1e4"]) == 0
    assert [(b["water"].hi, b["air"].hi) for _, b in seen] == [(1e4, 3.0)] * 2
    seen.clear()
    assert main(base + ["--range", "-50", "50", "--scale", "log", "--linthresh", "5",
                        "--clip", "0.2", "--phases", "together"]) == 0
    cv, bars = seen[0]
    assert list(bars) == [""] and (bars[""].lo, bars[""].hi) == (-50.0, 50.0)
    assert bars[""].kind == "log" and bars[""].linthresh == 5.0 and cv.clip == 0.2


def test_bad_input_api(tmp_path):
    with pytest.raises(SceneError) as e:
        R.Canvas(roi=(0.0, 0.0, 1.0, 0.0))
    assert e.value.parameter == "roi"
    for kw, name in ((dict(scale="cubic"), "scale"), (dict(phases="some"), "phases"),
                     (dict(interface="dots"), "interface"), (dict(clip=0.7), "clip"),
                     (dict(line_width=0), "line_width"), (dict(linthresh=-1.0), "linthresh"),
                     (dict(vrange={"air": (1.0, 0.0)}), "vrange"), (dict(h=-1.0), "h"),
                     (dict(h="abc"), "h"), (dict(h_factor=0.0), "h_factor")):
        with pytest.raises(SceneError) as e:
            R.Canvas(**kw)
        assert e.value.parameter == name, kw
    with pytest.raises(SceneError) as e:
        R.render_frame(tank(), field="vorticity")
    assert e.value.parameter == "field" and "pressure" in str(e.value)
    (tmp_path / "afile").write_text("x")
    with pytest.raises(SceneError) as e:
        R.FrameRecorder(str(tmp_path / "afile" / "frames"), 0.01)
    assert e.value.parameter == "frames folder"
    assert sorted(os.listdir(tmp_path)) == ["afile"]
    os.symlink(tmp_path / "nowhere", tmp_path / "dangling")
    with pytest.raises(SceneError) as e:
        R.FrameRecorder(str(tmp_path / "dangling"), 0.01)
    assert e.value.parameter == "frames folder" and "this is a link to" in str(e.value)
    with pytest.raises(SceneError) as e:  # under one: named, not 'a folder that can be
        R.FrameRecorder(str(tmp_path / "dangling" / "frames"), 0.01)  # written (File exists)'
    assert f"{tmp_path / 'dangling'} is a link to" in str(e.value), str(e.value)
    os.remove(tmp_path / "dangling")
    with pytest.raises(SceneError) as e:
        R.FrameRecorder(str(tmp_path / "f"), 0.0)
    assert e.value.parameter == "frames interval"
    assert sorted(os.listdir(tmp_path)) == ["afile"]
    for fps in (float("inf"), 1e-3, 1e3, True):  # (GIF: OverflowError at 1e-3 fps)
        with pytest.raises(SceneError) as e:
            R.FrameRecorder(str(tmp_path / "f"), 0.01, fps=fps)
        assert e.value.parameter == "fps", fps
    assert sorted(os.listdir(tmp_path)) == ["afile"]


def test_frames_during_a_run(tmp_path):
    scene = ts.dam_break(dx=0.1)
    scene.t_end, scene.output_interval = 0.05, 0.05
    out = str(tmp_path / "db")
    with pytest.raises(SceneError) as e:             # checked before anything is written
        ts.Simulation(scene).run(out=out, frames=dict(interval=0.02, field="nope"))
    assert e.value.parameter == "field" and not os.path.exists(os.path.join(out, "run.h5"))
    assert not os.path.exists(os.path.join(out, "frames"))
    for vrange in ({"air": (0.0, 1e3)}, {"Water": (0.0, 1e3)}, {3: (0.0, 1e3)}):
        with pytest.raises(SceneError) as e:  # a range for no phase of the run: refused
            ts.Simulation(scene).run(out=out, frames=dict(interval=0.02, vrange=vrange))
        assert e.value.parameter == "vrange" and "water (0)" in str(e.value), vrange
        assert not os.path.exists(out)  # (before, the bar was ranged on each frame)
    sim = ts.Simulation(scene)
    rec = R.FrameRecorder(os.path.join(out, "frames"), 0.02, size=(320, 180), movie="gif",
                          vrange={"water": (0.0, 1e4)})
    for old in ("frame_00007.png", "movie.mp4", "movie.gif"):  # an earlier recording's:
        open(os.path.join(out, "frames", old), "wb").close()  # the movie stayed before
    sim.run(out=out, frames=rec)
    assert rec.canvas.last_scales[0][1].hi == 1e4           # the phase's range, by name
    frames = sorted(os.listdir(os.path.join(out, "frames")))
    assert frames == ["frame_00000.png", "frame_00001.png", "frame_00002.png", "movie.gif"]
    check_xdmf(os.path.join(out, "run.xdmf"), os.path.join(out, "run.h5"), 2)
    cfg = json.loads(h5py.File(os.path.join(out, "run.h5"), "r").attrs["config"])
    assert cfg["dx"] == 0.1
    # a re-run into the same out without overwrite is refused, and leaves the earlier
    # run's frames and movie as they were (bind removed them before out was checked)
    before = {f: os.path.getmtime(os.path.join(out, "frames", f)) for f in frames}
    with pytest.raises(SceneError) as e:
        ts.Simulation(scene).run(out=out, frames=dict(interval=0.02, size=(320, 180)))
    assert e.value.parameter == "out" and "overwrite" in str(e.value)
    assert {f: os.path.getmtime(os.path.join(out, "frames", f))
            for f in sorted(os.listdir(os.path.join(out, "frames")))} == before
    (tmp_path / "other").mkdir()       # a folder holding another run: no frames/ made in it
    open(tmp_path / "other" / "run.h5", "wb").close()
    with pytest.raises(SceneError) as e:
        ts.Simulation(scene).run(out=str(tmp_path / "other"), frames=0.02)
    assert e.value.parameter == "out" and os.listdir(tmp_path / "other") == ["run.h5"]


def test_the_drawn_outline_holds_the_body_particles_of_a_run(tmp_path):
    """A heeled wedge's run (dx 0.04, 10 deg heel, free: it falls, hits and turns): at
    each snapshot the outline the frames draw (h5_body_polygons: the config's polygon
    placed by the interpolated body series) holds every body particle of the snapshot, at
    least a third of a spacing inside it (their first layer lies half a spacing in), and
    the frame draws the body's colour at their pixels.  The fill being inside the outline
    holds by construction; this checks that the outline is where the body is."""
    from taichi_sph.render.frames import h5_body_polygons, open_run
    from taichi_sph.render.kernels import BODY_CAT
    from taichi_sph.scenes.library import wedge_drop
    scene = wedge_drop(dx=0.04, heel_deg=10.0, gap=0.02)
    scene.t_end, scene.output_interval = scene.info["t0"] + 0.02, 0.005
    out = str(tmp_path / "wedge")
    ts.Simulation(scene).run(out=out)
    f = open_run(os.path.join(out, "run.h5"))
    keys = sorted(f["particles"].keys())
    assert len(keys) >= 4
    angles = []
    for key in keys:
        g = f["particles"][key]
        t = float(g.attrs["time"])
        body = g["kind"][()] == 2
        pts = g["position"][()][body]
        spacing = np.sqrt(g["volume"][()][body])
        (poly,) = h5_body_polygons(f, t)
        if np.allclose(poly[0], poly[-1]):
            poly = poly[:-1]                            # the closing vertex repeated
        assert inside_polygon(pts[:, 0], pts[:, 1], poly).all(), t
        assert (edge_distance(pts[:, 0], pts[:, 1], poly) >= spacing / 3).all(), t
        roi = (pts[:, 0].min() - 0.1, pts[:, 1].min() - 0.1, pts[:, 0].max() + 0.1,
               pts[:, 1].max() + 0.1)
        cv = R.Canvas((480, 240), "pressure", roi=roi)
        cv.render({k: g[k][()] for k in g.keys()}, time=t, polygons=[poly])
        sc, _, _, (i0, j0, i1, j1) = cv.viewport(roi)
        c, r = np.floor(cv.world_to_pixel(pts, roi)).astype(int).T
        assert (cv.last_categories[r - j0, c - i0] == BODY_CAT).all(), t
        angles.append(float(np.interp(t, f["bodies"]["wedge"]["time"][()],
                                      f["bodies"]["wedge"]["angle"][()])))
    assert np.ptp(angles) > 1e-4      # the body turned: the outline followed a rotation


def test_the_ambient_phase_is_a_gas_over_liquids():
    """fields.ambient_phase: the air of an air-water snapshot (one NaN density does not
    flip it), none for oil over water (800 against 1000: a free surface faces nothing
    there) or for one phase."""
    from taichi_sph.render.fields import ambient_phase
    phase = np.array([0, 0, 1, 1, 1])
    fluid = np.ones(5, bool)
    air = {"density": np.array([1000.0, np.nan, 1.2, 1.2, 1.2])}
    assert ambient_phase(air, phase, fluid, [0, 1]) == 1
    oil = {"density": np.array([1000.0, 1000.0, 800.0, 800.0, 800.0])}
    assert ambient_phase(oil, phase, fluid, [0, 1]) == -1
    assert ambient_phase(air, np.zeros(5, int), fluid, [0]) == -1
    assert ambient_phase({}, phase, fluid, [0, 1]) == -1


def test_an_unfilled_outline_has_no_line_inside():
    """fill_bodies=False: the pixels inside the hull that only the body's particles reach
    are the body's side (COVERED), not empty, so no free-surface line is drawn inside the
    outline: 789 black pixels inside it with them empty, 6 now (at the body's corners,
    where the body's own sum falls to a quarter; 24 at 56c87ba)."""
    p, poly = hovering_body(0.5 * DX)
    roi = (0.0, -0.1, 1.0, 0.2)
    cv = R.Canvas((1280, 540), "pressure", roi=roi, fill_bodies=False)
    img = cv.render(p, polygons=[poly])
    sc, _, _, (i0, j0, i1, j1) = cv.viewport(roi)
    wx, wy = pixel_world(cv, roi, *np.mgrid[j0:j1, i0:i1])
    deep = inside_polygon(wx, wy, poly) & (edge_distance(wx, wy, poly) > 3.0 / sc)
    assert deep.sum() > 1000
    assert (img[j0:j1, i0:i1][deep] == 0).all(axis=-1).sum() < 50


def test_an_automatic_range_leaves_clip_of_the_phase_beyond_its_bar():
    """The automatic range's rule (Canvas clip, default 1 %): a pressure ramp 0 .. 1 kPa
    across the water, symmetric about 0: 1 % of the water's drawn pixels lie beyond the bar
    (measured 1.00 %), 5 % with clip=0.05, none with clip=0 (the bar's end the largest drawn
    value).  With the quantile replaced by the maximum every share was 0 and no other fast
    test failed."""
    p = tank(nx=40, ny=10)
    roi = (0.0, 0.0, 40 * DX, 10 * DX)
    for clip in (None, 0.05, 0.0):
        cv = R.Canvas((640, 400), "pressure", roi=roi, **({} if clip is None else {"clip": clip}))
        cv.render(p)
        (_, scale), = cv.last_scales
        drawn = np.abs(cv.last_values[cv.last_categories == 0])
        share = float(np.mean(drawn > scale.hi))
        want = 0.01 if clip is None else clip
        assert abs(share - want) <= 0.002 and scale.centre == 0.0, (clip, share, scale.hi)
        if clip == 0.0:
            assert scale.hi == pytest.approx(drawn.max())


def test_spray_discs_do_not_set_an_automatic_range():
    """A water drop at 10 kPa in the air (one particle, drawn as the disc of its area) over
    water at 1 kPa, clip=0 so that no quantile hides it: the water's bar is the bulk's 1 kPa,
    not the drop's 10 kPa (the discs' pixels are left out of the range, as docs/frames.md
    says), and the drop is drawn.  With the discs counted the bar was 10 kPa."""
    p = tank(nx=20, ny=8, air_rows=8, lid=True)
    x, ph = p["position"], p["phase"]
    drop = int(np.argmin(np.hypot(x[:, 0] - 10.5 * DX, x[:, 1] - 12.5 * DX)))
    assert ph[drop] == 1
    p["phase"] = ph.copy()
    p["phase"][drop] = 0
    p["density"] = np.where(p["phase"] == 0, 1000.0, p["density"])
    p["pressure"] = np.where(p["phase"] == 0, 1e3, np.where(p["phase"] == 1, 300.0, 0.0))
    p["pressure"][drop] = 1e4
    roi = (0.0, 0.0, 20 * DX, 16 * DX)
    cv = R.Canvas((640, 400), "pressure", roi=roi, phase_names=["water", "air"], clip=0.0)
    cv.render(p)
    r, c = pixel(cv, roi, x[drop])
    assert cv.last_categories[r - cv.last_box[1], c - cv.last_box[0]] == 0      # drawn
    assert dict(cv.last_scales)["water"].hi == pytest.approx(1e3, rel=1e-6)


def shows_text(img, text, x, y, scale, anchor="left"):
    """Whether img's black pixels at (x, y) are exactly `text` in the frames' font (the box
    draw_text stamps it into)."""
    m = R.text_mask(text, scale)
    h, w = m.shape
    x = x - w if anchor == "right" else x
    return ((img[y:y + h, x:x + w] == 0).all(axis=2) == m).all()


def test_every_frame_names_its_time_field_and_unit():
    """Issue 14: the time, the field and its unit on every frame.  One phase: 't = 1.5000 s'
    at the top left and 'pressure [Pa]' (density: 'density [kg/m^3]') at the top right; two
    phases on their own bars: 'pressure' on top and each bar's label with its unit, in kPa
    from 10 kPa on ('water [kPa]', 'air [Pa]')."""
    roi = (0.0, 0.0, 20 * DX, 16 * DX)
    for field, title in (("pressure", "pressure [Pa]"), ("density", "density [kg/m^3]")):
        cv = R.Canvas((640, 400), field, roi=roi)
        img = cv.render(tank(), time=1.5)
        s = cv.text_scale
        assert shows_text(img, "t = 1.5000 s", cv.pad, cv.pad, s), field
        assert shows_text(img, title, cv.width - cv.pad, cv.pad, s, "right"), field
    p = tank(nx=20, ny=8, air_rows=8, lid=True)
    xr = p["position"][:, 0] / (19.5 * DX)
    p["pressure"] = np.where(p["phase"] == 0, 5e4 * xr, np.where(p["phase"] == 1, 300.0 * xr,
                                                                 0.0))
    cv = R.Canvas((640, 400), "pressure", roi=roi, phase_names=["water", "air"])
    img = cv.render(p, time=0.25)
    s = cv.text_scale
    assert shows_text(img, "t = 0.2500 s", cv.pad, cv.pad, s)
    assert shows_text(img, "pressure", cv.width - cv.pad, cv.pad, s, "right")
    for label, (bx0, by0, _, _) in zip(("water [kPa]", "air [Pa]"), cv.bar_boxes()):
        assert shows_text(img, label, bx0 - 1, by0 - 1 - cv.pad - cv.char_h, s), label


def test_frame_larger_than_the_memory_is_refused(monkeypatch):
    """A --size whose frame the memory does not hold is refused before anything is drawn,
    naming size (16384 x 16384 was accepted and would take ~5-8 GB); with 100 MB available
    the default 1280 x 720 (~30 MB) still draws."""
    from taichi_sph import preflight
    monkeypatch.setattr(preflight, "available_memory", lambda: 100e6)
    with pytest.raises(SceneError) as e:
        R.Canvas(size=(4096, 4096))
    assert e.value.parameter == "size" and "GB available" in str(e.value), str(e.value)
    R.Canvas(size=(1280, 720))
