"""Reference data shipped with the package, each file with its sources inside it:

    dam_break        surge-front positions: Martin & Moyce 1952 (experiment), Koshizuka &
                     Oka 1996 (experiment and MPS), as tabulated in PySPH's examples
    wedge_drops      Zhao, Faltinsen & Aarsnes 1996 drop test and its theory band
    oger2005_wedge   what Oger, Ferrant & Alessandrini 2005 state of their wedge, and this
                     project's defaults for what they do not state (marked as such)

`load(name)` is the one way in; nothing here reads a path outside the package.
"""
import functools
import json
import os

from ..core.errors import SceneError

HERE = os.path.dirname(os.path.abspath(__file__))
NAMES = tuple(sorted(f[:-5] for f in os.listdir(HERE) if f.endswith(".json")))


@functools.lru_cache(maxsize=None)
def _read(name):
    with open(os.path.join(HERE, name + ".json")) as f:
        return json.load(f)


def load(name):
    """The reference data set `name` (one of NAMES) as a dict (a fresh copy each call)."""
    if name not in NAMES:
        raise SceneError("reference", name, f"one of {', '.join(NAMES)}")
    return json.loads(json.dumps(_read(name)))
