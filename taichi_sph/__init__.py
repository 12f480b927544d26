"""taichi-sph: weakly compressible biphasic SPH for air-water impacts of rigid bodies."""
__version__ = "0.1.0"

import os as _os

_os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")

from .errors import SceneError, SimulationError  # noqa: E402
from .eos import Phase, air, water  # noqa: E402
from .runtime import init  # noqa: E402
from .scenes import SCENES, Block, Scene, Tank, build, dam_break, hydrostatic_tank  # noqa: E402
from .simulation import Simulation, restart, run  # noqa: E402
from .zones import Zone  # noqa: E402
