"""The README's main demo, demos/wedge_air_cushion.py, end to end at a tiny resolution
(dx = 0.04 m, to 1.5 ms after keel contact): both runs, the frames and the movie, the
side-by-side frame at 0.35 s, the air cushion visible before contact, the water's bar not
saturated after it, the acceleration plot, the hull sensors' plot, the summary, contact no
earlier with air; the sensor plot from a small synthetic run.h5; bad input stops before anything
is written; a missing matplotlib says how to install it.  The demo's main(argv) runs in this
process (the session's Taichi)."""
import builtins
import importlib.util
import json
import os

import numpy as np
import pytest

from taichi_sph.scenes import library

DEMO = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "demos",
                    "wedge_air_cushion.py")


def load_demo():
    spec = importlib.util.spec_from_file_location("wedge_air_cushion", DEMO)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow
def test_demo_end_to_end_tiny(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    import imageio.v3 as iio
    demo = load_demo()
    out = str(tmp_path / "wac")
    t_end = 0.3542
    assert demo.main(["--dx", "0.04", "--t-end", str(t_end), "--out", out]) == 0
    printed = capsys.readouterr().out
    files = set(os.listdir(out))
    assert {"air", "no_air", "frames", "accelerations.png", "summary.txt",
            "summary.json"} <= files
    for run in ("air", "no_air"):
        assert {"run.h5", "run.xdmf"} <= set(os.listdir(os.path.join(out, run)))
    frames = sorted(os.listdir(os.path.join(out, "frames")))
    n_frames = len([f for f in frames if f.startswith("frame_")])
    t0 = 0.3409
    assert n_frames >= int((t_end - t0) / demo.FRAME_INTERVAL), frames
    from taichi_sph.render import have_ffmpeg
    assert ("movie.mp4" if have_ffmpeg() else "movie.gif") in frames
    if have_ffmpeg():                                  # every frame in the movie
        import imageio.v2 as iio2
        movie = iio2.mimread(os.path.join(out, "frames", "movie.mp4"), format="FFMPEG")
        assert len(movie) == n_frames
    img = iio.imread(os.path.join(out, "frames", "frame_00005.png"))
    assert img.shape == (demo.FRAME_SIZE[1], demo.FRAME_SIZE[0], 3)
    black = (img == 0).all(axis=2).sum()
    assert 100 < black < 0.03 * img.shape[0] * img.shape[1]   # a thin interface line
    check_cushion_visible(demo, os.path.join(out, "air", "run.h5"))
    check_water_not_saturated(demo, out, frames)
    # oger2005's hull records sensors: they are read and plotted
    assert demo.read_sensors(os.path.join(out, "air", "run.h5"))
    assert "sensors.png" in files
    assert iio.imread(os.path.join(out, "sensors.png")).ndim == 3
    both = iio.imread(os.path.join(out, f"compare_{demo.COMPARE_TIME:.4f}.png"))
    W = demo.COMPARE_SIZE[0]
    assert both.shape == (demo.COMPARE_SIZE[1], 2 * W + demo.COMPARE_GAP, 3)
    check_compare_panels(both[:, :W], both[:, W + demo.COMPARE_GAP:])
    plot = iio.imread(os.path.join(out, "accelerations.png"))
    assert plot.ndim == 3 and plot.shape[0] > 500 and plot.shape[1] > 700
    text = open(os.path.join(out, "summary.txt")).read()
    assert text in printed
    assert len(text.splitlines()) <= 25                # one screen
    for word in ("keel contact", "0.3527", "peak", "air-cushion delay", "von Karman",
                 "Wagner", "air ", "no_air ", "sensors.png"):
        assert word in text, word
    summ = json.load(open(os.path.join(out, "summary.json")))
    for run in ("air", "no_air"):
        s = summ[run]
        # dt <= cfl h_i / (c_i + |v_i|) for every fluid particle, so the run from its start
        # to t_end took at least (t_end - start) / (cfl h_min / c_max) steps
        sc = library.oger2005(dx=0.04, air=run == "air", gap=demo.GAP, t_end=t_end)
        h_min = sc.h_factor * sc.info["auto"]["dx"]  # the finest zone's h
        dt_cfl = sc.cfl * h_min / max(ph.c0 for ph in sc.phases)
        assert s["error"] is None and s["steps"] >= (t_end - sc.start_time) / dt_cfl
        assert np.isfinite(s["peak"]) and s["peak"] > 0
        assert t0 < s["peak_time"] <= t_end + 1e-3
        assert t0 < s["half_time"] <= s["peak_time"]
    # keel contact: both runs start from the analytic free fall 4 cm above the water, so
    # contact ~ 0.3527 s holds by construction; what can differ is the air: the cushion can
    # only slow the wedge, so the air run reaches the water no earlier (+18.3 us at
    # dx = 0.04: 55 um higher at contact), and not a millisecond later.  With the air's
    # pressure on the hull reversed (bodies.f_body_loads, air pairs' sign flipped: the air
    # pulls the wedge down) the air run touches 21.8 us earlier and this fails.
    delay = summ["air"]["contact"] - summ["no_air"]["contact"]
    assert 0.0 <= delay < 1e-3, delay


def test_demo_bad_input_writes_nothing(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    demo = load_demo()
    for argv, word in ((["--dx", "-0.02"], "--dx"), (["--dx", "0"], "--dx"),
                       (["--dx", "0.3"], "--dx"),  # no room for the wedge: named as --dx
                       (["--dx", "0.2"], "--dx"),  # the zones' grading: named as --dx
                       (["--dx", "0.00002"], "--dx"),  # beyond the memory (~3.5 TB)
                       (["--dx", "1e-10"], "--dx"),  # (a MemoryError in the zones' check)
                       (["--t-end", "inf"], "--t-end"),
                       (["--t-end", "0.2"], "--t-end"),
                       (["--dx", "0.04", "--out", str(tmp_path / "afile" / "x")], "--out"),
                       (["--dx", "0.04", "--scale", "cubic"], "--scale"),
                       (["--dx", "0.04", "--phases", "some"], "--phases"),
                       (["--dx", "0.04", "--linthresh", "100"], "--linthresh"),  # no log
                       (["--dx", "0.04", "--scale", "log", "--linthresh", "-1"],
                        "--linthresh")):
        (tmp_path / "afile").write_text("x")
        assert demo.main(argv + ["--out", str(tmp_path / "o")] if "--out" not in argv
                         else argv) == 2
        err = capsys.readouterr().err
        assert f"error: {word} = " in err and len(err.strip().splitlines()) == 1, err
        assert sorted(os.listdir(tmp_path)) == ["afile"]


def test_demo_refuses_a_folder_holding_what_it_did_not_write(tmp_path, capsys):
    """--out holding a file of the user's (beside an earlier run's output, or inside its
    run folder): one line naming --out and the file, exit code 2, nothing touched."""
    pytest.importorskip("matplotlib")
    demo = load_demo()
    for mine in ("notes.txt", os.path.join("air", "my_mesh.vtu")):
        out = tmp_path / mine.replace(os.sep, "_")
        (out / "air").mkdir(parents=True)
        (out / "summary.txt").write_text("an earlier run")
        (out / mine).write_text("the user's")
        before = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
        assert demo.main(["--dx", "0.04", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert "error: --out = " in err and os.path.basename(mine.split(os.sep)[0]) in err
        assert len(err.strip().splitlines()) == 1, err
        assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == before
        assert (out / "summary.txt").read_text() == "an earlier run"


def test_demo_refuses_links_and_folders_inside_its_output(tmp_path, capsys):
    """What earlier_output would have removed though the demo did not write it: a link named
    air or frames to a folder of the user's (the re-run then ended in rmtree's OSError
    traceback, part of the folder removed), a folder inside a run folder (air/.git: any
    name starting with '.' was taken for a temporary file, air/snapshots for the run's,
    whatever they held) or named as a frame.  Each is refused, named, nothing touched; the
    temporary files a killed run leaves are the demo's."""
    pytest.importorskip("matplotlib")
    demo = load_demo()
    user = tmp_path / "user"
    (user / "frames").mkdir(parents=True)
    (user / "frames" / "frame_00000.png").write_text("the user's")
    (user / "run.h5").write_text("the user's")
    cases = {"air": lambda o: (o / "air").symlink_to(user, target_is_directory=True),
             "frames": lambda o: (o / "frames").symlink_to(user / "frames"),
             "summary.txt": lambda o: (o / "summary.txt").symlink_to(user / "run.h5"),
             "air/.git": lambda o: (o / "air" / ".git").mkdir(parents=True),
             "no_air/snapshots/thesis.tex": lambda o: (
                 (o / "no_air" / "snapshots").mkdir(parents=True),
                 (o / "no_air" / "snapshots" / "thesis.tex").write_text("the user's")),
             "frames/frame_00001.png": lambda o: (o / "frames" / "frame_00001.png").mkdir(
                 parents=True)}
    for k, (named, make) in enumerate(cases.items()):
        out = tmp_path / f"o{k}"
        out.mkdir()
        (out / "accelerations.png").write_text("an earlier run")
        make(out)
        before = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
        assert demo.main(["--dx", "0.04", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert f"holds {named}, which" in err and len(err.strip().splitlines()) == 1, err
        assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == before
        assert (out / "accelerations.png").read_text() == "an earlier run"
    assert sorted(str(p.relative_to(user)) for p in user.rglob("*")) == [
        "frames", "frames/frame_00000.png", "run.h5"]
    out = tmp_path / "killed"
    for name in ("accelerations.png.tmp.png", ".tmp-ab12.png", "frames/frame_00000.png",
                 "frames/.tmp-x1.mp4", "air/run.h5", "air/.tmp-y2.h5",
                 "air/snapshots/snapshot_00000.h5", "air/snapshots/.tmp-z3.h5"):
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text("")
    assert demo.earlier_output(str(out)) == [".tmp-ab12.png", "accelerations.png.tmp.png",
                                             "air", "frames"]


@pytest.mark.slow
def test_demo_rerun_replaces_all_of_its_earlier_output(tmp_path, capsys):
    """A re-run into an earlier run's folder replaces all of that output: with --no-frames
    the earlier frames, movie and side-by-side frame go too (they stayed, beside runs they
    were not made from)."""
    pytest.importorskip("matplotlib")
    demo = load_demo()
    out = tmp_path / "wac"
    for name in ("frames/frame_00000.png", "frames/movie.mp4", "compare_0.3500.png",
                 "sensors.png", "air/run.h5", "air/snapshots/snapshot_00000.h5"):
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_text("stale")
    assert demo.main(["--dx", "0.04", "--t-end", "0.3415", "--no-frames",
                      "--out", str(out)]) == 0
    capsys.readouterr()
    files = set(os.listdir(out))
    assert "frames" not in files and "compare_0.3500.png" not in files, files
    assert {"air", "no_air", "summary.txt", "summary.json", "accelerations.png"} <= files
    assert not (out / "air" / "snapshots" / "snapshot_00000.h5").read_bytes() == b"stale"


def test_demo_arch_the_machine_lacks_writes_nothing(tmp_path, capsys, monkeypatch):
    """--arch cuda on a machine without CUDA (runtime.init's refusal, stood in for here):
    one line naming --arch, exit code 2, no --out folder.  Before, the refusal came after
    --out was made: a SceneError traceback (exit 1) and an empty folder."""
    pytest.importorskip("matplotlib")
    from taichi_sph.core.errors import SceneError
    demo = load_demo()

    def no_cuda(arch="cpu", **kw):
        raise SceneError("arch", arch, "an arch this machine has (Taichi found no cuda "
                         "device and fell back to x64): cpu")
    monkeypatch.setattr(demo.ts, "init", no_cuda)
    assert demo.main(["--dx", "0.04", "--arch", "cuda", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "error: --arch = 'cuda'" in err and len(err.strip().splitlines()) == 1, err
    assert os.listdir(tmp_path) == []


@pytest.mark.slow
def test_demo_scale_and_phases_reach_its_frames(tmp_path, capsys, monkeypatch):
    """--scale log --phases together --linthresh 500: the frames, and both panels of the
    side-by-side frame, are drawn with one log colour bar for air and water, linear within
    500 Pa of its centre (a run of 1.5 ms from the
    start at dx = 0.04: two frames)."""
    pytest.importorskip("matplotlib")
    from taichi_sph import render
    demo = load_demo()
    seen = []

    class Spy(render.Canvas):
        def render(self, *a, **k):
            img = super().render(*a, **k)
            seen.append(list(self.last_scales))
            return img
    monkeypatch.setattr(render, "Canvas", Spy)
    monkeypatch.setattr(render.frames, "Canvas", Spy)
    out = str(tmp_path / "wac")
    t0 = library.oger2005(dx=0.04).info["t0"]
    assert demo.main(["--dx", "0.04", "--t-end", f"{t0 + 0.0015:.6f}", "--out", out,
                      "--scale", "log", "--phases", "together", "--linthresh", "500"]) == 0
    capsys.readouterr()
    frames = [f for f in os.listdir(os.path.join(out, "frames")) if f.startswith("frame_")]
    assert len(frames) == 2 and os.path.exists(os.path.join(out, "compare_0.3500.png"))
    assert len(seen) == 2 + 4                      # the frames; compare: two runs, two passes
    for scales in seen:
        assert [lab for lab, _ in scales] == [""] and scales[0][1].kind == "log"
        assert scales[0][1].linthresh == 500.0  # --linthresh: the log scale's linear part


def test_demo_without_matplotlib_says_how_to_install(monkeypatch):
    demo = load_demo()
    real = builtins.__import__

    def no_mpl(name, *a, **k):
        if name == "matplotlib" or name.startswith("matplotlib."):
            raise ImportError("No module named 'matplotlib'")
        return real(name, *a, **k)
    monkeypatch.setattr(builtins, "__import__", no_mpl)
    with pytest.raises(SystemExit) as e:
        demo.main(["--out", "never-written"])
    assert "pip install -e '.[plot]'" in str(e.value)
    assert not os.path.exists("never-written")


def check_cushion_visible(demo, h5_path):
    """The snapshot nearest 3.8 ms before keel contact (t = 0.3489 s), drawn as the demo's
    frames are (the Canvas defaults): the air squeezed under the hull's low side (the 5 deg
    heel puts one chine lower: from the keel 0.3 m towards it, within 2 cm below the hull,
    the pixels one sees) is over the far air (0.45 m or more across, 10 cm or more above the
    water) by more than 200 Pa, and its colour lies more than a quarter of the air's bar
    above the far air's: over half-way from the bar's grey centre towards its purple end.
    Returns (t, overpressure [Pa], fraction of the bar)."""
    from taichi_sph.render import Canvas, h5_body_polygons, open_run
    scene = library.oger2005(dx=0.04)
    view = demo.frame_view(scene)
    with open_run(h5_path) as f:
        keys = sorted(f["particles"].keys(), key=int)
        times = [float(f["particles"][k].attrs["time"]) for k in keys]
        near = np.abs(np.array(times) - (scene.info["contact_time"] - 3.8e-3))
        k = keys[int(np.argmin(near))]
        g = f["particles"][k]
        t = float(g.attrs["time"])
        parts = {n: g[n][()] for n in g.keys()}
        polys = h5_body_polygons(f, t)
    cv = Canvas(demo.FRAME_SIZE, phase_names=["water", "air"], **view)
    cv.render(parts, time=t, polygons=polys)
    got = demo.cushion_contrast(cv, polys, scene)
    assert got is not None and got["gap_pixels"] > 1000 and got["far_pixels"] > 1000, got
    assert got["over"] > 200.0 and got["fraction"] > 0.25, (t, got)
    return t, got["over"], got["fraction"]


def check_compare_panels(with_air, without_air):
    """The side-by-side frame: the air's colours (green-purple, off the grey centre the
    maps share) fill a share of the left panel and none of the right one, the right panel
    is whiter where the left has air, and both show the water's colours (panels swapped,
    or both drawn from one run, fail)."""
    from taichi_sph.render import MAPS
    from taichi_sph.render.colour import map_for

    def share(img, lut):
        a = np.asarray(img, np.int64).reshape(-1, 3)
        c = (a[:, 0] << 16) | (a[:, 1] << 8) | a[:, 2]
        lc = np.asarray(lut, np.int64)[np.abs(np.arange(256) - 127.5) > 24]  # not the grey
        # centre both maps share
        return np.isin(c, (lc[:, 0] << 16) | (lc[:, 1] << 8) | lc[:, 2]).mean()
    air, water = MAPS[map_for("symmetric", 1)], MAPS[map_for("symmetric", 0)]
    assert share(with_air, air) > 0.01 and share(without_air, air) == 0.0  # bar: 0.6 %
    assert share(with_air, water) > 0.02 and share(without_air, water) > 0.02
    white = [(np.asarray(p) == 255).all(axis=2).mean() for p in (with_air, without_air)]
    assert white[1] - white[0] > 0.03, white  # where the air run has air: margins aside


def check_water_not_saturated(demo, out, frames):
    """After keel contact (the last frame, 1.2 ms after it, and the last snapshot, 1.5 ms)
    the water's colour bar is not saturated over most of the water: under 5 % of the
    water's pixels in the view lie beyond the bar.  In the frame written, that is the share
    of the water's pixels (colours of its map, blue_red) in the map's end colours; in the
    snapshot drawn again as the demo draws it, demo.beyond_bar.  The demo ranges each frame
    on its pixels (1 % may saturate: 1.06 % and 1.00 % here), so this guards that choice:
    the fixed -2 .. +10 kPa of the demo before issue 14 leaves 86 % of the water beyond it
    at this instant, a fixed +-20 kPa 74 %.  Returns the two shares."""
    import imageio.v3 as iio
    from taichi_sph.render import MAPS, Canvas, h5_body_polygons, open_run
    scene = library.oger2005(dx=0.04)
    view = demo.frame_view(scene)
    last = [f for f in frames if f.startswith("frame_")][-1]
    img = iio.imread(os.path.join(out, "frames", last))
    cv = Canvas(demo.FRAME_SIZE, phase_names=["water", "air"], **view)
    i0, j0, i1, j1 = cv.viewport(cv.roi)[3]
    lut = MAPS["blue_red"]

    def code(a):
        a = np.asarray(a, np.int64).reshape(-1, 3)
        return (a[:, 0] << 16) | (a[:, 1] << 8) | a[:, 2]
    px = code(img[j0:j1, i0:i1])
    water = np.isin(px, code(lut))
    in_png = np.isin(px[water], code(lut[[0, 255]])).mean()
    with open_run(os.path.join(out, "air", "run.h5")) as f:
        k = max(f["particles"].keys(), key=int)
        g = f["particles"][k]
        t = float(g.attrs["time"])
        parts = {n: g[n][()] for n in g.keys()}
        polys = h5_body_polygons(f, t)
    assert t > scene.info["contact_time"] + 1e-3
    cv.render(parts, time=t, polygons=polys)
    drawn = demo.beyond_bar(cv, 0)
    assert in_png < 0.05 and drawn < 0.05, (last, in_png, t, drawn)
    return in_png, drawn


def test_sensor_plot_from_a_synthetic_run(tmp_path):
    """/bodies/<name>/sensors/pressure (T x S, Pa) and position (S x 2, m) are read and
    plotted; a run without them gives no sensors."""
    pytest.importorskip("matplotlib")
    import h5py
    import imageio.v3 as iio
    demo = load_demo()
    t = np.linspace(0.34, 0.36, 41)
    for key, scale in (("air", 1.0), ("no_air", 2.0)):
        os.makedirs(tmp_path / key)
        with h5py.File(tmp_path / key / "run.h5", "w") as f:
            g = f.create_group("bodies/wedge")
            g["time"] = t
            s = g.create_group("sensors")
            s["pressure"] = scale * np.stack([1e4 * np.exp(-((t - 0.353 - 0.002 * k) / 0.002) ** 2)
                                              for k in range(3)], 1)
            s["position"] = np.array([[0.0, -0.1], [0.1, -0.08], [0.2, -0.06]])
    got = demo.read_sensors(str(tmp_path / "air" / "run.h5"))
    tt, p, pos = got["wedge"]
    assert p.shape == (41, 3) and pos.shape == (3, 2) and np.allclose(tt, t)
    assert np.argmax(p[:, 2]) > np.argmax(p[:, 0])             # rows are times, columns sensors
    sensors = {k: demo.read_sensors(str(tmp_path / k / "run.h5")) for k in ("air", "no_air")}
    plt = demo.need_matplotlib()
    path = str(tmp_path / "sensors.png")
    demo.plot_sensors(path, sensors, {"contact_time": 0.3527}, plt)
    img = iio.imread(path)
    assert img.ndim == 3 and img.shape[0] > 400 and img.shape[1] > 800
    with h5py.File(tmp_path / "bare.h5", "w") as f:
        f.create_group("bodies/wedge")["time"] = t
    assert demo.read_sensors(str(tmp_path / "bare.h5")) == {}
