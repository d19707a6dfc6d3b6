"""deltasph: weakly compressible SPH with delta-SPH density diffusion (Fourtakas et al. 2019's
hydrostatic-corrected form) and wall pressure extrapolated onto the boundary particles (Adami,
Hu & Adams 2012): the engineering solver of DualSPHysics, PySPH's delta-SPH scheme and
TrixiParticles, written for sphfluid's Akinci boundary particles.

References

[MC09]  D. Molteni, A. Colagrossi. A simple procedure to improve the pressure evaluation in
        hydrodynamic context using the SPH. Comput. Phys. Commun. 180:861-872, 2009.
[AC10]  M. Antuono, A. Colagrossi, S. Marrone, D. Molteni. Free-surface flows solved by means
        of SPH schemes with numerical diffusive terms. Comput. Phys. Commun. 181:532-549, 2010.
[F19]   G. Fourtakas, J.M. Dominguez, R. Vacondio, B.D. Rogers. Local uniform stencil (LUST)
        boundary condition for arbitrary 3-D boundaries in parallel smoothed particle
        hydrodynamics (SPH) models. Comput. Fluids 190:346-361, 2019 (the density
        diffusion term with the hydrostatic correction, as DualSPHysics uses it).
[AHA12] S. Adami, X.Y. Hu, N.A. Adams. A generalized wall boundary condition for smoothed
        particle hydrodynamics. J. Comput. Phys. 231:7057-7075, 2012.
[M92]   J.J. Monaghan. Smoothed particle hydrodynamics. Annu. Rev. Astron. Astrophys.
        30:543-574, 1992.
[M05]   J.J. Monaghan. Smoothed particle hydrodynamics. Rep. Prog. Phys. 68:1703-1759, 2005
        (its leapfrog with velocity-dependent forces).
[AAT13] N. Akinci, G. Akinci, M. Teschner. Versatile surface tension and adhesion for SPH fluids.
        ACM Trans. Graph. 32(6):182, 2013.
[MFZ97] J.P. Morris, P.J. Fox, Y. Zhu. Modeling low Reynolds number incompressible flows
        using SPH. J. Comput. Phys. 136:214-226, 1997.

h is the support radius (2 dx by default), h_s = h / 2 the smoothing length of the cubic
spline; W_ij = W(x_i - x_j), grad W_ij = f(r) x_ij with f = W'(r) / r; j runs over fluid
neighbours, b over boundary particles (boundary/particles.py) with volume V_b and mass
psi_b = rho0 V_b.

Equation of state (Tait, [M92], [AC10], in the form of [F19]):

    p = B ((rho / rho0)^7 - 1),   B = rho0 c0^2 / 7,   c0 = sound_speed_ratio * expected_max_speed

The pressure is clamped at 0: unclamped (delta-SPH's usual choice), a thin jet running up the
downstream wall of the library's dam break went into tension down to -B, which pulled the spray
together and blew the run up at t = 0.53 s (docs/solvers/deltasph.md). c0 is chosen from the premise
``expected_max_speed`` (premise_speed): with c0 >= 10 v_max the Mach number stays below
0.1 and the density varies by about Ma^2 = 1 % [M92]. DualSPHysics and TrixiParticles
take c0 = 20 sqrt(g H) for a dam break of height H, i.e. ratio 10 with v_max = 2 sqrt(g H).

Continuity with density diffusion (the delta-term of [MC09], as [AC10] write it; hydrostatic correction [F19]):

    D rho_i / Dt = sum_j m_j v_ij . grad W_ij + sum_b psi_b v_i . grad W_ib
                   + 2 delta h_s c0 sum_j V_j (rho_ji - rho^H_ji) (x_ji . grad W_ij) / |x_ij|^2
                   + 2 delta h_s c0 sum_b V_b (rho_bi - rho^H_bi) (x_bi . grad W_ib) / |x_ib|^2

with V_j = m_j / rho_j, rho_ji = rho_j - rho_i, delta = 0.1 ([MC09], [AC10], [F19]), and the
hydrostatic density difference of [F19]

    rho^H_ji = rho0 ((1 + rho0 g . (x_j - x_i) / B)^(1/7) - 1)  ~=  rho0 g . (x_j - x_i) / c0^2.

Here the first-order expansion is used (one product per pair instead of a power): the two
differ by (6/49) eps^2 rho0 with eps = 7 g r / c0^2 <= 3e-4 for r <= h in the dam breaks
(c0 = 20 sqrt(g H), h = H / 30), nine orders below rho0. The correction makes the term vanish
where the density is the hydrostatic one (tests/invariants/test_deltasph.py): Molteni & Colagrossi's
plain term diffuses the hydrostatic density gradient itself, and a tank at rest drifts
([F19]; [AC10] instead renormalise the gradient).

The diffusion acts against the walls as well, the boundary particle b taking the density
rho_b of its extrapolated pressure ([AHA12] eq. (28), below), as for a fluid neighbour (the
"full" form of [F19]'s term, DualSPHysics' DensityDT = 3 option; its DensityDT = 2 keeps the
fluid pairs only). Why: with fluid pairs only, the stencil of a particle beside a wall is
one-sided, and what the first-order rho^H leaves of the hydrostatic density (O(g d / c0^2)
relative) does not cancel: in a tank at rest the density rate beside the walls was 2.4 against
0.21 kg/m^3/s inside, with the wall term 0.28 (tests/invariants/test_deltasph.py). In the
Lobovsky case the wall pressure's fluctuation at sensors 1 / 3 went from 12.5 / 12.1 % to
11.0 / 10.7 % at H/dx = 60 but from 13.6 / 13.3 % to 16.9 / 16.2 % at 120: the term is kept for
the walls' hydrostatic consistency, not for the ringing (docs/solvers/deltasph.md). The term does
not conserve the fluid's sum of V_i rho_i (the walls are a density reservoir); the masses, which
are what the solver conserves, are untouched.

Momentum (the symmetric pressure force and Monaghan's artificial viscosity Pi_ij of [M92];
the laminar viscosity of [MFZ97] eq. (8)):

    a_i = g - sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2 + Pi_ij) grad W_ij
            - sum_b psi_b (p_i/rho_i^2 + p_b/rho_b^2 + Pi_ib) grad W_ib
            + sum_j m_j 2 mu / (rho_i rho_j) (x_ij . grad W_ij) / (r^2 + 0.01 h^2) v_ij + walls' mu term,
    Pi_ij = -alpha h_s c0 (v_ij . x_ij) / (rho_ij (r^2 + 0.01 h_s^2))  for v_ij . x_ij < 0, else 0,

rho_ij = (rho_i + rho_j) / 2, alpha = artificial_viscosity (0.01 here, DualSPHysics' default). Against the walls Pi_ib takes v_b = 0 and is scaled by
boundary_viscosity. The laminar viscosity and [AAT13]'s cohesion are summed in the same pair loop
as the pressure (their formulas those of physics/sph_passes.py); the walls' viscosity, adhesion
and the push tool come from the shared pass (solvers/pressure_base.py).

Kernel: Wendland C2 on a support of 3 dx by default (``parameter_defaults``), as the engineering
codes use (DualSPHysics: 2h = 3.4 dx). With the cubic spline on 2 dx the square lattice of the
hydrostatic tank rearranged under pressure (largest speed 0.0087 sqrt(g H), bottom pressure
+2.0 % against the case's 0.01 and 2 %); with Wendland on 3 dx 0.0002 and +1.6 %; Wendland on
2.5 dx and 2 dx is too inconsistent (bottom pressure +5 % and +11 %).

Wall pressure ([AHA12] eq. (27) and (28)), on the Akinci boundary particles at rest (a_w = 0):

    p_b = (sum_f p_f W_bf + g . sum_f rho_f (x_b - x_f) W_bf) / sum_f W_bf,
    rho_b = rho0 (1 + p_b / B)^(1/7)

over the fluid neighbours f of b. p_b is clamped at 0 (the wall only pushes): a sparse
neighbourhood of splashing fluid extrapolates to a negative wall pressure that would pull
the fluid onto the wall. The wall thus carries the fluid's pressure plus the hydrostatic
rise across the gap, and the force on the fluid is smooth where the fluid lies on it.

Time integration: leapfrog kick-drift-kick with one force evaluation per step ([M05];
velocity Verlet for the positions). Between steps the state holds x^n and the predictions
v^n = v^(n-1/2) + dt'/2 a^(n-1) (``state.v``) and rho^n (``state.rho``), with a^(n-1) (``state.a``),
D^(n-1) (the state field ``drho``) and the last step dt'. A step evaluates a^n and D^n at x^n, v^n,
rho^n and then

    v^(n+1/2) = (v^n - dt'/2 a^(n-1)) + (dt' + dt)/2 a^n,   rho^(n+1/2) = (rho^n - dt'/2 D^(n-1)) + (dt' + dt)/2 D^n,
    x^(n+1) = x^n + dt v^(n+1/2),
    v^(n+1) ~ v^(n+1/2) + dt/2 a^n,                          rho^(n+1) ~ rho^(n+1/2) + dt/2 D^n  (predicted).

For forces that depend on positions only this is the (symplectic, time-reversible) velocity
Verlet scheme, second order; the velocity- and density-dependent parts read the predictions,
whose O(dt^2) error keeps the scheme second order [M05]. The half-step values are recovered
from the state rather than stored, so a velocity or density set from outside (the viewer, a
script) is the one the next step starts from. The first step has dt' = 0.

Density floor: the evolved density is kept at or above rho0. With the pressure clamped at 0
nothing resists a stretching splash, and its density fell without bound (to ~200 kg/m^3 in the
library's dam break); such a particle's volume m / rho enters every neighbour's diffusion and
viscosity sums several times over, and at H/dx = 120 the Lobovsky case blew up at T = 5.2 (924 m/s).
Below rho0 the pressure is 0 either way, so the floor changes only the volumes: water that has
been splashed is water at rest density when it lands (the same choice as the incompressible
solvers, which correct compression only).

Initial density: hydrostatic, p = rho0 |g| d with d the depth below the top of the fluid in
the same lattice column along gravity (plus dx/2), rho from the equation of state: a column
released from rest starts in equilibrium instead of ringing (as DualSPHysics initialises).

Time step ([M92], as BT07 and wcsph): dt <= 0.4 h_s / (c0 (1 + 0.6 alpha)) and
dt <= 0.25 sqrt(h_s / |a|_max), besides the shared CFL, viscous and ramp limits.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .. import parallel
from ..boundary.search import boundary_sums_range
from ..indexing import DIM_TAGS, U
from ..kernels.spline import TINY, VISC_EPS, cohesion_w, kernel_f_inv
from ..params import Param, declare
from ..physics.csf import colour_gradient_pass, curvature_pass, force_pass
from ..physics.sph_passes import gather_neighbours, neighbour_scratch, nonpressure_pass, wrap
from .base import InstabilityDetected, StepStats, gravity3
from .pressure_base import BoundarySums, ParticleSolver, StepData

TAIT_GAMMA = 7.0
AV_EPS = 0.01  # the 0.01 h_s^2 regulariser of Monaghan's Pi_ij [M92]
ACOUSTIC_CFL = 0.4  # dt <= 0.4 h_s / (c0 (1 + 0.6 alpha)) [M92], as BT07 and wcsph
FORCE_CFL = 0.25
P_MIN_FRACTION = 0.0  # dt <= 0.25 sqrt(h_s / |a|_max) [M92]

declare(
    Param("sound_speed_ratio", "1", 10.0, 5.0, 100.0,
          "deltasph: the speed of sound as a multiple of expected_max_speed, c0 = ratio * v_max (>= 10 keeps "
          "the Mach number below 0.1 and the density variation near 1 %).",
          symbol="c0/v_max", solvers=("deltasph",), log=True, group="solver"),
    Param("density_diffusion", "1", 0.1, 0.0, 1.0,
          "deltasph: the delta of the density diffusion term (Molteni & Colagrossi 2009; 0.1 is their value "
          "and DualSPHysics'; 0: none).", symbol="delta", solvers=("deltasph",), group="solver"),
)


@nb.njit(nogil=True, fastmath=True, cache=True)
def _tait_range(rho, rho0, B, p_min, p, start, stop):
    """p = B ((rho/rho0)^7 - 1), at least p_min (module doc)."""
    for i in range(start, stop):
        r = rho[i] / rho0
        r2 = r * r
        q = B * (r2 * r2 * r2 * r - 1.0)
        p[i] = q if q > p_min else p_min


@nb.njit(nogil=True, fastmath=True, cache=True)
def _adami_range(active, bf_start, bf_pair, bf_fluid, fb_w, x, bx, rho, p, gvec, rho0, B, p_b, rho_b, start, stop):
    """[AHA12] eq. (27), (28): p_b = (sum_f p_f W_bf + g . sum_f rho_f x_bf W_bf) / sum_f W_bf (>= 0),
    rho_b = rho0 (1 + p_b / B)^(1/7), over the boundary particles ``active[start:stop]``."""
    dim = x.shape[1]
    for a in range(start, stop):
        b = active[a]
        sw = 0.0
        sp = 0.0
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for q in range(bf_start[b], bf_start[b + 1]):
            f = bf_fluid[q]
            w = fb_w[bf_pair[q]]
            sw += w
            sp += p[f] * w
            rw = rho[f] * w
            s0 += rw * (bx[b, 0] - x[f, 0])
            s1 += rw * (bx[b, 1] - x[f, 1])
            if dim == 3:
                s2 += rw * (bx[b, 2] - x[f, 2])
        pb = 0.0
        if sw > 0.0:
            pb = (sp + gvec[0] * s0 + gvec[1] * s1 + gvec[2] * s2) / sw
        pb = pb if pb > 0.0 else 0.0
        p_b[b] = pb
        rho_b[b] = rho0 * (1.0 + pb / B) ** (1.0 / TAIT_GAMMA)


@nb.njit(nogil=True, fastmath=True, cache=True, error_model="numpy")
def _forces_range(x, v, mass, rho, p, nbr, nbr_count, period, h, kind, kw, c0, alpha, wall_alpha, delta, mu, gvec,
                  rho0, gamma, c_coh, normals, bx, p_b, rho_b, FB, a, drho, dim_tag, start, stop):
    """One pair loop for continuity, density diffusion, pressure, artificial and laminar viscosity and,
    with gamma > 0, [AAT13]'s cohesion and curvature (fluid pairs), then the boundary pairs:
    a += the pair accelerations, drho = D rho / Dt. Returns the largest |a|^2 of the range.
    FB: the fluid-major boundary pairs (``BoundaryPairs.fluid_major``), unpacked by name."""
    fb_start = FB.start
    fb_idx = FB.idx
    fb_g = FB.g
    dim = dim_tag.ndim  # a compile-time constant (sphfluid/indexing.py)
    xf = x.reshape(x.size)
    vf = v.reshape(v.size)
    nbrf = nbr.reshape(nbr.size)
    width = U(nbr.shape[1])
    hs = 0.5 * h
    av_eps2 = AV_EPS * hs * hs
    mu_eps2 = VISC_EPS * h * h
    c_av = alpha * hs * c0  # Pi_ij = -c_av vx / (rho_ij (r^2 + eps^2))
    c_dd = 2.0 * delta * hs * c0
    c_h = rho0 / (c0 * c0)  # rho^H_ji = c_h g . (x_j - x_i) = -c_h g . x_ij
    g0 = gvec[0]
    g1 = gvec[1]
    g2 = gvec[2]
    amax = 0.0
    bd0, bd1, bd2, bw0, bw1, bw2, bm, brho = neighbour_scratch(nbr.shape[1])
    bp = np.empty(nbr.shape[1])
    st = gamma > 0.0
    nf = normals.reshape(normals.size)  # (n, 3) whatever the dimension
    bn0 = np.zeros(nbr.shape[1])
    bn1 = np.zeros(nbr.shape[1])
    bn2 = np.zeros(nbr.shape[1])
    for i in range(start, stop):
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2] if dim == 3 else 0.0
        vi0 = v[i, 0]
        vi1 = v[i, 1]
        vi2 = v[i, 2] if dim == 3 else 0.0
        rhoi = rho[i]
        inv_rhoi = 1.0 / rhoi
        pri = p[i] * inv_rhoi * inv_rhoi
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        dr = 0.0
        row = U(i) * width
        nc = U(nbr_count[i])
        gather_neighbours(nc, row, nbrf, xf, vf, mass, rho, dim, xi0, xi1, xi2, vi0, vi1, vi2, period[0],
                          period[1], period[2], bd0, bd1, bd2, bw0, bw1, bw2, bm, brho)
        for t in range(nc):
            bp[t] = p[U(nbrf[row + t])]
        if st:
            ni0 = normals[i, 0]
            ni1 = normals[i, 1]
            ni2 = normals[i, 2] if dim == 3 else 0.0
            for t in range(nc):
                un = U(3) * U(nbrf[row + t])
                bn0[t] = ni0 - nf[un]
                bn1[t] = ni1 - nf[un + U(1)]
                if dim == 3:
                    bn2[t] = ni2 - nf[un + U(2)]
        for t in range(nc):
            d0 = bd0[t]
            d1 = bd1[t]
            d2 = bd2[t]
            w0 = bw0[t]
            w1 = bw1[t]
            w2 = bw2[t]
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            r = math.sqrt(r2)
            rhoj = brho[t]
            mj = bm[t]
            # one division for 1/r, 1/rho_j, 1/(rho_i + rho_j) and the two regularised 1/r^2 (kernels/spline.py)
            sr = rhoi + rhoj
            ra = r2 + av_eps2
            rm = r2 + mu_eps2
            rs = r * rhoj * sr
            dd = 1.0 / (rs * ra * rm + TINY)
            f = kernel_f_inv(r, dd * rhoj * sr * ra * rm, h, kind, kw)
            inv_rhoj = dd * r * sr * ra * rm
            inv_ra = dd * rs * rm
            inv_rm = dd * rs * ra
            vx = w0 * d0 + w1 * d1 + w2 * d2
            # continuity and diffusion with the hydrostatic correction [F19]: (x_ji . grad W_ij) / r^2 = -f
            rho_h = -c_h * (g0 * d0 + g1 * d1 + g2 * d2)
            dr += mj * f * (vx - c_dd * inv_rhoj * (rhoj - rhoi - rho_h))
            # pressure and Monaghan's viscosity (approaching pairs: a select, not a branch)
            s = pri + bp[t] * inv_rhoj * inv_rhoj
            av = 2.0 * c_av * (dd * r * rhoj * ra * rm) * vx * inv_ra  # 1/rho_ij = 2/(rho_i + rho_j)
            s -= av if vx < 0.0 else 0.0
            s *= -mj * f
            # laminar viscosity [MFZ97] eq. (8)
            lam = 2.0 * mu * inv_rhoi * mj * f * r2 * inv_rhoj * inv_rm
            a0 += s * d0 + lam * w0
            a1 += s * d1 + lam * w1
            a2 += s * d2 + lam * w2
            if st:
                # [AAT13] as physics/sph_passes.py: -K_ij (gamma m_j C(r) x_ij / r + gamma (n_i - n_j)),
                # K_ij = 2 rho0 / (rho_i + rho_j)
                kij = 2.0 * rho0 * (dd * r * rhoj * ra * rm)
                c = gamma * mj * cohesion_w(r, h, c_coh) * (dd * rhoj * sr * ra * rm)
                c = c if r > 0.0 else 0.0
                a0 -= kij * (c * d0 + gamma * bn0[t])
                a1 -= kij * (c * d1 + gamma * bn1[t])
                a2 -= kij * (c * d2 + gamma * bn2[t])
        for q in range(fb_start[i], fb_start[i + 1]):
            b = fb_idx[q]
            gq0 = fb_g[q, 0]
            gq1 = fb_g[q, 1]
            gq2 = fb_g[q, 2] if dim == 3 else 0.0
            # continuity against the wall at rest: psi_b v_i . grad W_ib, psi_b grad W_ib = rho0 fb_g
            dr += rho0 * (vi0 * gq0 + vi1 * gq1 + vi2 * gq2)
            rb = rho_b[b]
            # diffusion towards the wall's extrapolated density less the hydrostatic difference [F19]
            # (module doc): V_b f_ib = (V_b grad W_ib . x_ib) / r^2
            e0 = xi0 - bx[b, 0]
            e1 = xi1 - bx[b, 1]
            e2 = xi2 - bx[b, 2] if dim == 3 else 0.0
            vfb = (gq0 * e0 + gq1 * e1 + gq2 * e2) / (e0 * e0 + e1 * e1 + e2 * e2 + TINY)
            dr -= c_dd * vfb * (rb - rhoi + c_h * (g0 * e0 + g1 * e1 + g2 * e2))
            s = pri + p_b[b] / (rb * rb)
            if wall_alpha > 0.0:
                d0 = xi0 - bx[b, 0]
                d1 = xi1 - bx[b, 1]
                d2 = xi2 - bx[b, 2] if dim == 3 else 0.0
                vx = vi0 * d0 + vi1 * d1 + vi2 * d2
                if vx < 0.0:
                    s -= 2.0 * wall_alpha * hs * c0 / (rhoi + rb) * vx / (d0 * d0 + d1 * d1 + d2 * d2 + av_eps2)
            s *= -rho0
            a0 += s * gq0
            a1 += s * gq1
            a2 += s * gq2
        a[i, 0] += a0
        a[i, 1] += a1
        if dim == 3:
            a[i, 2] += a2
        drho[i] = dr
        m = a[i, 0] * a[i, 0] + a[i, 1] * a[i, 1] + (a[i, 2] * a[i, 2] if dim == 3 else 0.0)
        if m > amax:
            amax = m
    return amax


@nb.njit(nogil=True, fastmath=True, cache=True, error_model="numpy")
def _normals_range(x, mass, rho, nbr, nbr_count, period, h, kind, kw, out, dim_tag, start, stop):
    """[AAT13]'s n_i = h sum_j m_j / rho_j grad W_ij (as physics/sph_passes.py's), over gathered
    neighbours (the vectorisable form of the force pass); out is (n, 3)."""
    dim = dim_tag.ndim
    xf = x.reshape(x.size)
    nbrf = nbr.reshape(nbr.size)
    width = U(nbr.shape[1])
    ud = U(dim)
    bd0 = np.empty(nbr.shape[1])
    bd1 = np.empty(nbr.shape[1])
    bd2 = np.zeros(nbr.shape[1])
    bq = np.empty(nbr.shape[1])
    p0 = period[0]
    p1 = period[1]
    p2 = period[2]
    for i in range(start, stop):
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2] if dim == 3 else 0.0
        row = U(i) * width
        nc = U(nbr_count[i])
        for t in range(nc):
            j = U(nbrf[row + t])
            u = ud * j
            bd0[t] = wrap(xi0 - xf[u], p0)
            bd1[t] = wrap(xi1 - xf[u + U(1)], p1)
            if dim == 3:
                bd2[t] = wrap(xi2 - xf[u + U(2)], p2)
            bq[t] = mass[j] / rho[j]
        n0 = 0.0
        n1 = 0.0
        n2 = 0.0
        for t in range(nc):
            d0 = bd0[t]
            d1 = bd1[t]
            d2 = bd2[t]
            r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            f = bq[t] * kernel_f_inv(r, 1.0 / (r + TINY), h, kind, kw)
            n0 += f * d0
            n1 += f * d1
            n2 += f * d2
        out[i, 0] = h * n0
        out[i, 1] = h * n1
        out[i, 2] = h * n2 if dim == 3 else 0.0


@nb.njit(nogil=True, fastmath=True, cache=True)
def _kick_range(v, a_prev, rho, d_prev, a, drho, dt_prev, dt, rho_floor, v_new, rho_pred, start, stop):
    """From the predictions v^n, rho^n: v^(n-1/2) = v^n - dt'/2 a^(n-1) (the same for rho), then
    v_new = v^(n+1/2) = v^(n-1/2) + (dt' + dt)/2 a^n and rho_pred = rho^(n+1/2) + dt/2 D^n, at least
    rho_floor (module doc)."""
    dim = a.shape[1]
    hp = 0.5 * dt_prev
    kick = 0.5 * (dt_prev + dt)
    half = 0.5 * dt
    for i in range(start, stop):
        for d in range(dim):
            v_new[i, d] = (v[i, d] - hp * a_prev[i, d]) + kick * a[i, d]
        rn = (rho[i] - hp * d_prev[i]) + kick * drho[i] + half * drho[i]
        rho_pred[i] = rn if rn > rho_floor else rho_floor


def _round_up(value: float) -> str:
    """A round number at or just above value, for advice."""
    if value <= 0 or not math.isfinite(value):
        return f"{value:g}"
    e = math.floor(math.log10(value))
    for m in (1, 1.5, 2, 3, 5, 10):
        if m * 10 ** e >= value:
            return f"{m * 10 ** e:.3g}"
    return f"{value:.3g}"


def hydrostatic_density(x, dx, gravity, rest_density, B):
    """(rho, p) of fluid at rest: p = rho0 |g| (depth below the top of its run of particles in the same
    lattice column along gravity + dx/2), rho = rho0 (1 + p/B)^(1/7). A gap of more than 1.5 dx in a
    column starts a new run (a drop above a pool does not weigh on the pool)."""
    n, dim = x.shape
    g = np.asarray(gravity, dtype=np.float64)[:dim]
    gn = float(np.linalg.norm(g))
    if n == 0 or gn == 0.0:
        return np.full(n, float(rest_density)), np.zeros(n)
    up = -g / gn
    height = x @ up
    horizontal = x - height[:, None] * up[None, :]
    key = np.round(horizontal / dx).astype(np.int64)
    _, col = np.unique(key, axis=0, return_inverse=True)
    col = col.reshape(-1)
    order = np.lexsort((-height, col))  # by column, then from the top down
    hs, cs = height[order], col[order]
    start = np.ones(n, dtype=bool)
    start[1:] = (cs[1:] != cs[:-1]) | (hs[:-1] - hs[1:] > 1.5 * dx)
    run = np.cumsum(start) - 1
    top = hs[start][run]
    depth = np.empty(n)
    depth[order] = top - hs + 0.5 * dx
    p = rest_density * gn * depth
    return rest_density * (1.0 + p / B) ** (1.0 / TAIT_GAMMA), p


class DeltaSPH(ParticleSolver):
    name = "deltasph"
    citation = ("Fourtakas et al. 2019 (delta-SPH density diffusion, hydrostatic correction), Molteni & "
                "Colagrossi 2009; walls: Adami, Hu & Adams 2012 on Akinci et al. 2012 particles; Monaghan 1992")
    # Wendland C2 on a support of 3 dx (module doc, "Kernel")
    parameter_defaults = {"artificial_viscosity": 0.01, "wendland_kernel": True, "smoothing_ratio": 3.0}

    def __init__(self, geometry, dim: int):
        super().__init__(geometry, dim)
        self._p_b: np.ndarray | None = None
        self._rho_b: np.ndarray | None = None

    # --- the premise and the sound speed --------------------------------------------------------
    def premise_speed(self, params) -> float:
        """The largest flow speed the sound speed was chosen for (m/s): expected_max_speed."""
        return float(params.expected_max_speed)

    def sound_speed(self, params) -> float:
        """c0 = sound_speed_ratio * expected_max_speed."""
        return params.sound_speed_ratio * params.expected_max_speed

    def stiffness(self, params) -> float:
        """B = rho0 c0^2 / 7 (Pa)."""
        return params.rest_density * self.sound_speed(params) ** 2 / TAIT_GAMMA

    def extra_time_step_limit(self, state, params) -> float:
        hs = 0.5 * params.support_radius
        dt = ACOUSTIC_CFL * hs / (self.sound_speed(params) * (1.0 + 0.6 * params.artificial_viscosity))
        if self.last_accel_max > 0.0:
            dt = min(dt, FORCE_CFL * math.sqrt(hs / self.last_accel_max))
        return dt

    # --- fields -------------------------------------------------------------------------------------
    def prepare(self, state, params) -> None:
        super().prepare(state, params)
        state.add_field("drho")

    def initialize_fields(self, state, grid, params) -> None:
        """Hydrostatic density and pressure; D rho / Dt of the last step 0 (the first step has dt' = 0)."""
        self.ensure_boundary(params)
        rho, p = hydrostatic_density(state.x, params.particle_spacing, gravity3(params), params.rest_density,
                                     self.stiffness(params))
        state.rho[:] = rho
        state.p[:] = p
        state.extra["drho"][:] = 0.0

    def boundary_pressure(self):
        """(x_b, V_b, p_b) of the boundary particles: positions (nb, dim), volumes (nb,), the wall pressure
        of the last step (Pa, [AHA12] eq. (27)); None before the first step."""
        if self._p_b is None or self.boundary is None:
            return None
        b = self.boundary
        return b.x, b.volume, self._p_b.copy()

    def carried_state(self) -> dict[str, np.ndarray]:
        """The ramp (pressure_base) and the wall pressures of the last step (what boundary_pressure reports)."""
        d = super().carried_state()
        if self._p_b is not None:
            d["wall_pressure"] = self._p_b.copy()
        return d

    def restore_carried_state(self, saved: dict[str, np.ndarray]) -> None:
        super().restore_carried_state(saved)
        wp = saved.get("wall_pressure")
        self._p_b = None if wp is None else np.array(wp, dtype=np.float64)

    # --- one step -------------------------------------------------------------------------------------
    def _boundary_pass(self, state, params) -> None:
        """The fluid's boundary sums and this step's fluid-boundary pairs (as the density pass of the
        other solvers, without the fluid density summation: here the density is evolved)."""
        n = state.n
        b = self.ensure_boundary(params)
        kern = self.kernel(params)
        _, _, beta, c_adh = self.surface_tension_coefficients(params)
        s = BoundarySums(self.buf("gb", n, 3), self.buf("bvisc", n), self.buf("badh", n, 3),
                         self.buf("bcount", n, 1, np.int32))
        self.step_data = StepData(s)
        bsw = self.buf("bsw", n)
        pairs = self.pairs
        while True:
            rec_idx, rec_w, rec_g, cap = pairs.records(parallel.threads(), self.dim)
            written = parallel.run_indexed(boundary_sums_range, n, state.x, b.arrays, kern.h, kern.kind, kern.w_norm,
                                           c_adh if beta > 0 else 0.0, b.max_candidates, rec_idx, rec_w, rec_g, cap,
                                           bsw, s.gb, s.bvisc, s.badh, s.bcount)
            if max(written) <= cap:
                break
            pairs.grow(written)
        pairs.take(s.bcount, written, b)

    def _external_accelerations(self, state, neighbors, params, forcing, out) -> None:
        """Gravity, the walls' laminar viscosity, adhesion, push/pull into ``out`` (and the CSF surface
        tension); the fluid pairs' laminar viscosity and [AAT13]'s cohesion are in the fused force pass,
        which reads the normals computed here."""
        kern = self.kernel(params)
        gamma, c_coh, beta, _ = self.surface_tension_coefficients(params)
        normals = self.buf("normals", state.n, 3)
        mu = params.viscosity / self.laplacian_normalisation(params) if params.viscosity > 0 else 0.0
        if gamma > 0.0:
            parallel.run(_normals_range, state.n, state.x, state.mass, state.rho, neighbors.nbr, neighbors.nbr_count,
                         self.period, kern.h, kern.kind, kern.w_norm, normals, DIM_TAGS[self.dim])
        self.normals = normals
        # a pair cache marker (pv of length 2) with fluid viscosity and cohesion 0: the shared pass then runs
        # no fluid pair loop
        marker = (np.zeros(2, dtype=np.int64), np.zeros(2, dtype=np.int32), np.zeros(2, dtype=np.float32))
        nonpressure_pass(state.x, state.v, state.mass, state.rho, neighbors.nbr, neighbors.nbr_count, self.period,
                         kern, params.rest_density, 0.0, mu * params.boundary_viscosity, self.step_data.sums.bvisc,
                         normals, 0.0, c_coh, self.step_data.sums.badh, beta, gravity3(params),
                         forcing.packed(params.interaction_radius, params.interaction_strength), out, marker)
        if params.csf_surface_tension and params.surface_tension > 0.0:
            grad_c = self.buf("csf_grad_c", state.n, 3)
            self.curvature = self.buf("csf_curvature", state.n)
            colour_gradient_pass(state.x, state.mass, params.rest_density, neighbors.nbr, neighbors.nbr_count,
                                 self.period, kern, self.step_data.sums.gb, grad_c)
            self.surface_delta = self.buf("csf_delta", state.n)
            curvature_pass(state.x, state.mass, params.rest_density, neighbors.nbr, neighbors.nbr_count, self.period,
                           kern, grad_c, self.curvature, self.surface_delta)
            force_pass(params.rest_density, grad_c, self.curvature, self.surface_delta, params.surface_tension, out)

    def accelerations(self, state, neighbors, params, forcing, a, drho):
        """a^n and D rho / Dt at the state's positions, predicted velocities and densities; also the
        fluid pressure (returned) and the wall pressure (self._p_b). Returns (p, max |a|)."""
        n = state.n
        rho0 = params.rest_density
        B = self.stiffness(params)
        c0 = self.sound_speed(params)
        self._boundary_pass(state, params)
        p = self.scratch("p", state.p)
        parallel.run(_tait_range, n, state.rho, rho0, B, P_MIN_FRACTION * B, p)
        b = self.boundary
        p_b = self.buf("p_b", b.n)
        rho_b = self.buf("rho_b_abs", b.n)
        p_b[:] = 0.0
        rho_b[:] = rho0
        g = gravity3(params)
        pr = self.pairs
        parallel.run(_adami_range, pr.active.shape[0], pr.active, pr.bf_start, pr.bf_pair, pr.bf_fluid, pr.fb_w,
                     state.x, b.x, state.rho, p, g, rho0, B, p_b, rho_b)
        self._external_accelerations(state, neighbors, params, forcing, a)
        kern = self.kernel(params)
        mu = params.viscosity / self.laplacian_normalisation(params) if params.viscosity > 0 else 0.0
        alpha = params.artificial_viscosity
        gamma, c_coh, _, _ = self.surface_tension_coefficients(params)
        parts = parallel.run(_forces_range, n, state.x, state.v, state.mass, state.rho, p, neighbors.nbr,
                             neighbors.nbr_count, self.period, kern.h, kern.kind, kern.w_norm, c0, alpha,
                             alpha * params.boundary_viscosity, params.density_diffusion, mu, g, rho0, gamma, c_coh,
                             self.normals, b.x, p_b, rho_b, pr.fluid_major, a, drho,
                             DIM_TAGS[self.dim])
        return p, math.sqrt(max(parts)) if parts else 0.0

    def step(self, state, neighbors, params, dt, forcing):
        """One step: boundary pairs, Tait pressure, wall pressure [AHA12], accelerations and density rate
        at x^n, then the leapfrog kick-drift (module doc); stability guard; commit."""
        n = state.n
        a = self.scratch("a", state.a)
        drho = self.scratch("drho", state.extra["drho"])
        p, amax = self.accelerations(state, neighbors, params, forcing, a, drho)
        v_new = self.scratch("v", state.v)
        rho_pred = self.scratch("rho", state.rho)
        parallel.run(_kick_range, n, state.v, state.a, state.rho, state.extra["drho"], a, drho, self._last_dt, dt,
                     params.rest_density, v_new, rho_pred)
        stats = StepStats(dt=dt, max_speed=0.0, iterations=0)
        stats.extra["sound_speed"] = self.sound_speed(params)
        # x^(n+1) = x^n + dt v^(n+1/2) with the clamp and the guard; then the state's velocity becomes the
        # prediction v^(n+1/2) + dt/2 a^n (with the clamp's reflection)
        try:
            self.finish(state, params, dt, rho_pred, v_new, stats, a=a, p=p, drho=drho)
        except InstabilityDetected as exc:
            if exc.advice is None:
                # the step already obeys the acoustic limit of c0: what breaks is the premise of c0
                seen = max(float(np.sqrt(np.nanmax(np.sum(state.v * state.v, axis=1)))) if n else 0.0,
                           self.premise_speed(params))
                exc.advice = (f"the sound speed c0 = {self.sound_speed(params):.3g} m/s is chosen for flow speeds up "
                              f"to expected_max_speed = {params.expected_max_speed:g} m/s (the last good state moved "
                              f"at up to {seen:.3g} m/s); raise expected_max_speed (e.g. to {_round_up(1.5 * seen)}) "
                              f"or lower cfl_number (now {params.cfl_number:g})")
            raise
        state.v += (0.5 * dt) * state.a
        self._p_b = self.buf("p_b_out", self.boundary.n)
        np.copyto(self._p_b, self.buf("p_b", self.boundary.n))
        self.last_accel_max = amax
        self.note_step(dt, True)
        return stats
