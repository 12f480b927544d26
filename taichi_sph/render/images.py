"""Image files: PNG (written here, atomically) and the movie of a frame sequence: MP4 by
default when imageio-ffmpeg is installed (it ships its own ffmpeg binary), else GIF."""
import math
import os
import struct
import zlib

import numpy as np

from ..core.errors import SceneError


def encode_png(img, level=1):
    """PNG bytes of an (H, W, 3) uint8 image: 8-bit RGB, filter type 0 on every row, zlib at
    `level`.  Three times faster than Pillow's adaptive filters for frames like ours (which
    makes the PNG, not the drawing, the larger part of a frame's cost), files ~1.4 x larger."""
    a = np.ascontiguousarray(img, dtype=np.uint8)
    if a.ndim != 3 or a.shape[2] != 3:
        raise SceneError("img", a.shape, "an (height, width, 3) image")
    h, w = a.shape[:2]
    raw = np.zeros((h, 1 + 3 * w), np.uint8)
    raw[:, 1:] = a.reshape(h, 3 * w)

    def chunk(tag, data):
        return (struct.pack(">I", len(data)) + tag + data
                + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF))
    return (b"\x89PNG\r\n\x1a\n"
            + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw.tobytes(), level))
            + chunk(b"IEND", b""))


def save_png(img, path, level=1):
    """Write a PNG atomically (a temporary file in the same folder, then renamed)."""
    from ..io.files import write_atomic
    return write_atomic(path, encode_png(img, level))


MOVIES = ("gif", "mp4", "none")


def have_ffmpeg():
    """Whether imageio-ffmpeg (and so its bundled ffmpeg) can be imported."""
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


def check_movie(movie):
    """'auto' (the default): mp4 when imageio-ffmpeg is installed, else gif; 'mp4' without
    it is a SceneError naming the package; None means 'none'."""
    if movie is None:
        return "none"
    if movie == "auto":
        return "mp4" if have_ffmpeg() else "gif"
    if movie not in MOVIES:
        raise SceneError("movie", movie, f"one of {MOVIES + ('auto',)}")
    if movie == "mp4" and not have_ffmpeg():
        raise SceneError("movie", movie, "gif or none: mp4 needs the imageio-ffmpeg package "
                         "(pip install imageio-ffmpeg)")
    return movie


FPS_RANGE = (0.01, 100.0)  # frames per second a movie can hold: a GIF's delay is a whole
# number of 1/100 s up to 655 s (PIL: OverflowError under 0.0016 fps, a zero delay over
# 100), and an MP4 over ~1000 fps reads back at 0 fps, under ~1e-6 not at all


def check_fps(fps):
    """fps as a float; SceneError unless it is a number in FPS_RANGE (frames per second)."""
    lo, hi = FPS_RANGE
    if not (isinstance(fps, (int, float, np.integer, np.floating)) and not isinstance(fps, bool)
            and math.isfinite(fps) and lo <= fps <= hi):
        raise SceneError("fps", fps, f"a frame rate from {lo:g} to {hi:g} frames per second")
    return float(fps)


def assemble_movie(paths, out_path, fps=10, max_width=640):
    """GIF (frames box-filtered down to at most max_width pixels wide) or MP4 (full size,
    needs imageio-ffmpeg) of PNG frames, by imageio.  Returns out_path, or None if no frames."""
    import imageio.v2 as iio2
    import imageio.v3 as iio
    if not paths:
        return None
    from ..io.files import atomic_path
    ext = os.path.splitext(out_path)[1].lower()
    with atomic_path(out_path) as tmp:
        if ext == ".gif":
            from PIL import Image
            frames = []
            for p in paths:
                im = iio.imread(p)[..., :3]
                f = int(math.ceil(im.shape[1] / max_width))
                if f > 1:  # box filter f x f
                    im = np.asarray(Image.fromarray(im).reduce(f))
                frames.append(im)
            iio.imwrite(tmp, np.stack(frames), extension=".gif", duration=1000.0 / fps, loop=0)
        else:
            with iio2.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                 macro_block_size=2, pixelformat="yuv420p") as w:
                for p in paths:
                    w.append_data(iio.imread(p)[..., :3])
    return out_path
