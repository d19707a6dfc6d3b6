"""dfsph: Divergence-Free SPH, Bender & Koschier 2015/2017 [BK15, BK17].

J. Bender, D. Koschier. Divergence-Free Smoothed Particle Hydrodynamics. Proc. ACM
SIGGRAPH/Eurographics Symposium on Computer Animation (SCA), 147-155, 2015. [BK15]
J. Bender, D. Koschier. Divergence-Free SPH for Incompressible and Viscous Fluids.
IEEE Transactions on Visualization and Computer Graphics 23(3), 1193-1206, 2017. [BK17]

Two implicit pressure solves per step, both Jacobi-style iterations that move velocities
only (positions change once, at the end):

* the divergence-free solve [BK17 Algorithm 2] drives D rho / D t to zero;
* the constant-density solve [BK17 Algorithm 3] drives the predicted density to rho0.

Both use the same factor alpha_i [BK17 eq. (11)] and the same symmetric pressure
acceleration [BK17 eq. (8) and the one before it]

    a_i = - sum_j V_j (kappa_i + kappa_j) grad W_ij - sum_b V_b (kappa_i grad W_ib + kappa_b G_ib)

with rest volumes V_j = m_j / rho0 and the boundary volumes V_b of Akinci et al. 2012. Each
boundary particle b next to the fluid has its own density rho_b and a push-only density
constraint (kappa_b >= 0), solved together with the fluid's in both solves
(boundary/particles.py explains why); G_ib is its gradient, the same in its measurement,
in alpha_b and in its push, so each solve is a symmetric projection that never adds kinetic
energy (the force is -kappa times the constraints' velocity gradient). There are no explicit
boundary-pressure forces.

* density solve: G_ib = grad W_ib (radial): the positional constraint that holds the fluid
  lattice against the walls (a tank at rest);
* divergence solve: G_ib = n_b (n_b . grad W_ib), projected onto the wall normal of the
  domain walls (:func:`_bnd_setup_range`; radial at the box's edges and corners and on
  obstacles). Radial, a push-only constraint at the velocity level sees fluid sliding along
  the wall approach the boundary particles ahead of it and pushes it back, while those
  behind it cannot pull: friction at the particle scale (2D dam break: residual height at
  the wall off by 0.061; a layer sliding on a floor lost 6.3 % of its speed in 0.15 s).
  Projected in both solves, the tank's bottom layers lose their lattice and its pressure
  profile drifts; projected in the divergence solve only, the dam-break height error is
  0.044 and the tank is as good as before (docs/solvers.md, "The boundary").

Because the boundary is static, sum_b V_b grad W_ib is a per-particle vector computed once a
step, and the iterations read a cache of V_j grad W_ij per neighbour pair instead of
evaluating the kernel again (like SPlisHSPlasH's precomputed values).

Units: kappa is pressure over rest density (m^2/s^2), so p_i = rho0 kappa_i, which is
what ``state.p`` holds after a step. Warm starts [BK17 sec. 4]: the constant-density solve
starts from half the previous kappa (where the particle is compressed); the divergence
solve from half the previous kappa_v rescaled by the step ratio, as in SPlisHSPlasH.

Iteration counts and errors go to :class:`StepStats`: ``iterations`` (both solves),
``density_error_*`` (compression of the summed density at the start of the step, i.e.
the result of the previous step), and in ``extra`` the solves' own residuals.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba as nb
import numpy as np

from .. import parallel
from ..indexing import U
from ..params import Param, declare
from ..physics.sph_passes import pair_divergence
from ..physics.sph_passes import pressure_velocity_range as _apply_range
from .base import StepStats
from .pressure_base import MIN_NEIGHBOURS, ParticleSolver, StepData

declare(
    Param("dfsph_density_tolerance", "%", 0.05, 1e-4, 10.0,
          "DFSPH constant-density solve: iterate until the average compression (rho*/rho0 - 1) is below this.",
          symbol="eta", solvers=("dfsph",), log=True, group="solver"),
    Param("dfsph_divergence_tolerance", "%", 0.1, 1e-4, 10.0,
          "DFSPH divergence solve: iterate until the average density change over one step is below this.",
          symbol="eta_v", solvers=("dfsph",), log=True, group="solver"),
    Param("dfsph_max_density_tolerance", "%", 0.0, 0.0, 100.0,
          "DFSPH constant-density solve: also iterate until the largest compression is below this (0: average only, "
          "as BK17).", symbol="eta_max", solvers=("dfsph",), log=False, group="solver"),
    Param("dfsph_max_iterations", "1", 100, 1, 10000,
          "Upper bound on the iterations of each DFSPH solve.", kind="int", solvers=("dfsph",), group="solver"),
    Param("dfsph_divergence_solver", "", True, 0.0, 1.0,
          "Run the divergence-free solve (BK17 Algorithm 2); off: constant-density solve only.",
          kind="bool", solvers=("dfsph",), group="solver"),
    Param("dfsph_free_surface", "", True, 0.0, 1.0,
          "DFSPH: correct compression only (free-surface flows, the default); off: expansion too, for confined "
          "or periodic flows whose pressure goes below the mean (e.g. the Taylor-Green vortex).",
          kind="bool", solvers=("dfsph",), group="solver"),
    Param("dfsph_warm_start", "", True, 0.0, 1.0,
          "Start both solves from half the previous step's stiffness (BK17 sec. 4).",
          kind="bool", solvers=("dfsph",), group="solver"),
)

MIN_DENSITY_ITERATIONS = 2  # as SPlisHSPlasH: at least two Jacobi sweeps of the density solve
MIN_DIVERGENCE_ITERATIONS = 1
# Jacobi relaxation when expansion is corrected too: the clamp of the free-surface mode keeps the
# plain Jacobi sweep stable, the two-sided system needs omega = 0.5 (as IISPH uses)
CONFINED_RELAXATION = 0.5
WARM_START_FACTOR = 0.5  # SPlisHSPlasH's choice; 0.9 and 1.0 keep over-pressure alive and a tank at rest erupts (measured)


# --- the Numba passes (all read the pair cache of physics/sph_passes.py: pf[p] = V_j grad W_ij) ------

@nb.njit(inline="always", fastmath=True, cache=True)
def _velocity_divergence(i, vf, gb, pair_start, pidx, gf, nd):
    """v_i . sum_b V_b grad W_ib + sum_j V_j (v_i - v_j) . grad W_ij (flat views, nd the dimension)."""
    u = U(nd) * U(i)
    s = vf[u] * gb[i, 0] + vf[u + U(1)] * gb[i, 1]
    if nd == 3:
        s += vf[u + U(2)] * gb[i, 2]
    return s + pair_divergence(i, vf, pair_start, pidx, gf, nd)


@nb.njit(nogil=True, fastmath=True, cache=True)
def _divergence_range(v, pair_start, pidx, pf, gb, alpha, ncount, min_nb, clamp, dt, b, k, dim_tag, start, stop):
    """b_i = max(D rho_i / D t / rho0, 0) [BK17 eq. (9)], k_i = b_i alpha_i / dt [BK17 eq. (11)]."""
    nd = dim_tag.ndim if dim_tag.ndim > 1 else dim_tag.shape[0]  # compile-time (indexing.py)
    vf = v.reshape(v.size)
    gf = pf.reshape(pf.size)
    total = 0.0
    worst = 0.0
    inv_dt = 1.0 / dt
    for i in range(start, stop):
        s = _velocity_divergence(i, vf, gb, pair_start, pidx, gf, nd)
        if (clamp and s < 0.0) or ncount[i] < min_nb:
            s = 0.0  # only compression is corrected; too few neighbours: free surface
        b[i] = s
        k[i] = s * alpha[i] * inv_dt * (1.0 if clamp else CONFINED_RELAXATION)
        e = abs(s)
        total += e
        worst = max(worst, e)
    return total, worst


@nb.njit(nogil=True, fastmath=True, cache=True)
def _density_adv_range(v, rho, rho0, target, pair_start, pidx, pf, gb, alpha, clamp, dt, err, k, dim_tag, start,
                       stop):
    """rho*_i / rho0 = rho_i / rho0 + dt sum_j V_j (v_i - v_j) . grad W_ij  [BK17 sec. 3.3];
    err_i = max(rho*_i / rho0 - 1, 0); k_i = err_i alpha_i / dt^2  [BK17 eq. (11)]."""
    nd = dim_tag.ndim if dim_tag.ndim > 1 else dim_tag.shape[0]  # compile-time (indexing.py)
    vf = v.reshape(v.size)
    gf = pf.reshape(pf.size)
    total = 0.0
    worst = 0.0
    inv_rho0 = 1.0 / rho0
    inv_dt2 = 1.0 / (dt * dt)
    for i in range(start, stop):
        s = _velocity_divergence(i, vf, gb, pair_start, pidx, gf, nd)
        e = rho[i] * inv_rho0 + dt * s - target
        if clamp and e < 0.0:
            e = 0.0
        err[i] = e
        k[i] = e * alpha[i] * inv_dt2 * (1.0 if clamp else CONFINED_RELAXATION)
        if e < 0.0:
            e = -e
        total += e
        worst = max(worst, e)
    return total, worst


@nb.njit(nogil=True, fastmath=True, cache=True)
def _bnd_setup_range(active, bf_start, bf_pair, bf_fluid, fb_g, fb_w, push_normal, mass, inv_rho0, bvol,
                     self_density, den_min, bg, bgn, fb_gn, rho_b, alpha_b, alpha_bv, start, stop):
    """Everything a step needs per active boundary particle b, in one pass over its pairs:

    * bg, bgn: the constraints' gradients in boundary-major order as the boundary residuals read
      them, V_f grad W_bf (V_f = m_f / rho0), radial and projected onto b's push normal,
      V_f n_b (n_b . grad W_bf) (unchanged where n_b = 0: the box's edges and corners, obstacles;
      boundary/particles.py says why the divergence solve pushes along the normal); fb_gn: the
      projected V_b grad W_ib in fluid-major order (pair p = bf_pair[q], once each, so the ranges'
      writes never meet), for the divergence solve's pressure apply;
    * rho_b / rho0 = self_density_b + sum_f V_f W_bf (physics/sph_passes.py boundary_density_pass);
    * alpha_b = 1 / sum_f V_f V_b |G_bf|^2 for the density solve (G radial) and alpha_bv for the
      divergence solve (G projected): a boundary particle cannot move, so only the fluid neighbours'
      reaction enters its diagonal (the second sum of [BK17] eq. (11)).

    The same arithmetic as the six passes it replaces (a boundary-major copy, the projection both
    ways, the boundary density, alpha twice), in one read of each pair: less than half their time.
    The scattered writes to fb_gn cost less than a second pass over the pairs would (the figures:
    the decisions table of docs/developer/performance.md)."""
    dim = fb_g.shape[1]
    for a in range(start, stop):
        b = active[a]
        n0 = push_normal[b, 0]
        n1 = push_normal[b, 1]
        n2 = push_normal[b, 2] if dim == 3 else 0.0
        edge = n0 == 0.0 and n1 == 0.0 and n2 == 0.0
        sd = self_density[b]
        sr = 0.0
        sn = 0.0
        for q in range(bf_start[b], bf_start[b + 1]):
            p = bf_pair[q]
            f = bf_fluid[q]
            vol_f = mass[f] * inv_rho0  # V_f
            sd += vol_f * fb_w[p]
            g0 = fb_g[p, 0]
            g1 = fb_g[p, 1]
            g2 = fb_g[p, 2] if dim == 3 else 0.0
            w = vol_f / bvol[b]  # V_f / V_b
            bg[q, 0] = w * g0
            bg[q, 1] = w * g1
            if dim == 3:
                bg[q, 2] = w * g2
            if edge:
                h0 = g0
                h1 = g1
                h2 = g2
            else:
                d = g0 * n0 + g1 * n1
                if dim == 3:
                    d += g2 * n2
                h0 = d * n0
                h1 = d * n1
                h2 = d * n2
            bgn[q, 0] = w * h0
            bgn[q, 1] = w * h1
            fb_gn[p, 0] = h0
            fb_gn[p, 1] = h1
            if dim == 3:
                bgn[q, 2] = w * h2
                fb_gn[p, 2] = h2
            sr += w * (g0 * g0 + g1 * g1 + g2 * g2)
            sn += w * (h0 * h0 + h1 * h1 + h2 * h2)
        rho_b[b] = sd
        alpha_b[b] = 1.0 / max(sr, den_min)  # floored as the fluid's (physics/sph_passes.py)
        alpha_bv[b] = 1.0 / max(sn, den_min)


@nb.njit(nogil=True, fastmath=True, cache=True)
def _bnd_measure_range(active, divergence, v, bf_start, bf_fluid, bg, rho_b, alpha_b, clamp, dt, err, k, accumulate,
                       kappa, start, stop):
    """The boundary particles' constraints: D rho_b / D t = sum_f V_f v_f . G_fb (the boundary is at rest;
    bg holds the solve's V_f G_fb in boundary-major order, see :func:`_bnd_setup_range`), and the predicted
    rho_b* / rho0 = rho_b / rho0 + dt D rho_b / D t; residuals and k as for the fluid. With ``accumulate``
    the k just applied is first added to kappa (the fluid's is, in the pressure apply). Only the active
    boundary particles' k, err and kappa are written: the passes read no others."""
    dim = v.shape[1]
    ud = U(dim)
    vf = v.reshape(v.size)  # unsigned indices into flat views (sphfluid/indexing.py)
    gf = bg.reshape(bg.size)
    total = 0.0
    worst = 0.0
    for a in range(start, stop):
        b = active[a]
        s = 0.0
        for q in range(U(bf_start[b]), U(bf_start[b + 1])):
            p = ud * q
            u = ud * U(bf_fluid[q])
            d = vf[u] * gf[p] + vf[u + U(1)] * gf[p + U(1)]
            if dim == 3:
                d += vf[u + U(2)] * gf[p + U(2)]
            s += d
        if accumulate:
            kappa[b] += k[b]
        if divergence:
            e = max(0.0, s)  # a boundary particle never pulls (also in the confined mode)
            k[b] = e * alpha_b[b] / dt
        else:
            e = rho_b[b] + dt * s - 1.0
            e = max(e, 0.0)  # a boundary particle never pulls: its deficit is the solid's free side
            k[b] = e * alpha_b[b] / (dt * dt)
        err[b] = e
        if e < 0.0:
            e = -e
        total += e
        worst = max(worst, e)
    return total, worst


def _sum_max(parts) -> tuple[float, float]:
    return sum(p[0] for p in parts), max(p[1] for p in parts)


def _none() -> np.ndarray:
    return np.zeros(0)


@dataclass(eq=False)
class BoundaryConstraints:
    """The boundary particles' constraints of one step (n_b boundary particles, P the capacity of
    the step's fluid-boundary pairs, BoundaryPairs), written by :meth:`DFSPH.boundary_setup`
    (:func:`_bnd_setup_range`, inside the density pass) and read by the boundary residuals of
    both solves (:meth:`DFSPH._measure`); only the active boundary particles' entries are valid.

    * ``alpha_b``, ``alpha_bv`` (n_b,) float64, m^2: 1 / sum_f V_f V_b |G_bf|^2 for the density
      solve (G radial) and the divergence solve (G projected onto the push normal).
    * ``bnd_g``, ``bnd_gn`` (P, dim) float64, 1/m: V_f grad W_bf in boundary-major order, radial
      and projected (the fluid-major projected copy is ``BoundaryPairs.fb_gn``).
    """

    alpha_b: np.ndarray = field(default_factory=_none)
    alpha_bv: np.ndarray = field(default_factory=_none)
    bnd_g: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    bnd_gn: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


@dataclass(eq=False)
class SolveData:
    """What both solves of one step read besides the velocities and stiffnesses: made at the start
    of :meth:`DFSPH.step`, passed to :meth:`DFSPH._solve`, :meth:`DFSPH._measure` and
    :meth:`DFSPH._apply`.

    * ``data``: the step's density pass (:class:`StepData`: pair cache, alpha, boundary sums
      with gb and ncount, rho_b).
    * ``rho`` (n,) float64, kg/m^3: the step's summed density (the scratch committed after the
      guard); read by the density residual.
    * ``target`` (float, 1): the density the density solve aims at over rho0: 1, or in a confined
      flow the mean density (DFSPH.step says why).
    * ``err`` (n,) float64, 1: the fluid's residuals, written by each residual pass (divergence
      solve: D rho / Dt / rho0 in 1/s; density solve: rho* / rho0 - target); after the step the
      density solve's, committed as the field ``dfsph_density_adv``.
    * ``constraints``: the boundary particles' constraints (:class:`BoundaryConstraints`).
    """

    data: StepData
    rho: np.ndarray
    target: float
    err: np.ndarray
    constraints: BoundaryConstraints


class DFSPH(ParticleSolver):
    name = "dfsph"
    guards_density = True
    citation = ("Bender & Koschier 2015/2017, Divergence-Free SPH (for Incompressible and Viscous Fluids); "
                "boundary: Akinci et al. 2012; surface tension: Akinci et al. 2013")

    def __init__(self, geometry, dim: int):
        super().__init__(geometry, dim)
        # the boundary particles' stiffness of the last step (times dt for kappa_bv), for the warm start
        self._kappa_b: np.ndarray | None = None
        self._kappa_bv: np.ndarray | None = None
        # written by boundary_setup (in each density pass), read by both solves
        self.constraints = BoundaryConstraints()

    def prepare(self, state, params) -> None:
        super().prepare(state, params)
        self._kappa_b = None
        self._kappa_bv = None
        state.add_field("dfsph_alpha")
        state.add_field("dfsph_kappa")
        state.add_field("dfsph_kappa_v")
        state.add_field("dfsph_density_adv")

    def carried_state(self) -> dict[str, np.ndarray]:
        """Also the boundary particles' warm-start stiffness (per boundary particle, not per fluid one)."""
        out = super().carried_state()
        for name in ("_kappa_b", "_kappa_bv"):
            arr = getattr(self, name)
            if arr is not None:
                out[name.lstrip("_")] = arr
        return out

    def restore_carried_state(self, saved: dict[str, np.ndarray]) -> None:
        super().restore_carried_state(saved)
        for name in ("kappa_b", "kappa_bv"):
            if name in saved:
                setattr(self, "_" + name, np.ascontiguousarray(saved[name], dtype=np.float64))

    def compute_density(self, state, neighbors, params, factor: bool = True, rho=None, alpha=None) -> StepData:
        return super().compute_density(state, neighbors, params, factor=factor, rho=rho, alpha=alpha)

    def boundary_setup(self, state, params, data: StepData) -> None:
        """One pass over the boundary particles next to the fluid (:func:`_bnd_setup_range`): the
        constraints' gradients in boundary-major order, radial and projected onto the wall normal
        (``bnd_g``, ``bnd_gn``; and the projected ones fluid-major), rho_b (into ``data``), alpha_b and
        alpha_bv (into ``self.constraints``)."""
        b = self.boundary
        pr = self.pairs
        cap = pr.bf_pair.shape[0]  # the pairs' capacity (BoundaryPairs.take), so the buffers last
        c = self.constraints = BoundaryConstraints(self.buf("alpha_b", b.n), self.buf("alpha_bv", b.n),
                                                   self.buf("bnd_g", cap, self.dim), self.buf("bnd_gn", cap, self.dim))
        data.rho_b[:] = b.self_density
        if pr.count:
            parallel.run(_bnd_setup_range, pr.active.shape[0], pr.active, pr.bf_start, pr.bf_pair, pr.bf_fluid,
                         pr.fb_g, pr.fb_w, b.push_normal, state.mass, 1.0 / params.rest_density, b.volume,
                         b.self_density, 0.1 * self.lattice_gradient_sum(params), c.bnd_g, c.bnd_gn,
                         pr.projection_buffer(), data.rho_b, c.alpha_b, c.alpha_bv)

    # --- one solve: shared by the divergence and the density solve --------------------------------
    def _measure(self, divergence, sd: SolveData, state, params, v, dt, err, k, err_b, k_b, accumulate=False,
                 kappa_b=None):
        """The residuals of one solve (fluid into ``err``, boundary into ``err_b``) and the stiffness
        increments k, k_b; returns the fluid's (average, largest) residual."""
        n = state.n
        clamp = params.dfsph_free_surface
        data = sd.data
        cache = data.pairs
        if divergence:
            parts = parallel.run(_divergence_range, n, v, cache.pair_start, cache.pidx, cache.pf, data.sums.gb,
                                 data.alpha, data.sums.ncount, MIN_NEIGHBOURS[self.dim] if clamp else 0, clamp, dt,
                                 err, k, self.dim_tag)
        else:
            parts = parallel.run(_density_adv_range, n, v, sd.rho, params.rest_density, sd.target,
                                 cache.pair_start, cache.pidx, cache.pf, data.sums.gb, data.alpha, clamp, dt, err, k,
                                 self.dim_tag)
        total, worst = _sum_max(parts)
        if self.pairs.count:
            c = sd.constraints
            alpha_b = c.alpha_bv if divergence else c.alpha_b
            g = self._bnd_gradient(divergence, c)[1]
            parallel.run(_bnd_measure_range, self.pairs.active.shape[0], self.pairs.active, divergence, v,
                         self.pairs.bf_start, self.pairs.bf_fluid, g, data.rho_b, alpha_b, clamp, dt,
                         err_b, k_b, accumulate, k_b if kappa_b is None else kappa_b)
        else:
            err_b[:] = 0.0
            k_b[:] = 0.0
        return total / max(n, 1), worst

    def _bnd_gradient(self, divergence, constraints: BoundaryConstraints):
        """The boundary constraints' gradients, fluid-major (the pressure apply: V_b grad W_ib) and
        boundary-major (the boundary residuals: V_f grad W_bf): along the wall normal in the divergence
        solve, radial in the density solve (module docstring)."""
        pr = self.pairs
        return (pr.fb_gn, constraints.bnd_gn) if divergence else (pr.fb_g, constraints.bnd_g)

    def _apply(self, sd: SolveData, state, v, k, kappa, k_b, dt, accumulate, divergence):
        pr = self.pairs
        cache = sd.data.pairs
        parallel.run(_apply_range, state.n, v, k, kappa, k_b, cache.pair_start, cache.pidx, cache.pf,
                     sd.data.sums.gb, pr.fluid_major._replace(g=self._bnd_gradient(divergence, sd.constraints)[0]), dt,
                     accumulate, self.dim_tag)

    def _solve(self, divergence, sd: SolveData, state, params, v, dt, warm, warm_b, warm_divisor, tol, min_iter,
               tol_max=0.0):
        """Jacobi iterations on v until the average residual is below tol.

        ``warm``, ``warm_b``: the last step's stiffness of the fluid and boundary particles (None: a cold
        start), applied times WARM_START_FACTOR / ``warm_divisor``. Returns (iterations, avg, max, kappa,
        kappa_b): kappa_b in a buffer other than ``warm_b``, so the step's warm start stays intact until
        the step is committed.
        """
        n = state.n
        nb = self.boundary.n
        err = sd.err
        k = self.buf("k", n)
        kappa = self.buf("kappa_div" if divergence else "kappa_den", n)
        name = "kappa_b_div" if divergence else "kappa_b_den"
        kappa_b = self.buf(name, nb)
        if kappa_b is warm_b:
            kappa_b = self.buf(name + "_alt", nb)
        # only the active boundary particles' entries are written and read (_bnd_measure_range)
        err_b = self.buf("err_b", nb)
        k_b = self.buf("k_b", nb)
        divisor = warm_divisor / WARM_START_FACTOR  # one division: the same rounding as (warm / d) * 0.5
        # warm start [BK17 sec. 4]: half the last kappa (positive only where the particle was
        # compressed); applying it first saves the extra sweep a fresh residual would cost
        if warm is not None:
            np.divide(warm, divisor, out=kappa)
        else:
            kappa[:] = 0.0
        if warm is not None and warm_b is not None and warm_b.shape[0] == nb:
            np.divide(warm_b, divisor, out=kappa_b)
        else:
            kappa_b[:] = 0.0
        if warm is not None and (kappa.any() or kappa_b.any()):
            self._apply(sd, state, v, kappa, kappa, kappa_b, dt, False, divergence)
        avg, worst = self._measure(divergence, sd, state, params, v, dt, err, k, err_b, k_b)
        scale = dt if divergence else 1.0  # the divergence residual is a rate: compare rate * dt
        it = 0
        max_iter = params.dfsph_max_iterations
        while (avg * scale > tol or it < min_iter or (tol_max > 0.0 and worst * scale > tol_max)) and it < max_iter:
            self._apply(sd, state, v, k, kappa, k_b, dt, True, divergence)  # kappa += k
            # kappa_b += k_b, in the boundary residual's pass
            avg, worst = self._measure(divergence, sd, state, params, v, dt, err, k, err_b, k_b, True, kappa_b)
            it += 1
        return it, avg * scale, worst * scale, kappa, kappa_b

    def step(self, state, neighbors, params, dt, forcing):
        """One DFSPH step [BK17 Algorithm 1]:

        1. neighbours: fluid-fluid from ``neighbors`` (the simulation's grid), fluid-boundary
           from the static boundary grid built in :meth:`prepare`;
        2. density by summation with the boundary volumes [AIA12], the factor
           alpha_i [BK17 eq. (11)], and the cache of V_j grad W_ij; the boundary particles'
           densities, their gradients along the wall normals (divergence solve), alpha_b;
        3. divergence-free solve on a copy of v [BK17 Algorithm 2] (parameter
           dfsph_divergence_solver), warm-started from the last step's kappa_v;
        4. non-pressure accelerations at the divergence-free velocities: gravity, viscosity
           (Morris et al. 1997, fluid and walls), surface tension and adhesion (Akinci et al.
           2013), push/pull; v* = v + dt a (the walls act only through the two solves);
        5. constant-density solve on v* [BK17 Algorithm 3], warm-started from the last kappa
           (fluid and boundary particles); p = rho0 kappa;
        6. x_new = x + dt v_new (symplectic Euler), then the last-resort clamp to the solids;
        7. stability guard; x, v and the warm-start values are committed only if it passes.
        """
        # new values of state fields go to scratch arrays, committed after the guard (base.Solver)
        rho = self.scratch("rho", state.rho)
        alpha = self.scratch("dfsph_alpha", state.extra["dfsph_alpha"])
        err = self.scratch("dfsph_density_adv", state.extra["dfsph_density_adv"])
        data = self.compute_density(state, neighbors, params, factor=True, rho=rho, alpha=alpha)  # step 2
        # the density the constant-density solve aims at: rho0, or in a confined flow (no free
        # surface) the mean density, since a uniform offset cannot be removed from a box whose
        # volume is fixed (particle disorder moves the summed mean density off rho0 by ~0.1 %)
        target = 1.0 if params.dfsph_free_surface else float(rho.mean()) / params.rest_density
        sd = SolveData(data, rho, target, err, self.constraints)
        v = self.scratch("v", state.v)
        np.copyto(v, state.v)
        warm = params.dfsph_warm_start
        stats = StepStats(dt=dt, max_speed=0.0)
        # step 3: divergence-free solve
        it_v, div_avg, div_max = 0, 0.0, 0.0
        new_kappa_v = self.scratch("dfsph_kappa_v", state.extra["dfsph_kappa_v"])
        new_kappa_bv = None
        if params.dfsph_divergence_solver:
            # kappa_v is stored times the step size (SPlisHSPlasH): rescaled to this step (divided by dt)
            w = state.extra["dfsph_kappa_v"] if warm else None
            wb = self._kappa_bv if warm else None
            it_v, div_avg, div_max, kappa_v, kappa_bv = self._solve(True, sd, state, params, v, dt, w, wb,
                                                                    dt, params.dfsph_divergence_tolerance / 100.0,
                                                                    MIN_DIVERGENCE_ITERATIONS)
            np.multiply(kappa_v, dt, out=new_kappa_v)
            new_kappa_bv = kappa_bv
            new_kappa_bv *= dt
        else:
            new_kappa_v[:] = 0.0
        # step 4: non-pressure accelerations and the predicted velocity
        a = self.scratch("a", state.a)
        self.nonpressure_accelerations(state, neighbors, params, rho, v, forcing, a, data)
        a *= dt  # (a is overwritten with the step's total acceleration below)
        v += a
        # step 5: constant-density solve
        w = state.extra["dfsph_kappa"] if warm else None
        wb = self._kappa_b if warm else None
        it, den_avg, den_max, kappa, kappa_b = self._solve(False, sd, state, params, v, dt, w, wb, 1.0,
                                                           params.dfsph_density_tolerance / 100.0,
                                                           MIN_DENSITY_ITERATIONS,
                                                           params.dfsph_max_density_tolerance / 100.0)
        new_kappa = self.scratch("dfsph_kappa", state.extra["dfsph_kappa"])
        np.copyto(new_kappa, kappa)
        new_kappa_b = kappa_b  # _solve's buffer, not the warm start's: kept until the next step's
        p = self.scratch("p", state.p)
        np.multiply(kappa, params.rest_density, out=p)
        # state.a: the total acceleration of the step
        np.subtract(v, state.v, out=a)
        a /= dt
        stats.iterations = it + it_v
        stats.extra.update(density_iterations=it, divergence_iterations=it_v,
                           predicted_density_error_avg=den_avg, predicted_density_error_max=den_max,
                           divergence_error_avg=div_avg, divergence_error_max=div_max,
                           boundary_pressure_max=float(new_kappa_b.max(initial=0.0)) * params.rest_density)
        # steps 6-7
        self.finish(state, params, dt, rho, v, stats, a=a, p=p, dfsph_alpha=alpha, dfsph_density_adv=err,
                    dfsph_kappa=new_kappa, dfsph_kappa_v=new_kappa_v)
        self._kappa_b = new_kappa_b
        self._kappa_bv = new_kappa_bv
        self.note_step(dt, it < params.dfsph_max_iterations, it)
        return stats
