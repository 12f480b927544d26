"""Reading a run file: where run.h5 is, how to open it, which snapshots it holds, and which
of a snapshot's arrays only a restart needs.  Below both the writer (hdf5.py) and the XDMF
index (xdmf.py), which read a run through these."""
import os

import h5py

# arrays only a restart needs: kept out of run.xdmf's field list (the viewer's)
RESTART_ONLY = ("density_rate", "body_id", "body_offset", "slot", "neighbour_reference")


def run_file(path):
    """run.h5 of a run folder (or `path` itself if it is not a folder)."""
    path = os.fspath(path)
    return os.path.join(path, "run.h5") if os.path.isdir(path) else path


def same_file(a, b):
    """Whether paths a and b name one existing file (False if either does not exist)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return False


def open_run(path):
    """The run's run.h5 (path: the file or its folder) opened for reading, the way every
    reader should: read-only, HDF5's defaults otherwise (nothing writes run.h5 in place, so
    no writer holds a lock on it: no SWMR flag, no locking=False or HDF5_USE_FILE_LOCKING
    needed, and the same settings as a plain h5py.File(path) elsewhere in the process --
    HDF5 refuses to open one file twice with different locking flags).  Works during a run,
    after it and after a kill; /particles/<k> are followed into the snapshot files.
    Raises OSError (FileNotFoundError if there is no such file) like h5py.File."""
    return h5py.File(run_file(path), "r")


def snapshot_keys(f):
    """Keys of /particles of an open run file, in order, whose snapshot can be opened (a
    link to a removed snapshot file is left out)."""
    if "particles" not in f:
        return []
    parts = f["particles"]
    keys = sorted(parts.keys(), key=int)
    return [k for k in keys if parts.get(k) is not None]
