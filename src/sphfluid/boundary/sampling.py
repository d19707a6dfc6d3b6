"""Surface sampling of the walls and obstacles with boundary particles, after Akinci et al. 2012 [AIA12].

N. Akinci, M. Ihmsen, G. Akinci, B. Solenthaler, M. Teschner. Versatile Rigid-Fluid
Coupling for Incompressible SPH. ACM Transactions on Graphics 31(4), 62:1-62:8, 2012.

[AIA12] samples each solid's surface with static particles. Here every solid of
boundary/geometry.py is sampled at the fluid's spacing: the domain walls as lattice layers
outside the box; convex polytopes face by face, layer by layer, each face clipped by the
others (acute corners also on their bisector); spheres/circles as concentric shells. The
first layer lies half a spacing below the surface, so that walls continue the fluid
lattice. The samples carry a tag, a surface normal and their depth under the surface;
particles.py turns them into :class:`~sphfluid.boundary.particles.BoundaryParticles`.

Periodic axes have no walls; :func:`periodic_images` repeats the samples within reach of a
periodic face on the far side, so that the fluid finds them without minimum-image tests.
"""

from __future__ import annotations

import math

import numpy as np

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
