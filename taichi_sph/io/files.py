"""Files written whole: a temporary file in the same folder, renamed over the target, so
a reader never sees a half-written file."""
import contextlib
import os
import tempfile


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path in `path`'s folder (same extension) to write to; on success it
    is renamed over `path`, on any error removed, so a reader never sees a half-written
    file.  For writers that stream (the movie writer); `write_atomic` for bytes or text."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=os.path.splitext(path)[1], dir=folder)
    os.close(fd)
    try:
        yield tmp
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
