"""Neighbour search: a uniform-grid cell list built by counting sort, O(n) per step.

The grid covers the domain with cubic cells of edge = support radius h (plus 1e-6 h,
against round-off in the cell index), plus one layer
of empty ghost cells on every side, so the 3^dim cells around any particle's cell
are always valid indices (no bounds checks in the hot loop). Per step:

1. cell index of every particle (positions are clamped to the domain by the boundary);
2. counting sort: histogram of cell counts, exclusive prefix sum -> ``cell_start``,
   scatter -> ``cell_particles`` (particle indices grouped by cell);
3. neighbour lists: for each particle, the particles of the 3^dim surrounding cells
   closer than h, cached in a fixed-width table (``nbr``, ``nbr_count``) that the
   density and force passes both read, so nobody searches twice (as the thesis cached
   each particle's neighbours). The width grows if a particle ever has more. Each pair
   is tested once, from its lower slot in the sorted order, and written into both lists.

The sort order doubles as a spatial reordering of the particles (``order``) that the
simulation applies every few steps for cache locality.

:func:`brute_force_neighbors` is the thesis' O(n^2) all-pairs search, kept as the
reference that tests compare against and that the benchmark's scaling table uses.
A particle is never its own neighbour in these lists; passes add the self term.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from . import parallel
from .indexing import U


@nb.njit(nogil=True, cache=True)
def _sort(x, lo, inv_cell, dims_inner, strides, cell_id, cell_start, cell_particles, xs):
    """Cell index of every particle, then a counting sort; xs gets the positions in cell order.

    The scatter runs backwards and decrements each cell's end, so it needs no separate
    fill pointers and keeps the particles of a cell in index order (a stable sort).
    """
    n, dim = x.shape
    n_cells = cell_start.shape[0] - 1
    # explicit loops, not slice assignment: Numba's slice-assignment code drags in its
    # error-message (string) machinery, a second of compile time on a cold cache
    for c in range(n_cells + 1):
        cell_start[c] = 0
    # the grid's constants in locals and the axes written out: with them read from their
    # arrays inside the loop (which LLVM must assume the stores to cell_id may alias) the
    # sort was a third slower (measured: docs/developer/performance.md)
    lo0 = lo[0]
    lo1 = lo[1]
    lo2 = lo[2] if dim == 3 else 0.0
    m0 = dims_inner[0] - 1
    m1 = dims_inner[1] - 1
    m2 = dims_inner[2] - 1 if dim == 3 else 0
    s0 = strides[0]
    s1 = strides[1]
    s2 = strides[2] if dim == 3 else 0
    ghost = s0 + s1 + s2  # the ghost layer: interior cell k sits at k + 1 on every axis
    for i in range(n):
        # clamp: positions exactly on the upper wall, or (before the first boundary pass)
        # slightly outside, land in the last interior cell
        c = ghost + min(max(int((x[i, 0] - lo0) * inv_cell), 0), m0) * s0
        c += min(max(int((x[i, 1] - lo1) * inv_cell), 0), m1) * s1
        if dim == 3:
            c += min(max(int((x[i, 2] - lo2) * inv_cell), 0), m2) * s2
        cell_id[i] = c
        cell_start[c] += 1
    # inclusive prefix sum: cell_start[c] = end of cell c (cell_start[n_cells] = n)
    acc = 0
    for c in range(n_cells + 1):
        acc += cell_start[c]
        cell_start[c] = acc
    for i in range(n - 1, -1, -1):
        c = cell_id[i]
        slot = cell_start[c] - 1
        cell_start[c] = slot  # ends up as the start of cell c
        cell_particles[slot] = i
        xs[slot, 0] = x[i, 0]
        xs[slot, 1] = x[i, 1]
        if dim == 3:
            xs[slot, 2] = x[i, 2]


@nb.njit(inline="always", cache=True)
def cell_offsets(x0, x1, x2, lo, cell, inv_cell, dims_inner):
    """A 3D position's offsets inside the cell :func:`_sort` put it in, clamped to [0, cell] (a
    particle just outside the domain sits in the edge cell; the clamp only underestimates)."""
    f0 = min(max(x0 - lo[0] - min(max(int((x0 - lo[0]) * inv_cell), 0), dims_inner[0] - 1) * cell, 0.0), cell)
    f1 = min(max(x1 - lo[1] - min(max(int((x1 - lo[1]) * inv_cell), 0), dims_inner[1] - 1) * cell, 0.0), cell)
    f2 = min(max(x2 - lo[2] - min(max(int((x2 - lo[2]) * inv_cell), 0), dims_inner[2] - 1) * cell, 0.0), cell)
    return f0, f1, f2


@nb.njit(inline="always", cache=True)
def row_span(o, c, f0, f1, f2, cell, reach):
    """(first, end): the cells first .. end - 1 of 3D row o (centre cell c) that can hold a particle
    closer than sqrt(reach) to one at offsets (f0, f1, f2) in its cell; first == end: none. Row o
    is (dy, dz) = (o // 3 - 1, o % 3 - 1) (NeighborGrid checks the numbering)."""
    dy = o // 3 - 1
    dz = o % 3 - 1
    perp = 0.0
    if dy < 0:
        perp += f1 * f1
    elif dy > 0:
        perp += (cell - f1) * (cell - f1)
    if dz < 0:
        perp += f2 * f2
    elif dz > 0:
        perp += (cell - f2) * (cell - f2)
    if perp >= reach:
        return c, c
    first = c if perp + f0 * f0 >= reach else c - 1
    end = c + 1 if perp + (cell - f0) * (cell - f0) >= reach else c + 2
    return first, end


@nb.njit(inline="always", cache=True)
def _row_cells(o, ci, row_offsets, f0, f1, f2, cell, reach, dim):
    """(first, end): the cells of row o around cell ci that the search reads (3D: :func:`row_span`)."""
    c = ci + row_offsets[o]
    if dim == 3:
        return row_span(o, c, f0, f1, f2, cell, reach)
    return c - 1, c + 2


# no fastmath: the r^2 < h^2 test must round exactly as the brute-force reference does
@nb.njit(inline="always", cache=True)
def _scan_row(x0, x1, x2, xsf, h2, cell_particles, nbrf, row, cnt, last, t0, t1, slots, dim):
    """Test the candidate slots [t0, t1) against the particle at (x0, x1, x2) and append the ones closer
    than h to its row (``slots``: their slots beside them, or None); returns the new count.

    Branch-free compaction: every candidate is written to the next free slot and only a neighbour
    advances it (so a row is trusted only with a slot to spare: a full one may end in a rejected
    candidate, and the caller rebuilds wider). The r < h test is taken at random in a disordered
    flow, and a branch on it is often mispredicted (only on the first steps' lattice does the branch
    win; measured: docs/developer/performance.md)."""
    ud = U(dim)
    for t in range(U(t0), U(t1)):
        u = ud * t
        d0 = x0 - xsf[u]
        d1 = x1 - xsf[u + U(1)]
        r2 = d0 * d0 + d1 * d1
        if dim == 3:
            d2 = x2 - xsf[u + U(2)]
            r2 += d2 * d2
        k = min(cnt, last)
        nbrf[row + U(k)] = cell_particles[t]
        if slots is not None:
            slots[k] = t
        cnt += r2 < h2
    return cnt


@nb.njit(nogil=True, cache=True)
def _build_lists(xs, xsf, h2, cell_id, cell_start, cell_particles, row_offsets, nbr, nbrf, nbr_count, dim_tag, lo,
                 cell, dims_inner, start, stop):
    """Fill nbr/nbr_count for sorted slots [start, stop); return the largest count (>= width: overflow).

    ``xs`` holds the positions in cell order (xs[s] = x[cell_particles[s]]), and the three
    cells (cx-1, cx, cx+1) of one row are adjacent in the x-fastest cell numbering, so
    each row's candidates are one contiguous slot range.

    Each pair is tested once, from its lower slot: a particle scans only the candidates above
    its own slot (the rest of its cell's row and the 4 rows above it in 3D, 1 in 2D), appends
    the neighbours it finds to its own list and itself to theirs. Its lower neighbours are
    already in its list by then, as the slots are taken in order. A pair whose lower slot
    belongs to another thread's range is found from both sides (the first cell layers of a
    range scan their lower rows for slots below it first), so no thread writes another's rows.
    Every list comes out in increasing slot order, whatever the thread count (parallel.py's
    bitwise promise). Faster in 3D than searching every particle's 9 rows, the same in 2D
    (docs/developer/performance.md); the halved scan does not halve the time, since the writes
    into the neighbours' rows and counts are scattered.

    In 3D the rows, and the end cells of a row, that lie farther than h from the particle are
    skipped (its offsets in its cell from ``lo``, ``cell`` and ``dims_inner`` as in :func:`_sort`;
    row o is (dy, dz) = (o // 3 - 1, o % 3 - 1), NeighborGrid checks the numbering): about 24 %
    fewer candidates for particles spread evenly over their cells, and the same lists, since a
    skipped cell holds no neighbour. (In 2D, where it saves ~10 % of the candidates, it was 17 %
    slower, and is not used.)
    """
    dim = dim_tag.ndim  # a compile-time constant: see NeighborGrid.dim_tag
    last = nbr.shape[1] - 1
    reach = h2 * (1.0 + 1e-9)  # a cell at least this far (squared) holds no neighbour; the margin covers round-off
    inv_cell = 1.0 / cell
    width = U(nbr.shape[1])  # nbrf: a flat view of nbr, indexed with unsigned integers (sphfluid/indexing.py)
    slots = np.empty(nbr.shape[1], dtype=np.int64)  # the slots of a particle's upper neighbours
    # the rows below the particle's cell row and above it, each in increasing cell order
    if dim == 3:
        lower = (0, 3, 6, 1)
        upper = (7, 2, 5, 8)
        centre = 4
        sides = 4
    else:
        lower = (0, 0, 0, 0)
        upper = (2, 2, 2, 2)
        centre = 1
        sides = 1
    worst = 0
    for s in range(start, stop):
        nbr_count[cell_particles[s]] = 0
    # the pairs whose lower slot lies below this range
    for s in range(start, stop):
        i = cell_particles[s]
        ci = cell_id[i]
        if cell_start[ci + row_offsets[lower[0]] - 1] >= start:
            break  # the lowest candidate is in this range, and so for every later slot (the cells ascend)
        x0 = xs[s, 0]
        x1 = xs[s, 1]
        x2 = xs[s, 2] if dim == 3 else 0.0
        f0, f1, f2 = cell_offsets(x0, x1, x2, lo, cell, inv_cell, dims_inner) if dim == 3 else (0.0, 0.0, 0.0)
        cnt = 0
        for r in range(sides + 1):
            first, end = _row_cells(lower[r] if r < sides else centre, ci, row_offsets, f0, f1, f2, cell, reach, dim)
            cnt = _scan_row(x0, x1, x2, xsf, h2, cell_particles, nbrf, U(i) * width, cnt, last, cell_start[first],
                            min(cell_start[end], start), None, dim)
        nbr_count[i] = cnt
    for s in range(start, stop):
        i = cell_particles[s]
        ci = cell_id[i]
        x0 = xs[s, 0]
        x1 = xs[s, 1]
        x2 = xs[s, 2] if dim == 3 else 0.0
        f0, f1, f2 = cell_offsets(x0, x1, x2, lo, cell, inv_cell, dims_inner) if dim == 3 else (0.0, 0.0, 0.0)
        below = nbr_count[i]
        cnt = below
        for r in range(sides + 1):
            first, end = _row_cells(centre if r == 0 else upper[r - 1], ci, row_offsets, f0, f1, f2, cell, reach,
                                    dim)
            cnt = _scan_row(x0, x1, x2, xsf, h2, cell_particles, nbrf, U(i) * width, cnt, last,
                            s + 1 if r == 0 else cell_start[first], cell_start[end], slots, dim)
        nbr_count[i] = cnt  # final: its lower neighbours wrote themselves in before, the upper ones are found
        worst = max(worst, cnt)
        for a in range(below, min(cnt, last + 1)):
            t = slots[a]
            if t < stop:  # else the other range's particle, which finds the pair itself
                j = cell_particles[t]
                m = nbr_count[j]
                nbrf[U(j) * width + U(min(m, last))] = i
                nbr_count[j] = m + 1
    return worst


class NeighborGrid:
    """Uniform grid over an axis-aligned domain [lower, upper] with cell size h.

    After :meth:`update`, ``nbr[i, :nbr_count[i]]`` are the neighbours of particle i
    (indices into the current particle order), and ``order`` is the permutation that
    sorts particles by cell.
    """

    def __init__(self, lower, upper, h: float, width: int = 0):
        self.lower = np.asarray(lower, dtype=np.float64)
        self.upper = np.asarray(upper, dtype=np.float64)
        self.dim = self.lower.shape[0]
        self.h = float(h)
        # cells a hair wider than h: (x - lower) / cell is rounded separately for each particle,
        # and with cell == h a pair just under h apart could round into cells two apart
        self.cell = self.h * (1.0 + 1e-6)
        inner = np.maximum(1, np.ceil((self.upper - self.lower) / self.cell).astype(np.int64))
        self.dims_inner = inner
        full = inner + 2  # ghost layer on each side
        # x-fastest strides; the slowest axis last
        strides = np.ones(self.dim, dtype=np.int64)
        for d in range(1, self.dim):
            strides[d] = strides[d - 1] * full[d - 1]
        self.strides = strides
        self.n_cells = int(np.prod(full))
        if self.n_cells > 200_000_000:
            raise ValueError(f"the neighbour grid would need {self.n_cells} cells; use a larger particle spacing")
        # offsets of the rows (dy, dz) around a cell; each row spans the cells cx-1..cx+1
        rows = np.stack(np.meshgrid(*([np.array([-1, 0, 1])] * (self.dim - 1)), indexing="ij"), -1)
        rows = rows.reshape(-1, self.dim - 1)
        self.row_offsets = (rows * strides[1:]).sum(axis=1).astype(np.int64)
        if self.dim == 3:  # _build_lists takes row o to be (dy, dz) = (o // 3 - 1, o % 3 - 1)
            o = np.arange(rows.shape[0])
            assert np.array_equal(rows, np.stack([o // 3 - 1, o % 3 - 1], -1))
        self.cell_start = np.zeros(self.n_cells + 1, dtype=np.int64)
        # expected neighbours within h for spacing h/2: ~pi*4 (2D), ~4/3 pi*8 (3D); leave room for compression
        self.width = width or (48 if self.dim == 2 else 112)
        self.nbr = np.zeros((0, self.width), dtype=np.int32)
        self.nbr_count = np.zeros(0, dtype=np.int32)
        self.cell_id = np.zeros(0, dtype=np.int64)
        self.cell_particles = np.zeros(0, dtype=np.int64)
        self.generation = 0  # counts list rebuilds, so a solver can tell its fused results are current
        # an array whose number of axes is the dimension: _build_lists reads dim = dim_tag.ndim,
        # which Numba knows when it compiles, so its 2D and 3D versions are compiled apart without
        # the "if dim == 3" tests in the innermost loop (x.shape[1] is known only at run time).
        # Measured faster in 2D and 3D (docs/developer/performance.md). (The fused kernels of
        # physics/density.py take it but measured faster without it in 3D.)
        self.dim_tag = np.zeros((1,) * self.dim)
        self._xs = np.zeros((0, self.dim))

    def _ensure(self, n: int) -> None:
        if self.nbr.shape[0] != n or self.nbr.shape[1] != self.width:
            self.nbr = np.zeros((n, self.width), dtype=np.int32)
            self.nbr_count = np.zeros(n, dtype=np.int32)
        if self.cell_id.shape[0] != n:
            self.cell_id = np.zeros(n, dtype=np.int64)
            self.cell_particles = np.zeros(n, dtype=np.int64)
            self._xs = np.zeros((n, self.dim))

    def sort(self, x: np.ndarray) -> None:
        """Steps 1-2: cell indices and counting sort (no neighbour lists)."""
        self._ensure(x.shape[0])
        _sort(x, self.lower, 1.0 / self.cell, self.dims_inner, self.strides, self.cell_id, self.cell_start,
              self.cell_particles, self._xs)

    def update(self, x: np.ndarray) -> None:
        """Rebuild the cell list and the cached neighbour lists for positions x."""
        self.update_with(_build_lists, x)

    def update_with(self, kernel, x: np.ndarray, *extra) -> list:
        """Rebuild with a custom list-building range kernel that also computes something per particle.

        ``kernel(xs, xs_flat, h2, cell_id, cell_start, cell_particles, row_offsets, nbr, nbr_flat,
        nbr_count, dim_tag, lo, cell, dims_inner, *extra, start, stop)`` (``xs_flat``, ``nbr_flat``:
        flat views of xs and nbr; ``dim_tag``: see ``__init__``; the last three for
        :func:`cell_offsets`) must fill the lists with the neighbours ``_build_lists`` finds (in
        an order of its own: the fused kernels of physics/density.py scan all 3^dim cells of
        each particle, row by row), the same whatever the thread count, and return
        the largest neighbour count first (alone or as the first item of a tuple); a solver uses
        this to fuse its first neighbour pass (e.g. density) into the search. Returns the
        per-thread results of the final (non-overflowing) pass.
        """
        self.sort(x)
        while True:
            # the flat views beside xs and nbr: a reshape inside each kernel costs ~0.05 s of compile
            # time per kernel on a cold cache (sphfluid/indexing.py)
            parts = parallel.run(kernel, x.shape[0], self._xs, self._xs.reshape(-1), self.h * self.h, self.cell_id,
                                 self.cell_start, self.cell_particles, self.row_offsets, self.nbr,
                                 self.nbr.reshape(-1), self.nbr_count, self.dim_tag, self.lower, self.cell,
                                 self.dims_inner, *extra)
            worst = max(q[0] if isinstance(q, tuple) else q for q in parts)
            # a full row counts as overflow: the branch-free search writes every candidate to the
            # next free slot, so the last slot of a full row may hold a rejected candidate
            if worst < self.width:
                break
            self.width = int(worst * 1.25) + 4
            self._ensure(x.shape[0])
        self.generation += 1
        return parts

    @property
    def order(self) -> np.ndarray:
        """Particle indices sorted by cell: applying it makes neighbours close in memory."""
        return self.cell_particles

    def neighbors_of(self, i: int) -> np.ndarray:
        return self.nbr[i, : self.nbr_count[i]]

    def as_sets(self) -> list[set[int]]:
        return [set(self.neighbors_of(i).tolist()) for i in range(self.nbr_count.shape[0])]


@nb.njit(cache=True)
def _brute_force(x, h2, counts, nbr, fill):
    """All pairs: count neighbours (fill False), or write them into nbr (fill True)."""
    n, dim = x.shape
    for i in range(n):
        cnt = 0
        for j in range(n):
            if i == j:
                continue
            r2 = 0.0
            for d in range(dim):
                dx = x[i, d] - x[j, d]
                r2 += dx * dx
            if r2 < h2:
                if fill:
                    nbr[i, cnt] = j
                cnt += 1
        counts[i] = cnt


class BruteForceNeighbors:
    """The thesis' all-pairs O(n^2) search with the same interface as NeighborGrid."""

    def __init__(self, h: float):
        self.h = float(h)
        self.nbr = np.zeros((0, 1), dtype=np.int32)
        self.nbr_count = np.zeros(0, dtype=np.int32)

    def update(self, x: np.ndarray) -> None:
        x = np.ascontiguousarray(x, dtype=np.float64)
        counts = np.zeros(x.shape[0], dtype=np.int32)
        nbr = np.zeros((x.shape[0], 1), dtype=np.int32)
        _brute_force(x, self.h * self.h, counts, nbr, False)
        nbr = np.zeros((x.shape[0], max(1, int(counts.max(initial=0)))), dtype=np.int32)
        _brute_force(x, self.h * self.h, counts, nbr, True)
        self.nbr, self.nbr_count = nbr, counts

    def neighbors_of(self, i: int) -> np.ndarray:
        return self.nbr[i, : self.nbr_count[i]]

    def as_sets(self) -> list[set[int]]:
        return [set(self.neighbors_of(i).tolist()) for i in range(self.nbr_count.shape[0])]


def brute_force_neighbors(x: np.ndarray, h: float) -> list[set[int]]:
    """All-pairs reference: for each particle the set of others with |r| < h."""
    b = BruteForceNeighbors(h)
    b.update(x)
    return b.as_sets()
