"""Numba passes shared by the pressure solvers (wcsph, pcisph, dfsph): one loop over the
neighbours each, over plain arrays, run on all cores by ``parallel.run``.

* :func:`density_pass`: rho_i = sum_j m_j W_ij + rho0 sum_b V_b W_ib ([AIA12]), from
  the per-particle boundary sums that the solver's boundary pass (boundary/search.py) made
  just before and every later pass reuses (the boundary is static, so sum_b V_b grad W_ib
  and the viscous wall sum are per-particle constants of the step), and optionally DFSPH's
  factor alpha_i and a cache of V_j grad W_ij per neighbour pair; this module takes the
  boundary's arrays as arguments and imports nothing from boundary/ (layers import downwards);
* :func:`normals_pass`: the surface normals of [AAT13];
* :func:`nonpressure_pass`: gravity, viscosity (Morris, Fox & Zhu 1997 eq. (8), fluid
  and walls), surface tension and adhesion ([AAT13]), the push/pull tool;
* :func:`advect_pass`: x <- x + dt v, periodic wrap, and the last-resort clamp to the
  walls and obstacles (physics/collide.py), counting how often the clamp had to act.

Displacements use the minimum image on periodic axes (``period[d] > 0``; 0: none).
Kernels are those of kernels/spline.py (``kind``, normalisation ``kw``).

References: [AIA12] Akinci et al. 2012 (boundary/particles.py); [AAT13] Akinci,
Akinci & Teschner 2013, Versatile surface tension and adhesion for SPH fluids, ACM TOG
32(6) 182; [MFZ97] Morris, Fox & Zhu 1997, Modeling low Reynolds number incompressible
flows using SPH, J. Comput. Phys. 136, 214-226.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .. import parallel
from ..indexing import DIM_TAGS, U
from ..kernels.spline import TINY, VISC_EPS, cohesion_w, kernel_f_inv, kernel_w
from .collide import SAFE_FASTMATH, collide_one, count_non_finite


@nb.njit(inline="always", fastmath=True, cache=True)
def wrap(d, period):
    """Minimum-image displacement component (period 0: not periodic)."""
    if period > 0.0:
        return d - period * math.floor(d / period + 0.5)
    return d


@nb.njit(inline="always", cache=True)
def neighbour_scratch(width):
    """One thread's scratch for :func:`gather_neighbours`, for up to ``width`` neighbours:
    (bd0, bd1, bd2, bw0, bw1, bw2, bm, brho); the third components stay 0 in 2D."""
    return (np.empty(width), np.empty(width), np.zeros(width), np.empty(width), np.empty(width), np.zeros(width),
            np.empty(width), np.empty(width))


@nb.njit(inline="always", fastmath=True, cache=True)
def gather_neighbours(nc, row, nbrf, xf, vf, mass, rho, dim, xi0, xi1, xi2, vi0, vi1, vi2, p0, p1, p2,
                      bd0, bd1, bd2, bw0, bw1, bw2, bm, brho):
    """Copy particle i's neighbour data into contiguous scratch (t < nc, the neighbours in
    ``nbrf[row:]``): offsets x_i - x_j (minimum image), velocity differences v_i - v_j, masses
    and densities. The pair terms then loop over the scratch without indirect loads, which
    LLVM vectorises (the density pass explains it)."""
    ud = U(dim)
    for t in range(nc):
        j = U(nbrf[row + t])
        u = ud * j
        bd0[t] = wrap(xi0 - xf[u], p0)
        bd1[t] = wrap(xi1 - xf[u + U(1)], p1)
        bw0[t] = vi0 - vf[u]
        bw1[t] = vi1 - vf[u + U(1)]
        if dim == 3:
            bd2[t] = wrap(xi2 - xf[u + U(2)], p2)
            bw2[t] = vi2 - vf[u + U(2)]
        bm[t] = mass[j]
        brho[t] = rho[j]


# --- density, boundary sums, DFSPH factor ---------------------------------------------------

def density_pass(x, mass, nbr, nbr_count, period, kern, rest_density, rho, gb, bcount, ncount, bsw, alpha=None,
                 pair_start=None, pidx=None, pf=None, den_min=0.0, pv=None):
    """Fill rho, ncount (all neighbours), and with ``alpha`` the DFSPH factor and the pair cache:
    pair p = pair_start[i] + t of particle i has neighbour pidx[p] and pf[p] = V_j grad W_ij
    (float32, (P, dim)). Streaming 12 bytes per pair makes a sweep less than half as long as
    gathering the neighbour's position (docs/developer/performance.md), and the minimum image
    of periodic axes is then applied here only.

    With the pair cache, ``pv[p] = m_j (x_ij . grad W_ij) / (r^2 + eta^2)`` (float32) too: the
    viscous weight of the pair in [MFZ97] eq. (8), which :func:`nonpressure_pass` can read
    instead of the positions while they are unchanged.

    The boundary sums come first, from their own pass, which the solver runs before this one
    (boundary/search.py ``boundary_sums``, whose kernel says why it is not inlined here): it
    fills ``bsw`` (sum_b V_b W_ib), ``gb`` (sum_b V_b grad W_ib) and ``bcount`` (boundary
    neighbours), which this pass adds to the fluid's sums."""
    want = alpha is not None
    if not want:
        alpha = np.zeros(1)
        pair_start = np.zeros(1, dtype=np.int64)
        pidx = np.zeros(1, dtype=np.int32)
        pf = np.zeros((1, x.shape[1]), dtype=np.float32)
    if pv is None:
        pv = np.zeros(1, dtype=np.float32)
    parallel.run(_density_range, x.shape[0], x, mass, nbr, nbr_count, period, kern.h, kern.kind, kern.w_norm,
                 rest_density, want, den_min, pair_start, pidx, pf, pv, rho, bsw, gb, bcount, ncount, alpha,
                 DIM_TAGS[x.shape[1]])


