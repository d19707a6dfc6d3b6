"""Boundary particles with boundary volumes, Akinci et al. 2012 [AIA12].

N. Akinci, M. Ihmsen, G. Akinci, B. Solenthaler, M. Teschner. Versatile Rigid-Fluid
Coupling for Incompressible SPH. ACM Transactions on Graphics 31(4), 62:1-62:8, 2012.

The walls and obstacles are sampled with static particles. Because the sampling is not
uniform (edges, corners, curved faces, overlapping solids), each boundary particle b
carries a volume that normalises its neighbourhood:

    V_b = 1 / sum_k W(x_b - x_k)                                     [AIA12 eq. (4)]
    psi_b(rho0) = rho0 V_b                                           [AIA12 eq. (5)]

and the fluid sees the boundary in its density

    rho_i = sum_j m_j W_ij + sum_b psi_b W_ib                        [AIA12]

This module owns: the surface sampling of every solid of boundary/geometry.py (domain
walls as lattice layers outside the box; convex polytopes face by face, layer by layer,
each face clipped by the others; spheres/circles as concentric shells; the first layer
half a spacing below the surface, so that walls continue the fluid lattice), the
volumes, a static uniform grid over the boundary particles built once, the fluid's view
of the boundary (:func:`boundary_sums_range`, a pass before the solvers' density pass),
and the per-step fluid-boundary pair lists (:func:`boundary_pairs`).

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

Periodic axes have no walls; boundary particles within 2h of a periodic face are
repeated on the far side, so that the fluid finds them without minimum-image tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .. import parallel
from ..indexing import U
from ..physics.kernels_cubic import TINY, SplineKernel, adhesion_w, kernel_f_inv, kernel_w

# Morris et al. 1997's regulariser of 1 / r^2 in the viscous term: eta^2 = 0.01 h^2
VISC_EPS = 0.01
# Morris et al. 1997's cap on the no-slip extrapolation factor beta
MORRIS_BETA_MAX = 1.5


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
        """The most candidates a fluid particle can have (the scratch size of :func:`boundary_sums_range`):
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
        particle whose cell is 0 here has no boundary neighbour, and where :func:`boundary_sums_range`
        searches this grid (no candidate list, :func:`fine_candidates`) it skips the 3^(dim-1) empty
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

    def args(self):
        """The arrays the Numba passes take, in :func:`boundary_sums_range`' order."""
        return (self.x, self.volume, self.normal, self.depth, self.origin, self.inv_cell, self.dims, self.strides,
                self.cell_start, self.near, self.fine_inv, self.fine_dims, self.fine_start, self.fine_idx,
                self.fine_coarse)


# --- sampling ------------------------------------------------------------------------------
#
# Every sampler returns (points, tags): tag KEEP for the boundary particles the fluid sees,
# SOLID_ONLY for one extra layer deeper inside the solid and VIRTUAL for lattice sites on the
# fluid side of the surface. The last two exist only while the volumes are computed:
# V_b = 1 / sum_k W_bk over all three kinds. [AIA12] eq. (4) sums over boundary particles
# alone, which is right for the single-layer sampling of the paper (the one layer must stand
# in for the whole solid below it), but for several layers at the fluid spacing it counts the
# empty fluid side as missing solid and inflates the surface layer's volume: a fluid lattice
# at rest would then see 3 % (walls) to 4.5 % (corners) too much density, and an incompressible
# solver turns that into a jolt. Completing each neighbourhood with the fluid-side continuation
# makes a lattice at rest see exactly rho0 next to walls and corners, while sparse or overlapping
# samplings (edges, curved faces, solids that intersect) are still normalised as in [AIA12].

KEEP, SOLID_ONLY, VIRTUAL = 0, 1, 2


def _axis_grid(lo: float, hi: float, dx: float):
    count = max(1, int(round((hi - lo) / dx)))
    return count, (hi - lo) / count


