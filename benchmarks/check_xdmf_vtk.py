"""Check: VTK's XDMF reader (ParaView's "XDMF Reader", vtkXdmfReader) reads DIR/run.xdmf
back equal to run.h5: every time step, point and field.

    pip install vtk            # not a dependency of taichi-sph
    python benchmarks/check_xdmf_vtk.py DIR

Run it on a finished run or while a run writes DIR (it reads what is there). Prints one line
per time step; an AssertionError names what differs.  A check, not a test (VTK is large).
A DIR without run.xdmf, or VTK not installed: one line, exit code 2 (benchmarks/bench.py's
Parser and refused).
"""
import os
import sys

import numpy as np

from taichi_sph.core.errors import SceneError
from taichi_sph.io.hdf5 import open_run

from bench import Parser, refused  # benchmarks/


def main(argv=None):
    ap = Parser(description=__doc__.splitlines()[0])
    ap.add_argument("dir", metavar="DIR", help="a run folder (run.xdmf and run.h5)")
    folder = ap.parse_args(argv).dir
    if not os.path.isfile(os.path.join(folder, "run.xdmf")):
        raise SceneError("DIR", folder, "a run folder holding run.xdmf (there is none)")
    try:
        from vtkmodules.util.numpy_support import vtk_to_numpy
        from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline
        from vtkmodules.vtkIOXdmf2 import vtkXdmfReader
    except ImportError as e:
        print(f"check_xdmf_vtk.py: error: VTK is not installed here ({e}): pip install vtk",
              file=sys.stderr)
        return 2
    r = vtkXdmfReader()
    r.SetFileName(folder + "/run.xdmf")
    r.UpdateInformation()
    times = r.GetOutputInformation(0).Get(vtkStreamingDemandDrivenPipeline.TIME_STEPS())
    with open_run(folder) as f:
        for k, t in enumerate(times):
            r.UpdateTimeStep(t)
            out = r.GetOutputDataObject(0)
            g = f["particles"][str(k)]
            assert t == g.attrs["time"], (k, t)
            pts = vtk_to_numpy(out.GetPoints().GetData())
            assert np.array_equal(pts[:, :2], g["position"][()]) and not pts[:, 2].any(), k
            pd = out.GetPointData()
            names = sorted(pd.GetArrayName(i) for i in range(pd.GetNumberOfArrays()))
            for name in names:
                a, b = vtk_to_numpy(pd.GetArray(name)), g[name][()]
                if a.ndim == 2 and b.ndim == 2 and a.shape[1] == 3 > b.shape[1]:
                    assert not a[:, 2].any(), name
                    a = a[:, :b.shape[1]]
                assert np.array_equal(a, b), (k, name)
            print(k, t, out.GetNumberOfPoints(), "points", names)
    print(f"{len(times)} time steps read back equal to run.h5")
    return 0


if __name__ == "__main__":
    sys.exit(refused("check_xdmf_vtk.py", main))
