"""Solver registry: name -> class, filled in this one place.

The CLI's ``--solver`` choices, scene-file validation and the viewer's solver combo
are all derived from :func:`names`. Each solver module declares its own parameters
(``params.declare``) when imported here.

=============  ==========================================================================
name           method
=============  ==========================================================================
muller2003     Mueller, Charypar & Gross 2003: linear EOS, reflecting walls (the thesis)
wcsph          Becker & Teschner 2007: Tait EOS, artificial viscosity, Akinci 2012 walls
pcisph         Solenthaler & Pajarola 2009: predictive-corrective pressure, Akinci 2012 walls
dfsph          Bender & Koschier 2015/2017: divergence-free + constant-density solves
deltasph       delta-SPH (Fourtakas et al. 2019's density diffusion), Tait EOS, Adami 2012 wall pressure
=============  ==========================================================================

:data:`DEFAULT` (dfsph) is the solver of every built-in scene and of a scene file that
names none.
"""

from __future__ import annotations

from .. import params as _params
from .base import Forcing, InstabilityDetected, Solver, StepStats
from .dfsph import DFSPH
from .fourtakas2019 import DeltaSPH
from .muller2003 import Muller2003
from .pcisph import PCISPH
from .wcsph import WCSPH

_REGISTRY: dict[str, type[Solver]] = {}

#: the solver of water scenes: scene files without ``solver``, every built-in scene, Params()
DEFAULT = DFSPH.name


def names() -> list[str]:
    return list(_REGISTRY)


def get(name: str) -> type[Solver]:
    try:
        return _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown solver {name!r}; choose one of {', '.join(names())}") from None


def register(cls: type[Solver]) -> type[Solver]:
    """Add a solver: its name becomes a choice everywhere, its ``parameter_defaults`` go to params."""
    _params.declare_defaults(cls.name, cls.parameter_defaults, default=cls.name == DEFAULT)
    _REGISTRY[cls.name] = cls
    return cls


def unregister(name: str) -> None:
    """Take a registered solver back out (a test's or a plugin's), its defaults with it."""
    _REGISTRY.pop(name, None)
    _params.forget_defaults(name)


for _cls in (Muller2003, WCSPH, PCISPH, DFSPH, DeltaSPH):
    register(_cls)


__all__ = ["DEFAULT", "Forcing", "InstabilityDetected", "Solver", "StepStats", "names", "get", "register", "unregister"]
