"""Probes and water-level gauges: field values at arbitrary points, and water levels along lines.

    sim.probe([[0.5, 0.1]], "pressure")        # (1,) Pa; NaN where the point is not in the fluid
    sim.probe(points, "velocity")              # (n, dim) m/s
    sim.water_level([[[0.3, 0.0], [0.3, 1.0]]])  # (1,) m from the line's start

Interpolation (Shepard 1968; the kernel-normalised SPH interpolant, as PySPH's
``Interpolator`` and DualSPHysics' MeasureTool compute it)::

    A(x) = sum_j V_j A_j W(x - x_j) / c(x),     c(x) = sum_j V_j W(x - x_j),   V_j = m_j / rho_j

over the fluid particles (on periodic axes, ParticleSolver.set_periodic, with their images one
period away). Dividing by c(x) makes the interpolant exact for a constant field
wherever the kernel sees any fluid, and removes the first-order error of a linear field to
the extent that the particles are placed symmetrically about x (for a linear field
A = a.x + b the error is a . (sum_j V_j (x_j - x) W) / c(x), the kernel-weighted offset of the
neighbours' centroid, which is at most |a| h). The kernel is the solver's own (the cubic
spline or Wendland C2 on ``support_radius`` for wcsph, pcisph and dfsph, ParticleSolver.kernel;
poly6 on ``support_radius`` for muller2003, the kernel its density sum uses), so c(x) at a
particle's position is that particle's own rho / rho_j = 1.

Validity: c(x) is the fraction of the kernel's support that fluid fills (1 inside, 0 far from
it). A point reads NaN, never 0, where the *fluid* sum falls below :data:`VALID_FRACTION` = 0.2
of what fluid could fill there: ``c(x) < 0.2 a(x)``, with a(x) the *accessible fraction*, the
kernel-weighted share of the support that lies inside the domain and outside every obstacle
(:func:`accessible_fraction`: 1 in the interior, 1/2 on a flat wall, 1/4 in a 2D corner, 1/8 in
a 3D one; walls on periodic axes do not count). In the fluid's interior the rule is c >= 0.2: a
point in the air becomes invalid about a third of a support radius above a free surface (c falls
from 0.5 at the surface to 0.2 within 0.3 h for the cubic spline), so NaN marks "no fluid here"
rather than an extrapolation over a kernel's width. On a wall the same 20 % is taken of the
half support the fluid can reach: a sensor is valid as soon as the fluid covers a fifth of what
it could cover there, so the thin film a surge sends along a wall (one or two particles thick,
c = 0.1-0.2 on a flat wall) is read when it arrives, as a physical pressure sensor would, instead
of once the flow has thickened. DualSPHysics' MeasureTool uses 0.5 of the full support (its
``kclimit``) everywhere, which rejects every wall sensor (c = 0.40-0.50 under still water on the
tank tests).

Wall sensors (the rule agreed with the solvers): a solver that extrapolates a pressure to its
boundary particles returns ``(x_b, V_b, p_b)`` from ``Solver.boundary_pressure()``; the pressure
sum then runs over the fluid and these boundary particles, each with its V_b and p_b, while
validity is still decided by the fluid's c(x) alone (a dry wall reads NaN). A solver that returns
None (the default) has its pressure interpolated from the fluid particles only, so a sensor on a
wall reads the fluid next to it. Velocity and density always come from the fluid.

Gauges (water level along a segment from ``start`` to ``end``): c(s) is sampled along the segment
at spacing <= dx / 4 (:data:`GAUGE_SAMPLES_PER_DX`) and the level is the distance from ``start``
to the last point where c falls through 0.5 (:data:`LEVEL_FRACTION`) going from start to end,
linearly interpolated between samples; 0 where no sample is wet, the whole length where the end
is wet. For a half-space of fluid the kernel is symmetric, so c = 1/2 exactly at the free
surface: the 0.5 crossing is the surface without a calibration. DualSPHysics' gauges use the
equivalent mass criterion (interpolated mass against half a particle's, 0.4 in 2D by their
experience); the fraction needs no dimension-dependent constant, which is why it is used here.

References: D. Shepard, A two-dimensional interpolation function for irregularly-spaced data,
Proc. 23rd ACM National Conference, 517-524, 1968. S. Adami, X. Y. Hu, N. A. Adams, A generalized
wall boundary condition for smoothed particle hydrodynamics, J. Comput. Phys. 231, 7057-7075, 2012
(wall pressures extrapolated from the fluid to the boundary particles). DualSPHysics' MeasureTool
(post-processing guide: kernel-normalised interpolation above a kernel-sum limit) and GaugeSystem
(mass-based free surface); PySPH's ``pysph.tools.interpolator.Interpolator`` (Shepard-normalised).
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numba as nb
import numpy as np

from .kernels import KernelCoefficients
from .neighbors import NeighborGrid
from .physics.kernels_cubic import kernel_w
# quantity -> unit ("velocity" is a vector, the rest are scalars): declared where scenes/ can read them
from .vocabulary import PROBE_QUANTITIES as QUANTITIES
from .vocabulary import PROBE_UNITS as UNITS
from .vocabulary import VECTOR_QUANTITIES

LEVEL_UNIT = "m"

#: a point is in the fluid where the fluid's kernel sum c(x) = sum_j V_j W reaches this fraction of the
#: accessible fraction a(x) (module doc)
VALID_FRACTION = 0.2
#: quadrature nodes per support radius along each axis for a(x) (error well below 1 %: the interior
#: sum is normalised to 1, a flat wall gives 1/2 by symmetry)
ACCESSIBLE_NODES = 16
#: the free surface along a gauge: where c(s) crosses this
LEVEL_FRACTION = 0.5
#: gauge samples per particle spacing (spacing <= dx / 4)
GAUGE_SAMPLES_PER_DX = 4

POLY6 = 2  # kernel kind beside kernels_cubic.CUBIC (0) and WENDLAND (1)


@dataclass(frozen=True)
class ProbeKernel:
    """The kernel probes use: kind (0 cubic, 1 Wendland, 2 poly6), support radius h, constant k."""

    kind: int
    h: float
    k: float

    def W(self, r) -> np.ndarray:
        r = np.asarray(r, dtype=np.float64)
        out = np.empty(r.size)
        _eval_w(r.ravel(), self.h, self.kind, self.k, out)
        return out.reshape(r.shape)


def probe_kernel(sim) -> ProbeKernel:
    """The solver's own kernel (Solver.interpolation_kernel): the pressure solvers' spline, else poly6 (muller2003)."""
    k = sim.solver.interpolation_kernel(sim.params)
    if k is not None:
        return ProbeKernel(int(k.kind), float(k.h), float(k.w_norm))
    h = float(sim.params.support_radius)
    return ProbeKernel(POLY6, h, KernelCoefficients.for_dim(sim.dim, h).poly6)


@nb.njit(inline="always", fastmath=True, cache=True)
def _w(r2, h, kind, k):
    if kind == POLY6:
        d = h * h - r2
        return k * d * d * d if d > 0.0 else 0.0
    return kernel_w(math.sqrt(r2), h, kind, k)


@nb.njit(cache=True)
def _eval_w(r, h, kind, k, out):
    for i in range(r.shape[0]):
        out[i] = _w(r[i] * r[i], h, kind, k)


@nb.njit(cache=True)
def _kernel_sums(points, x, vol, vals, cell_start, cell_particles, lo, inv_cell, dims_inner, strides, h, kind, k,
                 csum, num):
    """csum[p] += sum_j V_j W(p - x_j), num[p, a] += sum_j V_j vals[j, a] W over the particles of a grid
    sorted by NeighborGrid.sort (cells of edge >= h with a ghost layer, so 3^dim cells are always valid)."""
    npt, dim = points.shape
    m = vals.shape[1]
    h2 = h * h
    for p in range(npt):
        c0 = min(max(int((points[p, 0] - lo[0]) * inv_cell), 0), dims_inner[0] - 1) + 1
        c1 = min(max(int((points[p, 1] - lo[1]) * inv_cell), 0), dims_inner[1] - 1) + 1
        c2 = min(max(int((points[p, 2] - lo[2]) * inv_cell), 0), dims_inner[2] - 1) + 1 if dim == 3 else 0
        zr = 3 if dim == 3 else 1
        for dz in range(zr):
            for dy in range(3):
                for dx in range(3):
                    cell = (c0 + dx - 1) * strides[0] + (c1 + dy - 1) * strides[1]
                    if dim == 3:
                        cell += (c2 + dz - 1) * strides[2]
                    for slot in range(cell_start[cell], cell_start[cell + 1]):
                        j = cell_particles[slot]
                        r2 = 0.0
                        for d in range(dim):
                            e = points[p, d] - x[j, d]
                            r2 += e * e
                        if r2 < h2:
                            w = vol[j] * _w(r2, h, kind, k)
                            csum[p] += w
                            for a in range(m):
                                num[p, a] += w * vals[j, a]


class _Sorted:
    """Particles binned on a NeighborGrid (cell = h) for point queries."""

    def __init__(self, lower, upper, h: float, x: np.ndarray):
        self.grid = NeighborGrid(lower, upper, h)
        self.key = (tuple(np.asarray(lower, float)), tuple(np.asarray(upper, float)), float(h))
        self.bin(x)

    def bin(self, x: np.ndarray) -> None:
        """Sort new positions into the same grid (its arrays are reused from one step to the next)."""
        self.x = np.ascontiguousarray(x, dtype=np.float64)
        self.grid.sort(self.x)

    def sums(self, kern: ProbeKernel, points: np.ndarray, vol: np.ndarray, vals: np.ndarray, csum, num) -> None:
        """Add the kernel sums of ``vol`` (V_j) and ``vol * vals`` at ``points`` (per binned particle)."""
        g = self.grid
        _kernel_sums(points, self.x, np.ascontiguousarray(vol, dtype=np.float64),
                     np.ascontiguousarray(vals, dtype=np.float64), g.cell_start, g.cell_particles, g.lower,
                     1.0 / g.cell, g.dims_inner, g.strides, kern.h, kern.kind, kern.k, csum, num)


class _Cache:
    """What repeated probe calls on one state share: the kernel and the binned fluid."""

    def __init__(self):
        self.key = None
        self.kern: ProbeKernel | None = None
        self.fluid: _Sorted | None = None
        self.images: np.ndarray | None = None  # periodic axes: the particle each binned entry copies
        self.bkey = None
        self.bnd: _Sorted | None = None
        self.access: dict = {}  # points' bytes -> accessible fraction (the walls are static)

    def take(self, arr: np.ndarray) -> np.ndarray:
        """A per-particle array in the binned order's indexing (periodic images included)."""
        return arr if self.images is None else arr[self.images]


