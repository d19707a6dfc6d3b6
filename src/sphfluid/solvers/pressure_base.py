"""What the boundary-particle solvers (wcsph, pcisph, dfsph, deltasph) share: Akinci 2012 boundary
particles, the cubic spline / Wendland kernels, the non-pressure forces, the adaptive
time step, periodic axes, and the advection with its last-resort clamp.

Each solver module implements its own pressure recipe in ``step``; this base class only
holds the pieces (one interface, the solver swapped by instance).

Adaptive time step (:meth:`ParticleSolver.time_step`), h the support radius:

    dt = min(time_step, cfl_number h / v_max, 0.125 (h/2)^2 / nu, capillary limit, solver limits, ramp)

where v_max is the largest particle speed plus |g| time_step (the speed it may gain in
the step), and (h/2) stands for the smoothing length of the viscous limit of Morris,
Fox & Zhu 1997. The ``time_step`` parameter is the upper bound. The ramp: the first step
takes time_step / 10, each later one at most 1.5 times the last, and a step whose pressure
solve hit its iteration limit makes the next one 0.9 times as long (an iterative solver
carries a column's weight one particle layer per sweep, so a tall column released from rest
needs many sweeps in its first steps; halving instead made a tall tank erupt, because the
compression a capped solve leaves must then be removed within an ever shorter step). In
pcisph and dfsph the next step also follows the density solve's iteration count: at most
sqrt(30 / iterations) times the last, within [0.9, 1.5] (TARGET_ITERATIONS), which holds
fluid at rest, where the speed sets no limit, at a step its solve can carry.
With ``csf_surface_tension`` the capillary limit is dt <= 0.025 sqrt(rho0 dx^3 / sigma).

Surface tension is Akinci, Akinci & Teschner 2013 [AAT13]. Its coefficient gamma is set
from the physical surface tension sigma (parameter ``surface_tension``, N/m) through the
mean-field relation for a pair force u'(r) = gamma m^2 C(r) between particles of number
density n = rho0 / m (docs/solvers.md):

    3D: sigma = (pi/8) rho0^2 gamma int_0^h C(r) r^4 dr
    2D: sigma = (1/3)  rho0^2 gamma int_0^h C(r) r^3 dr
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..boundary.akinci2012 import BoundaryPairs, BoundaryParticles, make_boundary
from ..indexing import DIM_TAGS
from ..params import Param, declare
from ..physics.csf import colour_gradient_pass, curvature_pass, force_pass
from ..physics.kernels_cubic import CUBIC, WENDLAND, SplineKernel, adhesion_norm, cohesion_moment, cohesion_norm
from ..physics.sph_passes import (advect_pass, boundary_density_pass, density_pass, max_speed, nonpressure_pass,
                                  normals_pass)
from .base import InstabilityDetected, Solver, StepStats, density_errors, gravity3, guard_check

PARTICLE_SOLVERS = ("wcsph", "pcisph", "dfsph", "deltasph")

declare(
    Param("cfl_number", "1", 0.2, 0.01, 1.0,
          "CFL number lambda of the adaptive step: dt <= lambda h / v_max (h the support radius); "
          "time_step is the upper bound.", symbol="lambda", solvers=PARTICLE_SOLVERS, group="time"),
    Param("boundary_viscosity", "1", 1.0, 0.0, 10.0,
          "Wall friction: the fluid viscosity acts against the boundary particles (at rest) times this factor "
          "(1: no-slip, 0: free slip).", symbol="mu_b/mu", solvers=PARTICLE_SOLVERS, group="boundary"),
    Param("wendland_kernel", "", False, 0.0, 1.0,
          "Use the Wendland C2 kernel instead of the cubic spline (both on the support radius h).",
          kind="bool", solvers=PARTICLE_SOLVERS, rebuild=True, group="numerics"),
    Param("adhesion", "1", 0.0, 0.0, 100.0,
          "Adhesion to walls and obstacles (Akinci et al. 2013) as a multiple of the cohesion "
          "coefficient (0: none).", symbol="beta/gamma", solvers=PARTICLE_SOLVERS, group="fluid"),
    Param("csf_surface_tension", "", False, 0.0, 1.0,
          "Surface tension as the continuum surface force sigma kappa grad c (Brackbill et al. 1992, in SPH "
          "Morris 2000; physics/csf.py), whose pressure jump is sigma kappa, instead of the cohesion and "
          "curvature forces of Akinci et al. 2013 (off, the default).",
          kind="bool", solvers=PARTICLE_SOLVERS, group="fluid"),
)

# The declared defaults (params.py) are water's, for these solvers: the viscosity of water at
# 20 C, 1.0e-3 Pa s (CRC Handbook), and time_step = 2 ms as the bound of the CFL step. Moving
# water in 2D is held below ~1 ms by the CFL limit anyway; in 3D at the library's dx = 25 mm the
# bound sets the pace (the 3D dam break to 0.5 s: 9.1 / 5.8 / 4.7 s wall at 1 / 2 / 2.5 ms), and
# fluid at rest is held by TARGET_ITERATIONS (below). 2.5 ms was not taken: on the coarse 3D
# obstacle course of tests/invariants/test_solvers.py (dx = 3 cm) DFSPH's last-resort clamp then acts (10
# times in 164 steps; never up to 2 ms). muller2003 declares its own (solvers/muller2003.py).

# The iterative solvers' guard: a particle compressed by more than this means the pressure solve
# no longer holds the fluid. Measured (2D): a drop's impact peaks at 9-14 % (dx = 8 mm, DFSPH);
# PCISPH on a 1 cm pool at rest with time_step 10 ms passes 30 % at step 32 and then explodes,
# the CFL step shrinking towards 1e-6 s instead of stopping, as DFSPH did at 5 ms (dx = 8 mm)
# before its step followed the iteration count (TARGET_ITERATIONS).
DENSITY_COLLAPSE = 0.3
CAPILLARY_LIMIT = 0.025  # dt <= this * sqrt(rho0 dx^3 / sigma) with csf_surface_tension (time_step)
RAMP_START = 0.1  # first step: this fraction of time_step
RAMP_GROWTH = 1.5  # later steps: at most this times the last
# after a solve that hit its iteration limit: at most this times the last step. Only a gentle cut:
# the compression an unconverged solve leaves in the positions must be removed by the next step,
# with a stiffness ~ error / dt^2 and velocities ~ error * depth / dt, so halving dt step after step
# (0.5, as before) made a tall tank at rest erupt (H/dx = 80: 0.07 m/s -> 1.6 m/s in six halvings,
# 3.8 m/s by t = 0.05 s); with 0.9 it stays below 0.15 m/s (H/dx = 80) and 0.23 m/s (120) in its
# first 0.3 s and settles. tests/invariants/test_solvers.py test_tall_tank_released_from_rest_does_not_erupt
RAMP_UNCONVERGED = 0.9
# The iterative solvers' step also follows their density solve's iteration count, which grows as
# dt^2 for fluid at rest (gravity compresses it by g dt^2 a step and the solve must undo that):
# the next step may grow or shrink by sqrt(TARGET_ITERATIONS / iterations), within [0.9, 1.5],
# so it settles where the solve takes ~30 iterations. Measured (DFSPH, 0.3 m pool at rest, 2D,
# dx = 8 mm, 1 s): without it 11.7 / 41 / 82 iterations at time_step 1 / 2 / 3 ms and an
# explosion at 5 ms; with it the pool at time_step 5 ms runs at ~2 ms (34.7 iterations, 7.2 s
# wall against 6.2 s at 1 ms). Moving water is CFL-limited long before (the DFSPH bench: the same
# 649 steps with and without it). Shrinking faster than 0.9 a step is what RAMP_UNCONVERGED avoids.
TARGET_ITERATIONS = 30

#: smallest neighbour count (fluid + boundary) for the DFSPH divergence solve, per dimension
#: (SPlisHSPlasH's choice): particles with fewer sit at the free surface and are left alone.
MIN_NEIGHBOURS = {2: 7, 3: 20}


def _empty(*shape, dtype=np.float64) -> np.ndarray:
    return np.zeros(shape, dtype=dtype)


@dataclass(eq=False)
class BoundarySums:
    """The fluid particles' sums over their boundary neighbours b (boundary/akinci2012.py
    ``boundary_sums_range``), n the fluid particles. Written by the density pass
    (:meth:`ParticleSolver.compute_density`; deltasph: its boundary pass); the arrays are the
    solver's work buffers, overwritten by the next step's pass.

    * ``gb`` (n, 3) float64, 1/m: sum_b V_b grad W_ib (third column 0 in 2D). Read by DFSPH's
      residuals and pressure apply, PCISPH's pressure apply, the CSF colour gradient, particle
      shifting (physics/shifting.py, after the step).
    * ``bvisc`` (n,) float64, 1/m^2: sum_b V_b (x_ib . grad W_ib) / (r^2 + 0.01 h^2), the wall's
      viscous weight. Read by the non-pressure pass.
    * ``badh`` (n, 3) float64, m^dim times the adhesion kernel's unit: sum_b V_b A(r) x_ib / r, the adhesion sum (0 without adhesion).
      Read by the non-pressure pass.
    * ``bcount`` (n,) int32: boundary neighbours of i. Read by ``BoundaryPairs.take`` (inside
      the density pass) to lay out the fluid-major pairs.
    * ``ncount`` (n,) int32: fluid + boundary neighbours of i (empty in deltasph, whose pass does
      not count them). Read by DFSPH's divergence residual (the free-surface test, MIN_NEIGHBOURS).
    """

    gb: np.ndarray = field(default_factory=lambda: _empty(0, 3))
    bvisc: np.ndarray = field(default_factory=lambda: _empty(0))
    badh: np.ndarray = field(default_factory=lambda: _empty(0, 3))
    bcount: np.ndarray = field(default_factory=lambda: _empty(0, dtype=np.int32))
    ncount: np.ndarray = field(default_factory=lambda: _empty(0, dtype=np.int32))


@dataclass(eq=False)
class PairCache:
    """The fluid pairs' cache written by the density pass with ``factor`` (physics/sph_passes.py
    ``density_pass``): pair p = pair_start[i] + t of particle i, its t-th neighbour. Read by the
    pressure sweeps (DFSPH, PCISPH: ``pf``), the normals and the viscosity of the non-pressure
    pass (``pf``, ``pv``) while the positions are those it was computed for (:meth:`valid_for`).

    * ``pair_start`` (n + 1,) int64: the first pair of each particle (a prefix sum of nbr_count).
    * ``pidx`` (capacity,) int32: the neighbour j of pair p.
    * ``pf`` (capacity, dim) float32, 1/m: V_j grad W_ij (V_j = m_j / rho0).
    * ``pv`` (capacity,) float32, kg/m^(dim+2): m_j (x_ij . grad W_ij) / (r^2 + 0.01 h^2), the viscous
      weight of [MFZ97] eq. (8).
    * ``x``, ``step``: the position array (by identity) and the state's step count the cache
      holds for; a later step or new positions make it stale.
    """

    pair_start: np.ndarray
    pidx: np.ndarray
    pf: np.ndarray
    pv: np.ndarray
    x: np.ndarray
    step: int

    def valid_for(self, state) -> bool:
        """Whether the cache holds for the state's current positions (same array, same step)."""
        return self.x is state.x and self.step == state.step


