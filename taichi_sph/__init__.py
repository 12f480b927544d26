"""taichi-sph: weakly compressible biphasic SPH for air-water impacts of rigid bodies.

Layers, imports pointing down only:  cli -> lab -> this package's front -> simulation ->
render -> (io, preflight, progress) -> (scenes, analysis) -> data -> core (tests/
test_layout.py, LAYERS).  `core` knows nothing of files, pictures or the command line;
nothing below `lab` runs more than one simulation.
"""
from .version import __version__  # noqa: F401

import os as _os

_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

from .core.errors import SceneError, SimulationError  # noqa: E402
from .core.eos import Phase, air, water  # noqa: E402
from .core.runtime import init  # noqa: E402
from .scenes.body import RigidBody  # noqa: E402
from .scenes.library import (SCENES, Block, Scene, Tank, build, dam_break,  # noqa: E402
                             hydrostatic_tank)
from .scenes.regions import Circle, FluidRegion, Inside, Polygon  # noqa: E402
from .scenes.zones import Zone  # noqa: E402
from .simulation import Simulation, restart, run  # noqa: E402
