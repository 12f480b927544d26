"""ParaView: an XDMF file beside run.h5 that describes its snapshots as a time series of point
clouds (no data copied: every DataItem points into run.h5).

    write_xdmf("runs/db/run.h5")        # -> runs/db/run.xdmf (the run writes it too)

Each snapshot /particles/<k> becomes one Uniform grid of a Temporal collection, at its time:
Polyvertex topology (one vertex per particle), XY geometry from `position`, and one Node
attribute per other dataset: 1-D datasets as scalars (pressure, density, mass, phase, kind,
...), N x 2 datasets (velocity) as a vector (ParaView's XDMF Reader pads it to 3 components
with z = 0) and as its components <name>_x, <name>_y (HyperSlab items: scalars every XDMF
reader takes).  File paths inside are relative (the run folder can move).
Checked with VTK 9's vtkXdmfReader (ParaView's "XDMF Reader"): every snapshot, time, point and
array reads back equal to run.h5.
"""
import os
from xml.sax.saxutils import quoteattr

from ..core.errors import SceneError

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
    return f'NumberType="{nt}" Precision="{dtype.itemsize}"'


def _hdf_item(h5_name, path, shape, dtype, indent):
    dims = " ".join(str(d) for d in shape)
    return (f'{indent}<DataItem Dimensions="{dims}" {_number(dtype)} Format="HDF">'
            f'{h5_name}:{path}</DataItem>\n')


def xdmf_text(f, h5_name):
    """The XDMF document (str) for an open h5py.File of a run, naming it h5_name."""
    grids = []
    parts = f["particles"] if "particles" in f else {}
    for key in sorted(parts.keys(), key=int):
        g = parts[key]
        if "position" not in g:
            continue
        n = g["position"].shape[0]
        t = float(g.attrs.get("time", 0.0))
        base = f"/particles/{key}"
        ind = "        "
        s = [f'      <Grid Name="snapshot_{int(key):05d}" GridType="Uniform">\n',
             f'{ind}<Time Value="{t!r}"/>\n',
             f'{ind}<Topology TopologyType="Polyvertex" NumberOfElements="{n}" '
             f'NodesPerElement="1"/>\n',
             f'{ind}<Geometry GeometryType="XY">\n',
             _hdf_item(h5_name, base + "/position", g["position"].shape, g["position"].dtype,
                       ind + "  "),
             f'{ind}</Geometry>\n']
        for name in sorted(g.keys()):
            d = g[name]
            if name == "position" or _number(d.dtype) is None or d.shape[:1] != (n,):
                continue
            if d.ndim == 1:
                s.append(f'{ind}<Attribute Name={quoteattr(name)} AttributeType="Scalar" '
                         f'Center="Node">\n')
                s.append(_hdf_item(h5_name, f"{base}/{name}", d.shape, d.dtype, ind + "  "))
                s.append(f'{ind}</Attribute>\n')
            elif d.ndim == 2:
                if d.shape[1] in (2, 3):
                    s.append(f'{ind}<Attribute Name={quoteattr(name)} AttributeType="Vector" '
                             f'Center="Node">\n')
                    s.append(_hdf_item(h5_name, f"{base}/{name}", d.shape, d.dtype, ind + "  "))
                    s.append(f'{ind}</Attribute>\n')
                for c in range(d.shape[1]):
                    comp = "xyz"[c] if d.shape[1] <= 3 else str(c)
                    s.append(f'{ind}<Attribute Name={quoteattr(f"{name}_{comp}")} '
                             f'AttributeType="Scalar" Center="Node">\n')
                    s.append(f'{ind}  <DataItem ItemType="HyperSlab" Dimensions="{n} 1" '
                             f'Type="HyperSlab">\n')
                    s.append(f'{ind}    <DataItem Dimensions="3 2" NumberType="Int" '
                             f'Format="XML">0 {c} 1 1 {n} 1</DataItem>\n')
                    s.append(_hdf_item(h5_name, f"{base}/{name}", d.shape, d.dtype, ind + "    "))
                    s.append(f'{ind}  </DataItem>\n')
                    s.append(f'{ind}</Attribute>\n')
        s.append("      </Grid>\n")
        grids.append("".join(s))
    return ('<?xml version="1.0" ?>\n'
            '<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n'
            '<Xdmf Version="2.0">\n'
            '  <Domain>\n'
            '    <Grid Name="particles" GridType="Collection" CollectionType="Temporal">\n'
            + "".join(grids) +
            '    </Grid>\n'
            '  </Domain>\n'
            '</Xdmf>\n')


def xdmf_path_for(h5_path):
    return os.path.splitext(os.fspath(h5_path))[0] + ".xdmf"


def write_xdmf_open(f, h5_path, xdmf_path=None):
    """Write the XDMF of an open h5py.File `f` (stored at h5_path) atomically; returns its path."""
    xdmf_path = xdmf_path or xdmf_path_for(h5_path)
    folder = os.path.dirname(os.path.abspath(xdmf_path))
    rel = os.path.relpath(os.path.abspath(h5_path), folder)
    from .files import write_atomic
    return write_atomic(xdmf_path, xdmf_text(f, rel.replace(os.sep, "/")))


def write_xdmf(h5_path, xdmf_path=None):
    """run.xdmf beside an existing run.h5 (or at xdmf_path); returns the path written."""
    import h5py
    h5_path = os.fspath(h5_path)
    if not os.path.isfile(h5_path):
        raise SceneError("h5_path", h5_path, "an existing run.h5 file")
    try:
        f = h5py.File(h5_path, "r")
    except OSError as e:
        raise SceneError("h5_path", h5_path, f"a readable HDF5 file ({e})") from None
    with f:
        if "particles" not in f:
            raise SceneError("h5_path", h5_path, "a run file with a /particles group")
        try:
            return write_xdmf_open(f, h5_path, xdmf_path)
        except OSError as e:
            raise SceneError("xdmf_path", xdmf_path or xdmf_path_for(h5_path),
                             f"a file that can be written ({e.strerror})") from None
