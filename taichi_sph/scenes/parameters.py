"""The scene builders' parameters: each one's unit, meaning and allowed values
(`PARAMS`, the builder-parameter half of the one table `--set`, `taichi-sph scenes` and
docs/scenes.md read; the Scene fields' half is model.SPECS), and `checked`, which refuses a
value outside them before a builder runs."""
import functools
import inspect

from ..core.errors import SceneError
from .body import MOTIONS
from .model import SPECS, FieldSpec

DAM_BREAK_VARIANTS = ("koshizuka_oka", "martin_moyce")

# finest spacing dx [m] of each oger2005 resolution (zones: dx, 2 dx, 4 dx; particles with
# air): "coarse" ~11k, "medium" ~39k, "fine" ~149k, "paper" the paper's ~230,000 (each
# one's time from release to 0.40 s: docs/performance.md, "The paper's case")
OGER2005_RESOLUTIONS = {"coarse": 0.0125, "medium": 0.00625, "fine": 0.003125, "paper": 0.0025}


# Each builder parameter's unit, meaning and allowed values, checked before the builder
# runs (`checked`, on every builder: from Python and from `--set` alike).  Ranges that
# involve two parameters (the gap under the drop height, the centre of gravity inside the
# section, the wedge inside its tank) are each builder's own.  The Scene fields' specs are
# model.SPECS (a builder parameter of the same name, such as t_end, is checked there).
def _param(unit, help, kind="number", **kw):
    return FieldSpec(unit, help, kind=kind, **kw)


_POS = dict(low=0.0, low_open=True)      # > 0
_AUTO = dict(low=0.0)                    # >= 0, 0: the scene's own value
PARAMS = {
    "dx": _param("m", "particle spacing", **_AUTO),
    "t_end": _param("s", "end time of the run"),
    "depth": _param("m", "water depth", **_POS), "width": _param("m", "tank width", **_POS),
    "column_width": _param("m", "width a of the water column (0: the variant's)", **_AUTO),
    "column_height": _param("m", "height of the water column", **_POS),
    "sound_speed": _param("m/s", "water's numerical sound speed c0 (0: ten times the "
                          "largest free-fall speed)", **_AUTO),
    "gravity_ramp": _param("s", "gravity ramped in smoothly over this time"),
    "variant": _param("-", "koshizuka_oka (a = 1 m, 4a x 4a tank) or martin_moyce "
                      "(a = 2.25 in, 16a x 4a)", "choice", choices=DAM_BREAK_VARIANTS),
    "resolution": _param("-", "finest spacing preset: coarse 0.0125, medium 0.00625, fine "
                         "0.003125, paper 0.0025 m", "choice",
                         choices=tuple(OGER2005_RESOLUTIONS)),
    "zones": _param("-", "variable particle spacing around the impact (the paper's)", "bool"),
    "tank_height": _param("m", "tank height", **_POS),
    "tank_width": _param("m", "tank width", **_POS),
    "air_density": _param("kg/m^3", "air's reference density rho0", **_POS),
    "water_sound_speed": _param("m/s", "water's numerical sound speed c0", **_POS),
    "air_sound_speed": _param("m/s", "air's numerical sound speed c0", **_POS),
    "breadth": _param("m", "wedge breadth", **_POS),
    "deadrise_deg": _param("deg", "wedge deadrise angle", low=0.0, high=90.0, low_open=True,
                           high_open=True),
    "side_height": _param("m", "height of the wedge's vertical sides above the chine",
                          low=0.0),
    "velocity": _param("m/s", "constant entry velocity (downwards)", **_POS),
    "air": _param("-", "air above the water", "bool"),
    "water_depth": _param("m", "water depth", **_POS),
    "tank_half_width": _param("m", "half the tank width", **_POS),
    "gap": _param("m", "keel height above the water at the start (0: 2 dx, or the full "
                  "drop)", **_AUTO),
    "mass": _param("kg/m", "body mass per unit length", **_POS),
    "inertia": _param("kg m^2/m", "moment of inertia about the centre of gravity", **_POS),
    "cog_height": _param("m (above keel)", "centre of gravity above the keel (inside the "
                         "section: at most its height)", low=0.0),
    "heel_deg": _param("deg (clockwise)", "heel angle at release", low=-90.0, high=90.0,
                       low_open=True, high_open=True),
    "drop_height": _param("m", "keel height above the water at release", **_POS),
    "entry_velocity": _param("m/s", "speed at contact (sets drop_height = v^2 / 2g; 0: off)",
                             **_AUTO),
    "air_height": _param("m", "air layer above the water (0: auto)", **_AUTO),
    "motion": _param("-", "free, vertical, fixed or velocity", "choice",
                     choices=tuple(MOTIONS)),
}


def checked(builder):
    """A builder whose parameters are checked against PARAMS before it runs: one line
    naming the parameter, its value and what is allowed (SceneError), for a value out of
    range, NaN or infinite, or of the wrong kind.  Parameters that are Scene fields (t_end,
    gravity_ramp, background_pressure) are left to the Scene's own check (model.SPECS),
    which a builder's 0 for "auto" would otherwise trip."""
    sig = inspect.signature(builder)

    @functools.wraps(builder)
    def build_checked(*args, **kwargs):
        try:
            bound = sig.bind(*args, **kwargs)
        except TypeError as e:
            raise SceneError("parameters", f"{args} {kwargs}", f"those of {builder.__name__}: "
                             f"{list(sig.parameters)} ({e})") from None
        for key, value in bound.arguments.items():
            if key in PARAMS and key not in SPECS:
                PARAMS[key].check(key, value)
            elif key == "dx":
                PARAMS["dx"].check(key, value)
        try:
            return builder(*args, **kwargs)
        except SceneError as e:  # from a builder it calls (oger2005 and zhao1996 build a
            if e.parameter in sig.parameters or "dx" not in sig.parameters:  # wedge_drop):
                raise                          # a value of its own that the scene's dx
            dx = bound.arguments.get("dx", sig.parameters["dx"].default)  # makes, not one
            raise SceneError("dx", dx,                                    # the user gave
                             f"a spacing the scene fits ({e})") from None
        except ArithmeticError as e:  # checked values whose arithmetic overflows (after
            # SceneError, so that a builder's own refusal names its parameter; a ValueError
            # stays a traceback, a bug rather than an input):
            numbers_given = {k: v for k, v in bound.arguments.items()  # one too large (1e300
                             if isinstance(v, (int, float)) and not isinstance(v, bool)}
            if not numbers_given:                                      # overflows): named,
                raise                                                  # the largest given
            key = max(numbers_given, key=lambda k: abs(numbers_given[k]))
            raise SceneError(key, numbers_given[key], f"a value {builder.__name__} can be "
                             f"built with in floating point ({type(e).__name__}: {e})") \
                from None
    return build_checked