def _with_periodic_images(sim, x: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray | None]:
    """Periodic axes (``ParticleSolver.set_periodic``, physics/periodic_neighbors.py): the positions plus
    a copy, shifted by one period, of every particle within h of a periodic face (corners included, one
    axis after the other), and the index of the particle each copies; (x, None) without periodic axes."""
    axes = sim.solver.periodic_axes
    if not axes:
        return x, None
    lo, hi = np.asarray(sim.geometry.lower, float), np.asarray(sim.geometry.upper, float)
    pos, idx = x, np.arange(x.shape[0])
    for d in axes:
        period = hi[d] - lo[d]
        low, high = pos[:, d] < lo[d] + h, pos[:, d] > hi[d] - h
        up, down = pos[low].copy(), pos[high].copy()
        up[:, d] += period
        down[:, d] -= period
        pos = np.concatenate([pos, up, down])
        idx = np.concatenate([idx, idx[low], idx[high]])
    return np.ascontiguousarray(pos), idx


_caches: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _cache(sim) -> _Cache:
    c = _caches.get(sim)
    if c is None:
        c = _caches[sim] = _Cache()
    kern = probe_kernel(sim)
    s = sim.state
    axes = tuple(sim.solver.periodic_axes)
    key = (id(s), id(s.x), s.x.ctypes.data, s.n, s.step, s.time, kern, axes)
    if c.key != key:
        c.kern = kern
        gkey = (tuple(np.asarray(sim.geometry.lower, float)), tuple(np.asarray(sim.geometry.upper, float)), kern.h)
        x, c.images = _with_periodic_images(sim, s.x, kern.h)
        if c.fluid is not None and c.fluid.key == gkey:
            c.fluid.bin(x)
        else:
            c.fluid = _Sorted(sim.geometry.lower, sim.geometry.upper, kern.h, x)
        c.key = key
    return c


