"""This step's fluid-boundary neighbour pairs, indexed both ways, for the boundary particles of
Akinci et al. 2012 [AIA12].

N. Akinci, M. Ihmsen, G. Akinci, B. Solenthaler, M. Teschner. Versatile Rigid-Fluid
Coupling for Incompressible SPH. ACM Transactions on Graphics 31(4), 62:1-62:8, 2012.

The pressure solvers sum over the fluid-boundary pairs from both ends: per fluid particle
(the pressure force of [AIA12] eq. (10) and its symmetric form, particles.py) and per
boundary particle (the boundary particles' own densities and pressures). The search pass
(search.py, ``boundary_sums_range``) records the pairs
fluid-major; :class:`BoundaryPairs` takes them over and groups them by boundary particle.
"""

from __future__ import annotations

from collections import namedtuple
from typing import TYPE_CHECKING

import numba as nb
import numpy as np

from .. import parallel

if TYPE_CHECKING:
    from .particles import BoundaryParticles

# --- per-step fluid-boundary pairs, both ways ------------------------------------------------------

@nb.njit(nogil=True, cache=True)
def _boundary_major_range(active, bf_start, bf_pair, fb_g, bf_g, start, stop):
    """bf_g[q] = fb_g[bf_pair[q]] for the pairs of the active boundary particles [start, stop)."""
    dim = fb_g.shape[1]
    for a in range(start, stop):
        b = active[a]
        for q in range(bf_start[b], bf_start[b + 1]):
            p = bf_pair[q]
            for d in range(dim):
                bf_g[q, d] = fb_g[p, d]


@nb.njit(cache=True)
def _transpose(fb_start, fb_idx, nb, bf_start, bf_pair, bf_fluid, fill, active):
    """Group the pairs by boundary particle: pairs of b are bf_pair[bf_start[b]:bf_start[b+1]]. Returns
    na, with active[:na] the boundary particles that have pairs, in order (``fill``: scratch of nb)."""
    n = fb_start.shape[0] - 1
    for b in range(nb + 1):
        bf_start[b] = 0
    for p in range(fb_idx.shape[0]):
        bf_start[fb_idx[p] + 1] += 1
    na = 0
    for b in range(nb):
        if bf_start[b + 1] > 0:  # still b's count here
            active[na] = b
            na += 1
        bf_start[b + 1] += bf_start[b]
        fill[b] = bf_start[b]
    for i in range(n):
        for p in range(fb_start[i], fb_start[i + 1]):
            b = fb_idx[p]
            bf_pair[fill[b]] = p
            bf_fluid[fill[b]] = i
            fill[b] += 1
    return na


# The fluid-major pairs (fb_start, fb_idx, fb_g) as one named argument of a Numba pass (the force
# passes of solvers/wcsph.py and solvers/fourtakas2019.py, PCISPH's predicted density, the pressure
# apply physics/sph_passes.py ``pressure_velocity_range``): unpacked by name, not matched by position.
# DFSPH's divergence solve passes it with g replaced by fb_gn (``_replace``).
FluidPairs = namedtuple("FluidPairs", ["start", "idx", "g"])


