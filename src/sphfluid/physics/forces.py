"""The [MCG03] internal forces and body forces, fused into one pass over the neighbours.

For particle i, with r_ij = r_i - r_j, and f the force density of [MCG03]:

* pressure, symmetric form [MCG03 eq. (10)]:
  f_i = - sum_j m_j (p_i + p_j) / (2 rho_j) grad W_spiky(r_ij)
* viscosity [MCG03 eq. (14)]: f_i = mu sum_j m_j (v_j - v_i) / rho_j lap W_visc(|r_ij|)
* surface tension from the colour field c_s = sum_j m_j / rho_j W_poly6 [MCG03 eqs. (15)-(19)]:
  n = grad c_s, f = -sigma lap(c_s) n / |n|, only where |n| > threshold
* gravity, the body force rho g, and an optional push/pull force around a point
  (the viewer's mouse), given as accelerations.

The acceleration is a_i = f_i / rho_i [MCG03 eq. (8)]. Dividing by rho_i makes the
pressure and viscosity pair terms m_i a_i = -m_i m_j (p_i + p_j)/(2 rho_i rho_j) grad W
antisymmetric in (i, j): pair forces obey Newton's third law and momentum is conserved
to round-off. The colour-field surface tension is not pairwise antisymmetric (a known
property of the [MCG03] model) and does not conserve momentum exactly.

The same pass can also finish the step for particle i once a_i is known (symplectic
Euler into separate output arrays, collisions, guard bookkeeping): a_i depends only on
the old state, so fusing saves a pass over memory and a compiled function. The kernel
formulas are written out in the loop rather than called, because Numba's IR inlining
of the kernels.py functions costs seconds of compile time; they are the same formulas
as kernels.py (poly6, spiky gradient, viscosity Laplacian, poly6 gradient/Laplacian), and
tests/invariants/test_invariants.py (test_forces_match_an_independent_numpy_transcription) checks this
pass against a NumPy evaluation built on kernels.py.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .. import parallel
from ..indexing import DIM_TAGS, U
from .collide import SAFE_FASTMATH, collide_one

_NO_GEOMETRY = (np.zeros(3), np.ones(3), np.zeros((0, 4)), np.zeros(1, dtype=np.int64), np.zeros((0, 4)))


def muller_accelerations(x, v, mass, rho, p, nbr, nbr_count, h, c_poly6, c_spiky, c_visc_lap,
                         mu, sigma, threshold, gravity, push, a):
    """Write a_i for every particle. gravity is (3,); push is (center x, y, z, radius, signed strength)."""
    lower, upper, planes, poly_start, spheres = _NO_GEOMETRY
    parallel.run(_forces_range, x.shape[0], DIM_TAGS[x.shape[1]], x, v, mass / rho, rho, p, nbr, nbr_count, h,
                 c_poly6, c_spiky, c_visc_lap, mu, sigma, threshold, gravity, push, a, False, 0.0,
                 lower[:x.shape[1]], upper[:x.shape[1]], planes, poly_start, spheres, 0.0, x, v, x.view(np.int64),
                 v.view(np.int64), x.reshape(-1), v.reshape(-1), nbr.reshape(-1))


def muller_step(x, v, mass, rho, p, nbr, nbr_count, h, c_poly6, c_spiky, c_visc_lap, mu, sigma, threshold,
                gravity, push, a, dt, lower, upper, planes, poly_start, spheres, restitution, x_out, v_out):
    """Accelerations, then v_out = v + dt a, x_out = x + dt v_out and collisions.

    Returns (max finite speed^2 after the step, number of particles with non-finite results).
    """
    parts = parallel.run(_forces_range, x.shape[0], DIM_TAGS[x.shape[1]], x, v, mass / rho, rho, p, nbr, nbr_count,
                         h, c_poly6, c_spiky, c_visc_lap, mu, sigma, threshold, gravity, push, a, True, dt, lower,
                         upper, planes, poly_start, spheres, restitution, x_out, v_out, x_out.view(np.int64),
                         v_out.view(np.int64), x.reshape(-1), v.reshape(-1), nbr.reshape(-1))
    return max(q[0] for q in parts), sum(q[1] for q in parts)


# vol = m / rho, divided once per particle by the callers rather than once per pair here
# (one division a particle instead of one a pair; measured: docs/developer/performance.md)
@nb.njit(nogil=True, fastmath=SAFE_FASTMATH, cache=True)
def _forces_range(dim_tag, x, v, vol, rho, p, nbr, nbr_count, h, c_poly6, c_spiky, c_visc_lap, mu, sigma, threshold,
                  gravity, push, a, integrate, dt, lower, upper, planes, poly_start, spheres, restitution,
                  x_out, v_out, x_bits, v_bits, xf, vf, nbrf, start, stop):
    # the dimension a compile-time constant in 2D (an array of dim axes, indexing.DIM_TAGS), where
    # it is faster with the same bits; 3D keeps the run-time x.shape[1] (no gain there), as the
    # fused search kernels of density.py do, where the constant made 3D slower
    # (docs/developer/performance.md)
    dim = 2 if dim_tag.ndim == 2 else x.shape[1]
    ud = U(dim)  # the pair loop: unsigned indices into xf, vf, nbrf, flat views of x, v, nbr (sphfluid/indexing.py)
    width = U(nbr.shape[1])
    h2 = h * h
    g0 = gravity[0]
    g1 = gravity[1]
    g2 = gravity[2]
    pc0 = push[0]
    pc1 = push[1]
    pc2 = push[2]
    pr = push[3]
    pa = push[4]
    # lap W_poly6(0) = -6 c h^2 (dim h^2)   (kernels.poly6_lap at r = 0)
    lap_self = -6.0 * c_poly6 * h2 * (dim * h2)
    vmax2 = 0.0
    bad = 0
    for i in range(start, stop):
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        vi0 = v[i, 0]
        vi1 = v[i, 1]
        xi2 = 0.0
        vi2 = 0.0
        if dim == 3:
            xi2 = x[i, 2]
            vi2 = v[i, 2]
        pi = p[i]
        rhoi = rho[i]
        fp0 = 0.0  # pressure force density
        fp1 = 0.0
        fp2 = 0.0
        fv0 = 0.0  # viscosity force density / mu
        fv1 = 0.0
        fv2 = 0.0
        n0 = 0.0  # colour-field gradient
        n1 = 0.0
        n2 = 0.0
        lapc = vol[i] * lap_self
        row = U(i) * width
        for t in range(U(nbr_count[i])):
            j = U(nbrf[row + t])
            u = ud * j
            d0 = xi0 - xf[u]
            d1 = xi1 - xf[u + U(1)]
            r2 = d0 * d0 + d1 * d1
            d2 = 0.0
            if dim == 3:
                d2 = xi2 - xf[u + U(2)]
                r2 += d2 * d2
            if r2 >= h2:
                continue
            r = math.sqrt(r2)
            vol_j = vol[j]
            hr = h - r
            q = h2 - r2
            # pressure: -m_j (p_i + p_j) / (2 rho_j) grad W_spiky,  grad W_spiky = -3 c (h - r)^2 r_vec / r
            if r > 0.0:
                sp = 1.5 * vol_j * (pi + p[j]) * c_spiky * hr * hr / r
                fp0 += sp * d0
                fp1 += sp * d1
                fp2 += sp * d2
            # viscosity: m_j (v_j - v_i) / rho_j lap W_visc,  lap W_visc = c (h - r)
            vl = vol_j * c_visc_lap * hr
            fv0 += vl * (vf[u] - vi0)
            fv1 += vl * (vf[u + U(1)] - vi1)
            if dim == 3:
                fv2 += vl * (vf[u + U(2)] - vi2)
            # colour field: grad W_poly6 = -6 c (h^2 - r^2)^2 r_vec,  lap = -6 c (h^2 - r^2)(dim (h^2 - r^2) - 4 r^2)
            cg = -6.0 * vol_j * c_poly6 * q
            n0 += cg * q * d0
            n1 += cg * q * d1
            n2 += cg * q * d2
            lapc += cg * (dim * q - 4.0 * r2)
        inv_rho = 1.0 / rhoi
        a0 = (fp0 + mu * fv0) * inv_rho + g0
        a1 = (fp1 + mu * fv1) * inv_rho + g1
        a2 = (fp2 + mu * fv2) * inv_rho + g2
        nn = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        if sigma > 0.0 and nn > threshold:
            s = -sigma * lapc / nn * inv_rho
            a0 += s * n0
            a1 += s * n1
            a2 += s * n2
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
        if integrate:
            # symplectic Euler: the position update uses the new velocity
            w0 = vi0 + dt * a0
            w1 = vi1 + dt * a1
            v_out[i, 0] = w0
            v_out[i, 1] = w1
            x_out[i, 0] = xi0 + dt * w0
            x_out[i, 1] = xi1 + dt * w1
            if dim == 3:
                w2 = vi2 + dt * a2
                v_out[i, 2] = w2
                x_out[i, 2] = xi2 + dt * w2
            # non-finite check on the stored bits (an all-ones exponent is inf or NaN): fast-math
            # may fold a floating-point isfinite() to true, an integer test it cannot touch
            finite = True
            for d in range(dim):
                if ((x_bits[i, d] >> 52) & 0x7FF) == 0x7FF or ((v_bits[i, d] >> 52) & 0x7FF) == 0x7FF:
                    finite = False
            if not finite:
                bad += 1
                continue
            collide_one(x_out, v_out, i, dim, lower, upper, planes, poly_start, spheres, restitution)
            sp2 = v_out[i, 0] * v_out[i, 0] + v_out[i, 1] * v_out[i, 1]
            if dim == 3:
                sp2 += v_out[i, 2] * v_out[i, 2]
            if sp2 > vmax2:
                vmax2 = sp2
    return vmax2, bad