@nb.njit(nogil=True, fastmath=True, cache=True, error_model="numpy")
def _density_range(x, mass, nbr, nbr_count, period, h, kind, kw, rho0, want, den_min, pair_start, pidx, pf, pv, rho,
                   bsw, gb, bcount, ncount, alpha, dim_tag, start, stop):
    dim = dim_tag.ndim if dim_tag.ndim > 1 else dim_tag.shape[0]  # compile-time (indexing.py)
    ud = U(dim)
    xf = x.reshape(x.size)  # flat views, unsigned indices (sphfluid/indexing.py)
    gf = pf.reshape(pf.size)
    nbrf = nbr.reshape(nbr.size)
    width = U(nbr.shape[1])
    eps2 = VISC_EPS * h * h
    want_pv = want and pv.shape[0] > 1
    p0 = period[0]
    p1 = period[1]
    p2 = period[2]
    w0 = kernel_w(0.0, h, kind, kw)
    inv_rho0 = 1.0 / rho0
    bd0 = np.empty(nbr.shape[1])  # this thread's scratch for the neighbours' offsets and masses
    bd1 = np.empty(nbr.shape[1])
    bd2 = np.zeros(nbr.shape[1])
    bm = np.empty(nbr.shape[1])
    for i in range(start, stop):
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2] if dim == 3 else 0.0
        s = mass[i] * w0
        sg0 = 0.0  # sum_j V_j grad W_ij
        sg1 = 0.0
        sg2 = 0.0
        s2 = 0.0  # sum_j |V_j grad W_ij|^2
        row = U(i) * width
        base = U(pair_start[i]) if want else U(0)
        nc = U(nbr_count[i])
        # the neighbours' offsets and masses are gathered into contiguous scratch first, and the
        # kernels evaluated over it in a second loop, one without indirect loads, which LLVM
        # vectorises: the square root and the division four pairs at a time. (Also needed:
        # error_model="numpy", since Python's ZeroDivisionError check is an early exit that
        # keeps a loop scalar.) The pass takes two thirds of the time it did scalar
        # (docs/developer/performance.md). Only offsets and masses: not
        # gather_neighbours, whose velocities and densities this pass does not read.
        for t in range(nc):
            j = U(nbrf[row + t])
            u = ud * j
            bd0[t] = wrap(xi0 - xf[u], p0)
            bd1[t] = wrap(xi1 - xf[u + U(1)], p1)
            if dim == 3:
                bd2[t] = wrap(xi2 - xf[u + U(2)], p2)
            bm[t] = mass[j]
            if want:
                pidx[base + t] = j
        if want:
            for t in range(nc):
                d0 = bd0[t]
                d1 = bd1[t]
                d2 = bd2[t] if dim == 3 else 0.0
                r2 = d0 * d0 + d1 * d1 + d2 * d2
                r = math.sqrt(r2)
                s += bm[t] * kernel_w(r, h, kind, kw)
                # one division for both 1 / r (the gradient) and 1 / (r^2 + eta^2) (the viscous weight):
                # dd = 1 / (r (r^2 + eta^2)) (kernels/spline.py)
                r2e = r2 + eps2
                dd = 1.0 / (r * r2e + TINY)
                fk = kernel_f_inv(r, dd * r2e, h, kind, kw)
                mj = bm[t]
                f = mj * inv_rho0 * fk
                q = base + t
                if want_pv:
                    pv[q] = mj * fk * r2 * (dd * r)
                g0 = f * d0
                g1 = f * d1
                g2 = f * d2
                q *= ud
                gf[q] = g0
                gf[q + U(1)] = g1
                if dim == 3:
                    gf[q + U(2)] = g2
                sg0 += g0
                sg1 += g1
                sg2 += g2
                s2 += g0 * g0 + g1 * g1 + g2 * g2
        else:
            for t in range(nc):
                d0 = bd0[t]
                d1 = bd1[t]
                d2 = bd2[t] if dim == 3 else 0.0
                s += bm[t] * kernel_w(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h, kind, kw)
        rho[i] = s + rho0 * bsw[i]
        ncount[i] = nbr_count[i] + bcount[i]
        if want:
            # alpha_i of eq. (11) [BK17] in rest volumes V_j = m_j / rho0 (rho_i ~ rho0):
            # 1 / (|sum_j V_j grad W_ij + sum_b V_b grad W_ib|^2 + sum_j |V_j grad W_ij|^2)
            t0 = sg0 + gb[i, 0]
            t1 = sg1 + gb[i, 1]
            t2 = sg2 + (gb[i, 2] if dim == 3 else 0.0)
            den = t0 * t0 + t1 * t1 + t2 * t2 + s2
            # floor: a particle whose only neighbours sit at the edge of the support would get an
            # unbounded factor from vanishing gradients (den_min: 1/10 of a full lattice's sum)
            alpha[i] = 1.0 / max(den, den_min)