def _boundary(sim, c: _Cache):
    """The solver's (x_b, V_b, p_b), binned (positions are static: rebinned when the arrays change)."""
    bp = sim.solver.boundary_pressure()
    if bp is None:
        return None, None, None
    xb, vb, pb = bp
    key = (id(xb), xb.shape, id(vb), c.kern.h)
    if c.bkey != key:
        lo = np.minimum(sim.geometry.lower, xb.min(axis=0)) if xb.shape[0] else sim.geometry.lower
        hi = np.maximum(sim.geometry.upper, xb.max(axis=0)) if xb.shape[0] else sim.geometry.upper
        c.bnd = _Sorted(lo, hi, c.kern.h, xb)
        c.bkey = key
    return c.bnd, vb, np.ascontiguousarray(pb, dtype=np.float64).reshape(-1, 1)


def _points(sim, points) -> np.ndarray:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim == 1:
        pts = pts.reshape(1, -1)
    if pts.ndim != 2 or pts.shape[1] != sim.dim:
        raise ValueError(f"points must have shape (n, {sim.dim}) for a {sim.dim}D simulation, got {np.shape(points)}")
    return np.ascontiguousarray(pts)


def check_quantity(quantity: str) -> str:
    if quantity not in UNITS:
        raise ValueError(f"unknown probe quantity {quantity!r}; choose from {', '.join(QUANTITIES)}")
    return quantity


