"""Offscreen frames of particle snapshots (issue 14): headless Taichi kernels, PNG, MP4 / GIF.

    colour.py     colour maps and scales (linear, symmetric, symmetric log)
    text.py       the bitmap font, number labels
    fields.py     field names and values, checks, each particle's own size
    interface.py  free-surface / interface particles (the paper's black points)
    kernels.py    the Taichi kernels: Shepard splats, pixel classes, polygons, dots
    canvas.py     Canvas: one frame
    images.py     PNG files, the movie
    frames.py     FrameRecorder (during a run), render_run (a saved run.h5)
"""
from .canvas import (BLACK, BODY_COLOUR, WALL_GREY, WHITE, Canvas, interface_pixels,
                     render_frame)
from .colour import LUT, MAPS, SCALES, Scale, colormap, luminance, map_for
from .fields import (FIELDS, UNITS, check_field, check_roi, field_names, field_values,
                     particle_sizes)
from .frames import (FrameRecorder, body_polygons, h5_body_polygons, open_run,
                     prepare_folder, render_run, sim_particles)
from .images import assemble_movie, check_fps, check_movie, encode_png, have_ffmpeg, save_png
from .interface import detect_interface
from .text import draw_text, format_value, text_mask

__all__ = ["BLACK", "BODY_COLOUR", "WALL_GREY", "WHITE", "Canvas", "interface_pixels",
           "render_frame", "LUT", "MAPS", "SCALES", "Scale", "colormap", "luminance",
           "map_for", "FIELDS", "UNITS", "check_field", "check_roi", "field_names",
           "field_values", "particle_sizes", "FrameRecorder", "body_polygons",
           "h5_body_polygons", "open_run", "prepare_folder", "render_run", "sim_particles",
           "assemble_movie", "check_fps", "check_movie", "encode_png", "have_ffmpeg", "save_png",
           "detect_interface", "draw_text", "format_value", "text_mask"]