def sample_walls(lower, upper, dx: float, layers: int, periodic) -> tuple[np.ndarray, np.ndarray]:
    """Lattice layers outside every non-periodic face of the box [lower, upper] (plus helpers)."""
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    dim = lower.shape[0]
    counts, steps = zip(*(_axis_grid(lower[d], upper[d], dx) for d in range(dim)))
    counts = np.array(counts)
    steps = np.array(steps)
    walled = ~np.asarray(periodic, dtype=bool)
    ext = layers + 1
    keys = []
    for d in range(dim):
        if not walled[d]:
            continue
        for side in (0, 1):
            ranges = []
            for e in range(dim):
                if e == d:
                    r = np.arange(-ext, layers) if side == 0 else np.arange(counts[d] - layers, counts[d] + ext)
                else:
                    r = np.arange(-ext, counts[e] + ext) if walled[e] else np.arange(counts[e])
                ranges.append(r)
            keys.append(np.stack(np.meshgrid(*ranges, indexing="ij"), axis=-1).reshape(-1, dim))
    if not keys:
        return np.zeros((0, dim)), np.zeros(0, dtype=np.int8), np.zeros((0, dim)), np.zeros(0)
    idx = np.unique(np.concatenate(keys), axis=0)
    # depth outside the box in layers (0: inside), and distance to the nearest wall inside
    below = np.where(walled, np.maximum(-idx, 0), 0)
    above = np.where(walled, np.maximum(idx - (counts - 1), 0), 0)
    depth = np.maximum(below, above).max(axis=1)
    inner = np.where(walled, np.minimum(idx, counts - 1 - idx), np.iinfo(np.int64).max).min(axis=1)
    tags = np.full(idx.shape[0], -1, dtype=np.int8)
    tags[(depth >= 1) & (depth <= layers)] = KEEP
    tags[depth == layers + 1] = SOLID_ONLY
    tags[(depth == 0) & (inner < layers)] = VIRTUAL
    ok = tags >= 0
    pts = lower + (idx[ok] + 0.5) * steps
    # the face the particle lies under: the axis it is deepest outside of; normal into the fluid
    below, above = below[ok], above[ok]
    axis = np.argmax(np.maximum(below, above), axis=1)
    rows = np.arange(axis.shape[0])
    normals = np.zeros((axis.shape[0], dim))
    normals[rows, axis] = np.where(below[rows, axis] > 0, 1.0, -1.0)
    depths = (np.maximum(below, above)[rows, axis] - 0.5) * steps[axis]
    return pts, tags[ok], normals, depths


def _tangent_basis(n: np.ndarray) -> list[np.ndarray]:
    dim = n.shape[0]
    if dim == 2:
        return [np.array([-n[1], n[0]])]
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1)
    t2 = np.cross(n, t1)
    return [t1, t2]


def sample_polytope(planes: np.ndarray, lower, upper, dx: float, layers: int) -> tuple[np.ndarray, np.ndarray]:
    """Layers of particles under each face of the convex solid {x: planes[:, :dim] x < planes[:, dim]}.

    Layer k of face f lies (k + 1/2) dx below f and keeps the points at least that deep
    under every other face, so the layers of neighbouring faces meet at the edges; the
    virtual layers lie above f, over the face itself. Faces are sampled over the domain
    (plus a margin); unbounded solids (3D planes) are cut there.
    """
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    dim = lower.shape[0]
    pad = (layers + 2) * dx
    lo, hi = lower - pad, upper + pad
    centre = 0.5 * (lo + hi)
    half = 0.5 * float(np.linalg.norm(hi - lo))
    m = int(math.ceil(half / dx))
    ticks = (np.arange(-m, m + 1)) * dx
    pts_all, tags_all, nrm_all, dep_all = [], [], [], []
    normals, offsets = planes[:, :dim], planes[:, dim]
    for f in range(planes.shape[0]):
        n = normals[f]
        tang = _tangent_basis(n)
        for k in range(-layers, layers + 1):
            depth = (k + 0.5) * dx  # > 0: inside the solid
            base = centre - (n @ centre - (offsets[f] - depth)) * n  # projection onto the layer plane
            if dim == 2:
                pts = base[None, :] + ticks[:, None] * tang[0][None, :]
            else:
                u, w = np.meshgrid(ticks, ticks, indexing="ij")
                pts = base[None, :] + u.reshape(-1, 1) * tang[0][None, :] + w.reshape(-1, 1) * tang[1][None, :]
            pts = pts[np.all((pts >= lo) & (pts <= hi), axis=1)]
            others = np.delete(pts @ normals.T - offsets[None, :], f, axis=1)  # < 0: inside that face
            if others.shape[1]:
                limit = -depth if depth > 0 else 0.0
                pts = pts[np.all(others <= limit + 1e-9 * dx, axis=1)]
            tag = VIRTUAL if depth < 0 else (SOLID_ONLY if k == layers else KEEP)
            pts_all.append(pts)
            tags_all.append(np.full(pts.shape[0], tag, dtype=np.int8))
            nrm_all.append(np.broadcast_to(n, pts.shape))
            dep_all.append(np.full(pts.shape[0], depth))
    if dim == 2:
        for pts, nrm, dep in _apex_points(normals, offsets, dx):
            pts_all.append(pts)
            tags_all.append(np.full(pts.shape[0], KEEP, dtype=np.int8))
            nrm_all.append(nrm)
            dep_all.append(dep)
    if not pts_all:
        return np.zeros((0, dim)), np.zeros(0, dtype=np.int8), np.zeros((0, dim)), np.zeros(0)
    return _unique_points(np.concatenate(pts_all), np.concatenate(tags_all), dx, np.concatenate(nrm_all),
                          np.concatenate(dep_all))


