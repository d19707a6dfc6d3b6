"""The cases of ``sphfluid validate``: name -> case function, each with its own default solver.

:data:`CASES` lists them in the order ``sphfluid validate`` runs them. A case lives in a module
of this package and is imported only when it runs (:meth:`Case.function`), so listing the
cases loads neither matplotlib nor Numba. Each entry also says which of the command's options
the case takes (``resolution``, ``compare_dfsph``): the command asks the entry, not the name.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from .helpers import CaseResult


@dataclass(frozen=True)
class Case:
    """One validation case: where its function lives, its default solver, what it compares."""

    name: str
    module: str  # in this package
    function_name: str
    solver: str  # its default solver
    description: str
    options: tuple[str, ...] = ("resolution",)  # keyword arguments the command line may pass

    def function(self) -> Callable[..., CaseResult]:
        """The case function, imported on first use."""
        return getattr(importlib.import_module(f".{self.module}", __package__), self.function_name)

    def takes(self, option: str) -> bool:
        return option in self.options


CASES: dict[str, Case] = {case.name: case for case in (
    Case("dam-break", "dam_break", "case_dam_break", "dfsph",
         "2D column a wide, 2a high: surge front Z(T) and residual height H(tau) against Martin & Moyce 1952, "
         "release-time shift <= 0.2 in T fitted"),
    Case("hydrostatic", "hydrostatic", "case_hydrostatic", "dfsph",
         "2D tank at rest for 2 s: layer pressures against the weight of the fluid above, bottom pressure, "
         "residual speed"),
    Case("poiseuille", "poiseuille", "case_poiseuille", "dfsph",
         "2D channel, periodic along the flow: start-up against the series solution of Morris, Fox & Zhu 1997 "
         "at steady state and two earlier times"),
    Case("droplet", "droplet", "case_droplet", "dfsph",
         "2D square droplet, no gravity, CSF surface tension: rounds into a circle; Laplace pressure jump "
         "against sigma / R"),
    Case("taylor-green", "taylor_green", "case_taylor_green", "dfsph",
         "periodic Taylor-Green vortex, Re = 100: the largest speed of the SPH velocity field against "
         "exp(-8 pi^2 t / Re) up to t = 2"),
    Case("incompressibility", "incompressibility", "case_incompressibility", "dfsph",
         "the benchmark's 3D dam break (coarser): DFSPH's density error throughout", options=()),
    Case("lobovsky", "lobovsky", "case_lobovsky", "deltasph",
         "2D dam break of Lobovsky et al. 2014 (H = 300 mm): impact time, plateau pressures and their "
         "smoothness at the downstream wall, water levels", options=("resolution", "compare_dfsph")),
)}


def names() -> list[str]:
    """The case names in the order ``sphfluid validate`` runs them."""
    return list(CASES)


def run_case(name: str, solver: str | None = None, out: Path = Path("."), **kw) -> CaseResult:
    """Run one case (``solver`` None: the case's own default) and time it."""
    case = CASES[name]
    t0 = time.perf_counter()
    res = case.function()(solver=solver or case.solver, out=out, **kw)
    res.wall = time.perf_counter() - t0
    return res