class BoundaryPairs:
    """This step's fluid-boundary neighbour pairs, indexed both ways (solver scratch).

    =========  ============  =====================================================
    fb_start   (n + 1,)      pairs of fluid i: fb_start[i] .. fb_start[i + 1]
    fb_idx     (P,) int32    boundary particle of each pair
    fb_w       (P,)          W_ib
    fb_g       (P, dim)      V_b grad W_ib  (1/m)
    fb_gn      (P, dim)      its part along the boundary particle's push normal (DFSPH)
    bf_start   (nb + 1,)     pairs of boundary b, through bf_pair (indices into fb_*)
    bf_pair    (P,)          pair index;  bf_fluid: the fluid particle of that pair
    bf_g       (P, dim)      fb_g in the order of bf_pair (:meth:`boundary_major`), for the passes
                             over boundary particles, which then stream the gradients instead of
                             gathering them (gathered once a step, in parallel; measured
                             faster, docs/developer/performance.md). DFSPH
                             keeps its own boundary-major copies instead (solvers/dfsph.py)
    active     (na,)         the boundary particles with at least one pair
    =========  ============  =====================================================
    """

    def __init__(self):
        self.fb_start = np.zeros(1, dtype=np.int64)
        self.fb_idx = np.zeros(0, dtype=np.int32)
        self.fb_w = np.zeros(0)
        self.fb_g = np.zeros((0, 3))
        self.fb_gn = np.zeros((0, 3))
        self.bf_start = np.zeros(1, dtype=np.int64)
        self.bf_pair = np.zeros(0, dtype=np.int64)
        self.bf_fluid = np.zeros(0, dtype=np.int64)
        self.bf_g = np.zeros((0, 3))
        self.active = np.zeros(0, dtype=np.int64)
        self._fill = np.zeros(0, dtype=np.int64)  # _transpose's scratch and its list of active particles
        self._active = np.zeros(0, dtype=np.int64)
        # the density pass's pair records (:meth:`records`), one region per thread
        self.region_cap = 4096
        self._rec_idx = np.zeros(0, dtype=np.int32)
        self._rec_w = np.zeros(0)
        self._rec_g = np.zeros((0, 3))

    @property
    def fluid_major(self) -> FluidPairs:
        """fb_start, fb_idx and fb_g as one :data:`FluidPairs` argument; made on each access, after take."""
        return FluidPairs(self.fb_start, self.fb_idx, self.fb_g)

    @property
    def count(self) -> int:
        return int(self.fb_start[-1])

    def records(self, parts: int, dim: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """Scratch for the density pass to record this step's pairs in (search.boundary_sums_range): ``parts``
        regions of ``cap`` records, one per range of ``parallel.run_indexed``. Returns
        (rec_idx, rec_w, rec_g, cap); :meth:`grow` after an overflow, :meth:`take` after the pass."""
        cap = self.region_cap
        if self._rec_idx.shape[0] != parts * cap or self._rec_g.shape[1] != dim:
            self._rec_idx = np.zeros(parts * cap, dtype=np.int32)
            self._rec_w = np.zeros(parts * cap)
            self._rec_g = np.zeros((parts * cap, dim))
        return self._rec_idx, self._rec_w, self._rec_g, cap

    def grow(self, written) -> None:
        """Regions big enough for ``written`` records each (the pass is then run again)."""
        self.region_cap = int(max(written) * 1.25) + 256

    def take(self, counts: np.ndarray, written, boundary: BoundaryParticles) -> None:
        """The pairs of this step from the density pass's records: ``counts`` boundary neighbours per
        fluid particle, ``written`` records per region (regions in particle order, so their
        concatenation is in fb_start order), then the pairs grouped by boundary particle.

        The record arrays become fb_idx, fb_w and fb_g: the first region is in place, and each later
        one is moved down behind the one before (the next step's pass writes its records over them)."""
        n = counts.shape[0]
        dim = self._rec_g.shape[1]
        if self.fb_start.shape[0] != n + 1:
            self.fb_start = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(counts, out=self.fb_start[1:])
        total = int(self.fb_start[-1])
        if total != sum(written):
            raise AssertionError(f"boundary pairs: {total} counted, {sum(written)} recorded")
        self.fb_idx, self.fb_w, self.fb_g = self._rec_idx, self._rec_w, self._rec_g
        pos = written[0]
        for k in range(1, len(written)):
            c = written[k]
            src = slice(k * self.region_cap, k * self.region_cap + c)
            # source and destination may overlap: NumPy's assignment copies as if they did not
            self.fb_idx[pos:pos + c] = self.fb_idx[src]
            self.fb_w[pos:pos + c] = self.fb_w[src]
            self.fb_g[pos:pos + c] = self.fb_g[src]
            pos += c
        if self.bf_pair.shape[0] < total or self.bf_g.shape[1] != dim:
            cap = int(total * 1.3) + 64
            self.bf_pair = np.zeros(cap, dtype=np.int64)
            self.bf_fluid = np.zeros(cap, dtype=np.int64)
            self.bf_g = np.zeros((cap, dim))
        if self.bf_start.shape[0] != boundary.n + 1:
            self.bf_start = np.zeros(boundary.n + 1, dtype=np.int64)
            self._fill = np.zeros(boundary.n, dtype=np.int64)
            self._active = np.zeros(boundary.n, dtype=np.int64)
        # the boundary particles that have fluid neighbours this step (the passes over the boundary
        # skip the others, usually most of them): self.active
        na = _transpose(self.fb_start, self.fb_idx[:total], boundary.n, self.bf_start, self.bf_pair, self.bf_fluid,
                        self._fill, self._active)
        self.active = self._active[:na]

    def boundary_major(self) -> None:
        """Fill bf_g, the boundary-major copy of fb_g (after :meth:`take`; DFSPH instead fills it in its
        own pass over the boundary particles, with its other per-boundary-particle sums)."""
        parallel.run(_boundary_major_range, self.active.shape[0], self.active, self.bf_start, self.bf_pair,
                     self.fb_g, self.bf_g)

    def projection_buffer(self) -> np.ndarray:
        """fb_gn, sized for this step's pairs: the gradients projected onto each boundary particle's
        ``push_normal``, which DFSPH fills (solvers/dfsph.py ``_bnd_setup_range``)."""
        if self.fb_gn.shape != self.fb_g.shape:
            self.fb_gn = np.zeros_like(self.fb_g)
        return self.fb_gn
