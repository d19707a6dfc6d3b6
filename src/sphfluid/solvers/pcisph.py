"""pcisph: Predictive-corrective incompressible SPH, Solenthaler & Pajarola 2009 [SP09].

B. Solenthaler, R. Pajarola. Predictive-Corrective Incompressible SPH. ACM Transactions
on Graphics 28(3) (Proc. SIGGRAPH), 40:1-40:6, 2009.

Each step predicts velocities with the current pressure guess, predicts the density
they lead to, and corrects the pressure from the density error, until the average error
is below the tolerance (at least three times, [SP09] sec. 3, Algorithm 1). The correction
uses one factor delta for all particles, computed once for a prototype particle with a
filled neighbourhood [SP09 eq. (8)]:

    delta = -1 / (beta (-sum_j grad W_ij . sum_j grad W_ij - sum_j grad W_ij . grad W_ij)),
    beta  = dt^2 m^2 2 / rho0^2

which in this code's pressure units k = p / rho0 and rest volumes V = m / rho0 reads
k_i += err_i / (2 dt^2 sum_j |V grad W_ij|^2)  (the lattice's sum grad W vanishes).
The factor 2 is the paper's assumption that the neighbours' pressures grow alike; it is
also what keeps the iteration stable without relaxation (measured on the dam break: the
largest eigenvalue of delta times the linearised density response is 1.24, below the 2
at which such an iteration diverges).

The predicted density is the first-order one, rho*_i = rho_i + dt sum_j V_j (v*_i - v*_j)
. grad W_ij (+ the boundary's, v_b = 0), on the step's positions, as IISPH (Ihmsen,
Cornelis, Solenthaler, Horvath & Teschner 2014, Implicit incompressible SPH) and DFSPH
predict it, not [SP09]'s summation at the predicted positions x*. The
summation makes the iteration nonlinear, and at the large steps of a tall column (the
validation's dam break: a/dx = 40, time_step 5 ms, 80 layers) it failed: with the ramp's
old halving after a capped solve, the 100 iterations of the rejected step raised the largest
pressure from 0.1 to 13 m^2/s^2 (7 times hydrostatic) while the largest predicted compression
grew from 1.6 % to 3.6 % (particles at 13 m/s, t = 0.013 s); with the 0.9 cut, the step at
t = 0.011-0.014 s was rejected at 3-5 m/s (2D, and 3D at the same a/dx). With the linear
prediction the iteration is the linear one delta was derived for (the bound 1.24 < 2 above),
the same runs reach tau = 3 (also at a/dx = 60, cfl_number 0.4, time_step 10 ms), and the
sweeps stream the pair cache instead of re-evaluating kernels.

The pressure acceleration is the symmetric one in k units shared with dfsph
(physics/sph_passes.py ``pressure_velocity_range``: the variational form, with the
boundary particles' own pressures of boundary/particles.py, which are predicted and
corrected the same way), evaluated at the positions of the start of the step as in
SPlisHSPlasH, with the step's neighbour lists [SP09 sec. 3].
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .. import parallel
from ..params import Param, declare
from ..physics.sph_passes import pair_divergence, pressure_velocity_range
from .base import StepStats
from .pressure_base import ParticleSolver

declare(
    Param("pcisph_density_tolerance", "%", 0.1, 1e-4, 10.0,
          "PCISPH: iterate until the average predicted compression (rho*/rho0 - 1) is below this.",
          symbol="eta", solvers=("pcisph",), log=True, group="solver"),
    Param("pcisph_max_iterations", "1", 100, 3, 10000,
          "PCISPH: upper bound on the prediction-correction iterations (at least 3 are always run).",
          kind="int", solvers=("pcisph",), group="solver"),
)

MIN_ITERATIONS = 3  # [SP09] Algorithm 1: "while (rho*_err > eta) or (iter < 3)"


@nb.njit(nogil=True, fastmath=True, cache=True)
def _predict_velocity_range(v, a_np, a_p, dt, v_pred, start, stop):
    """v* = v + dt (a_np + a_p)  [SP09 Algorithm 1]."""
    dim = v.shape[1]
    for i in range(start, stop):
        for d in range(dim):
            v_pred[i, d] = v[i, d] + dt * (a_np[i, d] + a_p[i, d])


@nb.njit(nogil=True, fastmath=True, cache=True)
def _predicted_density_range(v_pred, rho, inv_rho0, dt, pair_start, pidx, pf, FB, scale, err, k, dim_tag,
                             start, stop):
    """err_i = max(rho*_i / rho0 - 1, 0) with rho*_i / rho0 = rho_i / rho0 + dt (sum_j V_j (v*_i - v*_j) . grad W_ij
    + sum_b V_b v*_i . grad W_ib) (the continuity equation over the step); k_i += scale err_i.
    FB: the fluid-major boundary pairs (``BoundaryPairs.fluid_major``); only start and g are read."""
    fb_start = FB.start
    fb_g = FB.g
    dim = dim_tag.ndim if dim_tag.ndim > 1 else dim_tag.shape[0]  # compile-time (indexing.py)
    vf = v_pred.reshape(v_pred.size)
    gf = pf.reshape(pf.size)
    total = 0.0
    worst = 0.0
    for i in range(start, stop):
        v0 = v_pred[i, 0]
        v1 = v_pred[i, 1]
        v2 = v_pred[i, 2] if dim == 3 else 0.0
        s = pair_divergence(i, vf, pair_start, pidx, gf, dim)
        for q in range(fb_start[i], fb_start[i + 1]):
            s += v0 * fb_g[q, 0] + v1 * fb_g[q, 1]
            if dim == 3:
                s += v2 * fb_g[q, 2]
        e = rho[i] * inv_rho0 - 1.0 + dt * s
        e = max(e, 0.0)
        err[i] = e
        k[i] += scale * e
        total += e
        worst = max(worst, e)
    return total, worst


@nb.njit(nogil=True, fastmath=True, cache=True)
def _predicted_bnd_density_range(active, v_pred, mass, inv_rho0, rho_b, bvol, bf_start, bf_fluid, bg, dt, scale,
                                 k_b, start, stop):
    """The boundary particles' predicted densities and pressure corrections, as for the fluid:
    rho*_b / rho0 = rho_b / rho0 + dt sum_f V_f v*_f . grad W_fb (bg holds V_b grad W_fb in
    boundary-major order, BoundaryPairs.bf_g)."""
    dim = v_pred.shape[1]
    for a in range(start, stop):
        b = active[a]
        s = 0.0
        for q in range(bf_start[b], bf_start[b + 1]):
            f = bf_fluid[q]
            t = v_pred[f, 0] * bg[q, 0] + v_pred[f, 1] * bg[q, 1]
            if dim == 3:
                t += v_pred[f, 2] * bg[q, 2]
            s += mass[f] * inv_rho0 * t
        e = rho_b[b] - 1.0 + dt * s / bvol[b]
        if e > 0.0:
            k_b[b] += scale * e


class PCISPH(ParticleSolver):
    name = "pcisph"
    guards_density = True
    citation = ("Solenthaler & Pajarola 2009, Predictive-Corrective Incompressible SPH; "
                "boundary: Akinci et al. 2012; surface tension: Akinci et al. 2013")

    def step(self, state, neighbors, params, dt, forcing):
        """One PCISPH step [SP09 Algorithm 1]:

        1. neighbours: fluid-fluid from ``neighbors``, fluid-boundary from the static grid;
        2. density by summation with the boundary volumes [AIA12], the pair cache of V_j grad W_ij;
        3. non-pressure accelerations a_np (gravity, viscosity, surface tension, push/pull);
           pressures (fluid and boundary particles) start at zero;
        4. iterate (at least 3 times, until the average predicted compression is below the
           tolerance): predict v* with a_np + a_p; predict the density to first order in
           dt (fluid and boundary particles, module docstring); add delta times the
           compression to the pressure [SP09 eq. (8)]; recompute the pressure acceleration a_p;
        5. v += dt (a_np + a_p), x += dt v (symplectic Euler), last-resort clamp;
        6. stability guard; every changed field is committed only if it passes.
        """
        n = state.n
        rho = self.scratch("rho", state.rho)
        data = self.compute_density(state, neighbors, params, factor=True, rho=rho)  # step 2 (+ pair cache)
        cache, gb = data.pairs, data.sums.gb
        b = self.boundary
        a_np = self.buf("a_np", n, self.dim)
        self.nonpressure_accelerations(state, neighbors, params, rho, state.v, forcing, a_np, data)  # step 3
        k = self.buf("k", n)
        k[:] = 0.0
        k_b = self.buf("k_b", b.n)
        k_b[:] = 0.0
        a_p = self.buf("a_p", n, self.dim)
        a_p[:] = 0.0
        vp = self.buf("v_pred", n, self.dim)
        err = self.buf("err", n)
        dummy = self.buf("dummy", n)
        inv_rho0 = 1.0 / params.rest_density
        # [SP09 eq. (8)] in k units: 1 / (2 dt^2 sum_j |V grad W_ij|^2) over the prototype lattice
        scale = 1.0 / (2.0 * dt * dt * self.lattice_gradient_sum(params))
        pr = self.pairs
        tol = params.pcisph_density_tolerance / 100.0
        it = 0
        avg = worst = 0.0
        while it < params.pcisph_max_iterations:
            parallel.run(_predict_velocity_range, n, state.v, a_np, a_p, dt, vp)
            parts = parallel.run(_predicted_density_range, n, vp, rho, inv_rho0, dt, cache.pair_start, cache.pidx,
                                 cache.pf, pr.fluid_major, scale, err, k, self.dim_tag)
            avg = sum(p[0] for p in parts) / max(n, 1)
            worst = max(p[1] for p in parts)
            it += 1
            if pr.count:
                parallel.run(_predicted_bnd_density_range, pr.active.shape[0], pr.active, vp, state.mass, inv_rho0,
                             data.rho_b, b.volume, pr.bf_start, pr.bf_fluid, pr.bf_g, dt, scale, k_b)
            # a_p = - sum_j V_j (k_i + k_j) grad W_ij - sum_b V_b (k_i + k_b) grad W_ib at x(t)
            a_p[:] = 0.0
            parallel.run(pressure_velocity_range, n, a_p, k, dummy, k_b, cache.pair_start, cache.pidx, cache.pf,
                         gb, pr.fluid_major, 1.0, False, self.dim_tag)
            if it >= MIN_ITERATIONS and avg <= tol:
                break  # as SPlisHSPlasH: the last correction is applied, the error is the one it corrected
        a = self.scratch("a", state.a)
        np.add(a_np, a_p, out=a)
        v = self.scratch("v", state.v)
        np.multiply(a, dt, out=v)
        v += state.v
        p = self.scratch("p", state.p)
        np.multiply(k, params.rest_density, out=p)
        stats = StepStats(dt=dt, max_speed=0.0, iterations=it)
        stats.extra.update(predicted_density_error_avg=avg, predicted_density_error_max=worst)
        self.finish(state, params, dt, rho, v, stats, a=a, p=p)
        self.note_step(dt, it < params.pcisph_max_iterations, it)
        return stats