@nb.njit(inline="always", fastmath=True, cache=True)
def pair_divergence(i, vf, pair_start, pidx, gf, nd):
    """sum_j V_j (v_i - v_j) . grad W_ij over the pair cache of :func:`density_pass`: the fluid part of
    -D rho_i / D t / rho0. ``vf``, ``gf``: flat views of v and pf; ``nd``: the dimension, a
    compile-time constant (sphfluid/indexing.py)."""
    dim = U(nd)
    u = dim * U(i)
    vi0 = vf[u]
    vi1 = vf[u + U(1)]
    vi2 = vf[u + U(2)] if nd == 3 else 0.0
    s = 0.0
    for p in range(U(pair_start[i]), U(pair_start[i + 1])):
        uj = dim * U(pidx[p])
        q = dim * p
        s += (vi0 - vf[uj]) * gf[q] + (vi1 - vf[uj + U(1)]) * gf[q + U(1)]
        if nd == 3:
            s += (vi2 - vf[uj + U(2)]) * gf[q + U(2)]
    return s


@nb.njit(nogil=True, fastmath=True, cache=True)
def pressure_velocity_range(v, k, kappa, kb, pair_start, pidx, pf, gb, FB, dt, accumulate,
                            dim_tag, start, stop):
    """v_i -= dt (sum_j V_j (k_i + k_j) grad W_ij + sum_b V_b (k_i + k_b) grad W_ib); kappa_i += k_i.

    The symmetric pressure acceleration of the implicit solvers in units of k = p / rho0
    (m^2/s^2), with rest volumes V = m / rho0 [BK17 eq. (8) and the one before]: it is the
    gradient of the density constraints of the fluid and of the boundary particles, so a
    projection with it never adds kinetic energy (boundary/particles.py). Reads the pair
    cache of :func:`density_pass` and the fluid-major boundary pairs ``FB`` (``BoundaryPairs.fluid_major``,
    fields start, idx, g, read by name); ``FB.g`` is the gradient the boundary constraints were
    measured with (DFSPH's divergence solve: ``BoundaryPairs.fb_gn``, along the wall normal;
    otherwise ``fb_g``), while the fluid particle's own term k_i gb_i keeps the full sum of V_b grad W_ib.

    Pair loops index with unsigned integers into flat views, the dimension a compile-time
    constant (``dim_tag``; sphfluid/indexing.py); ``v`` and ``pf`` must be C-contiguous.
    """
    fb_start = FB.start
    fb_idx = FB.idx
    fb_g = FB.g
    nd = dim_tag.ndim if dim_tag.ndim > 1 else dim_tag.shape[0]  # compile-time (indexing.py)
    dim = U(nd)
    vf = v.reshape(v.size)
    gf = pf.reshape(pf.size)
    fbg = fb_g.reshape(fb_g.size)
    for i in range(start, stop):
        ki = k[i]
        s0 = ki * gb[i, 0]
        s1 = ki * gb[i, 1]
        s2 = ki * gb[i, 2] if nd == 3 else 0.0
        for p in range(U(fb_start[i]), U(fb_start[i + 1])):
            kbp = kb[U(fb_idx[p])]
            q = dim * p
            s0 += kbp * fbg[q]
            s1 += kbp * fbg[q + U(1)]
            if nd == 3:
                s2 += kbp * fbg[q + U(2)]
        for p in range(U(pair_start[i]), U(pair_start[i + 1])):
            ks = ki + k[U(pidx[p])]
            q = dim * p
            s0 += ks * gf[q]
            s1 += ks * gf[q + U(1)]
            if nd == 3:
                s2 += ks * gf[q + U(2)]
        u = dim * U(i)
        vf[u] -= dt * s0
        vf[u + U(1)] -= dt * s1
        if nd == 3:
            vf[u + U(2)] -= dt * s2
        if accumulate:
            kappa[i] += ki


