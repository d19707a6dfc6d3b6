"""The smoothing kernels of the pressure-solver family (wcsph, pcisph, dfsph, deltasph), 2D and 3D.

All kernels here take the *support radius* h (W = 0 for r >= h), the convention of
SPlisHSPlasH and of this project's ``params.support_radius``; q = r / h.

* Cubic spline (Monaghan 1992, written on the support radius):

      W(q) = k (6 q^3 - 6 q^2 + 1)   for q <= 1/2
      W(q) = 2 k (1 - q)^3           for 1/2 < q <= 1
      k = 8 / (pi h^3) (3D),  40 / (7 pi h^2) (2D)

* Wendland C2 (Wendland 1995; constants of Dehnen & Aly 2012, Table 1):

      W(q) = k (1 - q)^4 (1 + 4 q)
      k = 21 / (2 pi h^3) (3D),  7 / (pi h^2) (2D)

* The cohesion kernel C(r) and adhesion kernel A(r) of Akinci, Akinci & Teschner 2013
  [AAT13] (the pressure solvers' surface tension, physics/sph_passes.py). [AAT13] prints the 3D constants,
  32 / (pi h^9) and 0.007 / h^3.25; the 2D ones are chosen so that the 2D kernels have
  the same integral over their support as the 3D ones (computed once at import).

Gradients are returned as a *factor* f with grad W(r_vec) = f(r) r_vec, which is finite
at r = 0 for both kernels and saves the division by r in the hot loops.

The scalar functions are Numba-inlined into the solver passes; :class:`SplineKernel`
holds the constants for one (kind, dim, h) and evaluates them vectorised for tests.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

CUBIC = 0
WENDLAND = 1
KIND_NAMES = {CUBIC: "cubic spline", WENDLAND: "Wendland C2"}


def _w_norm(kind: int, dim: int) -> float:
    """k * h^dim for the kernel of this kind and dimension."""
    if kind == CUBIC:
        return 8.0 / math.pi if dim == 3 else 40.0 / (7.0 * math.pi)
    if kind == WENDLAND:
        return 21.0 / (2.0 * math.pi) if dim == 3 else 7.0 / math.pi
    raise ValueError(f"unknown kernel kind {kind}")


@dataclass(frozen=True)
class SplineKernel:
    """Constants of one kernel for one (kind, dim, h); ``w_norm`` = k of the formulas."""

    kind: int
    dim: int
    h: float
    w_norm: float

    @classmethod
    def make(cls, kind: int, dim: int, h: float) -> "SplineKernel":
        if dim not in (2, 3):
            raise ValueError(f"dimension must be 2 or 3, got {dim}")
        return cls(int(kind), dim, float(h), _w_norm(kind, dim) / h ** dim)

    @property
    def w_zero(self) -> float:
        return float(kernel_w(0.0, self.h, self.kind, self.w_norm))

    def W(self, r):
        r = np.asarray(r, dtype=np.float64)
        return _eval_w(r.ravel(), self.h, self.kind, self.w_norm).reshape(r.shape)

    def dW(self, r):
        """Radial derivative dW/dr."""
        r = np.asarray(r, dtype=np.float64)
        return (_eval_f(r.ravel(), self.h, self.kind, self.w_norm) * r.ravel()).reshape(r.shape)

    def grad(self, rvec):
        """grad W at displacement vectors rvec of shape (..., dim)."""
        rvec = np.asarray(rvec, dtype=np.float64)
        r = np.linalg.norm(rvec, axis=-1)
        f = _eval_f(r.ravel(), self.h, self.kind, self.w_norm).reshape(r.shape)
        return f[..., None] * rvec


# Branch-free: both pieces of the cubic spline are evaluated and one is selected (a select
# instruction, not a jump), and the support's edge is a max(); in a disordered flow the
# piece a neighbour falls in is a coin flip that a branch mispredicts (measured faster:
# docs/developer/performance.md).

@nb.njit(inline="always", fastmath=True, cache=True)
def kernel_w(r, h, kind, k):
    """W(r) for support radius h (0 for r >= h); k is the normalisation (SplineKernel.w_norm)."""
    q = r / h
    e = max(1.0 - q, 0.0)
    if kind == CUBIC:
        inner = 6.0 * q * q * (q - 1.0) + 1.0  # q <= 1/2
        outer = 2.0 * e * e * e  # 1/2 < q < 1
        return k * (inner if q <= 0.5 else outer)
    e2 = e * e
    return k * e2 * e2 * (1.0 + 4.0 * q)


@nb.njit(inline="always", fastmath=True, cache=True)
def kernel_f(r, h, kind, k):
    """Gradient factor f(r) = W'(r) / r, so that grad W(r_vec) = f r_vec (finite at r = 0; 0 for r >= h)."""
    q = r / h
    e = max(1.0 - q, 0.0)
    if kind == CUBIC:
        # dW/dq = 6 k q (3 q - 2) inside, -6 k (1 - q)^2 outside; f = dW/dq / (h^2 q)
        inner = 6.0 * (3.0 * q - 2.0)
        outer = -6.0 * e * e / max(q, 0.5)  # the max only keeps the unused value finite at q = 0
        return k / (h * h) * (inner if q <= 0.5 else outer)
    # Wendland C2: dW/dq = -20 k q (1 - q)^3
    return -20.0 * k * e * e * e / (h * h)


