"""Smoothing kernels of Mueller, Charypar & Gross 2003 [MCG03], in 2D and 3D.

Each kernel W(r, h) vanishes for r >= h and integrates to one over its support.
[MCG03] prints the 3D normalisation constants only; the 2D ones below are derived
by requiring  int_0^h W(r) 2 pi r dr = 1  (derivations in docs/kernels.md):

=========  =====================  =====================  ===========================
kernel     profile                3D constant            2D constant
=========  =====================  =====================  ===========================
poly6      (h^2 - r^2)^3          315 / (64 pi h^9)      4 / (pi h^8)
spiky      (h - r)^3              15 / (pi h^6)          10 / (pi h^5)
viscosity  see below              15 / (2 pi h^3)        40 / (pi h^5) (of lap W)
=========  =====================  =====================  ===========================

The viscosity kernel is defined through its Laplacian, lap W = K (h - r), which is
what the viscosity force uses [MCG03 eq. (22)]. In 3D this is [MCG03 eq. (21)]
W = 15/(2 pi h^3) (-r^3/(2h^3) + r^2/h^2 + h/(2r) - 1) with K = 45/(pi h^6). The 2D
kernel with a linear Laplacian solves (1/r)(r W')' = K (h - r) with W'(h) = W(h) = 0:
W = K (h r^2/4 - r^3/9 + h^3/6 ln(h/r) - 5 h^3/36), normalised by K = 40/(pi h^5).

The functions here are Numba-compiled scalar functions (inlined into the hot loops of
physics/) plus NumPy-vectorised wrappers used by tests and tools. Coefficients are
precomputed per (dim, h) by :class:`KernelCoefficients`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

PI = math.pi


@dataclass(frozen=True)
class KernelCoefficients:
    """Normalisation constants of the three [MCG03] kernels for one (dim, h)."""

    dim: int
    h: float
    poly6: float  # W_poly6 = poly6 * (h^2 - r^2)^3
    spiky: float  # W_spiky = spiky * (h - r)^3
    visc: float  # W_visc = visc * profile(r)  (3D profile of eq. (21); 2D log profile)
    visc_lap: float  # lap W_visc = visc_lap * (h - r)

    @classmethod
    def for_dim(cls, dim: int, h: float) -> "KernelCoefficients":
        if dim == 2:
            return cls(2, h, 4.0 / (PI * h**8), 10.0 / (PI * h**5), 40.0 / (PI * h**5), 40.0 / (PI * h**5))
        if dim == 3:
            return cls(3, h, 315.0 / (64.0 * PI * h**9), 15.0 / (PI * h**6), 15.0 / (2.0 * PI * h**3),
                       45.0 / (PI * h**6))
        raise ValueError(f"dimension must be 2 or 3, got {dim}")


# --- scalar kernels, inlined into the Numba loops ------------------------------------

@nb.njit(inline="always", fastmath=True, cache=True)
def poly6(r2, h2, c):
    """W_poly6 from the squared distance r2 = |r|^2, h2 = h^2, c = poly6 constant."""
    if r2 >= h2:
        return 0.0
    d = h2 - r2
    return c * d * d * d


@nb.njit(inline="always", fastmath=True, cache=True)
def poly6_grad_factor(r2, h2, c):
    """grad W_poly6(r) = factor * r_vec  with factor = -6 c (h^2 - r^2)^2."""
    if r2 >= h2:
        return 0.0
    d = h2 - r2
    return -6.0 * c * d * d


@nb.njit(inline="always", fastmath=True, cache=True)
def poly6_lap(r2, h2, c, dim):
    """lap W_poly6 = -6 c (h^2 - r^2) (dim (h^2 - r^2) - 4 r^2); 3D: [MCG03] eq. (20)."""
    if r2 >= h2:
        return 0.0
    d = h2 - r2
    return -6.0 * c * d * (dim * d - 4.0 * r2)


@nb.njit(inline="always", fastmath=True, cache=True)
def spiky_grad_factor(r, h, c):
    """grad W_spiky(r) = factor * r_vec  with factor = -3 c (h - r)^2 / r  ([MCG03] eq. (21))."""
    if r >= h or r <= 0.0:
        return 0.0
    d = h - r
    return -3.0 * c * d * d / r


@nb.njit(inline="always", fastmath=True, cache=True)
def spiky(r, h, c):
    if r >= h:
        return 0.0
    d = h - r
    return c * d * d * d


@nb.njit(inline="always", fastmath=True, cache=True)
def visc_lap(r, h, c):
    """lap W_visc = c (h - r)."""
    if r >= h:
        return 0.0
    return c * (h - r)


@nb.njit(inline="always", fastmath=True, cache=True)
def visc(r, h, c, dim):
    """W_visc itself (singular at r = 0, like its 3D original); used by tests and docs only."""
    if r >= h or r <= 0.0:
        return 0.0
    if dim == 3:
        q = r / h
        return c * (-0.5 * q * q * q + q * q + 0.5 / q - 1.0)
    return c * (h * r * r / 4.0 - r * r * r / 9.0 + h * h * h / 6.0 * math.log(h / r) - 5.0 * h * h * h / 36.0)


# --- vectorised wrappers (tests, plots, the docs) ---------------------------------------

@nb.njit(cache=True)
def _eval(kind, r, h, coef, dim):
    out = np.empty(r.shape[0])
    h2 = h * h
    for i in range(r.shape[0]):
        ri = r[i]
        if kind == 0:
            out[i] = poly6(ri * ri, h2, coef)
        elif kind == 1:
            out[i] = spiky(ri, h, coef)
        elif kind == 2:
            out[i] = visc(ri, h, coef, dim)
        elif kind == 3:
            out[i] = poly6_lap(ri * ri, h2, coef, dim)
        elif kind == 4:
            out[i] = visc_lap(ri, h, coef)
        elif kind == 5:
            out[i] = poly6_grad_factor(ri * ri, h2, coef) * ri
        else:
            out[i] = spiky_grad_factor(ri, h, coef) * ri
    return out


class Kernels:
    """The [MCG03] kernels for one dimension and support radius, vectorised over r.

    ``W_*`` take distances r (any shape). ``grad_*`` take displacement vectors of shape
    (..., dim) and return vectors; ``dW_*`` give the radial derivative dW/dr.
    """

    def __init__(self, dim: int, h: float):
        self.dim = dim
        self.h = float(h)
        self.coef = KernelCoefficients.for_dim(dim, h)

    def _run(self, kind, r, coef):
        r = np.asarray(r, dtype=np.float64)
        return _eval(kind, r.ravel(), self.h, coef, self.dim).reshape(r.shape)

    def W_poly6(self, r):
        return self._run(0, r, self.coef.poly6)

    def W_spiky(self, r):
        return self._run(1, r, self.coef.spiky)

    def W_visc(self, r):
        return self._run(2, r, self.coef.visc)

    def lap_poly6(self, r):
        return self._run(3, r, self.coef.poly6)

    def lap_visc(self, r):
        return self._run(4, r, self.coef.visc_lap)

    def dW_poly6(self, r):
        return self._run(5, r, self.coef.poly6)

    def dW_spiky(self, r):
        return self._run(6, r, self.coef.spiky)

    def _grad(self, kind, rvec, coef):
        rvec = np.asarray(rvec, dtype=np.float64)
        r = np.linalg.norm(rvec, axis=-1)
        dwdr = self._run(kind, r, coef)
        return (dwdr / np.where(r > 0, r, 1.0))[..., None] * rvec

    def grad_poly6(self, rvec):
        """grad W_poly6 at displacement vectors rvec (..., dim), through the Numba factor."""
        return self._grad(5, rvec, self.coef.poly6)

    def grad_spiky(self, rvec):
        return self._grad(6, rvec, self.coef.spiky)
