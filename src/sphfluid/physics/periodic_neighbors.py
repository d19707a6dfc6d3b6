"""Periodic neighbour search for the validation cases (Taylor-Green vortex, Poiseuille flow).

The simulation's :class:`~sphfluid.neighbors.NeighborGrid` knows walls only. This wrapper
gives it periodic axes with ghost copies: every particle within one support radius of a
periodic face is copied, shifted by one period, the ordinary grid search runs over the
real particles and the ghosts on a box one support radius larger, and the ghosts in the
neighbour table are mapped back to the particles they copy. The table then holds real
particle indices only, so the solvers' passes need just the minimum-image displacement
(``ParticleSolver.set_periodic``, physics/sph_passes.py ``wrap``).

Same interface as NeighborGrid (``update``, ``sort``, ``order``, ``nbr``, ``nbr_count``,
``h``), so ``Simulation.grid`` can be replaced by one (``sphfluid.simulation.make_periodic``). The period must exceed 2 h, so that
no particle meets another one twice.
"""

from __future__ import annotations

import numpy as np

from ..neighbors import NeighborGrid


class PeriodicNeighborGrid:
    def __init__(self, lower, upper, h: float, periodic_axes, width: int = 0):
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.dim = self.lower.shape[0]
        self.h = float(h)
        self.axes = tuple(int(a) for a in periodic_axes)
        self.period = self.upper - self.lower
        for d in self.axes:
            if self.period[d] <= 2.0 * self.h:
                raise ValueError(f"periodic axis {d}: the period {self.period[d]:g} m must exceed 2 h = {2 * self.h:g} m")
        pad = np.zeros(self.dim)
        pad[list(self.axes)] = self.h
        self._grid = NeighborGrid(self.lower - pad, self.upper + pad, self.h, width)
        self._sorter = NeighborGrid(self.lower, self.upper, self.h, width)
        self.nbr = np.zeros((0, 1), dtype=np.int32)
        self.nbr_count = np.zeros(0, dtype=np.int32)

    @property
    def width(self) -> int:
        return self._grid.width

    def _with_ghosts(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions of the real particles followed by their ghosts, and the source index of each."""
        pts = x
        src = np.arange(x.shape[0])
        for d in self.axes:
            lo = pts[:, d] < self.lower[d] + self.h
            hi = pts[:, d] >= self.upper[d] - self.h
            shift_lo = pts[lo].copy()
            shift_lo[:, d] += self.period[d]
            shift_hi = pts[hi].copy()
            shift_hi[:, d] -= self.period[d]
            pts = np.concatenate([pts, shift_lo, shift_hi])
            src = np.concatenate([src, src[lo], src[hi]])
        return np.ascontiguousarray(pts), src.astype(np.int32)

    def update(self, x: np.ndarray) -> None:
        n = x.shape[0]
        ext, src = self._with_ghosts(x)
        self._grid.update(ext)
        table = self._grid.nbr[:n]
        self.nbr = np.ascontiguousarray(np.take(src, table, mode="clip").astype(np.int32))
        self.nbr_count = np.ascontiguousarray(self._grid.nbr_count[:n])

    def sort(self, x: np.ndarray) -> None:
        self._sorter.sort(x)

    @property
    def order(self) -> np.ndarray:
        return self._sorter.order

    def neighbors_of(self, i: int) -> np.ndarray:
        return self.nbr[i, : self.nbr_count[i]]

    def as_sets(self) -> list[set[int]]:
        return [set(self.neighbors_of(i).tolist()) for i in range(self.nbr_count.shape[0])]