def _apex_points(normals: np.ndarray, offsets: np.ndarray, dx: float):
    """Boundary particles in the tips of a convex polygon's acute corners (2D).

    Layer k of a face keeps the points at least (k + 1/2) dx under every face, so a corner of
    interior angle theta < 90 degrees has none within 0.5 dx / sin(theta / 2) of its vertex
    (1.3 dx for 45 degrees), and fluid film creeping into the tip met no boundary particle there:
    at the 45-degree wedge of the library's obstacles scene, 36 of the 60 last-resort clamps of
    a 2 s DFSPH run (docs/solvers.md, "The boundary"). This puts particles on the corner's
    bisector, (k + 1/2) dx from the vertex, up to where layer 0 begins; their volumes come out
    of the usual normalisation. Yields (points, normals into the fluid, depths) per corner.
    """
    nf = normals.shape[0]
    for f in range(nf):
        for g in range(f + 1, nf):
            a = np.array([normals[f], normals[g]])
            if abs(np.linalg.det(a)) < 1e-12:
                continue  # parallel faces meet nowhere
            v = np.linalg.solve(a, np.array([offsets[f], offsets[g]]))
            if np.any(normals @ v - offsets > 1e-9 * dx * max(1.0, float(np.abs(offsets).max()))):
                continue  # the lines cross outside the polygon: not a vertex
            cos_n = float(normals[f] @ normals[g])  # the normals' angle is pi - theta
            theta = math.pi - math.acos(max(-1.0, min(1.0, cos_n)))
            if theta >= 0.5 * math.pi - 1e-9:
                continue  # right or obtuse: layer 0 reaches the corner
            out = normals[f] + normals[g]
            out /= np.linalg.norm(out)  # the bisector, out of the solid into the fluid
            s = (np.arange(int(math.ceil(0.5 / math.sin(0.5 * theta))) + 1) + 0.5) * dx
            s = s[s * math.sin(0.5 * theta) < 0.5 * dx * (1.0 - 1e-9)]  # shallower than layer 0
            if s.shape[0]:
                yield v[None, :] - s[:, None] * out[None, :], np.broadcast_to(out, (s.shape[0], 2)), \
                    s * math.sin(0.5 * theta)


def _shell(c: np.ndarray, rk: float, dx: float, phase: float) -> np.ndarray:
    dim = c.shape[0]
    if rk < 0.5 * dx:
        return c[None, :]
    if dim == 2:
        m = max(3, int(round(2.0 * math.pi * rk / dx)))
        t = 2.0 * math.pi * (np.arange(m) + phase) / m
        return c + rk * np.column_stack([np.cos(t), np.sin(t)])
    m = max(4, int(round(4.0 * math.pi * rk * rk / (dx * dx))))
    # Fibonacci sphere: near-uniform points, area dx^2 each
    i = np.arange(m) + 0.5
    z = 1.0 - 2.0 * i / m
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i + 2.0 * math.pi * phase
    s = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    return c + rk * np.column_stack([s * np.cos(phi), z, s * np.sin(phi)])