# --- density of the boundary particles next to the fluid (boundary/particles.py) ----------------

def boundary_density_pass(pairs, boundary, mass, rest_density, out):
    """out_b = rho_b / rho0 = self_density_b + sum_f V_f W_bf (V_f = m_f / rho0), for every b."""
    out[:] = boundary.self_density
    parallel.run(_boundary_density_range, pairs.active.shape[0], pairs.active, pairs.bf_start, pairs.bf_pair,
                 pairs.bf_fluid, pairs.fb_w, mass, 1.0 / rest_density, boundary.self_density, out)


@nb.njit(nogil=True, fastmath=True, cache=True)
def _boundary_density_range(active, bf_start, bf_pair, bf_fluid, fb_w, mass, inv_rho0, self_density, out, start,
                            stop):
    for a in range(start, stop):
        b = active[a]
        s = self_density[b]
        for q in range(bf_start[b], bf_start[b + 1]):
            s += mass[bf_fluid[q]] * inv_rho0 * fb_w[bf_pair[q]]
        out[b] = s


# --- surface normals of [AAT13] --------------------------------------------------------------

def normals_pass(x, mass, rho, nbr, nbr_count, period, kern, out, pair_cache=None, rest_density=0.0):
    """n_i of [AAT13] into ``out``. With ``pair_cache`` = (pair_start, pidx, pf) of this step's
    :func:`density_pass` (positions unchanged since) the sum reads the cached V_j grad W_ij:
    n_i = h rho0 sum_j pf_ij / rho_j, the same formula with the gradient in float32 and no
    kernel evaluated: a tenth of the time of the pass that gathers positions
    (docs/developer/performance.md)."""
    if pair_cache is not None:
        pair_start, pidx, pf = pair_cache
        parallel.run(_normals_cached_range, x.shape[0], rho, rest_density, kern.h, pair_start, pidx, pf, out,
                     DIM_TAGS[x.shape[1]])
        return
    parallel.run(_normals_range, x.shape[0], x, mass, rho, nbr, nbr_count, period, kern.h, kern.kind, kern.w_norm,
                 out)


@nb.njit(nogil=True, fastmath=True, cache=True)
def _normals_cached_range(rho, rho0, h, pair_start, pidx, pf, out, dim_tag, start, stop):
    """n_i = h rho0 sum_j pf[p] / rho_j over the pair cache (pf[p] = V_j grad W_ij, V_j = m_j / rho0)."""
    nd = dim_tag.ndim if dim_tag.ndim > 1 else dim_tag.shape[0]  # compile-time (indexing.py)
    ud = U(nd)
    gf = pf.reshape(pf.size)
    c = h * rho0
    for i in range(start, stop):
        n0 = 0.0
        n1 = 0.0
        n2 = 0.0
        for p in range(U(pair_start[i]), U(pair_start[i + 1])):
            w = 1.0 / rho[U(pidx[p])]
            q = ud * p
            n0 += w * gf[q]
            n1 += w * gf[q + U(1)]
            if nd == 3:
                n2 += w * gf[q + U(2)]
        out[i, 0] = c * n0
        out[i, 1] = c * n1
        if nd == 3:
            out[i, 2] = c * n2


