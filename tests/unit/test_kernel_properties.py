"""Properties every smoothing kernel of both families must have, checked the same way for each.

The families: kernels/mcg03.py ([MCG03] poly6, spiky, viscosity; support radius h) and
kernels/spline.py (cubic spline, Monaghan 1992; Wendland C2, Dehnen & Aly 2012; also
on the support radius). For each kernel, dimension and h:

* normalisation: int W dV = 1 in 2D and 3D, by adaptive quadrature (scipy.integrate.quad,
  a method independent of the Gauss-Legendre sums in test_kernels.py and test_solvers.py);
* compact support: W, dW/dr and grad W are exactly 0 from r = h on, and W > 0 just inside;
* positivity and monotonicity: W > 0 on [0, h) (the viscosity kernel on (0, h): r = 0 is
  its integrable singularity) and never increases with r;
* symmetry: grad W(-r) = -grad W(r) bitwise (what makes SPH pair forces antisymmetric) and
  grad W is radial;
* derivatives: dW/dr and every component of grad W against central differences of W
  itself; for the viscosity kernel, whose force uses only its Laplacian, that Laplacian
  against the radial finite difference f'' + (d - 1)/r f'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import pytest
from scipy import integrate

from sphfluid.kernels.mcg03 import Kernels
from sphfluid.kernels.spline import CUBIC, WENDLAND, SplineKernel


@dataclass
class Kernel:
    """One kernel for one (dim, h), as vectorised callables (None where the module has none)."""

    W: Callable
    dW: Callable | None
    grad: Callable | None
    lap: Callable | None
    singular_at_zero: bool = False
    seams: tuple[float, ...] = ()  # fractions of h where a derivative jumps (quadrature break points)


def _mcg03(kind):
    def make(dim, h):
        k = Kernels(dim, h)
        if kind == "poly6":
            return Kernel(k.W_poly6, k.dW_poly6, k.grad_poly6, k.lap_poly6)
        if kind == "spiky":
            return Kernel(k.W_spiky, k.dW_spiky, k.grad_spiky, None)
        return Kernel(k.W_visc, None, None, k.lap_visc, singular_at_zero=True)
    return make


def _spline(kind):
    def make(dim, h):
        k = SplineKernel.make(kind, dim, h)
        return Kernel(k.W, k.dW, k.grad, None, seams=(0.5,) if kind == CUBIC else ())
    return make


#: every kernel of both modules; a kernel added to either module belongs here
KERNELS = {
    "mcg03-poly6": _mcg03("poly6"),
    "mcg03-spiky": _mcg03("spiky"),
    "mcg03-viscosity": _mcg03("visc"),
    "cubic-spline": _spline(CUBIC),
    "wendland-c2": _spline(WENDLAND),
}
#: kernels without a gradient function: the [MCG03] viscosity kernel's force uses only its
#: Laplacian (eq. (14)), so kernels/mcg03.py never evaluates grad W_visc
NO_GRADIENT = {"mcg03-viscosity"}
DIMS = (2, 3)
HS = (0.02, 0.7)

params = pytest.mark.parametrize("name", list(KERNELS))
dims = pytest.mark.parametrize("dim", DIMS)
hs = pytest.mark.parametrize("h", HS)


def _scalar(f):
    return lambda r: float(f(np.array([r]))[0])


@params
@dims
@hs
def test_integrates_to_one(name, dim, h):
    k = KERNELS[name](dim, h)
    w = _scalar(k.W)
    area = (lambda r: 2 * math.pi * r) if dim == 2 else (lambda r: 4 * math.pi * r * r)
    points = [s * h for s in k.seams] or None
    total, err = integrate.quad(lambda r: w(r) * area(r), 0.0, h, points=points, limit=200, epsabs=1e-13,
                                epsrel=1e-12)
    assert err < 1e-9  # quad's own error estimate: the integrand is smooth (or log-singular) piecewise
    # a wrong constant is off by >= 1 % (2D vs 3D constants differ by factors of 2-10); the
    # quadrature is good to ~1e-10, so 1e-8 is round-off room, not slack for a wrong kernel
    assert total == pytest.approx(1.0, abs=1e-8)


@params
@dims
@hs
def test_compact_support(name, dim, h, rng):
    k = KERNELS[name](dim, h)
    outside = np.array([h, np.nextafter(h, 2 * h), 1.0001 * h, 2 * h, 1e6 * h])
    np.testing.assert_array_equal(k.W(outside), 0.0)
    for f in (k.dW, k.lap):
        if f is not None:
            np.testing.assert_array_equal(f(outside), 0.0)
    if k.grad is not None:
        u = rng.normal(size=(outside.size, dim))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        np.testing.assert_array_equal(k.grad(u * outside[:, None] * (1 + 1e-12)), 0.0)
    # and the support is not smaller than h
    assert np.all(k.W(np.array([0.99 * h, 0.999 * h])) > 0)


@params
@dims
@hs
def test_positive_and_non_increasing_inside(name, dim, h):
    k = KERNELS[name](dim, h)
    r = np.linspace(0.0, h, 2001)[:-1]
    if k.singular_at_zero:
        r = r[1:]
    w = k.W(r)
    assert np.all(w > 0)
    # from W's values alone (not its derivative): each step outwards is no larger than round-off up
    assert np.all(np.diff(w) <= 1e-13 * w.max())


@pytest.mark.parametrize("name", [n for n in KERNELS if n not in NO_GRADIENT])
@dims
@hs
def test_gradient_is_odd_and_radial(name, dim, h, rng):
    k = KERNELS[name](dim, h)
    u = rng.normal(size=(60, dim))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    rvec = u * rng.uniform(0.01 * h, 0.99 * h, size=(60, 1))
    g = k.grad(rvec)
    np.testing.assert_array_equal(k.grad(-rvec), -g)
    # radial: g = |g| (-r_hat) (the kernels fall outwards), so g . r_hat = -|g|
    along = np.sum(g * u, axis=1)
    np.testing.assert_allclose(along, -np.linalg.norm(g, axis=1), rtol=1e-12)
    assert np.all(along < 0)


@params
@dims
@hs
def test_derivatives_match_finite_differences_of_w(name, dim, h, rng):
    k = KERNELS[name](dim, h)
    lo = 0.1 if k.singular_at_zero else 0.02
    # stay off the cubic spline's seam at h/2 by more than the step (its W'' jumps there)
    r = np.array([s for s in np.linspace(lo, 0.98, 47) if all(abs(s - c) > 1e-3 for c in k.seams)]) * h
    if k.dW is not None:
        eps = 1e-6 * h
        fd = (k.W(r + eps) - k.W(r - eps)) / (2 * eps)
        # central difference: truncation eps^2 |W'''| / 6 ~ 1e-12 relative, cancellation ~1e-16 / 1e-6
        np.testing.assert_allclose(k.dW(r), fd, rtol=0, atol=1e-7 * np.abs(fd).max())
    assert (k.grad is None) == (name in NO_GRADIENT)
    if k.grad is not None:
        u = rng.normal(size=(r.size, dim))
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        rvec = u * r[:, None]
        eps = 1e-6 * h
        fd = np.empty_like(rvec)
        for d in range(dim):
            e = np.zeros(dim)
            e[d] = eps
            fd[:, d] = (k.W(np.linalg.norm(rvec + e, axis=1)) - k.W(np.linalg.norm(rvec - e, axis=1))) / (2 * eps)
        np.testing.assert_allclose(k.grad(rvec), fd, rtol=0, atol=1e-7 * np.abs(fd).max())  # as above
    if k.lap is not None:
        eps = 1e-4 * h
        f0, fp, fm = k.W(r), k.W(r + eps), k.W(r - eps)
        fd = (fp - 2 * f0 + fm) / eps**2 + (dim - 1) / r * (fp - fm) / (2 * eps)
        # second difference: truncation ~eps^2 = 1e-8 relative, cancellation 1e-16 / eps^2 = 1e-8
        np.testing.assert_allclose(k.lap(r), fd, rtol=0, atol=1e-5 * np.abs(fd).max())