def sample_sphere(center, radius: float, dx: float, layers: int) -> tuple[np.ndarray, np.ndarray]:
    """Concentric shells (k + 1/2) dx under the surface of a circle (2D) or sphere (3D), plus helpers."""
    c = np.asarray(center, dtype=np.float64)
    pts, tags = [], []
    for k in range(-layers, layers + 1):
        rk = radius - (k + 0.5) * dx
        shell = _shell(c, rk, dx, 0.5 * (k % 2))
        tag = VIRTUAL if k < 0 else (SOLID_ONLY if k == layers else KEEP)
        pts.append(shell)
        tags.append(np.full(shell.shape[0], tag, dtype=np.int8))
        if rk < 0.5 * dx:
            break
    pts = np.concatenate(pts)
    e = pts - c
    r = np.linalg.norm(e, axis=1)
    normals = np.where(r[:, None] > 0, e / np.where(r > 0, r, 1.0)[:, None], 0.0)
    if normals.shape[0] and c.shape[0] >= 2:
        normals[r == 0, 1] = 1.0
    return _unique_points(pts, np.concatenate(tags), dx, normals, radius - r)


def _unique_points(pts, tags, dx, normals, depths):
    """Drop points that coincide (within dx/4) with an earlier one, e.g. at edges and corners."""
    if pts.shape[0] == 0:
        return pts, tags, normals, depths
    key = np.round(pts / (0.25 * dx)).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    first.sort()
    return np.ascontiguousarray(pts[first]), tags[first], np.ascontiguousarray(normals[first]), depths[first]


def sample_geometry(geometry, dx: float, layers: int, periodic=None):
    """Positions, tags (KEEP, SOLID_ONLY, VIRTUAL), surface normals (into the fluid) and depths
    under the surface, for the walls and all obstacles."""
    dim = geometry.dim
    periodic = np.zeros(dim, dtype=bool) if periodic is None else np.asarray(periodic, dtype=bool)
    parts = [sample_walls(geometry.lower, geometry.upper, dx, layers, periodic)]
    for q in range(geometry.n_polytopes):
        rows = geometry.planes[geometry.poly_start[q]: geometry.poly_start[q + 1]]
        parts.append(sample_polytope(rows, geometry.lower, geometry.upper, dx, layers))
    for s in geometry.spheres:
        parts.append(sample_sphere(s[:dim], float(s[dim]), dx, layers))
    pts = np.concatenate([q[0] for q in parts])
    tags = np.concatenate([q[1] for q in parts])
    nrm = np.concatenate([q[2] for q in parts])
    dep = np.concatenate([q[3] for q in parts])
    # virtual (fluid-side) sites must lie in the fluid: not inside any solid, not outside the walls
    virt = tags == VIRTUAL
    if virt.any():
        walled = ~periodic
        out = np.any(((pts < geometry.lower + 0.25 * dx) | (pts > geometry.upper - 0.25 * dx)) & walled, axis=1)
        bad = virt & (geometry.inside_obstacle(pts, tol=0.25 * dx) | out)
        pts, tags, nrm, dep = pts[~bad], tags[~bad], nrm[~bad], dep[~bad]
    # nothing further than (layers + 1) spacings outside the domain can matter
    reach = (layers + 2) * dx
    lo = np.where(periodic, -np.inf, geometry.lower - reach)
    hi = np.where(periodic, np.inf, geometry.upper + reach)
    keep = np.all((pts >= lo) & (pts <= hi), axis=1)
    return np.ascontiguousarray(pts[keep]), tags[keep], np.ascontiguousarray(nrm[keep]), dep[keep]


def periodic_images(pts, tags, lower, upper, periodic, reach: float, *extra):
    """Add copies shifted by one period of the points within `reach` of a periodic face
    (``extra`` per-point arrays are copied along)."""
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    for d in range(pts.shape[1]):
        if not periodic[d] or pts.shape[0] == 0:
            continue
        L = upper[d] - lower[d]
        lo_mask = pts[:, d] < lower[d] + reach
        hi_mask = pts[:, d] > upper[d] - reach
        lo_side = pts[lo_mask].copy()
        lo_side[:, d] += L
        hi_side = pts[hi_mask].copy()
        hi_side[:, d] -= L
        pts = np.concatenate([pts, lo_side, hi_side])
        tags = np.concatenate([tags, tags[lo_mask], tags[hi_mask]])
        extra = tuple(np.concatenate([e, e[lo_mask], e[hi_mask]]) for e in extra)
    return (pts, tags) + tuple(extra)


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


