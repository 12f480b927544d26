"""What a frame can show and where: field names and values of a particle snapshot, checks of
the field, the region of interest and the image size, and each particle's own spacing and
smoothing length (from the snapshot's volume / smoothing_length: a zoned scene's particles
differ by a factor 4, so no single dx of the scene fits them all)."""
import math
import re

import numpy as np

from .. import preflight
from ..core.errors import SceneError
from ..core.kinds import FLUID

UNITS = {"pressure": "Pa", "density": "kg/m^3", "velocity": "m/s", "speed": "m/s",
         "velocity_x": "m/s", "velocity_y": "m/s", "position": "m", "position_x": "m",
         "position_y": "m", "mass": "kg/m", "phase": "", "kind": ""}
FIELDS = ("pressure", "density", "speed", "velocity", "velocity_x", "velocity_y", "position",
          "position_x", "position_y", "mass", "phase", "kind")


def field_names(particles):
    """Field names one can colour by, for a particle dict (snapshot or Simulation.particles())."""
    names = []
    for k, a in particles.items():
        a = np.asarray(a)
        if a.ndim == 1:
            names.append(k)
        elif a.ndim == 2 and a.shape[1] == 2:
            names += [k, k + "_x", k + "_y"]
    if "velocity" in particles:
        names.append("speed")
    return names


def field_values(particles, name):
    """The scalar to colour by: a 1-D dataset, |v| of a vector one (velocity: its magnitude),
    one component (velocity_x, position_y, ...), or speed = |velocity|."""
    src = "velocity" if name == "speed" else name
    comp = None
    if src not in particles and re.fullmatch(r".+_[xy]", src) and src[:-2] in particles:
        src, comp = src[:-2], "xy".index(src[-1])
    if src not in particles:
        raise SceneError("field", name, f"one of {sorted(set(field_names(particles)))}")
    a = np.asarray(particles[src])
    if a.ndim == 1 and comp is None:
        return a.astype(np.float64)
    if a.ndim == 2 and a.shape[1] == 2:
        if comp is not None:
            return a[:, comp].astype(np.float64)
        return np.hypot(a[:, 0].astype(np.float64), a[:, 1].astype(np.float64))
    raise SceneError("field", name, f"one of {sorted(set(field_names(particles)))}")


def check_field(name, particles=None):
    """SceneError unless `name` can be drawn (from `particles`, or the snapshot's fields)."""
    if particles is not None:
        field_values({k: v[:1] for k, v in particles.items()}, name)
    elif not isinstance(name, str) or name not in FIELDS:
        raise SceneError("field", name, f"one of {sorted(FIELDS)}")


def check_roi(roi, positions=None):
    """SceneError unless roi = (x0, y0, x1, y1) has finite x0 < x1, y0 < y1 and (when
    positions are given) overlaps their bounding box (an roi may be empty of particles for a
    while, such as the air a jet will cross, but not lie outside the tank altogether)."""
    if roi is None:
        return None
    try:
        r = tuple(float(v) for v in roi)
    except (TypeError, ValueError):
        raise SceneError("roi", roi, "four numbers (x0, y0, x1, y1) [m]") from None
    if len(r) != 4 or not all(math.isfinite(v) for v in r):
        raise SceneError("roi", roi, "four finite numbers (x0, y0, x1, y1) [m]")
    if not (r[2] > r[0] and r[3] > r[1]):
        raise SceneError("roi", roi, "a region of non-zero area: x0 < x1 and y0 < y1 [m]")
    if positions is not None and len(positions):
        x = np.asarray(positions)
        lo, hi = x.min(axis=0), x.max(axis=0)
        if r[2] < lo[0] or r[0] > hi[0] or r[3] < lo[1] or r[1] > hi[1]:
            raise SceneError("roi", roi, "a region that overlaps the particles (this one is "
                             f"empty: they span x {lo[0]:.4g}..{hi[0]:.4g}, "
                             f"y {lo[1]:.4g}..{hi[1]:.4g} m)")
    return r


def check_size(size):
    try:
        w, h = (int(v) for v in size)
    except (TypeError, ValueError):
        raise SceneError("size", size, "two integers (width, height) in pixels") from None
    if w < 160 or h < 90 or w > 16384 or h > 16384:
        raise SceneError("size", size, "width 160..16384 and height 90..16384 pixels")
    need = w * h * BYTES_PER_PIXEL
    available = preflight.available_memory()
    if need > available:
        raise SceneError("size", size, f"a frame the memory holds (about {need / 1e9:.1f} GB "
                         f"to draw {w} x {h} pixels, {available / 1e9:.1f} GB available)")
    return w, h


BYTES_PER_PIXEL = 32  # what drawing and saving a frame takes per pixel: 18-22 B measured
# (the peak resident memory over a 2048^2 and a 4096^2 frame of oger2005, 2026-12-24)


