"""The guard's check of the initial placement: particles on top of each other or of a wall.

A run that blows up at its first step because particles start closer than half a
particle spacing to each other or to a wall is not cured by a smaller time step (the
repulsion between them only grows as dt shrinks), so :class:`sphfluid.Simulation` asks
:func:`initial_overlap` first when a step from the initial state is rejected, and names
the placement instead of the time step. The scene sampler clips blocks so that this does
not happen (scenes/sampling.py); it catches states set by hand or read from elsewhere.
"""

from __future__ import annotations

import numpy as np

#: closer than this fraction of particle_spacing counts as overlapping
OVERLAP_FRACTION = 0.5


def overlapping(x: np.ndarray, nbr: np.ndarray, count: np.ndarray, geometry, dx: float) -> tuple[int, int]:
    """(pairs closer than dx/2, particles closer than dx/2 to a wall or an obstacle).

    ``nbr``/``count`` are the neighbour table of :class:`sphfluid.neighbors.NeighborGrid`
    (every pair within the support radius, both ways).
    """
    limit = OVERLAP_FRACTION * dx * (1.0 - 1e-6)
    pairs = 0
    n = x.shape[0]
    step = max(1, (1 << 22) // max(nbr.shape[1], 1))  # bound the temporary to a few million pairs
    for s in range(0, n, step):
        rows = slice(s, min(n, s + step))
        idx = nbr[rows]
        valid = np.arange(idx.shape[1])[None, :] < count[rows, None]
        j = np.where(valid, idx, 0)
        d = np.linalg.norm(x[j] - x[rows, None, :], axis=-1)
        i = np.arange(rows.start, rows.stop)[:, None]
        pairs += int(np.count_nonzero(valid & (d < limit) & (j > i)))
    walls = int(np.count_nonzero(geometry.signed_distance(x) < limit))
    return pairs, walls


def initial_overlap(sim) -> str | None:
    """Advice for a rejected first step if the initial particles overlap, else None."""
    grid = sim.grid
    nbr, count = getattr(grid, "nbr", None), getattr(grid, "nbr_count", None)
    if nbr is None or count is None or nbr.shape[0] != sim.state.n:
        return None
    dx = sim.params.particle_spacing
    pairs, walls = overlapping(sim.state.x, nbr, count, sim.geometry, dx)
    if not pairs and not walls:
        return None
    what = []
    if pairs:
        what.append(f"{pairs} particle pairs start closer than particle_spacing/2 = {0.5 * dx:g} m")
    if walls:
        what.append(f"{walls} particles start within particle_spacing/2 of a wall or an obstacle")
    return (f"the initial placement overlaps ({'; '.join(what)}), which no time step can resolve; keep every "
            f"[[fluid]] block inside the domain and off the obstacles (the scene sampler clips blocks that "
            f"cross them) and do not place particles on top of each other")