# On this machine's cores (AMD Zen 3) divisions and square roots share one unit that takes
# several cycles per operation, so the density pass rations them: kernel_f's outer piece
# divides by q, and a caller that holds 1/r already uses kernel_f_inv instead (measured in the
# density pass: docs/developer/performance.md; in other loops it did not always pay, e.g. WCSPH's
# force pass).
TINY = 1e-300  # added to a divisor that is 0 at r = 0 (coincident particles): 1 / TINY is finite
# Morris, Fox & Zhu 1997's regulariser of 1 / r^2 in the viscous term built on these gradients,
# (x_ij . grad W_ij) / (r^2 + eta^2) with eta^2 = VISC_EPS h^2: one value for the fluid pairs
# (physics/sph_passes.py), the wall pairs (boundary/search.py) and deltasph
VISC_EPS = 0.01


@nb.njit(inline="always", fastmath=True, cache=True)
def kernel_f_inv(r, inv_r, h, kind, k):
    """kernel_f(r, h, kind, k) given inv_r = 1 / r (any finite value at r = 0): no division of its own."""
    q = r / h  # h is loop-invariant: a multiplication by 1 / h after LLVM's hoisting
    e = max(1.0 - q, 0.0)
    if kind == CUBIC:
        inner = 6.0 * (3.0 * q - 2.0)
        outer = -6.0 * e * e * h * inv_r  # -6 (1 - q)^2 / q
        return k / (h * h) * (inner if q <= 0.5 else outer)
    return -20.0 * k * e * e * e / (h * h)


@nb.njit(cache=True)
def _eval_w(r, h, kind, k):
    out = np.empty(r.shape[0])
    for i in range(r.shape[0]):
        out[i] = kernel_w(r[i], h, kind, k)
    return out


@nb.njit(cache=True)
def _eval_f(r, h, kind, k):
    out = np.empty(r.shape[0])
    for i in range(r.shape[0]):
        out[i] = kernel_f(r[i], h, kind, k)
    return out


# --- Akinci, Akinci & Teschner 2013: cohesion and adhesion kernels -------------------------

def _cohesion_profile(q):
    """C(q h) h^9 / (32/pi) without the constant: the piecewise polynomial of [AAT13]."""
    q = np.asarray(q, dtype=np.float64)
    e = 1.0 - q
    outer = e ** 3 * q ** 3
    inner = 2.0 * e ** 3 * q ** 3 - 1.0 / 64.0
    return np.where(q > 1.0, 0.0, np.where(q > 0.5, outer, np.where(q > 0.0, inner, 0.0)))


