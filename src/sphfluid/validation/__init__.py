"""``sphfluid validate``: physics checks against experiments and analytic solutions.

Each case runs at a resolution that finishes in minutes on two cores, writes a PNG plot
(``validation-CASE.png``) of the simulation against the reference, and returns checks
(quantity, error, tolerance, pass/fail, where the tolerance comes from) that the command
prints as a table (:func:`format_table`); the exit status is 0 only if every check passes.

=================  ===========================================================================
case (module)      what is compared
=================  ===========================================================================
dam-break          2D column a wide, 2a high: surge front Z(T) and residual height H(tau) against
(dam_break)        Martin & Moyce 1952 (data/reference), release-time shift <= 0.2 in T fitted
hydrostatic        2D tank at rest for 2 s: layer pressures against the weight of the fluid above,
                   bottom pressure, residual speed
poiseuille         2D channel, periodic along the flow, start-up against the series solution of
                   Morris, Fox & Zhu 1997, at steady state and two earlier times
droplet            2D square droplet, no gravity, CSF surface tension (physics/csf.py): rounds into
                   a circle; Laplace pressure jump against sigma / R
taylor-green       periodic Taylor-Green vortex, Re = 100, 50 x 50 particles: the largest speed of
(taylor_green)     the SPH velocity field (Shepard interpolant) against exp(-8 pi^2 t / Re) up to
                   t = 2; particle maximum and fitted mode amplitude reported (particle shifting
                   of physics/shifting.py)
incompressibility  the benchmark's 3D dam break (coarser): DFSPH density error throughout
lobovsky           Lobovsky et al. 2014's dam break (deltasph by default): impact time, plateau
                   pressures, their smoothness, water levels
=================  ===========================================================================

The registry (:mod:`~sphfluid.validation.registry`) names the cases, their order, their
default solvers and the options they take; :mod:`~sphfluid.validation.helpers` holds what the
cases share. A case module is imported only when its case runs.
"""

from __future__ import annotations

from .helpers import (
    G,
    CaseResult,
    Check,
    format_table,
    make_scene,
    make_simulation,
    pyplot,
    read_reference,
    reference_dir,
    save_plot,
)
from .registry import CASES, Case, names, run_case

__all__ = ["CASES", "G", "Case", "CaseResult", "Check", "format_table", "make_scene", "make_simulation", "names",
           "pyplot", "read_reference", "reference_dir", "run_case", "save_plot"]
