"""Files written whole: a temporary file in the same folder, renamed over the target, so
a reader never sees a half-written file.

The temporary file comes from `tempfile.mkstemp`, which creates it with mode 0600 whatever
the umask (it is private while being written); before the rename it is given the mode a
file created directly would have, 0666 less the process's umask (0644 under umask 022), so
run.xdmf, the PNG frames and the snapshot files are as readable as anything else the run
writes (issue 18)."""
import contextlib
import os
import tempfile
import threading

_UMASK_LOCK = threading.Lock()


def current_umask():
    """The process's umask.  Linux shows it in /proc/self/status; elsewhere it is read by
    setting it and putting it back at once (under a lock: os.umask is process-wide)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def default_file_mode():
    """Mode of a regular file created now with open(): 0666 & ~umask."""
    return 0o666 & ~current_umask()


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path in `path`'s folder (same extension) to write to; on success it
    is given the umask's mode (`default_file_mode`) and renamed over `path`, on any error
    removed, so a reader never sees a half-written file.  For writers that stream (the
    movie writer, h5py); `write_atomic` for bytes or text."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=os.path.splitext(path)[1], dir=folder)
    os.close(fd)
    try:
        yield tmp
        os.chmod(tmp, default_file_mode())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def write_atomic(path, data):
    """Write bytes or text to `path` atomically (`atomic_path`)."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb" if isinstance(data, bytes) else "w") as f:
            f.write(data)
    return path