@nb.njit(nogil=True, fastmath=True, cache=True)
def _normals_range(x, mass, rho, nbr, nbr_count, period, h, kind, kw, out, start, stop):
    # n_i = h sum_j m_j / rho_j grad W_ij  [AAT13]: the scaled colour-field gradient,
    # pointing into the fluid, |n| ~ 1 at the surface and ~ 0 inside
    dim = x.shape[1]
    for i in range(start, stop):
        n0 = 0.0
        n1 = 0.0
        n2 = 0.0
        for t in range(nbr_count[i]):
            j = nbr[i, t]
            d0 = wrap(x[i, 0] - x[j, 0], period[0])
            d1 = wrap(x[i, 1] - x[j, 1], period[1])
            r2 = d0 * d0 + d1 * d1
            d2 = 0.0
            if dim == 3:
                d2 = wrap(x[i, 2] - x[j, 2], period[2])
                r2 += d2 * d2
            r = math.sqrt(r2)
            rhoj = rho[j]
            dd = 1.0 / (r * rhoj + TINY)  # 1 / r and 1 / rho_j from one division (kernels/spline.py)
            f = mass[j] * (dd * r) * kernel_f_inv(r, dd * rhoj, h, kind, kw)
            n0 += f * d0
            n1 += f * d1
            n2 += f * d2
        out[i, 0] = h * n0
        out[i, 1] = h * n1
        if dim == 3:
            out[i, 2] = h * n2


# --- non-pressure accelerations ----------------------------------------------------------------

def nonpressure_pass(x, v, mass, rho, nbr, nbr_count, period, kern, rest_density, viscosity, wall_viscosity,
                     bvisc, normals, gamma, c_coh, badh, beta, gravity, push, a, pair_cache=None):
    """a_i = g + viscosity + surface tension + adhesion + push/pull (module doc).

    ``pair_cache`` = (pair_start, pidx, pv) of this step's :func:`density_pass` (the positions
    unchanged since): the viscosity then reads the pairs' viscous weights pv instead of
    gathering positions and evaluating the kernel (the same formula, the weight in float32; a
    fifth of the time, docs/developer/performance.md); with surface tension
    only the cohesion loop gathers positions.
    """
    if pair_cache is None:
        pair_cache = (np.zeros(1, dtype=np.int64), np.zeros(1, dtype=np.int32), np.zeros(1, dtype=np.float32))
    parallel.run(_nonpressure_range, x.shape[0], x, v, mass, rho, nbr, nbr_count, period, kern.h, kern.kind,
                 kern.w_norm, rest_density, viscosity, wall_viscosity, bvisc, normals, gamma, c_coh, badh, beta,
                 gravity, push, *pair_cache, a, DIM_TAGS[x.shape[1]])


