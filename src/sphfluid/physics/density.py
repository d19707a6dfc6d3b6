"""Density by kernel summation and the linear equation of state of [MCG03].

rho_i = sum_j m_j W_poly6(|r_i - r_j|, h), the particle itself included  [MCG03 eq. (3)]
p_i   = k (rho_i - rho0)                                              [MCG03 eq. (12)]
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .. import parallel
from ..indexing import U


def density_poly6_linear_eos(x, mass, nbr, nbr_count, h, c_poly6, k, rho0, rho, p, negative_factor=1.0):
    """Write rho and p for every particle (on all threads); return (max, mean) compression.

    Compression is max(rho/rho0 - 1, 0) (see solvers.base.density_errors for why only
    compression counts). ``negative_factor`` scales negative pressures (rho < rho0): 1 is
    the plain linear law; 0 clamps p >= 0, removing the suction that free-surface
    particles (which lack neighbours) otherwise feel.
    """
    n = x.shape[0]
    parts = parallel.run(_density_range, n, x, mass, nbr, nbr_count, float(h), float(c_poly6), float(k), float(rho0),
                         rho, p, float(negative_factor))
    emax = max(q[0] for q in parts)
    return emax, (sum(q[1] for q in parts) / n if n else 0.0)


@nb.njit(nogil=True, fastmath=True, cache=True)
def _density_range(x, mass, nbr, nbr_count, h, c_poly6, k, rho0, rho, p, negative_factor, start, stop):
    dim = x.shape[1]
    h2 = h * h
    # W_poly6 = c (h^2 - r^2)^3 (kernels.poly6), written out: the neighbour list guarantees r < h
    w0 = c_poly6 * h2 * h2 * h2
    inv_rho0 = 1.0 / rho0
    emax = 0.0
    esum = 0.0
    for i in range(start, stop):
        s = mass[i] * w0
        xi0 = x[i, 0]
        xi1 = x[i, 1]
        xi2 = x[i, 2] if dim == 3 else 0.0
        for t in range(nbr_count[i]):
            j = nbr[i, t]
            d0 = xi0 - x[j, 0]
            d1 = xi1 - x[j, 1]
            r2 = d0 * d0 + d1 * d1
            if dim == 3:
                d2 = xi2 - x[j, 2]
                r2 += d2 * d2
            q = h2 - r2
            if q > 0.0:
                s += mass[j] * c_poly6 * q * q * q
        rho[i] = s
        pi = k * (s - rho0)
        p[i] = pi if pi >= 0.0 else negative_factor * pi
        e = s * inv_rho0 - 1.0
        if e > 0.0:
            esum += e
            if e > emax:
                emax = e
    return emax, esum


def lists_and_density_poly6(grid, x, mass, h, c_poly6, k, rho0, rho, p, negative_factor=1.0, compact=False):
    """Rebuild ``grid``'s neighbour lists and, in the same pass, rho and p (as above).

    One pass instead of two: the search already has every neighbour's squared distance.
    Returns (max, mean) compression like :func:`density_poly6_linear_eos`. ``compact`` picks
    the branch-free search (:func:`_lists_density_compact_range`); both give the same bits.
    """
    n = x.shape[0]
    kernel = _lists_density_compact_range if compact else _lists_density_range
    parts = grid.update_with(kernel, x, mass, float(c_poly6), float(k), float(rho0), float(negative_factor), rho, p)
    emax = max(q[1] for q in parts)
    return emax, (sum(q[2] for q in parts) / n if n else 0.0)


# no fastmath: the r^2 < h^2 test must round exactly as neighbors._build_lists (and the
# brute-force reference) does, so the lists are the same
@nb.njit(nogil=True, cache=True)
def _lists_density_range(xs, xsf, h2, cell_id, cell_start, cell_particles, row_offsets, nbr, nbrf,
                         nbr_count, dim_tag, lo,
                         cell, dims_inner, mass, c_poly6, k, rho0, negative_factor, rho, p, start, stop):
    # the dimension a compile-time constant in 2D only: faster in 2D, slower in 3D, so 3D keeps
    # the run-time x.shape[1] (docs/developer/performance.md). lo, cell, dims_inner
    # (NeighborGrid.update_with) unused: skipping the cells out of reach as neighbors._build_lists
    # does gave nothing here (measured)
    dim = 2 if dim_tag.ndim == 2 else xs.shape[1]
    width = nbr.shape[1]
    ud = U(dim)  # the candidate loop: unsigned indices into the flat views xsf, nbrf (sphfluid/indexing.py)
    uw = U(width)
    n_rows = row_offsets.shape[0]
    w0 = c_poly6 * h2 * h2 * h2  # W_poly6(0)
    inv_rho0 = 1.0 / rho0
    worst = 0
    emax = 0.0
    esum = 0.0
    for s in range(start, stop):
        i = cell_particles[s]
        ci = cell_id[i]
        x0 = xs[s, 0]
        x1 = xs[s, 1]
        x2 = xs[s, 2] if dim == 3 else 0.0
        cnt = 0
        dens = mass[i] * w0
        us = U(s)
        row = U(i) * uw
        for o in range(n_rows):
            c = ci + row_offsets[o]
            for t in range(U(cell_start[c - 1]), U(cell_start[c + 2])):
                if t == us:
                    continue
                u = ud * t
                d0 = x0 - xsf[u]
                d1 = x1 - xsf[u + U(1)]
                r2 = d0 * d0 + d1 * d1
                if dim == 3:
                    d2 = x2 - xsf[u + U(2)]
                    r2 += d2 * d2
                if r2 < h2:
                    j = cell_particles[t]
                    if cnt < width:
                        nbrf[row + U(cnt)] = j
                    cnt += 1
                    q = h2 - r2
                    dens += mass[j] * c_poly6 * q * q * q
        nbr_count[i] = cnt
        if cnt > worst:
            worst = cnt
        rho[i] = dens
        pi = k * (dens - rho0)
        p[i] = pi if pi >= 0.0 else negative_factor * pi
        e = dens * inv_rho0 - 1.0
        if e > 0.0:
            esum += e
            if e > emax:
                emax = e
    return worst, emax, esum


# no fastmath, and the density summed in the same order with the same expression as
# _lists_density_range: the two kernels give bitwise the same lists, rho and p
@nb.njit(nogil=True, cache=True)
def _lists_density_compact_range(xs, xsf, h2, cell_id, cell_start, cell_particles, row_offsets, nbr, nbrf,
                                 nbr_count, dim_tag,
                                 lo, cell, dims_inner, mass, c_poly6, k, rho0, negative_factor, rho, p, start,
                                 stop):
    """:func:`_lists_density_range` with the branch-free search of neighbors._build_lists.

    Each candidate's r^2 goes to a per-thread buffer beside its list slot; the density then
    runs over the accepted neighbours. Which of the two is faster depends on the flow: the
    branching one on the lattice of the first steps, this one in a developed flow, where the
    r < h test is a coin flip that the branch mispredicts (docs/developer/performance.md); the
    muller2003 solver times both now and then and uses the faster.
    """
    # dim_tag, lo, cell, dims_inner unused: with the dimension a compile-time constant this kernel
    # ran 3-7 % slower in 2D and 22 % in 3D; skipping the cells out of reach as
    # neighbors._build_lists does, -4 % (2D) to +6 % (3D) (measured, one thread)
    dim = xs.shape[1]
    last = nbr.shape[1] - 1
    n_rows = row_offsets.shape[0]
    ud = U(dim)  # the candidate loop: unsigned indices into the flat views xsf, nbrf (sphfluid/indexing.py)
    uw = U(nbr.shape[1])
    w0 = c_poly6 * h2 * h2 * h2  # W_poly6(0)
    inv_rho0 = 1.0 / rho0
    r2_of = np.empty(last + 1)
    worst = 0
    emax = 0.0
    esum = 0.0
    for s in range(start, stop):
        i = cell_particles[s]
        ci = cell_id[i]
        x0 = xs[s, 0]
        x1 = xs[s, 1]
        x2 = xs[s, 2] if dim == 3 else 0.0
        cnt = 0
        us = U(s)
        row = U(i) * uw
        for o in range(n_rows):
            c = ci + row_offsets[o]
            for t in range(U(cell_start[c - 1]), U(cell_start[c + 2])):
                if t == us:
                    continue
                u = ud * t
                d0 = x0 - xsf[u]
                d1 = x1 - xsf[u + U(1)]
                r2 = d0 * d0 + d1 * d1
                if dim == 3:
                    d2 = x2 - xsf[u + U(2)]
                    r2 += d2 * d2
                slot = min(cnt, last)  # a full row counts as overflow (NeighborGrid.update_with)
                nbrf[row + U(slot)] = cell_particles[t]
                r2_of[slot] = r2
                cnt += r2 < h2
        nbr_count[i] = cnt
        if cnt > worst:
            worst = cnt
        dens = mass[i] * w0
        for t in range(min(cnt, last + 1)):
            q = h2 - r2_of[t]
            dens += mass[nbr[i, t]] * c_poly6 * q * q * q
        rho[i] = dens
        pi = k * (dens - rho0)
        p[i] = pi if pi >= 0.0 else negative_factor * pi
        e = dens * inv_rho0 - 1.0
        if e > 0.0:
            esum += e
            if e > emax:
                emax = e
    return worst, emax, esum
