"""Solid boundaries: the domain walls and the obstacles.

geometry.py holds the solids as plain arrays (convex polytopes as sets of half-spaces,
spheres). The boundary particles of the pressure solvers (Akinci et al. 2012), one module
per job: sampling.py samples the solids' surfaces, particles.py makes the boundary
particles (volumes, static grid, reach mask), search.py finds the fluid's boundary
neighbours and sums over them, pairs.py indexes the pairs both ways. This package imports
from kernels/ (and parallel, indexing), never from physics/ or solvers/. The thesis'
reflection (a penetrating particle goes back to the surface, its velocity reflected about
the normal) is the Numba kernel physics/collide.py, inlined into the integrators of
physics/, which therefore keep it beside them.
"""

from .geometry import Geometry

__all__ = ["Geometry"]
