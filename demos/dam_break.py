"""Dam break demo: Koshizuka & Oka column collapse, surge front against the references.

    python demos/dam_break.py [--dx 0.04] [--out out/dam_break] [--arch cpu]
"""
import argparse
import os

import numpy as np

import taichi_sph as ts
from taichi_sph.data import load as load_reference



def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dx", type=float, default=0.04, help="particle spacing [m] (column 1 m)")
    ap.add_argument("--T", type=float, default=3.0, help="end time in units of sqrt(a/2g)")
    ap.add_argument("--out", default="out/dam_break")
    ap.add_argument("--arch", default="cpu")
    a = ap.parse_args()
    scene = ts.dam_break(dx=a.dx)
    tau = scene.info["time_scale"]
    scene.t_end = a.T * tau
    sim = ts.Simulation(scene, arch=a.arch)
    rows = []

    def front(s):
        p = s.particles()
        x = p["position"][p["kind"] == 0]
        rows.append((s.time / tau, x[:, 0].max() / scene.info["column_width"]))

    sim.run(out=a.out, on_output=front, overwrite=True)  # a demo re-run replaces its own output
    ref = load_reference("dam_break")
    print(f"{sim.solver.n} particles, {sim.steps} steps, {sim.wall_seconds:.1f} s wall, "
          f"{sim.steps * sim.solver.n / sim.wall_seconds / 1e6:.2f} M particle-steps/s")
    print(" T      Z (this run)   Z (Koshizuka & Oka MPS)")
    for T, Z in rows:
        zr = np.interp(T, ref["koshizuka_oka_1996_mps"]["T"], ref["koshizuka_oka_1996_mps"]["Z"]) \
            if ref else float("nan")
        print(f"{T:5.2f}   {Z:8.3f}       {zr:8.3f}")
    print(f"wrote {os.path.join(a.out, 'run.h5')}")


if __name__ == "__main__":
    main()
