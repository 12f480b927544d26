"""The README's main demo, demos/wedge_air_cushion.py, end to end at a tiny resolution
(dx = 0.04 m, to 1.5 ms after keel contact): both runs, the frames and GIF, the acceleration
plot, the summary; bad input stops before anything is written; a missing matplotlib says how
to install it.  The demo's main(argv) runs in this process (the session's Taichi)."""
import builtins
import importlib.util
import json
import os

import numpy as np
import pytest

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
    assert "movie.gif" in frames
    img = iio.imread(os.path.join(out, "frames", "frame_00005.png"))
    assert img.shape == (demo.FRAME_SIZE[1], demo.FRAME_SIZE[0], 3)
    assert (img == 0).all(axis=2).sum() > 100          # the free surface, in black
    plot = iio.imread(os.path.join(out, "accelerations.png"))
    assert plot.ndim == 3 and plot.shape[0] > 500 and plot.shape[1] > 700
    text = open(os.path.join(out, "summary.txt")).read()
    assert text in printed
    assert len(text.splitlines()) <= 25                # one screen
    for word in ("keel contact", "0.3527", "peak", "air-cushion delay", "von Karman",
                 "Wagner", "air ", "no_air "):
        assert word in text, word
    summ = json.load(open(os.path.join(out, "summary.json")))
    for run in ("air", "no_air"):
        s = summ[run]
        assert s["error"] is None and s["steps"] > 50
        assert np.isfinite(s["peak"]) and s["peak"] > 0
        assert t0 < s["peak_time"] <= t_end + 1e-3
        assert t0 < s["half_time"] <= s["peak_time"]
        assert s["contact"] == pytest.approx(0.3527, abs=1e-3)   # free fall to the water


def test_demo_bad_input_writes_nothing(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    demo = load_demo()
    for argv, word in ((["--dx", "-0.02"], "dx"), (["--t-end", "0.2"], "--t-end"),
                       (["--dx", "0.04", "--out", str(tmp_path / "afile" / "x")], "--out")):
        (tmp_path / "afile").write_text("x")
        assert demo.main(argv + ["--out", str(tmp_path / "o")] if "--out" not in argv
                         else argv) == 2
        err = capsys.readouterr().err
        assert f"error: {word} = " in err, err
        assert sorted(os.listdir(tmp_path)) == ["afile"]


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