@dataclass(eq=False)
class StepData:
    """What one step's density pass (:meth:`ParticleSolver.compute_density`) computes and the
    step's later passes read; returned by it and passed to them, and kept as
    ``ParticleSolver.step_data`` (the last one: particle shifting reads ``sums.gb`` after the step).

    * ``sums``: the boundary sums (:class:`BoundarySums`).
    * ``rho_b`` (n_b,) float64, 1: the boundary particles' densities over rho0, self_density_b +
      sum_f V_f W_bf, written by ``boundary_setup``; read by WCSPH (their Tait pressure), PCISPH's
      and DFSPH's boundary residuals.
    * ``alpha`` (n,) float64, m^2: DFSPH's factor 1 / (|sum_j V_j grad W_ij|^2 + sum_j |V_j grad
      W_ij|^2) [BK17 eq. (11)] with ``factor``, else None; read by DFSPH's residuals.
    * ``pairs``: the pair cache (:class:`PairCache`) with ``factor``, else None (the non-pressure
      pass then evaluates the kernels from the positions).
    """

    sums: BoundarySums = field(default_factory=BoundarySums)
    rho_b: np.ndarray = field(default_factory=lambda: _empty(0))
    alpha: np.ndarray | None = None
    pairs: PairCache | None = None


class ParticleSolver(Solver):
    """Shared machinery; subclasses implement ``step`` (and may extend ``time_step``)."""

    adaptive_step = True  # dt = min(time_step, CFL, ...): see time_step
    supports_periodic = True
    guards_density = False  # the iterative solvers (pcisph, dfsph) stop at DENSITY_COLLAPSE

    def __init__(self, geometry, dim: int):
        super().__init__(geometry, dim)
        self.period = np.zeros(3)
        self.dim_tag = DIM_TAGS[dim]  # the pair loops' compile-time dimension (sphfluid/indexing.py)
        self.boundary: BoundaryParticles | None = None
        self._bkey = None
        self._kern: SplineKernel | None = None
        self._work: dict[str, np.ndarray] = {}
        self._dt_key = None
        self._dt = 0.0
        self.last_accel_max = 0.0
        self.pairs = BoundaryPairs()
        self._last_dt = 0.0
        self._unconverged = False
        self._iterations = 0
        # the last density pass's results (compute_density); empty until the first
        self.step_data = StepData()
        # lattice sums cached per (h, kernel kind, spacing): laplacian_normalisation, lattice_gradient_sum
        self._lap_key: tuple | None = None
        self._lap = 0.0
        self._lgs_key: tuple | None = None
        self._lgs = 0.0

    # --- configuration ------------------------------------------------------------------
    def set_periodic(self, axes) -> None:
        """Make the given axes (indices) periodic: no walls there, minimum-image distances."""
        self.period = np.zeros(3)
        for d in axes:
            self.period[d] = float(self.geometry.upper[d] - self.geometry.lower[d])
        self._bkey = None

    @property
    def periodic_axes(self) -> tuple[int, ...]:
        return tuple(d for d in range(self.dim) if self.period[d] > 0.0)

    def interpolation_kernel(self, params) -> SplineKernel:
        return self.kernel(params)

    def boundary_gradient(self, state) -> np.ndarray | None:
        """sum_b V_b grad W_ib of the last density pass (``step_data.sums.gb``)."""
        return self.step_data.sums.gb

    @property
    def boundary_count(self) -> int:
        return 0 if self.boundary is None else self.boundary.n

    def kernel(self, params) -> SplineKernel:
        kind = WENDLAND if params.wendland_kernel else CUBIC
        h = params.support_radius
        if self._kern is None or self._kern.h != h or self._kern.kind != kind:
            self._kern = SplineKernel.make(kind, self.dim, h)
        return self._kern

    def ensure_boundary(self, params) -> BoundaryParticles:
        kern = self.kernel(params)
        key = (kern.h, kern.kind, params.particle_spacing, tuple(self.period))
        if self._bkey != key:
            periodic = self.period[: self.dim] > 0.0
            self.boundary = make_boundary(self.geometry, params.particle_spacing, kern.h, kern.kind, periodic)
            self._bkey = key
        return self.boundary

    def prepare(self, state, params) -> None:
        self.ensure_boundary(params)
        self._dt_key = None

    def particle_mass(self, params) -> float:
        """Mass that gives rest density to a particle inside a full lattice of the spacing.

        sum_j W_ij over a square/cubic lattice is not exactly 1 / dx^dim (the cubic spline
        with h = 2 dx is a few per cent off), so m = rho0 dx^dim would start the fluid
        out of equilibrium; calibrating m to the lattice sum makes the block start at rest.
        """
        dx = params.particle_spacing
        kern = self.kernel(params)
        m = int(math.ceil(kern.h / dx)) + 1
        axis = np.arange(-m, m + 1) * dx
        sites = np.stack(np.meshgrid(*([axis] * self.dim), indexing="ij"), -1).reshape(-1, self.dim)
        wsum = float(np.sum(kern.W(np.linalg.norm(sites, axis=1))))
        return params.rest_density / wsum

    def laplacian_normalisation(self, params) -> float:
        """-sum_j V_j (W'(r)/r) y_j^2 r^2 / (r^2 + 0.01 h^2) over a full lattice: the factor by which
        the viscous term of Morris et al. 1997 (eq. (8)) misses the exact Laplacian of y^2 on the
        particle lattice (cubic spline, h = 2 dx: 0.980 in 2D, 0.992 in 3D; Wendland C2: 0.910,
        0.922). The viscosity is divided by it, so that a lattice carries exactly the stress of
        the fluid's viscosity (the Poiseuille validation depends on it at the 2 % level)."""
        dx = params.particle_spacing
        kern = self.kernel(params)
        key = (kern.h, kern.kind, dx)
        if self._lap_key != key:
            m = int(math.ceil(kern.h / dx)) + 1
            axis = np.arange(-m, m + 1) * dx
            sites = np.stack(np.meshgrid(*([axis] * self.dim), indexing="ij"), -1).reshape(-1, self.dim)
            r = np.linalg.norm(sites, axis=1)
            sites, r = sites[r > 0], r[r > 0]
            vol = self.particle_mass(params) / params.rest_density
            f = kern.dW(r) / r
            r2 = r * r
            total = -float(np.sum(vol * f * sites[:, 1] ** 2 * r2 / (r2 + 0.01 * kern.h ** 2)))
            self._lap_key, self._lap = key, total
        return self._lap

    def lattice_gradient_sum(self, params) -> float:
        """sum_j |V grad W_ij|^2 over a full lattice of the spacing (1/m^2): the scale of DFSPH's 1/alpha."""
        dx = params.particle_spacing
        kern = self.kernel(params)
        key = (kern.h, kern.kind, dx)
        if self._lgs_key != key:
            m = int(math.ceil(kern.h / dx)) + 1
            axis = np.arange(-m, m + 1) * dx
            sites = np.stack(np.meshgrid(*([axis] * self.dim), indexing="ij"), -1).reshape(-1, self.dim)
            g = kern.grad(sites) * self.particle_mass(params) / params.rest_density
            self._lgs_key, self._lgs = key, float(np.sum(g * g))
        return self._lgs

    # --- work arrays (solver-owned, not part of the state; new state values use scratch/commit) -----
    def buf(self, name: str, n: int, width: int = 1, dtype=np.float64) -> np.ndarray:
        shape = (n,) if width == 1 else (n, width)
        arr = self._work.get(name)
        if arr is None or arr.shape != shape or arr.dtype != dtype:
            arr = np.zeros(shape, dtype=dtype)
            self._work[name] = arr
        return arr

    # --- shared passes ------------------------------------------------------------------------------
    def surface_tension_coefficients(self, params) -> tuple[float, float, float, float]:
        """(gamma, cohesion constant, beta, adhesion constant) of [AAT13] for sigma = surface_tension."""
        sigma = params.surface_tension
        h = params.support_radius
        if sigma <= 0.0:
            return 0.0, 0.0, 0.0, 0.0
        moment = cohesion_moment(self.dim, h)
        rho0 = params.rest_density
        if self.dim == 3:
            gamma = 8.0 * sigma / (math.pi * rho0 * rho0 * moment)
        else:
            gamma = 3.0 * sigma / (rho0 * rho0 * moment)
        beta = params.adhesion * gamma
        if params.csf_surface_tension:
            gamma = 0.0  # no cohesion: the CSF force instead; adhesion keeps [AAT13]'s scale
        return gamma, cohesion_norm(self.dim, h), beta, adhesion_norm(self.dim, h) if beta > 0 else 0.0

    def boundary_sum_buffers(self, n: int) -> BoundarySums:
        """The work buffers of the boundary sums of n particles (their values are the last pass's)."""
        return BoundarySums(self.buf("gb", n, 3), self.buf("bvisc", n), self.buf("badh", n, 3),
                            self.buf("bcount", n, 1, np.int32), self.buf("ncount", n, 1, np.int32))

    def compute_density(self, state, neighbors, params, factor: bool = False, rho=None, alpha=None) -> StepData:
        """Density by summation with the boundary contribution (into ``rho``, default the state's),
        the per-particle boundary sums, the boundary particles' densities, and with ``factor``
        DFSPH's alpha (into ``alpha``) and the pair cache of V_j grad W_ij. Returns them as a
        :class:`StepData` (also kept as ``self.step_data``)."""
        n = state.n
        rho = state.rho if rho is None else rho
        b = self.ensure_boundary(params)
        kern = self.kernel(params)
        _, _, beta, c_adh = self.surface_tension_coefficients(params)
        sums = self.boundary_sum_buffers(n)
        cache = None
        if factor:
            alpha = self.buf("alpha", n) if alpha is None else alpha
            pair_start = self.buf("pair_start", n + 1, 1, np.int64)
            np.cumsum(neighbors.nbr_count, out=pair_start[1:])
            npairs = int(pair_start[-1])
            if self._work.get("pidx") is None or self._work["pidx"].shape[0] < npairs or \
                    self._work["pf"].shape[1] != self.dim:
                cap = int(npairs * 1.2) + 16
                self._work["pidx"] = np.zeros(cap, dtype=np.int32)
                self._work["pf"] = np.zeros((cap, self.dim), dtype=np.float32)
                self._work["pv"] = np.zeros(cap, dtype=np.float32)
            pidx, pf, pv = self._work["pidx"], self._work["pf"], self._work["pv"]
            density_pass(state.x, state.mass, neighbors.nbr, neighbors.nbr_count, self.period, kern,
                         params.rest_density, b, self.pairs, c_adh if beta > 0 else 0.0, rho, sums.gb, sums.bvisc,
                         sums.badh, sums.bcount, sums.ncount, self.buf("bsw", n), alpha, pair_start,
                         pidx, pf, 0.1 * self.lattice_gradient_sum(params), pv)
            # the viscous pair weights hold for these positions (until the state's step changes)
            cache = PairCache(pair_start, pidx, pf, pv, state.x, state.step)
        else:
            alpha = None
            density_pass(state.x, state.mass, neighbors.nbr, neighbors.nbr_count, self.period, kern,
                         params.rest_density, b, self.pairs, c_adh if beta > 0 else 0.0, rho, sums.gb, sums.bvisc,
                         sums.badh, sums.bcount, sums.ncount, self.buf("bsw", n))
        # the boundary particles' own densities (their pressure, boundary/akinci2012.py); the pairs
        # were recorded by the density pass
        data = StepData(sums, self.buf("rho_b", b.n), alpha, cache)
        self.step_data = data
        self.boundary_setup(state, params, data)
        return data

    def boundary_setup(self, state, params, data: StepData) -> None:
        """The passes over the boundary particles after the density pass: the boundary-major copy of the
        pairs' gradients (BoundaryPairs.bf_g) and the boundary particles' densities ``data.rho_b``."""
        self.pairs.boundary_major()
        boundary_density_pass(self.pairs, self.boundary, state.mass, params.rest_density, data.rho_b)

    def nonpressure_accelerations(self, state, neighbors, params, rho, v, forcing, out, data: StepData) -> None:
        """Gravity, viscosity (fluid and walls), surface tension ([AAT13], or with csf_surface_tension the
        continuum surface force of physics/csf.py), adhesion, push/pull into ``out``; ``data``: this
        step's density pass (its boundary sums, and its pair cache where it holds for the positions)."""
        kern = self.kernel(params)
        gamma, c_coh, beta, _ = self.surface_tension_coefficients(params)
        normals = self.buf("normals", state.n, 3)
        mu = params.viscosity / self.laplacian_normalisation(params) if params.viscosity > 0 else 0.0
        sums = data.sums
        # the pair cache of this step's density pass, if the positions are still those
        cached = data.pairs
        fresh = cached is not None and cached.valid_for(state)
        pair_cache = (cached.pair_start, cached.pidx, cached.pv) if fresh else None
        if gamma > 0.0:
            normals_pass(state.x, state.mass, rho, neighbors.nbr, neighbors.nbr_count, self.period, kern, normals,
                         (cached.pair_start, cached.pidx, cached.pf) if fresh else None, params.rest_density)
        nonpressure_pass(state.x, v, state.mass, rho, neighbors.nbr, neighbors.nbr_count, self.period, kern,
                         params.rest_density, mu, mu * params.boundary_viscosity,
                         sums.bvisc, normals, gamma, c_coh, sums.badh, beta, gravity3(params),
                         forcing.packed(params.interaction_radius, params.interaction_strength), out, pair_cache)
        if params.csf_surface_tension and params.surface_tension > 0.0:
            # continuum surface force (physics/csf.py); the walls count as fluid in the colour (sums.gb)
            grad_c = self.buf("csf_grad_c", state.n, 3)
            curvature = self.buf("csf_curvature", state.n)
            colour_gradient_pass(state.x, state.mass, params.rest_density, neighbors.nbr, neighbors.nbr_count,
                                 self.period, kern, sums.gb, grad_c)
            surface_delta = self.buf("csf_delta", state.n)
            curvature_pass(state.x, state.mass, params.rest_density, neighbors.nbr, neighbors.nbr_count, self.period,
                           kern, grad_c, curvature, surface_delta)
            force_pass(params.rest_density, grad_c, curvature, surface_delta, params.surface_tension, out)

    def finish(self, state, params, dt, rho, v_new, stats: StepStats, x_from=None, **fields) -> StepStats:
        """x_new = x_from + dt v_new (x_from: the state's positions unless given), clamp, guard;
        then commit x, v, rho and ``fields``.

        Nothing of the state changes before the guard has passed (base.Solver.commit).
        """
        x_new = self.scratch("x", state.x)
        x_from = state.x if x_from is None else x_from
        vmax2, non_finite, clamped = advect_pass(x_from, v_new, dt, self.period, self.geometry, params.restitution,
                                                 x_new)
        stats.max_speed = math.sqrt(vmax2)
        stats.non_finite = non_finite
        stats.extra["clamped"] = int(clamped)
        emax, eavg = density_errors(rho, params.rest_density)
        stats.density_error_max = emax
        stats.density_error_avg = eavg
        guard_check(stats, dt, params.support_radius, params.guard_cfl)
        if self.guards_density and emax > DENSITY_COLLAPSE:
            raise InstabilityDetected(
                stats, f"a particle is compressed by {100 * emax:.0f} % (the guard stops at "
                       f"{100 * DENSITY_COLLAPSE:.0f} %): the pressure solve no longer holds the fluid",
                advice=f"time_step = {params.time_step:g} s lets the fluid compress faster than the pressure solve "
                       f"undoes it at particle_spacing = {params.particle_spacing:g} m; use time_step <= "
                       f"{params.time_step / 2:.2g} s")
        self.commit(state, x=x_new, v=v_new, rho=rho, **fields)
        return stats

    # --- time step ----------------------------------------------------------------------------------
    def extra_time_step_limit(self, state, params) -> float:
        return math.inf

    def time_step(self, state, params) -> float:
        key = (id(state.v), state.step, state.time, params.version)
        if key == self._dt_key:
            return self._dt
        h = params.support_radius
        g = float(np.linalg.norm(gravity3(params)))
        vmax = max_speed(state.v) + g * params.time_step
        dt = params.time_step
        if vmax > 0.0 and math.isfinite(vmax):  # a non-finite speed is the guard's to report, not a zero step
            dt = min(dt, params.cfl_number * h / vmax)
        nu = params.viscosity / params.rest_density
        if nu > 0.0:
            dt = min(dt, 0.125 * (0.5 * h) ** 2 / nu)
        if params.csf_surface_tension and params.surface_tension > 0.0:
            # capillary limit of the CSF force: measured on the square droplet (validation/droplet.py,
            # mu = 3 Pa s), stable below ~0.025 sqrt(rho0 dx^3 / sigma), 16x stricter than
            # Brackbill et al.'s capillary-wave bound sqrt(rho dx^3 / (2 pi sigma))
            dx = params.particle_spacing
            dt = min(dt, CAPILLARY_LIMIT * math.sqrt(params.rest_density * dx ** 3 / params.surface_tension))
        dt = min(dt, self.extra_time_step_limit(state, params))
        prev = self._last_dt if state.step > 0 else 0.0
        if prev > 0.0:
            factor = RAMP_UNCONVERGED if self._unconverged else RAMP_GROWTH
            if self._iterations > 0:  # the iterative solvers (note_step)
                factor = min(factor, max(RAMP_UNCONVERGED, math.sqrt(TARGET_ITERATIONS / self._iterations)))
            dt = min(dt, factor * prev)
        else:
            dt = min(dt, RAMP_START * params.time_step)
        self._dt_key, self._dt = key, dt
        return dt

    def carried_state(self) -> dict[str, np.ndarray]:
        """The time-step ramp and the last largest acceleration (checkpoints, base.Solver)."""
        return {"last_dt": np.float64(self._last_dt), "unconverged": np.bool_(self._unconverged),
                "last_iterations": np.int64(self._iterations), "last_accel_max": np.float64(self.last_accel_max)}

    def restore_carried_state(self, saved: dict[str, np.ndarray]) -> None:
        self._last_dt = float(saved.get("last_dt", 0.0))
        self._unconverged = bool(saved.get("unconverged", False))
        self._iterations = int(saved.get("last_iterations", 0))
        self.last_accel_max = float(saved.get("last_accel_max", 0.0))
        self._dt_key = None

    def shortened_step(self, dt: float, dt_free: float) -> None:
        """The step just taken was shortened from ``dt_free`` (Simulation.step: to land on a frame
        or the end time): the ramp grows from the step this solver chose, so landing on a time
        does not throttle the steps after it."""
        self._last_dt = dt_free

    def note_step(self, dt: float, converged: bool, iterations: int = 0) -> None:
        """Record the step just taken, for the ramp of :meth:`time_step` (``iterations``: of the
        density solve, which the next step follows; 0 for solvers without one)."""
        self._last_dt = dt
        self._unconverged = not converged
        self._iterations = iterations