def estimate_dx(particles):
    """Particle spacing from a snapshot: median sqrt(mass / density) of fluid particles."""
    kind = np.asarray(particles.get("kind", np.zeros(len(particles["position"]), int)))
    m = np.asarray(particles.get("mass", []), float)
    r = np.asarray(particles.get("density", []), float)
    if len(m) == len(kind) and len(r) == len(kind):
        ok = (kind == FLUID) & (m > 0) & (r > 0)
        if ok.any():
            return float(np.median(np.sqrt(m[ok] / r[ok])))
    raise SceneError("dx", None, "a particle spacing > 0 (the snapshot has no fluid mass and "
                     "density to estimate it from)")


def check_vrange(vrange):
    if vrange is None:
        return None
    try:
        lo, hi = (float(v) for v in vrange)
    except (TypeError, ValueError):
        raise SceneError("vrange", vrange, "two numbers (vmin, vmax)") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise SceneError("vrange", vrange, "finite vmin < vmax")
    return lo, hi


def fluid_phases(kind, phase=None):
    """(phase per particle, mask of the fluid particles, their phase ids sorted) of a
    snapshot's kind and phase arrays (no phase: one fluid phase, 0)."""
    kind = np.asarray(kind)
    phase = np.where(kind == FLUID, 0, -1) if phase is None else np.asarray(phase)
    fluid = (kind == FLUID) & (phase >= 0)
    return phase, fluid, sorted(int(p) for p in np.unique(phase[fluid]))


GAS_DENSITY_RATIO = 0.1  # a phase this much lighter than the heaviest is a gas over liquids


def ambient_phase(particles, phase, fluid, ids):
    """The phase that fills what the others leave in the tank: the lightest of two or more
    fluid phases (by mean density, NaN left out) when it is a gas, under GAS_DENSITY_RATIO
    of the heaviest (the air of an air-water scene, 1.2 against 1000 kg/m^3; not the oil
    over water of a two-liquid scene, 800, whose free surface faces nothing); -1 with one
    phase or without densities."""
    rho = particles.get("density")
    if len(ids) < 2 or rho is None:
        return -1
    rho = np.asarray(rho, float)
    known = {}
    for p in ids:
        r = rho[fluid & (phase == p)]
        r = r[np.isfinite(r)]
        if r.size:
            known[p] = float(r.mean())
    if len(known) < 2:
        return -1
    light = min(known, key=known.get)
    return light if known[light] < GAS_DENSITY_RATIO * max(known.values()) else -1


def fluid_range(values, position, fluid, roi, clip=0.0, centre=None):
    """(min, max) of the finite values of fluid particles inside roi; None if there are none.
    clip > 0 leaves that fraction of them outside the range (a few spikes of a slamming
    pressure would otherwise wash out the rest): the clip/2 and 1 - clip/2 quantiles, or with
    a centre c, c -+ the 1 - clip quantile of |v - c| (for the symmetric scales)."""
    x = np.asarray(position)
    inside = (fluid & (x[:, 0] >= roi[0]) & (x[:, 0] <= roi[2]) & (x[:, 1] >= roi[1])
              & (x[:, 1] <= roi[3]) & np.isfinite(values))
    if not inside.any():
        return None
    v = values[inside]
    if not clip:
        return float(v.min()), float(v.max())
    if centre is not None:
        a = float(np.quantile(np.abs(v - centre), 1.0 - clip))
        return centre - a, centre + a
    return float(np.quantile(v, 0.5 * clip)), float(np.quantile(v, 1.0 - 0.5 * clip))


def particle_sizes(particles, dx=None, h_factor=1.33):
    """(spacing s_i, smoothing length h_i) of every particle, in metres.

    s_i = sqrt(volume_i) where the snapshot holds volumes (a snapshot of run.h5 always does;
    the solver's V_i = m_i / rho_i for the fluid), else sqrt(m_i / rho_i), else `dx`, else the
    median fluid spacing; h_i = smoothing_length_i where held, else h_factor s_i.  A
    refinement zone's particles thus get their own size, not the far field's."""
    n = len(np.asarray(particles["position"]).reshape(-1, 2))
    s = np.full(n, np.nan)
    vol = particles.get("volume")
    if vol is not None and len(vol) == n:
        v = np.asarray(vol, float)
        ok = np.isfinite(v) & (v > 0)
        s[ok] = np.sqrt(v[ok])
    m, r = particles.get("mass"), particles.get("density")
    if m is not None and r is not None and len(m) == n and len(r) == n:
        m, r = np.asarray(m, float), np.asarray(r, float)
        ok = ~np.isfinite(s) & (m > 0) & (r > 0)
        s[ok] = np.sqrt(m[ok] / r[ok])
    bad = ~np.isfinite(s)
    if bad.any():
        if dx is None:
            good = np.isfinite(s)
            dx = float(np.median(s[good])) if good.any() else estimate_dx(particles)
        s[bad] = dx
    h = h_factor * s
    hl = particles.get("smoothing_length")
    if hl is not None and len(hl) == n:
        hl = np.asarray(hl, float)
        ok = np.isfinite(hl) & (hl > 0)
        h[ok] = hl[ok]
    return s, h