@nb.njit(nogil=True, fastmath=True, cache=True, error_model="numpy")
def _nonpressure_range(x, v, mass, rho, nbr, nbr_count, period, h, kind, kw, rho0, mu, mu_wall, bvisc, normals,
                       gamma, c_coh, badh, beta, gravity, push, pair_start, pidx, pv, a, dim_tag, start, stop):
    dim = dim_tag.ndim if dim_tag.ndim > 1 else dim_tag.shape[0]  # compile-time (indexing.py)
    ud = U(dim)  # the pair loops: unsigned indices into flat views
    vf = v.reshape(v.size)
    xf = x.reshape(x.size)
    nbrf = nbr.reshape(nbr.size)
    nf = normals.reshape(normals.size)  # (n, 3) whatever the dimension
    p0 = period[0]
    p1 = period[1]
    p2 = period[2]
    width = U(nbr.shape[1])
    eps2 = VISC_EPS * h * h
    st = gamma > 0.0
    cached = pv.shape[0] > 1  # the viscosity from the pair cache; positions only for the cohesion
    pc0 = push[0]
    pc1 = push[1]
    pc2 = push[2]
    pr = push[3]
    pa = push[4]
    # this thread's scratch: the neighbours' offsets, relative velocities, masses, densities and
    # normal differences
    w = nbr.shape[1]
    bd0, bd1, bd2, bw0, bw1, bw2, bm, brho = neighbour_scratch(w)
    bn0 = np.zeros(w)
    bn1 = np.zeros(w)
    bn2 = np.zeros(w)
    for i in range(start, stop):
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2] if dim == 3 else 0.0
        vi0 = v[i, 0]
        vi1 = v[i, 1]
        vi2 = v[i, 2] if dim == 3 else 0.0
        rhoi = rho[i]
        inv_rhoi = 1.0 / rhoi
        a0 = gravity[0]
        a1 = gravity[1]
        a2 = gravity[2]
        if st:
            ni0 = normals[i, 0]
            ni1 = normals[i, 1]
            ni2 = normals[i, 2] if dim == 3 else 0.0
        else:
            ni0 = 0.0
            ni1 = 0.0
            ni2 = 0.0
        if cached and mu > 0.0:
            # the same viscous sum from the pair cache: pv = m_j (x_ij . grad W_ij) / (r^2 + eta^2)
            for p in range(U(pair_start[i]), U(pair_start[i + 1])):
                j = U(pidx[p])
                s = 2.0 * mu * inv_rhoi * pv[p] / rho[j]
                u = ud * j
                a0 += s * (vi0 - vf[u])
                a1 += s * (vi1 - vf[u + U(1)])
                if dim == 3:
                    a2 += s * (vi2 - vf[u + U(2)])
        row = U(i) * width
        nc = U(nbr_count[i]) if st or not cached else U(0)
        # gathered first, then the pair terms over the scratch (gather_neighbours)
        gather_neighbours(nc, row, nbrf, xf, vf, mass, rho, dim, xi0, xi1, xi2, vi0, vi1, vi2, p0, p1, p2,
                          bd0, bd1, bd2, bw0, bw1, bw2, bm, brho)
        if st:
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
            r2 = d0 * d0 + d1 * d1 + d2 * d2
            r = math.sqrt(r2)
            # the pair's four reciprocals, 1 / r, 1 / (r^2 + eta^2), 1 / rho_j and 1 / (rho_i + rho_j),
            # from one division instead of five (kernels/spline.py)
            rhoj = brho[t]
            r2e = r2 + eps2
            sr = rhoi + rhoj
            dd = 1.0 / (r * r2e * rhoj * sr + TINY)
            if mu > 0.0 and not cached:
                # [MFZ97] eq. (8): sum_j m_j (mu_i + mu_j) / (rho_i rho_j) (x_ij . grad W_ij) / (r^2 + eta^2) v_ij
                f = kernel_f_inv(r, dd * r2e * rhoj * sr, h, kind, kw)
                s = 2.0 * mu * bm[t] * inv_rhoi * f * r2 * (dd * r * sr)
                a0 += s * bw0[t]
                a1 += s * bw1[t]
                a2 += s * bw2[t]
            if st:
                # [AAT13]: K_ij (cohesion + curvature), K_ij = 2 rho0 / (rho_i + rho_j)
                kij = 2.0 * rho0 * (dd * r * r2e * rhoj)
                c = gamma * bm[t] * cohesion_w(r, h, c_coh) * (dd * r2e * rhoj * sr)
                c = c if r > 0.0 else 0.0
                a0 -= kij * (c * d0 + gamma * bn0[t])
                a1 -= kij * (c * d1 + gamma * bn1[t])
                a2 -= kij * (c * d2 + gamma * bn2[t])
        if mu_wall > 0.0:
            # the same viscous term against boundary particles at rest: m_b / rho_b -> V_b
            s = 2.0 * mu_wall * inv_rhoi * bvisc[i]
            a0 += s * vi0
            a1 += s * vi1
            a2 += s * vi2
        if beta > 0.0:
            # adhesion [AAT13]: -beta sum_b psi_b A(r) x_ib / r
            a0 -= beta * rho0 * badh[i, 0]
            a1 -= beta * rho0 * badh[i, 1]
            if dim == 3:
                a2 -= beta * rho0 * badh[i, 2]
        if pa != 0.0:
            e0 = xi0 - pc0
            e1 = xi1 - pc1
            e2 = xi2 - pc2 if dim == 3 else 0.0
            er = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            if er < pr and er > 0.0:
                s = pa * (1.0 - er / pr) / er
                a0 += s * e0
                a1 += s * e1
                a2 += s * e2
        a[i, 0] = a0
        a[i, 1] = a1
        if dim == 3:
            a[i, 2] = a2


