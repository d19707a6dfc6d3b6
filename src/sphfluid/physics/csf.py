"""Continuum-surface-force (CSF) surface tension for the boundary-particle solvers.

Brackbill, Kothe & Zemach 1992 [BKZ92] write surface tension as a body force spread over
the interface by the gradient of a colour field c (1 in the fluid, 0 outside):

    f = sigma kappa n,   n = grad c,   kappa = -div(n / |n|)

so that the force per unit area of interface is sigma kappa and, at rest, the pressure jumps
by the Young-Laplace sigma kappa (sigma / R for a 2D drop of radius R). In SPH (Morris 2000,
Simulating surface tension with smoothed particle hydrodynamics, Int. J. Numer. Meth.
Fluids 33, 333-353 [Mor00]) n_i = sum_j V_j grad W_ij and the curvature is the SPH
divergence of the unit normals; where |n| is small (inside the fluid) its direction is
noise, so [Mor00] filters the normals: only particles with |n| > eps / h carry one, and the
divergence sums over those neighbours alone.

What this module does beyond [Mor00], and why (measured on rings of particles, tests/
test_droplet.py, and on the square droplet of validation/droplet.py):

1. **Rest volumes.** V_j = m_j / rho0, so c_i = sum_j V_j W_ij is the summed density over
   rho0. With the summed volumes m_j / rho_j the thin surface particles weigh more than
   the bulk, grad c one layer below the surface points outwards, and the curvature there
   flips sign (-0.55 / R on rings of particles).
2. **Free surface.** [Mor00] has two fluids; here there is no outer phase, so the colour
   field and the band of reliable normals exist on the inner side of the surface only.
   The plain SPH divergence over that one-sided band misses about 30 % of kappa (0.70 / R on
   rings of particles). A gradient correction [Bonet & Lok 1999] makes it exact for linear
   fields, but a band one particle layer thick makes the correction matrix
   L = sum_j V_j (x_j - x_i) (x) grad W_ij singular in the normal direction. The unit
   normals of a smooth surface change only along the surface, though (their derivative
   is the curvature tensor, which lives in the tangent plane), so only the tangential
   block of L is needed:

       2D: kappa_i = -(t.B.t) / (t.L.t),    t the unit tangent
       3D: kappa_i = -tr((T'BT) (T'LT)^-1), T the 3x2 tangent basis

   with B = sum_j V_j (nhat_j - nhat_i) (x) grad W_ij over the same neighbours as L. On the
   outer ring of a disc of particle rings (R / dx = 10, 20, both kernels) the mean of
   kappa_i r_i is 1.0000 (single particles within 7.4 %), on the outer shell of a ball of
   shells 2.002 (tests/reference/test_droplet.py). Walls count as fluid in the colour field (the boundary sum
   sum_b V_b grad W_ib of [AIA12] is added to n), so a wall is no interface.
3. **The filter.** eps = 0.3 (NORMAL_THRESHOLD): on a settled drop only the outer layer
   passes. With 0.1, particle disorder inside (h |n| up to 0.17, measured) let noisy normals
   and curvatures act inside the drop, and it tore into rings within 1.5 s.
4. **The delta function's weight.** [BKZ92]'s delta function |grad c| integrates to 1
   across the interface. Sampled at fluid particles only it integrates to D ~ 0.5 (the
   outer half of the colour jump has no particles), and the pressure jump would be half of
   sigma kappa. A constant D measured on a flat lattice surface (0.506) is not enough: on
   the settled drop the surface layer packs tighter along the surface and sits deeper in
   the layer below, and D fell to 0.96, 0.94, 0.93 of the lattice value at a / dx = 32, 48,
   64, taking the pressure jump with it (-5 % to -9 %). The delta function is therefore
   normalised along the surface, particle by particle:

       delta_i = |grad c_i| / S_i,   S_i = sum_j V_j |grad c_j| W_s(|x_ij - (x_ij . nhat_i) nhat_i|)

   over the band particles j (i included), with W_s the cubic spline in dim - 1 dimensions
   on the tangential distance: S_i is the local value of D, so sum_i V_i delta_i per unit
   area of surface is 1 whatever the arrangement, also for a band of several layers. The
   force per unit volume is sigma kappa_i delta_i nhat_i. With it the droplet's jump is 2-5 %
   below sigma / R at a / dx = 24 to 64 (DFSPH), with no trend.

Not included: a time-step limit for capillary waves; the solvers' CFL and viscous limits are
the only ones. [BKZ92]'s dt < sqrt(rho dx^3 / (2 pi sigma)) would not be enough: the square
droplet (sigma = 1 N/m, mu = 3 Pa s) went unstable above dt ~ 0.025 sqrt(rho0 dx^3 / sigma)
with every solver (DFSPH: dx = 5 mm stable at 0.25 ms, not at 0.35 ms; 6.7 mm: 0.5 and 1 ms;
10 mm: 0.5 and 2 ms, 1 ms marginal; PCISPH and WCSPH fail too at 5 mm and 1 ms). The droplet
case's viscous limit (mu = 10 Pa s) keeps it below.

References: [BKZ92] J. U. Brackbill, D. B. Kothe, C. Zemach, A continuum method for
modeling surface tension, J. Comput. Phys. 100 (1992) 335-354; [Mor00] above; [AIA12]
boundary/particles.py; J. Bonet, T.-S. L. Lok, Variational and momentum preservation
aspects of SPH formulations, Comput. Methods Appl. Mech. Engrg. 180 (1999) 97-115.
"""

