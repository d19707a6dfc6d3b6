"""Boundary particles with boundary volumes, Akinci et al. 2012 [AIA12].

N. Akinci, M. Ihmsen, G. Akinci, B. Solenthaler, M. Teschner. Versatile Rigid-Fluid
Coupling for Incompressible SPH. ACM Transactions on Graphics 31(4), 62:1-62:8, 2012.

Because the sampling of the walls and obstacles (sampling.py) is not uniform (edges,
corners, curved faces, overlapping solids), each boundary particle b carries a volume
that normalises its neighbourhood:

    V_b = 1 / sum_k W(x_b - x_k)                                     [AIA12 eq. (4)]
    psi_b(rho0) = rho0 V_b                                           [AIA12 eq. (5)]

and the fluid sees the boundary in its density

    rho_i = sum_j m_j W_ij + sum_b psi_b W_ib                        [AIA12]

This module owns :class:`BoundaryParticles` (the particles sorted into a static uniform
grid of cell h, built once, with the reach mask :attr:`BoundaryParticles.near`), their
volumes and their own share of their density, and :func:`make_boundary`, which samples,
adds periodic images, computes the volumes and builds the static candidate lists of
search.py. The fluid's view of the boundary is search.py's pass; the per-step pairs are
pairs.py's :class:`~sphfluid.boundary.pairs.BoundaryPairs`.

Pressure at the boundary. [AIA12] eq. (10) lets a boundary neighbour push with the fluid
particle's own pressure alone, psi_b p_i / rho_i^2 grad W_ib. That force is the gradient
of the density constraint (the *variational* form: an implicit solver projecting with it
never adds kinetic energy), but it is only half of what a uniform pressure exerts through
fluid neighbours, (p_i + p_j): with boundary volumes that complete the fluid lattice, a
fluid layer at rest next to a wall is pushed into it, and no hydrostatic state exists
there. (SPlisHSPlasH's single-layer volumes are inflated by ~50 %, which hides half of
the deficit.) Mirroring the pressure, p_b = p_i (the factor 2), fixes the statics but is
not variational: measured here, a closed box of fluid at rest then gains kinetic energy
exponentially under DFSPH, and explicit lagged variants of the mirror do too.

So the boundary particles next to the fluid carry their own pressure p_b, from their own
density rho_b = sum_f m_f W_bf + sum_b' psi_b' W_bb' (the same summation as for the fluid),
and the pressure force is the symmetric one, -m_i psi_b (p_i / rho_i^2 + p_b / rho_b^2)
grad W_ib: the implicit solvers solve for p_b together with the fluid pressures (one
more density constraint per boundary particle, satisfied by moving the fluid), the
explicit one takes p_b from its equation of state, like the fluid. This is the
variational form of a boundary with pressure (Band et al. 2018, Pressure Boundaries for
Implicit Incompressible SPH, ACM TOG 37(2) 14, discuss the alternatives): a lattice at
rest is in equilibrium with the hydrostatic pressure on both sides of the wall.

Push along the normal (DFSPH's divergence solve). A push-only constraint of a single boundary
particle pushes radially away from it, so fluid sliding along a wall is pushed back by the
boundary particles it approaches and never pulled by those it leaves: wall friction at the
particle scale, strongest in the velocity-level (divergence) solve, which sees the sliding
directly (measured in the 2D dam break: the fluid at the wall fell at -0.2 m/s beside a column
at -0.6 m/s; a layer sliding along a floor lost 6.3 % of its speed in 0.15 s, 0.6 % now).
DFSPH's divergence solve therefore uses the constraint's gradient projected onto the boundary
particle's ``push_normal`` (solvers/dfsph.py ``_bnd_setup_range``), in the measurement and in the push
alike, so that the projection stays symmetric. ``push_normal`` is the face normal for particles
outside exactly one face of the domain box, and 0 (radial) at its edges and corners and on
obstacles (projected there, fluid hitting an obstacle's edge head-on reached inside it: the
last-resort clamp acted 11 to 15 times in the 3D obstacle test, against 0). The density
solves and PCISPH and WCSPH use the radial gradient ``fb_g``.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .. import parallel
from ..kernels.spline import SplineKernel, kernel_w
from .sampling import KEEP, periodic_images, sample_geometry
from .search import fine_candidates


# The static arrays the Numba passes read (search.boundary_sums_range), as ONE argument: named, so a pass
# unpacks them by name and no caller has to match a positional order. A namedtuple, not a tuple: Numba
# types it field by field, so neither compile time nor speed changes (docs/developer/performance.md).
BoundaryArrays = namedtuple("BoundaryArrays", ["x", "volume", "normal", "depth", "origin", "inv_cell", "dims",
                                               "strides", "cell_start", "near", "fine_inv", "fine_dims",
                                               "fine_start", "fine_idx", "fine_coarse"])


@dataclass
class BoundaryParticles:
    """Static boundary particles, sorted by the cells of their own grid.

    ==========  ==============  ======  =====================================================
    field       shape           unit    meaning
    ==========  ==============  ======  =====================================================
    x           (nb, dim)       m       positions, in cell order
    volume      (nb,)           m^dim   V_b of [AIA12] eq. (4); psi_b = rho0 V_b
    origin      (3,)            m       lower corner of the grid (ghost layer included)
    dims        (3,) int64      1       cells per axis (1 for the unused z axis in 2D)
    strides     (3,) int64      1       x-fastest cell numbering
    cell_start  (n_cells + 1,)  1       particles of cell c are x[cell_start[c]:cell_start[c+1]]
    ==========  ==============  ======  =====================================================
    """

    x: np.ndarray
    volume: np.ndarray
    origin: np.ndarray
    inv_cell: float
    dims: np.ndarray
    strides: np.ndarray
    cell_start: np.ndarray
    h: float
    kind: int
    spacing: float
    tags: np.ndarray | None = None
    normal: np.ndarray | None = None  # (nb, 3) surface normal into the fluid (for Morris no-slip walls)
    depth: np.ndarray | None = None  # (nb,) m, distance under the solid's surface
    self_density: np.ndarray | None = None  # sum_b' V_b' W_bb' (the boundary's own share of its rho / rho0)
    # (nb, 3): the direction of the boundary particle's push in DFSPH's divergence solve
    # (solvers/dfsph.py ``_bnd_setup_range``): the face normal of the domain wall it lies under, or 0 (radial)
    # at the box's edges and corners (outside two or more faces) and for obstacles
    push_normal: np.ndarray | None = None
    # static candidate lists on a grid twice as fine as the one above (:func:`fine_candidates`): the
    # boundary particles within h of each fine cell, fine_start (n_fine + 1,) into fine_idx; a cell
    # with fine_coarse = 1 has no list (deep inside a solid, where no fluid particle should be) and is
    # searched on the grid above. Unset: one fallback cell, which every position clamps to.
    fine_inv: float = 0.0
    fine_dims: np.ndarray = field(default_factory=lambda: np.ones(3, dtype=np.int64))
    fine_start: np.ndarray = field(default_factory=lambda: np.zeros(2, dtype=np.int32))
    fine_idx: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int32))
    fine_coarse: np.ndarray = field(default_factory=lambda: np.ones(1, dtype=np.uint8))

    @property
    def n(self) -> int:
        return self.x.shape[0]

    def psi(self, rest_density: float) -> np.ndarray:
        return rest_density * self.volume

    @property
    def max_candidates(self) -> int:
        """The most candidates a fluid particle can have (the scratch size of search.boundary_sums_range):
        3^dim times the fullest cell of the grid, or the longest candidate list if longer."""
        if getattr(self, "_max_candidates", None) is None:
            full = int(np.diff(self.cell_start).max()) if self.cell_start.shape[0] > 1 else 0
            dim = self.x.shape[1]
            longest = int(np.diff(self.fine_start).max())
            self._max_candidates = max(1, 3 ** dim * full, longest)
        return self._max_candidates

    @property
    def near(self) -> np.ndarray:
        """(n_cells,) uint8: 1 where the 3^dim cells around a cell hold a boundary particle. A fluid
        particle whose cell is 0 here has no boundary neighbour, and where search.boundary_sums_range
        searches this grid (no candidate list, search.fine_candidates) it skips the 3^(dim-1) empty
        rows after one load."""
        if getattr(self, "_near", None) is None:
            occupied = (np.diff(self.cell_start) > 0).reshape(tuple(int(d) for d in self.dims[::-1]))
            near = occupied.copy()
            for axis in range(self.x.shape[1]):  # grow by one cell along each used axis (z, y, x in array order)
                a = 2 - axis
                grown = near.copy()
                # np.roll wraps around the grid's outer cells: a superset, never a missed neighbour
                grown |= np.roll(near, 1, axis=a)
                grown |= np.roll(near, -1, axis=a)
                near = grown
            self._near = np.ascontiguousarray(near.reshape(-1), dtype=np.uint8)
        return self._near

    @property
    def arrays(self) -> BoundaryArrays:
        """The static arrays as one :data:`BoundaryArrays` argument for the Numba passes; made on each access
        (a few microseconds), so it always holds the current fields (search.fine_candidates sets some late)."""
        return BoundaryArrays(self.x, self.volume, self.normal, self.depth, self.origin, self.inv_cell, self.dims,
                              self.strides, self.cell_start, self.near, self.fine_inv, self.fine_dims,
                              self.fine_start, self.fine_idx, self.fine_coarse)


# --- static grid and volumes ----------------------------------------------------------------

@nb.njit(cache=True)
def _bin(x, origin, inv_cell, dims, strides, cell_start, order):
    n, dim = x.shape
    ncell = cell_start.shape[0] - 1
    cid = np.empty(n, dtype=np.int64)
    for i in range(n):
        c = 0
        for d in range(dim):
            k = int((x[i, d] - origin[d]) * inv_cell)
            k = min(max(k, 1), dims[d] - 2)
            c += k * strides[d]
        cid[i] = c
    cell_start[:] = 0
    for i in range(n):
        cell_start[cid[i] + 1] += 1
    for c in range(ncell):
        cell_start[c + 1] += cell_start[c]
    fill = cell_start[:-1].copy()
    for i in range(n):
        order[fill[cid[i]]] = i
        fill[cid[i]] += 1


def build_boundary(points: np.ndarray, dim: int, h: float, kind: int, spacing: float, volume=None,
                   tags=None, normal=None, depth=None) -> BoundaryParticles:
    """Sort the points into a static grid (cell = h); compute their volumes V_b unless given."""
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, dim)
    if points.shape[0]:
        lo = points.min(axis=0) - 3.0 * h
        hi = points.max(axis=0) + 3.0 * h
    else:
        lo = np.zeros(dim)
        hi = np.full(dim, 4.0 * h)
    dims = np.ones(3, dtype=np.int64)
    dims[:dim] = np.ceil((hi - lo) / h).astype(np.int64) + 1
    strides = np.array([1, dims[0], dims[0] * dims[1]], dtype=np.int64)
    n_cells = int(np.prod(dims))
    if n_cells > 200_000_000:
        raise ValueError(f"the boundary grid would need {n_cells} cells; use a larger particle spacing")
    origin = np.zeros(3)
    origin[:dim] = lo
    cell_start = np.zeros(n_cells + 1, dtype=np.int64)
    order = np.empty(points.shape[0], dtype=np.int64)
    _bin(points, origin, 1.0 / h, dims, strides, cell_start, order)
    xs = np.ascontiguousarray(points[order])
    b = BoundaryParticles(xs, np.zeros(xs.shape[0]), origin, 1.0 / h, dims, strides, cell_start, h, kind, spacing)
    if tags is not None:
        b.tags = np.asarray(tags)[order]
    b.normal = np.zeros((xs.shape[0], 3))
    b.depth = np.zeros(xs.shape[0])
    if normal is not None:
        b.normal[:, :dim] = np.asarray(normal)[order]
        b.depth[:] = np.asarray(depth)[order]
    if volume is not None:
        b.volume = np.ascontiguousarray(np.asarray(volume, dtype=np.float64)[order])
    elif xs.shape[0]:
        kern = SplineKernel.make(kind, dim, h)
        parallel.run(_volumes_range, xs.shape[0], xs, origin, 1.0 / h, dims, strides, cell_start, h, kind,
                     kern.w_norm, b.volume)
    return b


@nb.njit(nogil=True, fastmath=True, cache=True)
def _volumes_range(xs, origin, inv_cell, dims, strides, cell_start, h, kind, kw, vol, start, stop):
    dim = xs.shape[1]
    for i in range(start, stop):
        s = 0.0
        x2 = xs[i, 2] if dim == 3 else 0.0
        cx = min(max(int((xs[i, 0] - origin[0]) * inv_cell), 1), dims[0] - 2)
        cy = min(max(int((xs[i, 1] - origin[1]) * inv_cell), 1), dims[1] - 2)
        cz = min(max(int((x2 - origin[2]) * inv_cell), 1), dims[2] - 2) if dim == 3 else 0
        z0 = -1 if dim == 3 else 0
        z1 = 2 if dim == 3 else 1
        for dz in range(z0, z1):
            for dy in range(-1, 2):
                c = cx + (cy + dy) * strides[1] + (cz + dz) * strides[2]
                for t in range(cell_start[c - 1], cell_start[c + 2]):
                    d0 = xs[i, 0] - xs[t, 0]
                    d1 = xs[i, 1] - xs[t, 1]
                    r2 = d0 * d0 + d1 * d1
                    if dim == 3:
                        d2 = x2 - xs[t, 2]
                        r2 += d2 * d2
                    s += kernel_w(math.sqrt(r2), h, kind, kw)
        vol[i] = 1.0 / s  # [AIA12] eq. (4) over solid + fluid-side sites; s >= W(0) > 0


def make_boundary(geometry, dx: float, h: float, kind: int, periodic=None) -> BoundaryParticles:
    """Sample, add periodic images, compute the volumes, keep the particles the fluid sees."""
    dim = geometry.dim
    periodic = np.zeros(dim, dtype=bool) if periodic is None else np.asarray(periodic, dtype=bool)
    layers = max(1, int(math.ceil(h / dx - 1e-9)))
    pts, tags, nrm, dep = sample_geometry(geometry, dx, layers, periodic)
    if periodic.any():
        pts, tags, nrm, dep = periodic_images(pts, tags, geometry.lower, geometry.upper, periodic,
                                              2.0 * h + 2.0 * dx, nrm, dep)
    full = build_boundary(pts, dim, h, kind, dx, tags=tags, normal=nrm, depth=dep)
    keep = full.tags == KEEP
    if periodic.any():  # the images are needed only within one support radius of the domain
        lo = np.where(periodic, geometry.lower - h - dx, -np.inf)
        hi = np.where(periodic, geometry.upper + h + dx, np.inf)
        keep &= np.all((full.x[:, :dim] >= lo) & (full.x[:, :dim] <= hi), axis=1)
    b = build_boundary(full.x[keep], dim, h, kind, dx, volume=full.volume[keep], normal=full.normal[keep, :dim],
                       depth=full.depth[keep])
    b.self_density = np.zeros(b.n)
    # the push direction: the face normal where a particle lies outside exactly one walled face of
    # the box; radial (0) at the box's edges and corners, where no single normal exists, and for the
    # obstacles (inside the box), whose edges the fluid hits head-on
    lo = np.where(periodic, -np.inf, np.asarray(geometry.lower, dtype=np.float64)[:dim])
    hi = np.where(periodic, np.inf, np.asarray(geometry.upper, dtype=np.float64)[:dim])
    outside = ((b.x[:, :dim] < lo) | (b.x[:, :dim] > hi)).sum(axis=1)
    b.push_normal = np.where((outside == 1)[:, None], b.normal, 0.0)
    if b.n:
        kern = SplineKernel.make(kind, dim, h)
        parallel.run(_self_density_range, b.n, b.x, b.volume, b.origin, b.inv_cell, b.dims, b.strides, b.cell_start,
                     h, kind, kern.w_norm, b.self_density)
        fine_candidates(b, geometry.signed_distance, dx)
    return b


@nb.njit(nogil=True, fastmath=True, cache=True)
def _self_density_range(xs, vol, origin, inv_cell, dims, strides, cell_start, h, kind, kw, out, start, stop):
    dim = xs.shape[1]
    for i in range(start, stop):
        x2 = xs[i, 2] if dim == 3 else 0.0
        cnt, sw = _grid_density(xs[i, 0], xs[i, 1], x2, dim, xs, vol, origin, inv_cell, dims, strides, cell_start,
                                h, kind, kw)
        out[i] = sw


@nb.njit(inline="always", fastmath=True, cache=True)
def _grid_density(x0, x1, x2, dim, bx, bvol, origin, inv_cell, dims, strides, cell_start, h, kind, kw):
    cnt = 0
    sw = 0.0
    cx = min(max(int((x0 - origin[0]) * inv_cell), 1), dims[0] - 2)
    cy = min(max(int((x1 - origin[1]) * inv_cell), 1), dims[1] - 2)
    cz = min(max(int((x2 - origin[2]) * inv_cell), 1), dims[2] - 2) if dim == 3 else 0
    z0 = -1 if dim == 3 else 0
    z1 = 2 if dim == 3 else 1
    h2 = h * h
    for dz in range(z0, z1):
        for dy in range(-1, 2):
            c = cx + (cy + dy) * strides[1] + (cz + dz) * strides[2]
            for t in range(cell_start[c - 1], cell_start[c + 2]):
                d0 = x0 - bx[t, 0]
                d1 = x1 - bx[t, 1]
                r2 = d0 * d0 + d1 * d1
                if dim == 3:
                    d2 = x2 - bx[t, 2]
                    r2 += d2 * d2
                if r2 < h2:
                    cnt += 1
                    sw += bvol[t] * kernel_w(math.sqrt(r2), h, kind, kw)
    return cnt, sw