# --- advection with the last-resort clamp ----------------------------------------------------------

def advect_pass(x, v, dt, period, geometry, restitution, x_out):
    """x_out = x + dt v, wrapped on periodic axes, then clamped out of solids (v reflected in place).

    Returns (max |v|^2, non-finite count, clamp count). With boundary particles doing their
    job the clamp count stays 0; the tests check that.
    """
    g = geometry
    # the kernel tests the stored bits of x_out and v (views of the same memory); for an array
    # that is not contiguous it gets a one-row dummy and NumPy counts afterwards
    in_kernel = x_out.flags.c_contiguous and v.flags.c_contiguous
    x_bits = x_out.view(np.int64) if in_kernel else _NO_BITS
    v_bits = v.view(np.int64) if in_kernel else _NO_BITS
    parts = parallel.run(_advect_range, x.shape[0], x, v, dt, period, g.lower, g.upper, g.planes, g.poly_start,
                         g.spheres, restitution, x_out, in_kernel, x_bits, v_bits)
    bad = sum(p[2] for p in parts) if in_kernel else count_non_finite(x_out, v)
    return max(p[0] for p in parts), bad, sum(p[1] for p in parts)


_NO_BITS = np.zeros((1, 3), dtype=np.int64)


@nb.njit(nogil=True, fastmath=SAFE_FASTMATH, cache=True)
def _advect_range(x, v, dt, period, lower, upper, planes, poly_start, spheres, restitution, x_out, check, x_bits,
                  v_bits, start, stop):
    dim = x.shape[1]
    vmax2 = 0.0
    clamped = 0
    bad = 0
    for i in range(start, stop):
        for d in range(dim):
            xd = x[i, d] + dt * v[i, d]
            if period[d] > 0.0:
                xd -= period[d] * math.floor((xd - lower[d]) / period[d])
            x_out[i, d] = xd
        y0 = x_out[i, 0]
        y1 = x_out[i, 1]
        y2 = x_out[i, 2] if dim == 3 else 0.0
        collide_one(x_out, v, i, dim, lower, upper, planes, poly_start, spheres, restitution)
        moved = (x_out[i, 0] != y0) or (x_out[i, 1] != y1)
        if dim == 3:
            moved = moved or (x_out[i, 2] != y2)
        if moved:
            clamped += 1
        # non-finite test on the stored bits (an all-ones exponent is inf or NaN), as in
        # physics/forces.py: fast-math may fold a floating-point isfinite() to true, and a
        # separate NumPy pass costs a pass over x and v. The two copies stay: one inlined helper
        # for both made the muller2003 force pass slower (docs/developer/performance.md)
        if check:
            finite = True
            for d in range(dim):
                if ((x_bits[i, d] >> 52) & 0x7FF) == 0x7FF or ((v_bits[i, d] >> 52) & 0x7FF) == 0x7FF:
                    finite = False
            if not finite:
                bad += 1
                continue
        s = 0.0
        for d in range(dim):
            s += v[i, d] * v[i, d]
        if s > vmax2:
            vmax2 = s
    return vmax2, clamped, bad


# --- small helpers ----------------------------------------------------------------------------------

def pair_offsets(nbr_count: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Exclusive prefix sum of the neighbour counts: pair k of particle i is start[i] + t."""
    n = nbr_count.shape[0]
    if out is None or out.shape[0] != n + 1:
        out = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(nbr_count, out=out[1:])
    out[0] = 0
    return out


def max_speed(v: np.ndarray) -> float:
    if v.shape[0] == 0:
        return 0.0
    return math.sqrt(max(parallel.run(_max_speed2_range, v.shape[0], v)))


@nb.njit(nogil=True, fastmath=True, cache=True)
def _max_speed2_range(v, start, stop):
    m = 0.0
    dim = v.shape[1]
    for i in range(start, stop):
        s = 0.0
        for d in range(dim):
            s += v[i, d] * v[i, d]
        if s > m:
            m = s
    return m
