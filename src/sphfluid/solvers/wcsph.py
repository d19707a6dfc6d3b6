"""wcsph: Weakly compressible SPH for free surface flows, Becker & Teschner 2007 [BT07].

M. Becker, M. Teschner. Weakly compressible SPH for free surface flows. Proc. ACM
SIGGRAPH/Eurographics Symposium on Computer Animation (SCA), 209-217, 2007.

An explicit solver: the pressure follows from the density through the stiff Tait
equation of state [BT07]

    p = B ((rho / rho0)^gamma - 1),   gamma = 7,   B = rho0 c_s^2 / gamma

with the speed of sound chosen from the largest speed the flow is expected to reach,
c_s = v_max / sqrt(eta), so that density varies by about eta (1 %) [BT07].
Negative pressures are clamped to zero (a free-surface fluid does not pull), as is
common with the Tait equation.

Pressure acceleration, symmetric [BT07]:  a_i = -sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) grad W_ij,
and against the boundary particles (Akinci et al. 2012, boundary/particles.py), whose
pressure p_b comes from the same equation of state applied to their own density, but is
never below the particle's own (the mirror p_b = p_i of [AIA12]; thin solids have too
little density of their own to push back in time):
-sum_b psi_b (p_i/rho_i^2 + max(p_b/rho_b^2, p_i/rho_i^2)) grad W_ib.

Artificial viscosity (Monaghan 1992), as in [BT07]:

    a_i -= sum_j m_j Pi_ij grad W_ij,   Pi_ij = -nu min(v_ij . x_ij, 0) / (|x_ij|^2 + 0.01 h_s^2),
    nu = 2 alpha h_s c_s / (rho_i + rho_j)

with h_s = h / 2 the smoothing length of the cubic spline written on its support radius
h. The same term acts against the (resting) boundary particles, scaled by
``boundary_viscosity``. Optional XSPH (Monaghan 1989): the particles move with
v_i + eps sum_j (m_j / rho_ij) (v_j - v_i) W_ij, rho_ij = (rho_i + rho_j) / 2.

Time step, as in [BT07] (after Monaghan): dt <= 0.4 h_s / (c_s (1 + 0.6 alpha)) (sound and viscosity) and
dt <= 0.25 sqrt(h_s / |a|_max) (forces), besides the shared CFL and viscous limits of
solvers/pressure_base.py.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .. import parallel
from ..indexing import U
from ..kernels.spline import kernel_f, kernel_w
from ..params import Param, declare
from ..physics.sph_passes import boundary_density_pass, gather_neighbours, neighbour_scratch
from .base import StepStats
from .pressure_base import ParticleSolver, StepData

TAIT_GAMMA = 7.0
VISC_EPS = 0.01  # the 0.01 h^2 regulariser of Monaghan's Pi_ij

declare(
    Param("expected_max_speed", "m/s", 5.0, 1e-3, 1e3,
          "WCSPH, deltasph: the largest speed the flow is expected to reach, which sets the speed of sound "
          "(wcsph: v_max / sqrt(eta); deltasph: sound_speed_ratio * v_max).",
          symbol="v_max", solvers=("wcsph", "deltasph"), log=True, group="solver"),
    Param("density_variation", "1", 0.01, 1e-4, 0.1,
          "WCSPH: the density variation eta the sound speed is chosen for, c_s = v_max / sqrt(eta) (BT07: 1 %).",
          symbol="eta", solvers=("wcsph",), log=True, group="solver"),
    Param("artificial_viscosity", "1", 0.05, 0.0, 1.0,
          "WCSPH, deltasph: Monaghan's artificial viscosity alpha (BT07 use 0.08 to 0.5; deltasph defaults to "
          "0.01, as DualSPHysics; 0: none).",
          symbol="alpha", solvers=("wcsph", "deltasph"), group="solver"),
    Param("xsph", "1", 0.0, 0.0, 1.0,
          "WCSPH: XSPH velocity smoothing epsilon of the particle motion (0: off; 0.5 is Monaghan's value).",
          symbol="eps", solvers=("wcsph",), group="solver"),
)


@nb.njit(nogil=True, fastmath=True, cache=True)
def _tait_range(rho, rho0, B, p, start, stop):
    for i in range(start, stop):
        r = rho[i] / rho0
        r2 = r * r
        q = B * (r2 * r2 * r2 * r - 1.0)  # gamma = 7
        p[i] = q if q > 0.0 else 0.0


@nb.njit(nogil=True, fastmath=True, cache=True, error_model="numpy")
def _forces_range(x, v, mass, rho, p, nbr, nbr_count, period, h, kind, kw, alpha_visc, cs, wall_visc, xsph,
                  bx, rho_b, p_b, rho0, FB, a, corr, start, stop):
    """a += pressure + artificial viscosity (fluid and boundary); corr = the XSPH velocity correction.
    ``FB`` is the fluid-boundary pairs (pairs.FluidPairs), unpacked by name here."""
    fb_start = FB.start
    fb_idx = FB.idx
    fb_g = FB.g
    dim = x.shape[1]
    xf = x.reshape(x.size)
    vf = v.reshape(v.size)
    nbrf = nbr.reshape(nbr.size)
    width = U(nbr.shape[1])
    hs = 0.5 * h
    eps2 = VISC_EPS * hs * hs
    amax = 0.0
    # this thread's scratch for the neighbours' offsets, relative velocities, masses, densities, pressures
    bd0, bd1, bd2, bw0, bw1, bw2, bm, brho = neighbour_scratch(nbr.shape[1])
    bp = np.empty(nbr.shape[1])
    for i in range(start, stop):
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2] if dim == 3 else 0.0
        vi0 = v[i, 0]
        vi1 = v[i, 1]
        vi2 = v[i, 2] if dim == 3 else 0.0
        rhoi = rho[i]
        pri = p[i] / (rhoi * rhoi)
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        row = U(i) * width
        nc = U(nbr_count[i])
        # gathered first, then the pair terms over the scratch (sph_passes.gather_neighbours; with
        # error_model="numpy" the loop has no ZeroDivisionError exits and LLVM vectorises it)
        gather_neighbours(nc, row, nbrf, xf, vf, mass, rho, dim, xi0, xi1, xi2, vi0, vi1, vi2, period[0],
                          period[1], period[2], bd0, bd1, bd2, bw0, bw1, bw2, bm, brho)
        for t in range(nc):
            bp[t] = p[U(nbrf[row + t])]
        for t in range(nc):
            d0 = bd0[t]
            d1 = bd1[t]
            d2 = bd2[t]
            w0 = bw0[t]
            w1 = bw1[t]
            w2 = bw2[t]
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            r = math.sqrt(r2)
            f = kernel_f(r, h, kind, kw)
            rhoj = brho[t]
            s = pri + bp[t] / (rhoj * rhoj)
            vx = w0 * d0 + w1 * d1 + w2 * d2
            # Monaghan's artificial viscosity, approaching pairs only (a select, not a branch)
            av = 2.0 * alpha_visc * hs * cs / (rhoi + rhoj) * vx / (r2 + eps2)
            s -= av if vx < 0.0 else 0.0
            s *= -bm[t] * f
            a0 += s * d0
            a1 += s * d1
            a2 += s * d2
        if xsph > 0.0:  # XSPH, in a loop of its own: inside the one above it kept that loop scalar
            for t in range(nc):
                rhoj = brho[t]
                r = math.sqrt(bd0[t] * bd0[t] + bd1[t] * bd1[t] + bd2[t] * bd2[t])
                c = xsph * bm[t] / (0.5 * (rhoi + rhoj)) * kernel_w(r, h, kind, kw)
                c0 -= c * bw0[t]
                c1 -= c * bw1[t]
                c2 -= c * bw2[t]
        for q in range(fb_start[i], fb_start[i + 1]):
            b = fb_idx[q]
            rb = rho0 * rho_b[b]
            # at least the mirror p_b = p_i: a thin or sparsely sampled solid has a low density of its
            # own, and its equation-of-state pressure would rise too late to stop the fluid
            pb = p_b[b] / (rb * rb)
            s = pri + (pb if pb > pri else pri)
            # psi_b grad W_ib = rho0 V_b grad W_ib = rho0 fb_g
            if wall_visc > 0.0:
                d0 = xi0 - bx[b, 0]
                d1 = xi1 - bx[b, 1]
                d2 = xi2 - bx[b, 2] if dim == 3 else 0.0
                vx = vi0 * d0 + vi1 * d1 + vi2 * d2
                if vx < 0.0:
                    nu = 2.0 * wall_visc * hs * cs / (rhoi + rb)
                    s += -nu * vx / (d0 * d0 + d1 * d1 + d2 * d2 + eps2)
            s *= -rho0
            a0 += s * fb_g[q, 0]
            a1 += s * fb_g[q, 1]
            if dim == 3:
                a2 += s * fb_g[q, 2]
        a[i, 0] += a0
        a[i, 1] += a1
        if dim == 3:
            a[i, 2] += a2
        corr[i, 0] = c0
        corr[i, 1] = c1
        if dim == 3:
            corr[i, 2] = c2
        m = a[i, 0] * a[i, 0] + a[i, 1] * a[i, 1] + (a[i, 2] * a[i, 2] if dim == 3 else 0.0)
        if m > amax:
            amax = m
    return amax


class WCSPH(ParticleSolver):
    name = "wcsph"
    citation = ("Becker & Teschner 2007, Weakly compressible SPH for free surface flows; "
                "boundary: Akinci et al. 2012; surface tension: Akinci et al. 2013")

    def sound_speed(self, params) -> float:
        """c_s = v_max / sqrt(eta) [BT07]."""
        return params.expected_max_speed / math.sqrt(params.density_variation)

    premise_parameter = "expected_max_speed"

    def premise_speed(self, params) -> float:
        """The speed the sound speed is chosen for: a faster flow compresses more than planned
        (sphfluid/monitor.py warns)."""
        return params.expected_max_speed

    def premise_density_variation(self, params) -> float:
        """The density variation eta the sound speed is chosen for (sphfluid/monitor.py warns at 3 eta)."""
        return params.density_variation

    def stiffness(self, params) -> float:
        """B = rho0 c_s^2 / gamma of the Tait equation (Pa)."""
        return params.rest_density * self.sound_speed(params) ** 2 / TAIT_GAMMA

    def boundary_setup(self, state, params, data: StepData) -> None:
        """Only the boundary particles' densities: the force pass reads the pairs fluid-major, so the
        boundary-major copy of their gradients (BoundaryPairs.boundary_major) is not made."""
        boundary_density_pass(self.pairs, self.boundary, state.mass, params.rest_density, data.rho_b)

    def extra_time_step_limit(self, state, params) -> float:
        hs = 0.5 * params.support_radius
        cs = self.sound_speed(params)
        dt = 0.4 * hs / (cs * (1.0 + 0.6 * params.artificial_viscosity))
        if self.last_accel_max > 0.0:
            dt = min(dt, 0.25 * math.sqrt(hs / self.last_accel_max))
        return dt

    def step(self, state, neighbors, params, dt, forcing):
        """One WCSPH step [BT07]:

        1. neighbours: fluid-fluid from ``neighbors``, fluid-boundary from the static grid;
        2. density by summation with the boundary volumes [AIA12], and the boundary
           particles' own densities;
        3. pressures from the Tait equation, p = B ((rho/rho0)^7 - 1), clamped at 0, for the
           fluid and the boundary particles;
        4. accelerations: gravity, viscosity, surface tension, push/pull (shared passes), then
           the symmetric pressure force and Monaghan's artificial viscosity, fluid and boundary;
        5. symplectic Euler v += dt a, x += dt (v + XSPH correction), last-resort clamp;
        6. stability guard; every changed field is committed only if it passes.
        """
        n = state.n
        rho = self.scratch("rho", state.rho)
        data = self.compute_density(state, neighbors, params, rho=rho)  # step 2
        B = self.stiffness(params)
        p = self.scratch("p", state.p)
        parallel.run(_tait_range, n, rho, params.rest_density, B, p)  # step 3
        b = self.boundary
        p_b = self.buf("p_b", b.n)
        rb = self.buf("rho_b_abs", b.n)
        np.multiply(data.rho_b, params.rest_density, out=rb)
        parallel.run(_tait_range, b.n, rb, params.rest_density, B, p_b)
        a = self.scratch("a", state.a)
        self.nonpressure_accelerations(state, neighbors, params, rho, state.v, forcing, a, data)  # step 4
        corr = self.buf("xsph", n, self.dim)
        kern = self.kernel(params)
        pr = self.pairs
        wall = params.artificial_viscosity * params.boundary_viscosity
        parts = parallel.run(_forces_range, n, state.x, state.v, state.mass, rho, p, neighbors.nbr,
                             neighbors.nbr_count, self.period, kern.h, kern.kind, kern.w_norm,
                             params.artificial_viscosity, self.sound_speed(params), wall, params.xsph, b.x, data.rho_b,
                             p_b, params.rest_density, pr.fluid_major, a, corr)
        amax = math.sqrt(max(parts))
        v = self.scratch("v", state.v)
        np.multiply(a, dt, out=v)
        v += state.v  # step 5: v(t + dt)
        x_start = state.x
        if params.xsph > 0.0:
            x_start = self.buf("x_xsph", n, self.dim)
            np.multiply(corr, dt, out=x_start)
            x_start += state.x
        stats = StepStats(dt=dt, max_speed=0.0, iterations=0)
        stats.extra["sound_speed"] = self.sound_speed(params)
        self.finish(state, params, dt, rho, v, stats, x_from=x_start, a=a, p=p)
        self.last_accel_max = amax
        self.note_step(dt, True)
        return stats