FINE_CELLS_MAX = 1 << 24  # above this many fine cells (a 64 MiB start array) the grid above is searched


def fine_candidates(b: BoundaryParticles, signed_distance, dx: float) -> None:
    """Static candidate lists for :func:`boundary_sums_range`: for each cell of a grid of edge h/2 aligned with
    the boundary's own (cell h), the boundary particles within h of any point of the cell.

    Searching the 3^dim cells of edge h around a fluid particle tests 16 candidates per boundary
    neighbour it finds next to a wall (the bench's 3D dam break at t = 0.8 s: 2.9 million candidates
    for 180 000 pairs): the wall is a slab two layers deep, and those cells cover a 3h x 3h patch of
    it where the kernel reaches a disc of radius < h. A list per h/2 cell holds only what can be in
    reach from that cell. A cell whose centre lies deeper inside a solid than its half diagonal plus
    dx/2 (``signed_distance``, geometry.Geometry) holds no fluid particle, and gets no list: a particle
    there (nothing keeps one out but the last-resort clamp) is searched on the coarse grid, so every
    position finds all its neighbours. Every list is a subset of that search's candidates, so the
    scratch sized by :attr:`BoundaryParticles.max_candidates` holds it."""
    dim = b.x.shape[1]
    dims = np.ones(3, dtype=np.int64)
    dims[:dim] = 2 * b.dims[:dim]
    n_cells = int(np.prod(dims))
    if n_cells > FINE_CELLS_MAX:
        return
    cell = 0.5 / b.inv_cell
    axes = [b.origin[d] + (np.arange(dims[d]) + 0.5) * cell for d in range(dim)]
    deep = -(0.5 * math.sqrt(dim) * cell + 0.5 * dx)
    coarse = np.empty(n_cells, dtype=np.uint8)
    plane = int(dims[0] * dims[1])
    step = max(1, (1 << 20) // plane)  # planes of cells (z, or the one plane in 2D) a million cells at a time
    for z0 in range(0, int(dims[2]), step):
        zs = axes[2][z0:z0 + step] if dim == 3 else None
        grids = np.meshgrid(*([zs] if dim == 3 else []), axes[1], axes[0], indexing="ij")[::-1]
        centres = np.stack(grids, axis=-1).reshape(-1, dim)  # x fastest
        coarse[z0 * plane:z0 * plane + centres.shape[0]] = signed_distance(centres) < deep
    strides = np.array([1, dims[0], dims[0] * dims[1]], dtype=np.int64)
    start = np.zeros(n_cells + 1, dtype=np.int64)
    _fine_lists(b.x, b.origin, 2.0 * b.inv_cell, dims, strides, coarse, b.h, start, np.zeros(0, dtype=np.int32), True)
    np.cumsum(start, out=start)
    if start[-1] >= np.iinfo(np.int32).max:
        return
    idx = np.empty(int(start[-1]), dtype=np.int32)
    _fine_lists(b.x, b.origin, 2.0 * b.inv_cell, dims, strides, coarse, b.h, start, idx, False)
    b.fine_inv = 2.0 * b.inv_cell
    b.fine_dims = dims
    b.fine_start = start.astype(np.int32)  # half the memory: 7.7 instead of 15 MB for the bench
    b.fine_idx = idx
    b.fine_coarse = coarse
    b._max_candidates = None


@nb.njit(cache=True)
def _fine_lists(bx, origin, inv, dims, strides, coarse, h, start, idx, count):
    """count: start[c + 1] = the number of boundary particles within h of cell c; else fill idx from
    the prefix sums in start (each list in boundary order), leaving start as it was."""
    nb_, dim = bx.shape
    cell = 1.0 / inv
    reach = h * h * (1.0 + 1e-6)  # generous: a fluid particle's own r^2 < h^2 test decides
    fill = start[:-1].copy() if not count else start[:1].copy()
    lo = np.zeros(3, dtype=np.int64)
    hi = np.zeros(3, dtype=np.int64)
    for b in range(nb_):
        for d in range(3):
            if d < dim:
                lo[d] = min(max(int((bx[b, d] - h - origin[d]) * inv), 0), dims[d] - 1)
                hi[d] = min(max(int((bx[b, d] + h - origin[d]) * inv), 0), dims[d] - 1)
            else:
                lo[d] = 0
                hi[d] = 0
        for kz in range(lo[2], hi[2] + 1):
            for ky in range(lo[1], hi[1] + 1):
                for kx in range(lo[0], hi[0] + 1):
                    c = kx + ky * strides[1] + kz * strides[2]
                    if coarse[c]:
                        continue
                    # squared distance from the particle to the cell's box
                    r2 = 0.0
                    for d in range(dim):
                        k = kx if d == 0 else (ky if d == 1 else kz)
                        e = origin[d] + k * cell
                        g = max(e - bx[b, d], bx[b, d] - (e + cell), 0.0)
                        r2 += g * g
                    if r2 >= reach:
                        continue
                    if count:
                        start[c + 1] += 1
                    else:
                        idx[fill[c]] = b
                        fill[c] += 1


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


# --- the fluid's view of the boundary: a pass over the fluid particles --------------------------

@nb.njit(nogil=True, fastmath=True, cache=True, error_model="numpy")
def boundary_sums_range(x, bx, bvol, bnormal, bdepth, origin, inv_cell, dims, strides, cell_start, near, fine_inv,
                        fine_dims, fine_start, fine_idx, fine_coarse, h, kind, kw, c_adh, max_cand, rec_idx, rec_w,
                        rec_g, cap, sw_out, gb, bvisc, badh, bcount, k, start, stop):
    """Sums over the boundary neighbours b of the fluid particles i in [start, stop), and their pair records:

    sw_out_i = sum_b V_b W_ib, gb_i = sum_b V_b grad W_ib,
    bvisc_i = sum_b beta_ib V_b (x_ib . grad W_ib) / (r^2 + 0.01 h^2)  [the viscous wall term],
    badh_i = sum_b V_b A(r) x_ib / r  [adhesion, only if c_adh > 0], bcount_i = the number of them.
    Multiply the volume sums by rho0 to get the psi-weighted sums of [AIA12]. Returns the records
    written (more than ``cap``: the region overflowed; nothing is lost but a rerun, BoundaryPairs.grow).

    Records: this range's region is rec_*[k cap : (k + 1) cap], pairs in particle order; each gets the
    boundary index rec_idx, W_ib in rec_w and V_b grad W_ib in rec_g (BoundaryPairs.take), so the pairs
    need no second search. The candidates (the static list of the particle's h/2 cell, fine_candidates,
    or the 3^dim cells of the boundary's grid where it has none) are first compacted without a branch
    (the r < h test is taken at random), then the accepted ones evaluated, as in neighbors._build_lists.

    A pass of its own, not a helper inlined into the density pass's particle loop: Numba binds an
    inlined function's array arguments to new references, and here (a function with loops and several
    exits) its reference-count pruning left an NRT_incref/NRT_decref pair per array and particle,
    atomic operations on counters the two threads share, which cost more than the search itself
    (measured: the decisions table of docs/developer/performance.md).

    No-slip walls as Morris, Fox & Zhu 1997 (sec. 3.3): the boundary particle takes the
    velocity -(d_b / d_i) v_i that makes the velocity vanish *on the wall*, d_b its depth
    under the surface and d_i the fluid particle's distance above it, so the relative
    velocity in the viscous term is beta v_i, beta = min(1.5, 1 + d_b / d_i).
    """
    dim = x.shape[1]
    ud = U(dim)
    xf = x.reshape(x.size)
    bxf = bx.reshape(bx.size)  # unsigned indices into flat views (sphfluid/indexing.py)
    eps2 = VISC_EPS * h * h
    h2 = h * h
    cand = np.empty(max_cand, dtype=np.int64)  # this thread's scratch for the candidates
    last = max_cand - 1
    pos = k * cap
    end = pos + cap
    first = pos
    for i in range(start, stop):
        ui = ud * U(i)
        x0 = xf[ui]
        x1 = xf[ui + U(1)]
        x2 = xf[ui + U(2)] if dim == 3 else 0.0
        m = 0
        # the static candidate list of the particle's h/2 cell (fine_candidates)
        fx = min(max(int((x0 - origin[0]) * fine_inv), 0), fine_dims[0] - 1)
        fy = min(max(int((x1 - origin[1]) * fine_inv), 0), fine_dims[1] - 1)
        fz = min(max(int((x2 - origin[2]) * fine_inv), 0), fine_dims[2] - 1) if dim == 3 else 0
        fc = fx + (fy + fz * fine_dims[1]) * fine_dims[0]
        if fine_coarse[fc] == 0:
            for q in range(U(fine_start[fc]), U(fine_start[fc + 1])):
                t = U(fine_idx[q])
                u = ud * t
                d0 = x0 - bxf[u]
                d1 = x1 - bxf[u + U(1)]
                r2 = d0 * d0 + d1 * d1
                if dim == 3:
                    d2 = x2 - bxf[u + U(2)]
                    r2 += d2 * d2
                cand[min(m, last)] = t
                m += r2 < h2
        else:  # no list (inside a solid, or none built): the 3^dim cells of the boundary's own grid
            # (the same compaction as above, written out again: as an inlined helper taking bxf and
            # cand it paid reference counting per call and the list path took twice as long;
            # docs/developer/performance.md)
            cx = min(max(int((x0 - origin[0]) * inv_cell), 1), dims[0] - 2)
            cy = min(max(int((x1 - origin[1]) * inv_cell), 1), dims[1] - 2)
            cz = min(max(int((x2 - origin[2]) * inv_cell), 1), dims[2] - 2) if dim == 3 else 0
            z0 = -1 if dim == 3 else 0
            z1 = 2 if dim == 3 else 1
            if near[cx + cy * strides[1] + cz * strides[2]] == 0:  # no boundary particle in reach
                z1 = z0
            for dz in range(z0, z1):
                for dy in range(-1, 2):
                    c = cx + (cy + dy) * strides[1] + (cz + dz) * strides[2]
                    for t in range(U(cell_start[c - 1]), U(cell_start[c + 2])):
                        u = ud * t
                        d0 = x0 - bxf[u]
                        d1 = x1 - bxf[u + U(1)]
                        r2 = d0 * d0 + d1 * d1
                        if dim == 3:
                            d2 = x2 - bxf[u + U(2)]
                            r2 += d2 * d2
                        cand[min(m, last)] = t
                        m += r2 < h2
        m = min(m, last + 1)  # cand holds every candidate: never truncated
        sw = 0.0
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        sv = 0.0
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        for a in range(m):
            t = U(cand[a])
            u = ud * t
            d0 = x0 - bxf[u]
            d1 = x1 - bxf[u + U(1)]
            r2 = d0 * d0 + d1 * d1
            d2 = 0.0
            if dim == 3:
                d2 = x2 - bxf[u + U(2)]
                r2 += d2 * d2
            r = math.sqrt(r2)
            vb = bvol[t]
            w = kernel_w(r, h, kind, kw)
            sw += vb * w
            r2e = r2 + eps2
            dd = 1.0 / (r * r2e + TINY)  # 1 / r and 1 / (r^2 + eta^2) from one division (kernels_cubic.py)
            f = vb * kernel_f_inv(r, dd * r2e, h, kind, kw)
            e0 = f * d0
            e1 = f * d1
            e2 = f * d2
            g0 += e0
            g1 += e1
            g2 += e2
            if pos < end:
                rec_idx[pos] = t
                rec_w[pos] = w
                rec_g[pos, 0] = e0
                rec_g[pos, 1] = e1
                if dim == 3:
                    rec_g[pos, 2] = e2
            pos += 1
            di = d0 * bnormal[t, 0] + d1 * bnormal[t, 1] + d2 * bnormal[t, 2] - bdepth[t]
            beta = MORRIS_BETA_MAX
            if di > 0.0 and 1.0 + bdepth[t] / di < beta:
                beta = 1.0 + bdepth[t] / di
            sv += beta * f * r2 * (dd * r)
            if c_adh > 0.0 and r > 0.0:
                s = vb * adhesion_w(r, h, c_adh) / r
                a0 += s * d0
                a1 += s * d1
                a2 += s * d2
        sw_out[i] = sw
        gb[i, 0] = g0
        gb[i, 1] = g1
        if dim == 3:
            gb[i, 2] = g2
        bvisc[i] = sv
        bcount[i] = m
        badh[i, 0] = a0
        badh[i, 1] = a1
        if dim == 3:
            badh[i, 2] = a2
    return pos - first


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
    def count(self) -> int:
        return int(self.fb_start[-1])

    def records(self, parts: int, dim: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """Scratch for the density pass to record this step's pairs in (:func:`boundary_sums_range`): ``parts``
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
