"""The figures of docs/frames.md: the demo's air run (demos/wedge_air_cushion.py, scene
oger2005 with air, its frame view and frame interval) drawn frame by frame, printing for each
frame the two colour bars, how the air cushion shows (the demo's cushion_contrast), the
water's largest pressure in view and the share of its pixels beyond its bar; at the end the
drawing time per frame.

    python benchmarks/frame_figures.py [--dx 0.02] [--t-end 0.3645] [--threads 2]
                                       [--out out/frame_figures]

The frames go to OUT/frames (no movie).  A run on several threads is not bitwise repeatable;
its bars agree with the demo's labels to the digits printed on them.

Bad arguments (--dx not above 0 or one the scene cannot be built with, --t-end not a finite
time after the start, --threads below 1, an --out that is a file or cannot be written) stop
the script before Taichi starts or anything is written: one line naming the option, its
value and what is allowed, exit code 2 (benchmarks/bench.py's Parser and refused).
"""
import math
import os
import sys

import numpy as np

import taichi_sph as ts
from taichi_sph.core.errors import SceneError
from taichi_sph.render import FrameRecorder, body_polygons, prepare_folder
from taichi_sph.scenes import library

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "demos"))
import wedge_air_cushion as demo  # noqa: E402  (demos/: its frame view, sizes and measure)
from bench import Parser, check_count, check_positive, refused  # noqa: E402  (benchmarks/)


def air_scene(dx, t_end):
    """The demo's air scene at dx up to t_end, checked (SceneError naming the option; a dx
    of 0 would silently be the scene's coarse preset)."""
    check_positive("--dx", dx, "(m)")
    try:
        scene = library.oger2005(dx=dx, air=True, gap=demo.GAP, t_end=1e9)
        t0 = scene.start_time
        if not (math.isfinite(t_end) and t_end > t0):
            raise SceneError("--t-end", t_end, f"a finite time after the start t0 = "
                             f"{t0:.4f} s")
        scene.t_end = t_end
        scene.validate()
    except SceneError as e:
        if str(e.parameter).startswith("--"):
            raise
        raise SceneError("--dx", dx, f"a spacing the scene fits ({e})") from None
    return scene


def main(argv=None):
    ap = Parser(description=" ".join(__doc__.split("\n\n")[0].split()))
    ap.add_argument("--dx", type=float, default=0.02)
    ap.add_argument("--t-end", type=float, default=0.3645)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=os.path.join("out", "frame_figures"))
    args = ap.parse_args(argv)
    # every argument before Taichi starts or anything is written
    check_count("--threads", args.threads)
    scene = air_scene(args.dx, args.t_end)
    try:  # the last check: creates the folder (removed again if refused)
        prepare_folder(os.path.join(args.out, "frames"), "--out")
    except SceneError as e:
        raise SceneError("--out", args.out, e.allowed) from None
    ts.init("cpu", threads=args.threads)
    sim = ts.Simulation(scene, arch="cpu")
    rec = FrameRecorder(os.path.join(args.out, "frames"), demo.FRAME_INTERVAL,
                        size=demo.FRAME_SIZE, movie="none", **demo.frame_view(scene))
    print("frame              t [s]  air bar [Pa]  water bar [kPa]  cushion over far air [Pa]"
          "  (of the bar)  water max [kPa]  beyond its bar")
    done = [0]

    def frames(s):
        rec(s)
        if len(rec.paths) == done[0]:
            return
        done[0] = len(rec.paths)
        cv = rec.canvas
        bars = dict(cv.last_scales)
        water = cv.last_values[cv.last_categories == 0]
        cushion = demo.cushion_contrast(cv, body_polygons(s), scene)
        shown = ("%9.0f  (%.2f)" % (cushion["over"], cushion["fraction"]) if cushion
                 else "   closed")
        print(f"{os.path.basename(rec.paths[-1])}  {s.time:.4f}  {bars['air'].hi:12.0f}"
              f"  {bars['water'].hi / 1e3:15.2f}  {shown:>26}  "
              f"{water.max() / 1e3:15.1f}  {demo.beyond_bar(cv, 0):13.1%}",
              flush=True)

    sim.run(frames=frames)
    rec.finish()
    print(f"{len(rec.paths)} frames, {rec.seconds / max(1, len(rec.paths)):.3f} s each to draw "
          f"and save ({args.threads} threads)")


if __name__ == "__main__":
    sys.exit(refused("frame_figures.py", main))
