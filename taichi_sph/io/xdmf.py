"""ParaView and meshio: run.xdmf beside run.h5, an XDMF 3 time series of point clouds (no
data copied: every DataItem points into run.h5, whose /particles/<k> link to the snapshot
files).

    write_xdmf("runs/db/run.h5")        # -> runs/db/run.xdmf (the run writes it too)

One Temporal collection; each snapshot /particles/<k> is one Uniform grid at its time with
a Polyvertex topology (connectivity /vertices, 0 .. N-1, so that meshio's reader, which
needs an explicit one, takes it), XY geometry from `position`, and one Node attribute per
field: 1-D datasets as scalars (pressure, density, mass, phase, kind, volume, ...), N x 2
datasets (velocity, acceleration, and position itself, the only way meshio's time-series
reader gives the moving positions) as vectors (ParaView pads them to 3 components with
z = 0 and offers the components).  Arrays only a restart needs (runfile.RESTART_ONLY) are left
out.  Element and attribute names follow the XDMF 3 model (DataType, TopologyType,
GeometryType, as meshio writes them), which ParaView's XDMF readers take.  File paths
inside are relative (the run folder can move).
Checked: meshio.xdmf.TimeSeriesReader (tests/test_export.py) and VTK 9.7's vtkXdmfReader
(ParaView's "XDMF Reader"; benchmarks/check_xdmf_vtk.py, during a run and after a kill)
read every snapshot, time, point and field back equal to run.h5.
"""
import os
from xml.sax.saxutils import quoteattr

from ..core.errors import SceneError
from .files import write_atomic
from .runfile import RESTART_ONLY, open_run, snapshot_keys

_TYPES = {"f": "Float", "i": "Int", "u": "UInt"}


def _number(dtype):
    kind = dtype.kind
    if kind not in _TYPES:
        return None
    nt = _TYPES[kind]
    if nt == "Int" and dtype.itemsize == 1:
        nt = "Char"
    if nt == "UInt" and dtype.itemsize == 1:
        nt = "UChar"
    return f'DataType="{nt}" Precision="{dtype.itemsize}"'


def _hdf_item(h5_name, path, shape, dtype, indent):
    dims = " ".join(str(d) for d in shape)
    return (f'{indent}<DataItem Dimensions="{dims}" {_number(dtype)} Format="HDF">'
            f'{h5_name}:{path}</DataItem>\n')


def grid_text(k, time, datasets, h5_name):
    """One snapshot's Uniform grid: k its index, datasets {name: (shape, numpy dtype)}."""
    if "position" not in datasets:
        return ""
    shape, dtype = datasets["position"]
    n = shape[0]
    base = f"/particles/{k}"
    ind = "        "
    s = [f'      <Grid Name="snapshot_{int(k):05d}" GridType="Uniform">\n',
         f'{ind}<Time Value="{float(time)!r}"/>\n',
         f'{ind}<Topology TopologyType="Polyvertex" NumberOfElements="{n}" '
         f'NodesPerElement="1">\n',
         f'{ind}  <DataItem Dimensions="{n} 1" DataType="Int" Precision="4" Format="HDF">'
         f'{h5_name}:/vertices</DataItem>\n',
         f'{ind}</Topology>\n',
         f'{ind}<Geometry GeometryType="XY">\n',
         _hdf_item(h5_name, base + "/position", shape, dtype, ind + "  "),
         f'{ind}</Geometry>\n']
    for name in sorted(datasets):
        shp, dt = datasets[name]
        if name in RESTART_ONLY or _number(dt) is None or tuple(shp[:1]) != (n,):
            continue
        if len(shp) == 1:
            kind = "Scalar"
        elif len(shp) == 2 and shp[1] in (2, 3):
            kind = "Vector"
        else:
            continue
        s.append(f'{ind}<Attribute Name={quoteattr(name)} AttributeType="{kind}" '
                 f'Center="Node">\n')
        s.append(_hdf_item(h5_name, f"{base}/{name}", shp, dt, ind + "  "))
        s.append(f'{ind}</Attribute>\n')
    s.append("      </Grid>\n")
    return "".join(s)


def document(grids):
    """The XDMF document around the snapshot grids (grid_text)."""
    return ('<?xml version="1.0" ?>\n'
            '<Xdmf Version="3.0">\n'
            '  <Domain>\n'
            '    <Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n'
            + "".join(grids) +
            '    </Grid>\n'
            '  </Domain>\n'
            '</Xdmf>\n')


def xdmf_text(f, h5_name):
    """The XDMF document (str) for an open h5py.File of a run, naming it h5_name."""
    import h5py
    grids = []
    for key in snapshot_keys(f):
        g = f["particles"][key]
        datasets = {name: (g[name].shape, g[name].dtype) for name in g.keys()
                    if isinstance(g[name], h5py.Dataset)}
        grids.append(grid_text(int(key), float(g.attrs.get("time", 0.0)), datasets, h5_name))
    return document(grids)


def xdmf_path_for(h5_path):
    return os.path.splitext(os.fspath(h5_path))[0] + ".xdmf"


def write_xdmf_open(f, h5_path, xdmf_path=None):
    """Write the XDMF of an open h5py.File `f` (stored at h5_path) atomically; returns its
    path.  The file must hold /vertices (RunWriter writes it)."""
    xdmf_path = xdmf_path or xdmf_path_for(h5_path)
    folder = os.path.dirname(os.path.abspath(xdmf_path))
    rel = os.path.relpath(os.path.abspath(h5_path), folder)
    return write_atomic(xdmf_path, xdmf_text(f, rel.replace(os.sep, "/")))


def write_xdmf(h5_path, xdmf_path=None):
    """run.xdmf beside an existing run.h5 (or at xdmf_path); returns the path written."""
    h5_path = os.fspath(h5_path)
    if not os.path.isfile(h5_path):
        raise SceneError("h5_path", h5_path, "an existing run.h5 file")
    try:
        f = open_run(h5_path)
    except OSError as e:
        raise SceneError("h5_path", h5_path, f"a readable HDF5 file ({e})") from None
    with f:
        if "particles" not in f:
            raise SceneError("h5_path", h5_path, "a run file with a /particles group")
        if len(f["particles"]) and "vertices" not in f:
            raise SceneError("h5_path", h5_path, "a run file written by taichi-sph 0.1 with "
                             "the snapshot-file layout (/vertices missing)")
        try:
            return write_xdmf_open(f, h5_path, xdmf_path)
        except OSError as e:
            raise SceneError("xdmf_path", xdmf_path or xdmf_path_for(h5_path),
                             f"a file that can be written ({e.strerror})") from None
