"""Fill a scene's fluid blocks with particles on a square (2D) or cubic (3D) lattice.

Lattice sites sit at lower + (i + 1/2) dx inside each block, so a block of width L holds
L/dx particles per row and the fluid's volume is exactly the block's.

Blocks that cross the domain's walls or overlap an obstacle are *clipped*: a site is
dropped when it lies closer than dx/2 to a wall or an obstacle's surface (or outside the
domain, or inside the obstacle), which is where a block placed flush against that wall
would have put its first row. A site is also dropped when it lies closer than dx/2 to an
earlier block (overlapping blocks are filled once, their union). Nothing then starts on
top of a boundary particle or of another fluid particle. :func:`sample_fluid_report`
says per block how many sites were dropped and why; :class:`sphfluid.Simulation` logs a
warning for every block that lost sites to a wall or an obstacle.

:func:`count_fluid` gives the same count without holding all particles at once (a block
is evaluated a slab of lattice rows at a time, or counted per axis where only the walls
clip it), for the pre-flight estimate (:mod:`sphfluid.preflight`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scene import Scene

#: sites are tested this many lattice sites at a time (bounds the memory of a count)
CHUNK_SITES = 1 << 20
#: a site at dx/2 from a wall (a block flush against it) is kept despite round-off
_TOL = 1e-6


@dataclass
class BlockReport:
    """What happened to one [[fluid]] block's lattice sites."""

    index: int
    sites: int          # lattice sites of the block (a circle/sphere: those inside it)
    outside: int        # outside the domain or closer than dx/2 to a wall
    in_obstacle: int    # inside an obstacle or closer than dx/2 to one
    overlapped: int     # already filled by an earlier block
    kept: int
    beyond: tuple = ()  # (axis, metres) the block reaches past the domain, per side that it crosses

    @property
    def clipped(self) -> int:
        return self.outside + self.in_obstacle

    def warning(self, dx: float) -> str | None:
        """One line for a block that lost sites to a wall or an obstacle, else None."""
        if not self.clipped:
            return None
        why = []
        if self.outside:
            where = ", ".join(f"{m:.3g} m past the {side} {axis} wall" for axis, side, m in self.beyond)
            why.append(f"{self.outside} outside the domain or within particle_spacing/2 = {0.5 * dx:g} m of "
                       f"a wall" + (f" (the block reaches {where})" if where else ""))
        if self.in_obstacle:
            why.append(f"{self.in_obstacle} inside an obstacle or within particle_spacing/2 of one")
        return (f"fluid[{self.index}]: {self.clipped} of {self.sites} particles dropped: {'; '.join(why)}; "
                f"{self.kept} kept")


def lattice_axes(lower, upper, dx: float) -> list[np.ndarray]:
    """The lattice coordinates along each axis of the block [lower, upper]."""
    lower = np.asarray(lower, dtype=np.float64)
    upper = np.asarray(upper, dtype=np.float64)
    counts = np.maximum(1, np.floor((upper - lower) / dx + 1e-9).astype(np.int64))
    # centre the lattice in the block when L is not a multiple of dx
    start = lower + 0.5 * ((upper - lower) - counts * dx) + 0.5 * dx
    return [start[d] + dx * np.arange(counts[d]) for d in range(lower.shape[0])]


def lattice_in_box(lower, upper, dx: float) -> np.ndarray:
    axes = lattice_axes(lower, upper, dx)
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(axes))


def _bounds(f: dict) -> tuple[np.ndarray, np.ndarray]:
    if f["shape"] == "box":
        return np.asarray(f["lower"], dtype=np.float64), np.asarray(f["upper"], dtype=np.float64)
    c, r = np.asarray(f["center"], dtype=np.float64), float(f["radius"])
    return c - r, c + r


def _distance_to_block(f: dict, x: np.ndarray) -> np.ndarray:
    """Distance from each point to the block (0 inside)."""
    if f["shape"] == "box":
        lo, hi = _bounds(f)
        gap = np.maximum(np.maximum(lo - x, x - hi), 0.0)
        return np.sqrt(np.einsum("ij,ij->i", gap, gap))
    return np.maximum(np.linalg.norm(x - np.asarray(f["center"]), axis=1) - float(f["radius"]), 0.0)