def accessible_fraction(sim, points) -> np.ndarray:
    """a(x): the share of the kernel's weight, int W(x - y) dy over the support, that lies inside the
    domain and outside every obstacle (the most of the support fluid can fill; module docstring).

    A quadrature on a lattice of h / ACCESSIBLE_NODES around each point, each node weighted by the
    share of its cell on the open side of the nearest surface (linear in the signed distance, so a
    surface cutting through cells costs no first-order error), normalised by the same sum without
    walls: a(x) = 1 exactly away from them. Walls on periodic axes do not count. Cached per point set
    (the geometry is static)."""
    pts = _points(sim, points)
    c = _cache(sim)
    key = (pts.tobytes(), c.kern, tuple(sim.solver.periodic_axes))
    got = c.access.get(key)
    if got is not None:
        return got
    h = c.kern.h
    step = h / ACCESSIBLE_NODES
    axis = (np.arange(-ACCESSIBLE_NODES, ACCESSIBLE_NODES) + 0.5) * step
    nodes = np.stack(np.meshgrid(*([axis] * sim.dim), indexing="ij"), -1).reshape(-1, sim.dim)
    w = c.kern.W(np.linalg.norm(nodes, axis=1))
    nodes, w = nodes[w > 0.0], w[w > 0.0]
    lo, hi = np.asarray(sim.geometry.lower, float), np.asarray(sim.geometry.upper, float)
    walled = np.array([d not in key[2] for d in range(sim.dim)])
    out = np.empty(pts.shape[0])
    big = np.where(walled, 0.0, np.inf)  # a periodic axis has no wall
    for k, p in enumerate(pts):
        y = p + nodes
        dist = np.minimum(np.minimum(y - lo + big, hi - y + big).min(axis=1), sim.geometry.obstacle_distance(y))
        share = np.clip(0.5 + dist / step, 0.0, 1.0)
        out[k] = float(np.sum(w * share) / np.sum(w))
    if len(c.access) > 64:  # arbitrary API calls: keep the cache small
        c.access.clear()
    c.access[key] = out
    return out


def valid_points(sim, points, csum: np.ndarray) -> np.ndarray:
    """Where a reading with the fluid kernel sum ``csum`` counts: c >= VALID_FRACTION a(x), c > 0."""
    return (csum >= VALID_FRACTION * accessible_fraction(sim, points)) & (csum > 0.0)