from __future__ import annotations

import math

import numba as nb

from .. import parallel
from ..kernels.spline import kernel_f

#: [Mor00]'s filter: a particle carries a normal where h |grad c| exceeds this (on a lattice
#: or rings h |grad c| ~ 1 on the outer layer and < 0.02 below it; particle disorder inside a
#: drop gives up to 0.17, measured, which must stay out: module doc, point 3)
NORMAL_THRESHOLD = 0.3
#: t.L.t below this (1 for a full neighbourhood, 0.68-0.73 for a single flat lattice layer,
#: both kernels, h = 2 dx) is too few reliable neighbours along the surface to take a
#: derivative: kappa = 0 there (an isolated particle or pair)
TANGENTIAL_FLOOR = 0.05


@nb.njit(inline="always", fastmath=True, cache=True)
def _wrap(d, period):
    if period > 0.0:
        return d - period * math.floor(d / period + 0.5)
    return d


# --- colour gradient -----------------------------------------------------------------------------

def colour_gradient_pass(x, mass, rest_density, nbr, nbr_count, period, kern, gb, out):
    """out_i = sum_j V_j grad W_ij + gb_i (1/m; V_j = m_j / rho0, gb the boundary sum
    sum_b V_b grad W_ib, zeros for none): the colour gradient, pointing into the fluid. out is (n, 3)."""
    parallel.run(_colour_range, x.shape[0], x, mass, 1.0 / rest_density, nbr, nbr_count, period, kern.h, kern.kind,
                 kern.w_norm, gb, out)


@nb.njit(nogil=True, fastmath=True, cache=True)
def _colour_range(x, mass, inv_rho0, nbr, nbr_count, period, h, kind, kw, gb, out, start, stop):
    dim = x.shape[1]
    for i in range(start, stop):
        n0 = gb[i, 0]
        n1 = gb[i, 1]
        n2 = gb[i, 2] if dim == 3 else 0.0
        for t in range(nbr_count[i]):
            j = nbr[i, t]
            d0 = _wrap(x[i, 0] - x[j, 0], period[0])
            d1 = _wrap(x[i, 1] - x[j, 1], period[1])
            r2 = d0 * d0 + d1 * d1
            d2 = 0.0
            if dim == 3:
                d2 = _wrap(x[i, 2] - x[j, 2], period[2])
                r2 += d2 * d2
            f = mass[j] * inv_rho0 * kernel_f(math.sqrt(r2), h, kind, kw)
            n0 += f * d0
            n1 += f * d1
            n2 += f * d2
        out[i, 0] = n0
        out[i, 1] = n1
        out[i, 2] = n2


# --- curvature, delta function and force ----------------------------------------------------------

@nb.njit(inline="always", fastmath=True, cache=True)
def surface_w(r, h, k):
    """The cubic spline of kernels/spline.py in one dimension fewer (the surface's),
    whatever the solver's kernel: k = 4 / (3 h) for a 2D fluid's curves, 40 / (7 pi h^2) for
    a 3D fluid's surfaces."""
    q = r / h
    if q >= 1.0:
        return 0.0
    if q <= 0.5:
        return k * (6.0 * q * q * (q - 1.0) + 1.0)
    e = 1.0 - q
    return 2.0 * k * e * e * e