def _chunks(f: dict, dx: float):
    """The block's lattice sites (inside it), a slab of rows along axis 0 at a time."""
    axes = lattice_axes(*_bounds(f), dx)
    per_row = int(np.prod([a.size for a in axes[1:]])) if len(axes) > 1 else 1
    rows = max(1, CHUNK_SITES // max(per_row, 1))
    for s in range(0, axes[0].size, rows):
        pts = np.stack(np.meshgrid(axes[0][s:s + rows], *axes[1:], indexing="ij"), axis=-1).reshape(-1, len(axes))
        if f["shape"] != "box":
            pts = pts[np.linalg.norm(pts - np.asarray(f["center"]), axis=1) <= float(f["radius"])]
        yield pts


def _classify(scene: Scene, geom, k: int, pts: np.ndarray, dx: float):
    """Masks (outside, in_obstacle, overlapped) for sites of block k; each site in the first that applies."""
    margin = 0.5 * dx * (1.0 - _TOL)
    lo, hi = np.asarray(scene.domain_lower), np.asarray(scene.domain_upper)
    wall = np.minimum((pts - lo).min(axis=1), (hi - pts).min(axis=1))
    outside = wall < margin
    in_obstacle = np.zeros(pts.shape[0], dtype=bool)
    if geom.n_polytopes or geom.spheres.shape[0]:
        solid = np.full(pts.shape[0], np.inf)
        for q in range(geom.n_polytopes):
            rows = geom.planes[geom.poly_start[q]: geom.poly_start[q + 1]]
            solid = np.minimum(solid, (pts @ rows[:, :-1].T - rows[:, -1]).max(axis=1))
        for sp in geom.spheres:
            solid = np.minimum(solid, np.linalg.norm(pts - sp[:-1], axis=1) - sp[-1])
        in_obstacle = ~outside & (solid < margin)
    overlapped = np.zeros(pts.shape[0], dtype=bool)
    for j in range(k):
        overlapped |= _distance_to_block(scene.fluids[j], pts) < margin
    overlapped &= ~outside & ~in_obstacle
    return outside, in_obstacle, overlapped


def _beyond(scene: Scene, f: dict) -> tuple:
    a, b = _bounds(f)
    names = "xyz"
    out = []
    for d in range(scene.dim):
        if a[d] < scene.domain_lower[d]:
            out.append((names[d], "lower", float(scene.domain_lower[d] - a[d])))
        if b[d] > scene.domain_upper[d]:
            out.append((names[d], "upper", float(b[d] - scene.domain_upper[d])))
    return tuple(out)


def _axis_kept(axis: np.ndarray, lo: float, hi: float, dx: float) -> int:
    margin = 0.5 * dx * (1.0 - _TOL)
    return int(np.count_nonzero((axis - lo >= margin) & (hi - axis >= margin)))


def _walls_only(scene: Scene, geom, k: int) -> bool:
    """Block k is a box that only the walls can clip (no obstacles, no earlier block near it)."""
    f = scene.fluids[k]
    if f["shape"] != "box" or geom.n_polytopes or geom.spheres.shape[0]:
        return False
    a, b = _bounds(f)
    for j in range(k):
        c, d = _bounds(scene.fluids[j])
        if np.all(c < b + 1e-12) and np.all(a < d + 1e-12):
            return False
    return True


def _blocks(scene: Scene, dx: float, keep_points: bool):
    geom = scene.geometry()
    for k, f in enumerate(scene.fluids):
        if not keep_points and _walls_only(scene, geom, k):  # count per axis, nothing allocated
            axes = lattice_axes(*_bounds(f), dx)
            sites = int(np.prod([a.size for a in axes]))
            kept = int(np.prod([_axis_kept(a, scene.domain_lower[d], scene.domain_upper[d], dx)
                                for d, a in enumerate(axes)]))
            yield BlockReport(k, sites, sites - kept, 0, 0, kept, _beyond(scene, f)), None
            continue
        counts = np.zeros(4, dtype=np.int64)
        kept_pts = []
        for pts in _chunks(f, dx):
            outside, in_obstacle, overlapped = _classify(scene, geom, k, pts, dx)
            keep = ~(outside | in_obstacle | overlapped)
            counts += (pts.shape[0], outside.sum(), in_obstacle.sum(), overlapped.sum())
            if keep_points:
                kept_pts.append(pts[keep])
        sites, out, obst, over = (int(c) for c in counts)
        report = BlockReport(k, sites, out, obst, over, sites - out - obst - over, _beyond(scene, f))
        yield report, (np.concatenate(kept_pts) if kept_pts else np.zeros((0, scene.dim))) if keep_points else None


def sample_fluid_report(scene: Scene, dx: float) -> tuple[np.ndarray, np.ndarray, list[BlockReport]]:
    """Positions, initial velocities and a :class:`BlockReport` per block."""
    xs, vs, reports = [], [], []
    for report, pts in _blocks(scene, dx, keep_points=True):
        f = scene.fluids[report.index]
        vel = np.asarray(f.get("velocity", [0.0] * scene.dim), dtype=np.float64)
        xs.append(pts)
        vs.append(np.broadcast_to(vel, pts.shape))
        reports.append(report)
    x = np.concatenate(xs) if xs else np.zeros((0, scene.dim))
    v = np.concatenate(vs) if vs else np.zeros((0, scene.dim))
    # drop duplicates that round-off left where blocks touch (same lattice sites)
    key = np.round(x / (0.25 * dx)).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    first.sort()
    return np.ascontiguousarray(x[first]), np.ascontiguousarray(v[first]), reports


def sample_fluid(scene: Scene, dx: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions and initial velocities of all fluid particles of ``scene``."""
    x, v, _ = sample_fluid_report(scene, dx)
    return x, v


def count_fluid(scene: Scene, dx: float) -> tuple[int, list[BlockReport]]:
    """How many particles :func:`sample_fluid` makes, without holding them all (see the module docstring)."""
    reports = [r for r, _ in _blocks(scene, dx, keep_points=False)]
    return sum(r.kept for r in reports), reports