def fluid_fraction(sim, points) -> np.ndarray:
    """c(x) = sum_j V_j W(x - x_j) over the fluid particles (1 inside the fluid, 0 far outside)."""
    pts = _points(sim, points)
    c = _cache(sim)
    csum = np.zeros(pts.shape[0])
    s = sim.state
    c.fluid.sums(c.kern, pts, c.take(s.mass / s.rho), np.zeros((c.fluid.x.shape[0], 0)), csum,
                 np.zeros((pts.shape[0], 0)))
    return csum


def probe(sim, points, quantity: str) -> np.ndarray:
    """The Shepard-interpolated ``quantity`` at ``points`` ((n, dim) m): (n,) or (n, dim) for velocity,
    in :data:`UNITS`; NaN where the fluid fraction is below :data:`VALID_FRACTION` of the accessible
    fraction (module docstring)."""
    check_quantity(quantity)
    pts = _points(sim, points)
    c = _cache(sim)
    s = sim.state
    n = pts.shape[0]
    if quantity == "pressure":
        vals = s.p.reshape(-1, 1)
    elif quantity == "density":
        vals = s.rho.reshape(-1, 1)
    else:
        vals = s.v
    csum = np.zeros(n)
    num = np.zeros((n, vals.shape[1]))
    c.fluid.sums(c.kern, pts, c.take(s.mass / s.rho), c.take(vals), csum, num)
    valid = valid_points(sim, pts, csum)
    denom = csum.copy()
    if quantity == "pressure":
        bnd, vb, pb = _boundary(sim, c)
        if bnd is not None:
            bnd.sums(c.kern, pts, vb, pb, denom, num)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = num / denom[:, None]
    out[~valid] = np.nan
    if quantity == "speed":
        return np.sqrt(np.einsum("ij,ij->i", out, out))
    if quantity in VECTOR_QUANTITIES:
        return out
    return out[:, 0]


def _lines(sim, lines) -> np.ndarray:
    ln = np.asarray(lines, dtype=np.float64)
    if ln.ndim == 2:
        ln = ln.reshape(1, *ln.shape)
    if ln.ndim != 3 or ln.shape[1] != 2 or ln.shape[2] != sim.dim:
        raise ValueError(f"lines must have shape (n, 2, {sim.dim}) (start and end points), got {np.shape(lines)}")
    return ln


def gauge_samples(sim, start, end) -> np.ndarray:
    """The distances along [start, end] where a gauge samples c(s): spacing <= dx / 4, both ends included."""
    length = float(np.linalg.norm(np.asarray(end, float) - np.asarray(start, float)))
    ds = sim.params.particle_spacing / GAUGE_SAMPLES_PER_DX
    count = max(2, int(math.ceil(length / ds)) + 1)
    return np.linspace(0.0, length, count)


def level_from_profile(s: np.ndarray, c: np.ndarray, fraction: float = LEVEL_FRACTION) -> float:
    """The distance of the last wet-to-dry crossing of c through ``fraction`` along s (0: all dry,
    s[-1]: wet at the end), linear between the two samples around it."""
    wet = c >= fraction
    if not wet.any():
        return 0.0
    if wet[-1]:
        return float(s[-1])
    i = int(np.flatnonzero(wet[:-1] & ~wet[1:])[-1])
    t = (c[i] - fraction) / (c[i] - c[i + 1])
    return float(s[i] + t * (s[i + 1] - s[i]))


def water_level(sim, lines) -> np.ndarray:
    """Water level (m from each line's start) along segments ``lines`` ((n, 2, dim): start, end)."""
    ln = _lines(sim, lines)
    out = np.zeros(ln.shape[0])
    if ln.shape[0] == 0:
        return out
    profiles = []
    for a, b in ln:
        s = gauge_samples(sim, a, b)
        length = s[-1]
        u = (b - a) / length if length > 0 else np.zeros_like(a)
        profiles.append((s, a + s[:, None] * u))
    pts = np.concatenate([p for _, p in profiles])
    cs = fluid_fraction(sim, pts)
    k = 0
    for i, (s, _) in enumerate(profiles):
        out[i] = level_from_profile(s, cs[k:k + s.shape[0]])
        k += s.shape[0]
    return out


# --- sensor sets: the scene's [[probe]] and [[gauge]] entries, sampled on their schedules -------------