def _surface_norm(dim, h):
    return 4.0 / (3.0 * h) if dim == 2 else 40.0 / (7.0 * math.pi * h * h)


def curvature_pass(x, mass, rest_density, nbr, nbr_count, period, kern, grad_c, kappa, delta,
                   threshold=NORMAL_THRESHOLD):
    """Per particle of the filtered band (0 elsewhere): the curvature kappa_i = -div(nhat) in the
    tangential form of the module doc (1/m) and the delta function delta_i = |grad c_i| / S_i
    (1/m, point 4 of the module doc)."""
    parallel.run(_curvature_range, x.shape[0], x, mass, 1.0 / rest_density, nbr, nbr_count, period, kern.h, kern.kind,
                 kern.w_norm, _surface_norm(x.shape[1], kern.h), grad_c, threshold / kern.h, kappa, delta)


def force_pass(rest_density, grad_c, kappa, delta, sigma, a):
    """a_i += sigma kappa_i delta_i nhat_i / rho0 (the [BKZ92] force per unit mass, in rest volumes)
    into ``a`` ((n, dim)), from the output of :func:`curvature_pass` (0 off the band)."""
    parallel.run(_force_range, a.shape[0], 1.0 / rest_density, grad_c, kappa, delta, sigma, a)


@nb.njit(nogil=True, fastmath=True, cache=True)
def _curvature_range(x, mass, inv_rho0, nbr, nbr_count, period, h, kind, kw, ks, grad_c, nmin, kappa, delta, start,
                     stop):
    dim = x.shape[1]
    nmin2 = nmin * nmin
    for i in range(start, stop):
        ni0 = grad_c[i, 0]
        ni1 = grad_c[i, 1]
        ni2 = grad_c[i, 2] if dim == 3 else 0.0
        q = ni0 * ni0 + ni1 * ni1 + ni2 * ni2
        if q <= nmin2:
            kappa[i] = 0.0
            delta[i] = 0.0
            continue
        gi = math.sqrt(q)
        inv = 1.0 / gi
        e0 = ni0 * inv
        e1 = ni1 * inv
        e2 = ni2 * inv
        # B = sum_j V_j (nhat_j - nhat_i) (x) grad W_ij, L = sum_j V_j (x_j - x_i) (x) grad W_ij
        b00 = b01 = b02 = b10 = b11 = b12 = b20 = b21 = b22 = 0.0
        l00 = l01 = l02 = l11 = l12 = l22 = 0.0  # symmetric: grad W_ij is parallel to x_i - x_j
        area = mass[i] * inv_rho0 * gi * ks  # S_i, own term (the surface kernel at 0 is ks)
        for t in range(nbr_count[i]):
            j = nbr[i, t]
            nj0 = grad_c[j, 0]
            nj1 = grad_c[j, 1]
            nj2 = grad_c[j, 2] if dim == 3 else 0.0
            qj = nj0 * nj0 + nj1 * nj1 + nj2 * nj2
            if qj <= nmin2:
                continue
            gj = math.sqrt(qj)
            invj = 1.0 / gj
            d0 = _wrap(x[i, 0] - x[j, 0], period[0])
            d1 = _wrap(x[i, 1] - x[j, 1], period[1])
            r2 = d0 * d0 + d1 * d1
            d2 = 0.0
            if dim == 3:
                d2 = _wrap(x[i, 2] - x[j, 2], period[2])
                r2 += d2 * d2
            vj = mass[j] * inv_rho0
            # S_i += V_j |grad c_j| W_s(tangential distance): a band of several layers counts once
            rt2 = r2 - (d0 * e0 + d1 * e1 + d2 * e2) ** 2
            area += vj * gj * surface_w(math.sqrt(max(rt2, 0.0)), h, ks)
            f = vj * kernel_f(math.sqrt(r2), h, kind, kw)  # V_j grad W_ij = f d
            g0 = f * d0
            g1 = f * d1
            g2 = f * d2
            u0 = nj0 * invj - e0
            u1 = nj1 * invj - e1
            u2 = nj2 * invj - e2
            b00 += u0 * g0
            b01 += u0 * g1
            b02 += u0 * g2
            b10 += u1 * g0
            b11 += u1 * g1
            b12 += u1 * g2
            b20 += u2 * g0
            b21 += u2 * g1
            b22 += u2 * g2
            # (x_j - x_i) (x) grad W_ij = -f d (x) d
            l00 -= g0 * d0
            l01 -= g0 * d1
            l02 -= g0 * d2
            l11 -= g1 * d1
            l12 -= g1 * d2
            l22 -= g2 * d2
        k = 0.0
        if dim == 2:
            t0 = -e1
            t1 = e0
            tlt = t0 * t0 * l00 + 2.0 * t0 * t1 * l01 + t1 * t1 * l11
            if tlt > TANGENTIAL_FLOOR:
                tbt = t0 * (b00 * t0 + b01 * t1) + t1 * (b10 * t0 + b11 * t1)
                k = -tbt / tlt
        else:
            # tangent basis: u = normalised (e x axis of e's smallest component), w = e x u
            if abs(e0) <= abs(e1) and abs(e0) <= abs(e2):
                u0, u1, u2 = 0.0, e2, -e1
            elif abs(e1) <= abs(e2):
                u0, u1, u2 = -e2, 0.0, e0
            else:
                u0, u1, u2 = e1, -e0, 0.0
            un = 1.0 / math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
            u0 *= un
            u1 *= un
            u2 *= un
            w0 = e1 * u2 - e2 * u1
            w1 = e2 * u0 - e0 * u2
            w2 = e0 * u1 - e1 * u0
            # 2x2 blocks T'LT (symmetric) and T'BT
            lu0 = l00 * u0 + l01 * u1 + l02 * u2
            lu1 = l01 * u0 + l11 * u1 + l12 * u2
            lu2 = l02 * u0 + l12 * u1 + l22 * u2
            lw0 = l00 * w0 + l01 * w1 + l02 * w2
            lw1 = l01 * w0 + l11 * w1 + l12 * w2
            lw2 = l02 * w0 + l12 * w1 + l22 * w2
            luu = u0 * lu0 + u1 * lu1 + u2 * lu2
            luw = u0 * lw0 + u1 * lw1 + u2 * lw2
            lww = w0 * lw0 + w1 * lw1 + w2 * lw2
            bu0 = b00 * u0 + b01 * u1 + b02 * u2
            bu1 = b10 * u0 + b11 * u1 + b12 * u2
            bu2 = b20 * u0 + b21 * u1 + b22 * u2
            bw0 = b00 * w0 + b01 * w1 + b02 * w2
            bw1 = b10 * w0 + b11 * w1 + b12 * w2
            bw2 = b20 * w0 + b21 * w1 + b22 * w2
            buu = u0 * bu0 + u1 * bu1 + u2 * bu2
            buw = u0 * bw0 + u1 * bw1 + u2 * bw2
            bwu = w0 * bu0 + w1 * bu1 + w2 * bu2
            bww = w0 * bw0 + w1 * bw1 + w2 * bw2
            det = luu * lww - luw * luw
            if luu > TANGENTIAL_FLOOR and lww > TANGENTIAL_FLOOR and det > TANGENTIAL_FLOOR * TANGENTIAL_FLOOR:
                # tr(Bt Lt^-1), Lt^-1 = [[lww, -luw], [-luw, luu]] / det
                k = -(buu * lww - buw * luw - bwu * luw + bww * luu) / det
        kappa[i] = k
        delta[i] = gi / area


@nb.njit(nogil=True, fastmath=True, cache=True)
def _force_range(inv_rho0, grad_c, kappa, delta, sigma, a, start, stop):
    dim = a.shape[1]
    for i in range(start, stop):
        if delta[i] <= 0.0:
            continue
        ni0 = grad_c[i, 0]
        ni1 = grad_c[i, 1]
        ni2 = grad_c[i, 2] if dim == 3 else 0.0
        # sigma kappa delta nhat / rho0, nhat = grad c / |grad c|
        c = sigma * kappa[i] * delta[i] * inv_rho0 / math.sqrt(ni0 * ni0 + ni1 * ni1 + ni2 * ni2)
        a[i, 0] += c * ni0
        a[i, 1] += c * ni1
        if dim == 3:
            a[i, 2] += c * ni2
