"""Offscreen frames, interface detection, frames during a run, `taichi-sph render`, XDMF."""
import json
import os
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

import taichi_sph as ts
from taichi_sph.render import frames as R
from taichi_sph.cli import main
from taichi_sph.core.errors import SceneError
from taichi_sph.io.hdf5 import RunWriter
from taichi_sph.io.xdmf import write_xdmf

DX = 0.02


def tank(nx=20, ny=10, air_rows=0, layers=3, lid=False, body=None):
    """Water on a lattice [0, nx dx] x [0, ny dx] (air rows above it if asked), walls of
    `layers` rows left, right and below (and above with lid); pressure linear in x, 0..1000."""
    def lattice(i0, i1, j0, j1):
        X, Y = np.meshgrid((np.arange(i0, i1) + 0.5) * DX, (np.arange(j0, j1) + 0.5) * DX)
        return np.stack([X.ravel(), Y.ravel()], 1)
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
                mass=rho * DX * DX, phase=phase, kind=kind)


def pixel(canvas, roi, xy):
    c, r = np.floor(canvas.world_to_pixel(np.asarray(xy, float), roi)).astype(int)
    return r, c


def test_synthetic_frame_size_and_colours():
    body = np.array([[0.2, 0.32], [0.22, 0.32], [0.2, 0.34]])
    p = tank(body=body)
    roi = (-0.08, -0.08, 0.48, 0.4)
    poly = [(0.1, 0.3), (0.3, 0.3), (0.3, 0.36), (0.1, 0.36)]
    cv = R.Canvas((400, 240), "pressure", roi=roi, vrange=(0.0, 1000.0), dx=DX)
    img = cv.render(p, time=0.25, polygons=[poly])
    assert img.shape == (240, 400, 3) and img.dtype == np.uint8
    x, k = p["position"], p["kind"]
    nx = 20
    # bottom row of water: leftmost is vmin, rightmost vmax, in between its own colour
    for i in (0, 7, nx - 1):
        pr = p["pressure"][i]
        assert tuple(img[pixel(cv, roi, x[i])]) == tuple(R.colormap(pr / 1000.0)), i
    assert tuple(img[pixel(cv, roi, x[0])]) == tuple(R.LUT[0])
    assert tuple(img[pixel(cv, roi, x[nx - 1])]) == tuple(R.LUT[255])
    top = np.nonzero((k == 0) & np.isclose(x[:, 1], 9.5 * DX))[0]
    for i in top:                                   # free surface in black
        assert tuple(img[pixel(cv, roi, x[i])]) == R.BLACK
    wall = np.nonzero(k == 1)[0][0]
    assert tuple(img[pixel(cv, roi, x[wall])]) == R.WALL_GREY
    b = np.nonzero(k == 2)[0][0]
    assert tuple(img[pixel(cv, roi, x[b])]) == R.BODY_COLOUR
    assert tuple(img[pixel(cv, roi, (0.3, 0.33))]) == R.BLACK    # polygon outline
    assert tuple(img[pixel(cv, roi, (0.15, 0.33))]) == R.BODY_COLOUR  # ... filled
    assert tuple(img[pixel(cv, roi, (0.25, 0.27))]) == R.WHITE   # empty space in the roi
    bx0, by0, bx1, by1 = cv.bar_box()                            # colour bar: vmax on top
    assert tuple(img[by0, (bx0 + bx1) // 2]) == tuple(R.LUT[255])
    assert tuple(img[by1 - 1, (bx0 + bx1) // 2]) == tuple(R.LUT[0])
    assert (img[:cv.top, :cv.width // 3] == 0).all(axis=2).any()  # the time is printed


def test_colormap_monotonic_in_luminance():
    lum = R.luminance(R.LUT)
    assert R.LUT.shape == (256, 3)
    assert np.all(np.diff(lum) > 0)
    assert tuple(R.colormap(0.0)) == tuple(R.LUT[0]) and tuple(R.colormap(1.0)) == tuple(R.LUT[255])
    assert tuple(R.colormap(np.nan)) == R.NAN_COLOUR
    assert tuple(R.colormap(2.0)) == tuple(R.LUT[255])


def test_interface_free_surface():
    p = tank(nx=16, ny=12)
    m = R.detect_interface(p["position"], p["phase"], p["kind"], DX, density=p["density"])
    y, fluid = p["position"][:, 1], p["kind"] == 0
    assert m[fluid & np.isclose(y, 11.5 * DX)].all()              # the surface row
    assert not m[fluid & (y < 10.0 * DX)].any()                  # the bulk
    assert not m[~fluid].any()


def test_interface_two_phases():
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


def test_frames_are_deterministic(tmp_path):
    p = tank(nx=30, ny=15)
    p["pressure"] = p["pressure"] + np.sin(p["position"][:, 1] * 40.0)
    a = R.save_png(R.render_frame(p, size=(320, 200), time=0.1, dx=DX), tmp_path / "a.png")
    b = R.save_png(R.render_frame(p, size=(320, 200), time=0.1, dx=DX), tmp_path / "b.png")
    assert open(a, "rb").read() == open(b, "rb").read()


def saved_run(folder, n_snap=2):
    os.makedirs(folder, exist_ok=True)
    w = RunWriter(os.path.join(folder, "run.h5"), {"dx": DX, "h_factor": 1.33})
    p = tank()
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
    d = saved_run(str(tmp_path / "run"), n_snap=3)
    assert main(["render", d, "--size", "320", "180", "--every", "2", "--field", "speed"]) == 0
    files = sorted(os.listdir(os.path.join(d, "frames")))
    assert files == ["frame_00000.png", "frame_00001.png", "movie.gif"]
    assert "wrote 2 frames" in capsys.readouterr().out
    import imageio.v3 as iio
    assert iio.imread(os.path.join(d, "frames", "frame_00000.png")).shape == (180, 320, 3)


def test_cli_render_bad_input_writes_nothing(tmp_path, capsys):
    d = saved_run(str(tmp_path / "run"), n_snap=1)
    before = sorted(os.listdir(d))
    (tmp_path / "afile").write_text("x")
    for argv, word in ((["--roi", "0", "0", "0", "1"], "roi"),
                       (["--roi", "5", "5", "6", "6"], "roi"),
                       (["--field", "nope"], "field"),
                       (["--out", str(tmp_path / "afile" / "frames")], "out")):
        assert main(["render", d, "--size", "320", "180"] + argv) == 2
        assert f"error: {word} = " in capsys.readouterr().err
        assert sorted(os.listdir(d)) == before
    assert sorted(os.listdir(tmp_path)) == ["afile", "run"]
    assert main(["render", str(tmp_path / "empty")]) == 2
    assert "DIR" in capsys.readouterr().err


def test_bad_input_api(tmp_path):
    with pytest.raises(SceneError) as e:
        R.Canvas(roi=(0.0, 0.0, 1.0, 0.0))
    assert e.value.parameter == "roi"
    with pytest.raises(SceneError) as e:
        R.render_frame(tank(), field="vorticity", dx=DX)
    assert e.value.parameter == "field" and "pressure" in str(e.value)
    (tmp_path / "afile").write_text("x")
    with pytest.raises(SceneError) as e:
        R.FrameRecorder(str(tmp_path / "afile" / "frames"), 0.01)
    assert e.value.parameter == "frames folder"
    assert sorted(os.listdir(tmp_path)) == ["afile"]
    with pytest.raises(SceneError) as e:
        R.FrameRecorder(str(tmp_path / "f"), 0.0)
    assert e.value.parameter == "frames interval"
    assert sorted(os.listdir(tmp_path)) == ["afile"]


def test_frames_during_a_run(tmp_path):
    scene = ts.dam_break(dx=0.1)
    scene.t_end, scene.output_interval = 0.05, 0.05
    out = str(tmp_path / "db")
    with pytest.raises(SceneError) as e:             # checked before anything is written
        ts.Simulation(scene).run(out=out, frames=dict(interval=0.02, field="nope"))
    assert e.value.parameter == "field" and not os.path.exists(os.path.join(out, "run.h5"))
    assert not os.path.exists(os.path.join(out, "frames"))
    sim = ts.Simulation(scene)
    sim.run(out=out, frames=dict(interval=0.02, size=(320, 180)))
    frames = sorted(os.listdir(os.path.join(out, "frames")))
    assert frames == ["frame_00000.png", "frame_00001.png", "frame_00002.png", "movie.gif"]
    check_xdmf(os.path.join(out, "run.xdmf"), os.path.join(out, "run.h5"), 2)
    cfg = json.loads(h5py.File(os.path.join(out, "run.h5"), "r").attrs["config"])
    assert cfg["dx"] == 0.1
