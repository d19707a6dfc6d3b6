"""The fluid's search for its boundary neighbours, Akinci et al. 2012 [AIA12].

N. Akinci, M. Ihmsen, G. Akinci, B. Solenthaler, M. Teschner. Versatile Rigid-Fluid
Coupling for Incompressible SPH. ACM Transactions on Graphics 31(4), 62:1-62:8, 2012.

[AIA12] adds the boundary particles' contributions to every fluid sum (the density
rho_i = sum_j m_j W_ij + sum_b psi_b W_ib, the pressure force, the viscous and adhesion
terms). This module finds the boundary neighbours of the fluid particles and sums over
them once a step: :func:`fine_candidates` builds, once, static candidate lists per cell of
a grid of edge h/2 over the boundary particles (particles.py), and
:func:`boundary_sums_range` is the Numba pass over the fluid particles that the solvers
run before their density pass (:func:`boundary_sums` runs it on all cores). It also
records each fluid-boundary pair for pairs.py's :class:`~sphfluid.boundary.pairs.BoundaryPairs`,
so the pairs need no second search.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import math

import numba as nb
import numpy as np

from .. import parallel
from ..indexing import U
from ..kernels.spline import TINY, VISC_EPS, adhesion_w, kernel_f_inv, kernel_w

if TYPE_CHECKING:
    from .particles import BoundaryParticles

# Morris et al. 1997's cap on the no-slip extrapolation factor beta
MORRIS_BETA_MAX = 1.5

FINE_CELLS_MAX = 1 << 24  # above this many fine cells (a 64 MiB start array) the grid above is searched


def fine_candidates(b: BoundaryParticles, signed_distance, dx: float) -> None:
    """Static candidate lists for :func:`boundary_sums_range`: for each cell of a grid of edge h/2 aligned with
    the boundary's own (cell h), the boundary particles within h of any point of the cell.

    Searching the 3^dim cells of edge h around a fluid particle tests 16 candidates per boundary
    neighbour it finds next to a wall (the bench's 3D dam break at t = 0.8 s: 2.9 million candidates
    for 180 000 pairs): the wall is a slab two layers deep, and those cells cover a 3h x 3h patch of
    it where the kernel reaches a disc of radius < h. A list per h/2 cell holds only what can be in
    reach from that cell. A cell whose centre lies deeper inside a solid than its half diagonal plus
    dx/2 (``signed_distance``, geometry.Geometry) holds no fluid particle, and gets no list: a particle
    there (nothing keeps one out but the last-resort clamp) is searched on the coarse grid, so every
    position finds all its neighbours. Every list is a subset of that search's candidates, so the
    scratch sized by :attr:`BoundaryParticles.max_candidates` holds it."""
    dim = b.x.shape[1]
    dims = np.ones(3, dtype=np.int64)
    dims[:dim] = 2 * b.dims[:dim]
    n_cells = int(np.prod(dims))
    if n_cells > FINE_CELLS_MAX:
        return
    cell = 0.5 / b.inv_cell
    axes = [b.origin[d] + (np.arange(dims[d]) + 0.5) * cell for d in range(dim)]
    deep = -(0.5 * math.sqrt(dim) * cell + 0.5 * dx)
    coarse = np.empty(n_cells, dtype=np.uint8)
    plane = int(dims[0] * dims[1])
    step = max(1, (1 << 20) // plane)  # planes of cells (z, or the one plane in 2D) a million cells at a time
    for z0 in range(0, int(dims[2]), step):
        zs = axes[2][z0:z0 + step] if dim == 3 else None
        grids = np.meshgrid(*([zs] if dim == 3 else []), axes[1], axes[0], indexing="ij")[::-1]
        centres = np.stack(grids, axis=-1).reshape(-1, dim)  # x fastest
        coarse[z0 * plane:z0 * plane + centres.shape[0]] = signed_distance(centres) < deep
    strides = np.array([1, dims[0], dims[0] * dims[1]], dtype=np.int64)
    start = np.zeros(n_cells + 1, dtype=np.int64)
    _fine_lists(b.x, b.origin, 2.0 * b.inv_cell, dims, strides, coarse, b.h, start, np.zeros(0, dtype=np.int32), True)
    np.cumsum(start, out=start)
    if start[-1] >= np.iinfo(np.int32).max:
        return
    idx = np.empty(int(start[-1]), dtype=np.int32)
    _fine_lists(b.x, b.origin, 2.0 * b.inv_cell, dims, strides, coarse, b.h, start, idx, False)
    b.fine_inv = 2.0 * b.inv_cell
    b.fine_dims = dims
    b.fine_start = start.astype(np.int32)  # half the memory: 7.7 instead of 15 MB for the bench
    b.fine_idx = idx
    b.fine_coarse = coarse
    b._max_candidates = None


@nb.njit(cache=True)
def _fine_lists(bx, origin, inv, dims, strides, coarse, h, start, idx, count):
    """count: start[c + 1] = the number of boundary particles within h of cell c; else fill idx from
    the prefix sums in start (each list in boundary order), leaving start as it was."""
    nb_, dim = bx.shape
    cell = 1.0 / inv
    reach = h * h * (1.0 + 1e-6)  # generous: a fluid particle's own r^2 < h^2 test decides
    fill = start[:-1].copy() if not count else start[:1].copy()
    lo = np.zeros(3, dtype=np.int64)
    hi = np.zeros(3, dtype=np.int64)
    for b in range(nb_):
        for d in range(3):
            if d < dim:
                lo[d] = min(max(int((bx[b, d] - h - origin[d]) * inv), 0), dims[d] - 1)
                hi[d] = min(max(int((bx[b, d] + h - origin[d]) * inv), 0), dims[d] - 1)
            else:
                lo[d] = 0
                hi[d] = 0
        for kz in range(lo[2], hi[2] + 1):
            for ky in range(lo[1], hi[1] + 1):
                for kx in range(lo[0], hi[0] + 1):
                    c = kx + ky * strides[1] + kz * strides[2]
                    if coarse[c]:
                        continue
                    # squared distance from the particle to the cell's box
                    r2 = 0.0
                    for d in range(dim):
                        k = kx if d == 0 else (ky if d == 1 else kz)
                        e = origin[d] + k * cell
                        g = max(e - bx[b, d], bx[b, d] - (e + cell), 0.0)
                        r2 += g * g
                    if r2 >= reach:
                        continue
                    if count:
                        start[c + 1] += 1
                    else:
                        idx[fill[c]] = b
                        fill[c] += 1


# --- the fluid's view of the boundary: a pass over the fluid particles --------------------------

@nb.njit(nogil=True, fastmath=True, cache=True, error_model="numpy")
def boundary_sums_range(x, B, h, kind, kw, c_adh, max_cand, rec_idx, rec_w, rec_g, cap, sw_out, gb, bvisc, badh,
                        bcount, k, start, stop):
    """Sums over the boundary neighbours b of the fluid particles i in [start, stop), and their pair records:

    sw_out_i = sum_b V_b W_ib, gb_i = sum_b V_b grad W_ib,
    bvisc_i = sum_b beta_ib V_b (x_ib . grad W_ib) / (r^2 + 0.01 h^2)  [the viscous wall term],
    badh_i = sum_b V_b A(r) x_ib / r  [adhesion, only if c_adh > 0], bcount_i = the number of them.
    Multiply the volume sums by rho0 to get the psi-weighted sums of [AIA12]. Returns the records
    written (more than ``cap``: the region overflowed; nothing is lost but a rerun, BoundaryPairs.grow).

    Records: this range's region is rec_*[k cap : (k + 1) cap], pairs in particle order; each gets the
    boundary index rec_idx, W_ib in rec_w and V_b grad W_ib in rec_g (BoundaryPairs.take), so the pairs
    need no second search. The candidates (the static list of the particle's h/2 cell, fine_candidates,
    or the 3^dim cells of the boundary's grid where it has none) are first compacted without a branch
    (the r < h test is taken at random), then the accepted ones evaluated, as in neighbors._build_lists.

    A pass of its own, not a helper inlined into the density pass's particle loop: Numba binds an
    inlined function's array arguments to new references, and here (a function with loops and several
    exits) its reference-count pruning left an NRT_incref/NRT_decref pair per array and particle,
    atomic operations on counters the two threads share, which cost more than the search itself
    (measured: the decisions table of docs/developer/performance.md).

    No-slip walls as Morris, Fox & Zhu 1997 (sec. 3.3): the boundary particle takes the
    velocity -(d_b / d_i) v_i that makes the velocity vanish *on the wall*, d_b its depth
    under the surface and d_i the fluid particle's distance above it, so the relative
    velocity in the viscous term is beta v_i, beta = min(1.5, 1 + d_b / d_i).

    ``B`` is the boundary's static arrays (particles.BoundaryArrays), unpacked by name here.
    """
    bx = B.x
    bvol = B.volume
    bnormal = B.normal
    bdepth = B.depth
    origin = B.origin
    inv_cell = B.inv_cell
    dims = B.dims
    strides = B.strides
    cell_start = B.cell_start
    near = B.near
    fine_inv = B.fine_inv
    fine_dims = B.fine_dims
    fine_start = B.fine_start
    fine_idx = B.fine_idx
    fine_coarse = B.fine_coarse
    dim = x.shape[1]
    ud = U(dim)
    xf = x.reshape(x.size)
    bxf = bx.reshape(bx.size)  # unsigned indices into flat views (sphfluid/indexing.py)
    eps2 = VISC_EPS * h * h
    h2 = h * h
    cand = np.empty(max_cand, dtype=np.int64)  # this thread's scratch for the candidates
    last = max_cand - 1
    pos = k * cap
    end = pos + cap
    first = pos
    for i in range(start, stop):
        ui = ud * U(i)
        x0 = xf[ui]
        x1 = xf[ui + U(1)]
        x2 = xf[ui + U(2)] if dim == 3 else 0.0
        m = 0
        # the static candidate list of the particle's h/2 cell (fine_candidates)
        fx = min(max(int((x0 - origin[0]) * fine_inv), 0), fine_dims[0] - 1)
        fy = min(max(int((x1 - origin[1]) * fine_inv), 0), fine_dims[1] - 1)
        fz = min(max(int((x2 - origin[2]) * fine_inv), 0), fine_dims[2] - 1) if dim == 3 else 0
        fc = fx + (fy + fz * fine_dims[1]) * fine_dims[0]
        if fine_coarse[fc] == 0:
            for q in range(U(fine_start[fc]), U(fine_start[fc + 1])):
                t = U(fine_idx[q])
                u = ud * t
                d0 = x0 - bxf[u]
                d1 = x1 - bxf[u + U(1)]
                r2 = d0 * d0 + d1 * d1
                if dim == 3:
                    d2 = x2 - bxf[u + U(2)]
                    r2 += d2 * d2
                cand[min(m, last)] = t
                m += r2 < h2
        else:  # no list (inside a solid, or none built): the 3^dim cells of the boundary's own grid
            # (the same compaction as above, written out again: as an inlined helper taking bxf and
            # cand it paid reference counting per call and the list path took twice as long;
            # docs/developer/performance.md)
            cx = min(max(int((x0 - origin[0]) * inv_cell), 1), dims[0] - 2)
            cy = min(max(int((x1 - origin[1]) * inv_cell), 1), dims[1] - 2)
            cz = min(max(int((x2 - origin[2]) * inv_cell), 1), dims[2] - 2) if dim == 3 else 0
            z0 = -1 if dim == 3 else 0
            z1 = 2 if dim == 3 else 1
            if near[cx + cy * strides[1] + cz * strides[2]] == 0:  # no boundary particle in reach
                z1 = z0
            for dz in range(z0, z1):
                for dy in range(-1, 2):
                    c = cx + (cy + dy) * strides[1] + (cz + dz) * strides[2]
                    for t in range(U(cell_start[c - 1]), U(cell_start[c + 2])):
                        u = ud * t
                        d0 = x0 - bxf[u]
                        d1 = x1 - bxf[u + U(1)]
                        r2 = d0 * d0 + d1 * d1
                        if dim == 3:
                            d2 = x2 - bxf[u + U(2)]
                            r2 += d2 * d2
                        cand[min(m, last)] = t
                        m += r2 < h2
        m = min(m, last + 1)  # cand holds every candidate: never truncated
        sw = 0.0
        g0 = 0.0
        g1 = 0.0
        g2 = 0.0
        sv = 0.0
        a0 = 0.0
        a1 = 0.0
        a2 = 0.0
        for a in range(m):
            t = U(cand[a])
            u = ud * t
            d0 = x0 - bxf[u]
            d1 = x1 - bxf[u + U(1)]
            r2 = d0 * d0 + d1 * d1
            d2 = 0.0
            if dim == 3:
                d2 = x2 - bxf[u + U(2)]
                r2 += d2 * d2
            r = math.sqrt(r2)
            vb = bvol[t]
            w = kernel_w(r, h, kind, kw)
            sw += vb * w
            r2e = r2 + eps2
            dd = 1.0 / (r * r2e + TINY)  # 1 / r and 1 / (r^2 + eta^2) from one division (kernels/spline.py)
            f = vb * kernel_f_inv(r, dd * r2e, h, kind, kw)
            e0 = f * d0
            e1 = f * d1
            e2 = f * d2
            g0 += e0
            g1 += e1
            g2 += e2
            if pos < end:
                rec_idx[pos] = t
                rec_w[pos] = w
                rec_g[pos, 0] = e0
                rec_g[pos, 1] = e1
                if dim == 3:
                    rec_g[pos, 2] = e2
            pos += 1
            di = d0 * bnormal[t, 0] + d1 * bnormal[t, 1] + d2 * bnormal[t, 2] - bdepth[t]
            beta = MORRIS_BETA_MAX
            if di > 0.0 and 1.0 + bdepth[t] / di < beta:
                beta = 1.0 + bdepth[t] / di
            sv += beta * f * r2 * (dd * r)
            if c_adh > 0.0 and r > 0.0:
                s = vb * adhesion_w(r, h, c_adh) / r
                a0 += s * d0
                a1 += s * d1
                a2 += s * d2
        sw_out[i] = sw
        gb[i, 0] = g0
        gb[i, 1] = g1
        if dim == 3:
            gb[i, 2] = g2
        bvisc[i] = sv
        bcount[i] = m
        badh[i, 0] = a0
        badh[i, 1] = a1
        if dim == 3:
            badh[i, 2] = a2
    return pos - first


def boundary_sums(x, boundary, pairs, kern, c_adh, bsw, gb, bvisc, badh, bcount) -> None:
    """The fluid's boundary sums of this step (:func:`boundary_sums_range` on all cores) into bsw, gb, bvisc,
    badh and bcount, and its fluid-boundary pairs into ``pairs`` (BoundaryPairs.take), for the density pass
    that follows (physics/sph_passes.py ``density_pass``). Each thread's range records its pairs into a
    region of its own, concatenated after; the pass runs again with larger regions if one overflowed."""
    while True:
        rec_idx, rec_w, rec_g, cap = pairs.records(parallel.threads(), x.shape[1])
        written = parallel.run_indexed(boundary_sums_range, x.shape[0], x, boundary.arrays, kern.h, kern.kind,
                                       kern.w_norm, c_adh, boundary.max_candidates, rec_idx, rec_w, rec_g, cap, bsw,
                                       gb, bvisc, badh, bcount)
        if max(written) <= cap:
            break
        pairs.grow(written)  # more boundary pairs than the regions hold: once, then they fit
    pairs.take(bcount, written, boundary)
