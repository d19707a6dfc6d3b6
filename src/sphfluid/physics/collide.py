"""Collision response with the domain walls and convex obstacles (the thesis' reflection).

A particle found inside a solid is moved to the nearest point of its surface and its
velocity, if it points into the solid, is reflected about the outward normal n:

    v <- v - (1 + c_R) (v . n) n        (c_R = 1: pure reflection)

Inlined into the integrators (the muller2003 fused pass in forces.py, sph_passes.advect_pass), so it
lives here with the other pure Numba kernels. Geometry arrays: boundary/geometry.py.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

def count_non_finite(*arrays: np.ndarray) -> int:
    """Particles (rows) with a NaN or infinite entry in any of the arrays, in NumPy.

    Inside the kernels LLVM folds a floating-point isfinite() to true under fast-math flags
    (even without nnan/ninf); the integrators (physics/forces.py, sph_passes._advect_range)
    test the float64 bits instead, and this is the count for arrays they cannot view as bits
    (not contiguous).
    """
    bad = None
    for a in arrays:
        row = ~np.isfinite(a)
        if row.ndim > 1:
            row = row.any(axis=1)
        bad = row if bad is None else (bad | row)
    return 0 if bad is None else int(bad.sum())


# fastmath without the no-NaN/no-Inf assumptions: the guard must see non-finite values
SAFE_FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}


@nb.njit(inline="always", fastmath=SAFE_FASTMATH)
def _reflect(v, i, dim, n0, n1, n2, restitution):
    vn = v[i, 0] * n0 + v[i, 1] * n1
    if dim == 3:
        vn += v[i, 2] * n2
    if vn < 0.0:
        s = (1.0 + restitution) * vn
        v[i, 0] -= s * n0
        v[i, 1] -= s * n1
        if dim == 3:
            v[i, 2] -= s * n2


@nb.njit(inline="always", fastmath=SAFE_FASTMATH)
def collide_one(x, v, i, dim, lower, upper, planes, poly_start, spheres, restitution):
    # obstacles first, then the walls, so the final position is always inside the domain
    for q in range(poly_start.shape[0] - 1):
        best = -1.0e300
        bf = -1
        for f in range(poly_start[q], poly_start[q + 1]):
            s = planes[f, 0] * x[i, 0] + planes[f, 1] * x[i, 1] - planes[f, dim]
            if dim == 3:
                s += planes[f, 2] * x[i, 2]
            if s > best:
                best = s
                bf = f
            if s >= 0.0:
                break  # outside this face: outside the convex solid
        if bf >= 0 and best < 0.0:
            n0 = planes[bf, 0]
            n1 = planes[bf, 1]
            n2 = planes[bf, 2] if dim == 3 else 0.0
            x[i, 0] -= best * n0
            x[i, 1] -= best * n1
            if dim == 3:
                x[i, 2] -= best * n2
            _reflect(v, i, dim, n0, n1, n2, restitution)
    for k in range(spheres.shape[0]):
        e0 = x[i, 0] - spheres[k, 0]
        e1 = x[i, 1] - spheres[k, 1]
        e2 = x[i, 2] - spheres[k, 2] if dim == 3 else 0.0
        rad = spheres[k, dim]
        r = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
        if r < rad:
            if r > 0.0:
                n0 = e0 / r
                n1 = e1 / r
                n2 = e2 / r
            else:
                n0 = 0.0
                n1 = 1.0
                n2 = 0.0
            x[i, 0] = spheres[k, 0] + rad * n0
            x[i, 1] = spheres[k, 1] + rad * n1
            if dim == 3:
                x[i, 2] = spheres[k, 2] + rad * n2
            _reflect(v, i, dim, n0, n1, n2, restitution)
    for d in range(dim):
        if x[i, d] < lower[d]:
            x[i, d] = lower[d]
            if v[i, d] < 0.0:
                v[i, d] = -restitution * v[i, d]
        elif x[i, d] > upper[d]:
            x[i, d] = upper[d]
            if v[i, d] > 0.0:
                v[i, d] = -restitution * v[i, d]