AXES = "xyz"


def _due(entry: dict, step: int, time: float, prev_time: float | None) -> bool:
    """Every step by default; ``every`` N: steps that are multiples of N; ``rate`` f Hz: the first step
    at or past each multiple of 1/f (and the first state sampled). Depends only on the step, its time
    and the previous step's time, so a resumed run samples the same steps as an uninterrupted one."""
    if "every" in entry:
        return step % int(entry["every"]) == 0
    if "rate" in entry:
        if prev_time is None:
            return True
        f = float(entry["rate"])
        return math.floor(time * f + 1e-9) > math.floor(prev_time * f + 1e-9)
    return True


@dataclass
class Column:
    """One output column: a probe's quantity (one component of a vector) or a gauge's level."""

    sensor: str  # the probe's or gauge's (safe) name
    quantity: str  # pressure, velocity, speed, density, level
    component: int  # -1 for a scalar
    unit: str

    @property
    def header(self) -> str:
        comp = f"_{AXES[self.component]}" if self.component >= 0 else ""
        return f"{self.sensor}_{self.quantity}{comp}_{self.unit}"


class SensorSet:
    """The scene's probes and gauges for one simulation; :meth:`sample` gives one row per kind.

    ``probes``: dicts with name, point, quantity (a list), optional rate (Hz) or every (steps);
    ``gauges``: name, start, end, rate/every (scenes/scene.py validates them).
    """

    def __init__(self, dim: int, probes: list[dict], gauges: list[dict]):
        self.dim = dim
        self.probes = [dict(p, quantity=[p["quantity"]] if isinstance(p["quantity"], str) else list(p["quantity"]))
                       for p in probes]
        self.gauges = [dict(g) for g in gauges]
        for p in self.probes:
            for q in p["quantity"]:
                check_quantity(q)
        self.probe_columns: list[Column] = []
        self._probe_slots: list[tuple[int, str, int]] = []  # (probe index, quantity, first column)
        for i, p in enumerate(self.probes):
            for q in p["quantity"]:
                self._probe_slots.append((i, q, len(self.probe_columns)))
                comps = range(dim) if q in VECTOR_QUANTITIES else [-1]
                self.probe_columns += [Column(p["name"], q, c, UNITS[q]) for c in comps]
        self.gauge_columns = [Column(g["name"], "level", -1, LEVEL_UNIT) for g in self.gauges]

    @classmethod
    def from_scene(cls, scene) -> "SensorSet | None":
        """The scene's sensors, or None if it has none."""
        probes, gauges = getattr(scene, "probes", []), getattr(scene, "gauges", [])
        return cls(scene.dim, probes, gauges) if probes or gauges else None

    def sample(self, sim, prev_time: float | None) -> tuple[list | None, list | None]:
        """(probe row, gauge row) for the current state: one value per column (NaN: invalid, None: that
        sensor is not due at this step); a row is None where no sensor of its kind is due."""
        step, time = sim.state.step, sim.state.time
        prow = grow = None
        due_p = [i for i, p in enumerate(self.probes) if _due(p, step, time, prev_time)]
        if due_p:
            prow = [None] * len(self.probe_columns)
            due = set(due_p)
            by_q: dict[str, list[tuple[int, int]]] = {}
            for i, q, col in self._probe_slots:
                if i in due:
                    by_q.setdefault(q, []).append((i, col))
            for q, slots in by_q.items():
                pts = np.array([self.probes[i]["point"] for i, _ in slots], dtype=np.float64)
                vals = probe(sim, pts, q)
                for (_, col), v in zip(slots, vals):
                    if np.ndim(v):
                        prow[col:col + len(v)] = [float(c) for c in v]
                    else:
                        prow[col] = float(v)
        due_g = [i for i, g in enumerate(self.gauges) if _due(g, step, time, prev_time)]
        if due_g:
            grow = [None] * len(self.gauges)
            lines = np.array([[self.gauges[i]["start"], self.gauges[i]["end"]] for i in due_g], dtype=np.float64)
            for i, v in zip(due_g, water_level(sim, lines)):
                grow[i] = float(v)
        return prow, grow
