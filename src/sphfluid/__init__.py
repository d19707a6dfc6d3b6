"""sphfluid: Smoothed Particle Hydrodynamics fluids in 2D and 3D.

    import sphfluid
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2)
    sim.run(until=1.0)
    sim.state.x   # (n, 2) positions, metres
    run = sphfluid.load_run("runs/mine")   # a run folder back in Python (frames read lazily)
"""

from ._version import __version__
from . import solvers as _solvers  # noqa: F401 - each solver declares its parameters and defaults (params.py)
from .guard import UnstableSimulation
from .params import ParameterError, Params, all_parameters
from .results import load_run
from .scenes import SceneError
from .simulation import Simulation
from .state import State

__all__ = ["Simulation", "State", "Params", "all_parameters", "ParameterError", "SceneError", "UnstableSimulation",
           "load_run", "__version__"]