def _adhesion_profile(q):
    q = np.asarray(q, dtype=np.float64)
    inside = (q > 0.5) & (q <= 1.0)
    arg = np.where(inside, -4.0 * q * q + 6.0 * q - 2.0, 0.0)
    return np.where(inside, np.maximum(arg, 0.0) ** 0.25, 0.0)


def _radial_moment(profile, power: int, n: int = 4000) -> float:
    """int_0^1 profile(q) q^power dq (midpoint rule; the profiles are bounded)."""
    q = (np.arange(n) + 0.5) / n
    return float(np.sum(profile(q) * q ** power) / n)


# 3D constants as printed in [AAT13]; 2D: same integral over the support (see module doc)
_COH3 = 32.0 / math.pi
_ADH3 = 0.007
_COH2 = _COH3 * (4.0 * math.pi * _radial_moment(_cohesion_profile, 2)) / (2.0 * math.pi * _radial_moment(_cohesion_profile, 1))
_ADH2 = _ADH3 * (4.0 * math.pi * _radial_moment(_adhesion_profile, 2)) / (2.0 * math.pi * _radial_moment(_adhesion_profile, 1))


# int_0^1 profile(q) q^(dim+1) dq of the cohesion profile, per dimension: computed once here (the
# solvers ask for the moment every step, and the 4000-point quadrature was a sixth of a small 2D
# step; docs/developer/performance.md)
_COH_MOMENT = {dim: _radial_moment(_cohesion_profile, dim + 1) for dim in (2, 3)}


def cohesion_norm(dim: int, h: float) -> float:
    """Constant c of C(r) = c * profile(r): 32/(pi h^9) in 3D, its 2D counterpart / h^8."""
    return _COH3 / h ** 9 if dim == 3 else _COH2 / h ** 8


def adhesion_norm(dim: int, h: float) -> float:
    """Constant of A(r): 0.007 / h^3.25 in 3D [AAT13], the 2D counterpart / h^2.25."""
    return _ADH3 / h ** 3.25 if dim == 3 else _ADH2 / h ** 2.25


def cohesion_moment(dim: int, h: float) -> float:
    """int_0^h C(r) r^(dim+1) dr, the moment that sets the cohesion's surface tension.

    A pair force of magnitude u'(r) between particles of number density n gives, in a
    mean-field estimate (uniform density up to a sharp interface), the surface tension
    sigma = (pi/8) n^2 int r^4 u' dr in 3D and sigma = (1/3) n^2 int r^3 u' dr in 2D
    (the work to separate two half-spaces, per unit area and per face; docs/solvers.md).
    """
    c = cohesion_norm(dim, h)
    return c * h ** 6 * h ** (dim + 2) * _COH_MOMENT[dim]


@nb.njit(inline="always", fastmath=True, cache=True)
def cohesion_w(r, h, c):
    """C(r) of [AAT13]: repulsive (< 0) below h/2, attractive above; c = cohesion_norm.

    Branch-free (selects, as kernel_w): which half of the support a neighbour falls in is a coin
    flip that a branch mispredicts."""
    e = max(h - r, 0.0)  # 0 from r = h on: the outer piece vanishes there
    t = e * e * e * r * r * r
    h3 = h * h * h
    inner = 2.0 * t - h3 * h3 / 64.0
    return c * (t if 2.0 * r > h else inner) if r > 0.0 else 0.0


@nb.njit(inline="always", fastmath=True, cache=True)
def adhesion_w(r, h, c):
    """A(r) of [AAT13], non-zero only for h/2 < r < h; c = adhesion_norm."""
    if r >= h or 2.0 * r <= h:
        return 0.0
    arg = -4.0 * r * r / h + 6.0 * r - 2.0 * h
    if arg <= 0.0:
        return 0.0
    return c * math.sqrt(math.sqrt(arg))
