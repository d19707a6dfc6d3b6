"""Layer 1: properties of the [MCG03] smoothing kernels, over kernel x dimension x h.

Every expectation is derived here from calculus (normalisation integrals, finite
differences, the radial Laplacian f'' + (d-1)/r f'), or from the constants printed in
Mueller, Charypar & Gross 2003 -- never from running the code.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphfluid.kernels import mcg03 as K
from sphfluid.kernels.mcg03 import KernelCoefficients, Kernels

DIMS = (2, 3)
HS = (0.01, 0.0457, 1.0)  # 0.0457 m is the support radius MCG03 used
KINDS = ("poly6", "spiky", "visc")


def W(k: Kernels, kind: str, r):
    return {"poly6": k.W_poly6, "spiky": k.W_spiky, "visc": k.W_visc}[kind](r)


def sphere_area(dim: int, r):
    """Area of the sphere of radius r in dim dimensions (circumference in 2D)."""
    return 2.0 * math.pi * r if dim == 2 else 4.0 * math.pi * r * r


def radial_integral(f, dim: int, h: float, n: int = 200) -> float:
    """int_0^h f(r) |S^{d-1}|(r) dr by Gauss-Legendre after the substitution r = h s^2.

    The substitution (dr = 2 h s ds) grades the nodes towards r = 0, where the 2D
    viscosity kernel has its integrable log singularity (r ln(h/r) -> s^2 ln s, smooth
    enough for Gauss-Legendre to converge to ~1e-12); for the polynomial profiles it is
    exact up to round-off.
    """
    s, w = np.polynomial.legendre.leggauss(n)
    s = 0.5 * (s + 1.0)
    w = 0.5 * w
    r = h * s * s
    return float(np.sum(w * f(r) * sphere_area(dim, r) * 2.0 * h * s))


# --- normalisation ----------------------------------------------------------------------

@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("h", HS)
def test_kernel_integrates_to_one(kind, dim, h):
    k = Kernels(dim, h)
    total = radial_integral(lambda r: W(k, kind, r), dim, h)
    # brief: 1e-3. The quadrature is good to ~1e-10 (see radial_integral), so 1e-8
    # still leaves round-off room and catches a wrong constant far below 1e-3.
    assert total == pytest.approx(1.0, abs=1e-8)


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("kind", ("poly6", "spiky"))
def test_kernel_integrates_to_one_on_a_cartesian_grid(kind, dim):
    """Independent of the radial reduction: a midpoint sum over a Cartesian grid."""
    h = 0.5
    n = 400 if dim == 2 else 80
    c = (np.arange(n) + 0.5) / n * 2 * h - h
    cell = (2 * h / n) ** dim
    mesh = np.meshgrid(*([c] * dim), indexing="ij")
    r = np.sqrt(sum(m * m for m in mesh))
    total = float(W(Kernels(dim, h), kind, r).sum() * cell)
    # midpoint rule: O((h/n)^2) error; spiky's kink at r = 0 costs O((h/n)^dim) more.
    # 400^2 / 80^3 cells give < 2e-4 / 2e-3; a wrong 2D/3D constant is off by >= 10 %.
    assert total == pytest.approx(1.0, abs=2e-4 if dim == 2 else 2e-3)


# --- printed constants ------------------------------------------------------------------

@pytest.mark.parametrize("h", HS)
def test_3d_constants_are_the_papers(h):
    c = KernelCoefficients.for_dim(3, h)
    pi = math.pi
    # [MCG03] eqs. (20)-(22), as printed; only round-off can differ
    assert c.poly6 == pytest.approx(315.0 / (64.0 * pi * h**9), rel=1e-14)
    assert c.spiky == pytest.approx(15.0 / (pi * h**6), rel=1e-14)
    assert c.visc == pytest.approx(15.0 / (2.0 * pi * h**3), rel=1e-14)
    assert c.visc_lap == pytest.approx(45.0 / (pi * h**6), rel=1e-14)
    k = Kernels(3, h)
    # the kernels themselves at r = 0 (poly6, spiky) and at r = h/2 (lap visc)
    assert k.W_poly6(0.0) == pytest.approx(315.0 / (64.0 * pi * h**9) * h**6, rel=1e-13)
    assert k.W_spiky(0.0) == pytest.approx(15.0 / (pi * h**6) * h**3, rel=1e-13)
    assert k.lap_visc(h / 2) == pytest.approx(45.0 / (pi * h**6) * h / 2, rel=1e-13)


def test_unsupported_dimension_is_refused():
    with pytest.raises(ValueError):
        KernelCoefficients.for_dim(4, 1.0)


# --- derivatives against finite differences -----------------------------------------------

def _inner_radii(h, n=41, lo=0.05, hi=0.98):
    return np.linspace(lo * h, hi * h, n)


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("kind", ("poly6", "spiky"))
@pytest.mark.parametrize("h", HS)
def test_radial_derivative_matches_finite_differences(kind, dim, h):
    k = Kernels(dim, h)
    r = _inner_radii(h)
    eps = 1e-6 * h
    fd = (W(k, kind, r + eps) - W(k, kind, r - eps)) / (2 * eps)
    dw = k.dW_poly6(r) if kind == "poly6" else k.dW_spiky(r)
    scale = np.abs(fd).max()
    # central difference: truncation eps^2 |W'''|/6 ~ 1e-12 relative, cancellation
    # ~1e-16 / 1e-6 = 1e-10 relative; 1e-7 is well above both, far below any real error
    np.testing.assert_allclose(dw, fd, rtol=0, atol=1e-7 * scale)


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("kind", ("poly6", "spiky"))
@pytest.mark.parametrize("h", HS)
def test_gradient_vector_matches_finite_differences(kind, dim, h, rng):
    k = Kernels(dim, h)
    # random displacement vectors inside the support, away from the origin (spiky's
    # gradient is discontinuous there) and from the edge
    u = rng.normal(size=(50, dim))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    rvec = u * rng.uniform(0.05 * h, 0.98 * h, size=(50, 1))
    grad = k.grad_poly6(rvec) if kind == "poly6" else k.grad_spiky(rvec)
    assert grad.shape == rvec.shape
    eps = 1e-6 * h
    fd = np.empty_like(rvec)
    for d in range(dim):
        e = np.zeros(dim)
        e[d] = eps
        fd[:, d] = (W(k, kind, np.linalg.norm(rvec + e, axis=1)) - W(k, kind, np.linalg.norm(rvec - e, axis=1))) / (
            2 * eps)
    scale = np.abs(fd).max()
    np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-7 * scale)  # same error budget as above
    # odd in r: grad W(-r) = -grad W(r), what makes the pair forces antisymmetric
    grad_neg = k.grad_poly6(-rvec) if kind == "poly6" else k.grad_spiky(-rvec)
    np.testing.assert_array_equal(grad_neg, -grad)


@pytest.mark.parametrize("dim", DIMS)
def test_gradients_vanish_at_the_origin(dim):
    k = Kernels(dim, 0.1)
    zero = np.zeros((1, dim))
    np.testing.assert_array_equal(k.grad_poly6(zero), 0.0)  # poly6 is smooth with a maximum at 0
    np.testing.assert_array_equal(k.grad_spiky(zero), 0.0)  # spiky: no direction at r = 0, so no force


def _radial_laplacian_fd(f, r, dim, eps):
    """lap f(|x|) = f'' + (d-1)/r f' by central differences."""
    f0, fp, fm = f(r), f(r + eps), f(r - eps)
    return (fp - 2 * f0 + fm) / eps**2 + (dim - 1) / r * (fp - fm) / (2 * eps)


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("h", HS)
def test_poly6_laplacian_matches_finite_differences(dim, h):
    k = Kernels(dim, h)
    r = _inner_radii(h)
    eps = 1e-4 * h
    fd = _radial_laplacian_fd(k.W_poly6, r, dim, eps)
    scale = np.abs(fd).max()
    # second difference: truncation ~eps^2 = 1e-8 relative, cancellation 1e-16/eps^2 = 1e-8
    np.testing.assert_allclose(k.lap_poly6(r), fd, rtol=0, atol=1e-5 * scale)


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("h", HS)
def test_viscosity_laplacian_matches_finite_differences_of_the_kernel(dim, h):
    """lap_visc is used by the force; W_visc is the kernel it must be the Laplacian of."""
    k = Kernels(dim, h)
    r = _inner_radii(h, lo=0.1)  # W_visc is singular at 0; stay where the FD is well conditioned
    eps = 1e-4 * h
    fd = _radial_laplacian_fd(k.W_visc, r, dim, eps)
    scale = np.abs(fd).max()
    np.testing.assert_allclose(k.lap_visc(r), fd, rtol=0, atol=1e-5 * scale)  # as for poly6 above


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("h", HS)
def test_poly6_laplacian_integrates_to_zero(dim, h):
    """Divergence theorem: int lap W dV = flux of grad W through r = h, which is 0."""
    k = Kernels(dim, h)
    total = radial_integral(k.lap_poly6, dim, h)
    scale = radial_integral(lambda r: np.abs(k.lap_poly6(r)), dim, h)
    assert abs(total) < 1e-10 * scale  # polynomial integrand: Gauss-Legendre is exact up to round-off


# --- support and sign -----------------------------------------------------------------------

@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("h", HS)
def test_compact_support(dim, h, rng):
    k = Kernels(dim, h)
    r = np.array([h, h * (1 + 1e-15), np.nextafter(h, 2 * h), 1.5 * h, 10 * h, 1e6 * h])
    for f in (k.W_poly6, k.W_spiky, k.W_visc, k.lap_poly6, k.lap_visc, k.dW_poly6, k.dW_spiky):
        np.testing.assert_array_equal(f(r), 0.0)
    u = rng.normal(size=(r.size, dim))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    rvec = u * r[:, None] * (1 + 1e-12)  # nudge out so |rvec| >= h survives the norm's round-off
    np.testing.assert_array_equal(k.grad_poly6(rvec), 0.0)
    np.testing.assert_array_equal(k.grad_spiky(rvec), 0.0)


@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("h", HS)
def test_signs_inside_the_support(dim, h):
    k = Kernels(dim, h)
    r = np.linspace(0.0, h, 1001)[:-1]  # [0, h)
    assert np.all(k.W_poly6(r) > 0)
    assert np.all(k.W_spiky(r) > 0)
    # MCG03 sec. 3.5 chose the viscosity kernel for this: lap W > 0 everywhere inside,
    # so the viscosity force only ever damps relative velocity
    assert np.all(k.lap_visc(r) > 0)
    assert np.all(k.W_visc(r[1:]) > 0)  # the kernel itself is positive too (r = 0 is its singularity)
    # kernels fall monotonically: the gradients point inwards
    assert np.all(k.dW_poly6(r[1:]) < 0)
    assert np.all(k.dW_spiky(r[1:]) < 0)


# --- the Numba scalar functions of the hot loops -----------------------------------------

@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("h", (0.0457, 1.0))
def test_numba_scalars_agree_with_wrappers_and_formulas(dim, h):
    k = Kernels(dim, h)
    c = k.coef
    h2 = h * h
    for r in np.linspace(0.0, 1.2 * h, 25):
        r = float(r)
        r2 = r * r
        inside = r < h
        d = h2 - r2
        # independent transcriptions of the profiles (module docstring / [MCG03])
        w_poly6 = c.poly6 * d**3 if inside else 0.0
        w_spiky = c.spiky * (h - r) ** 3 if inside else 0.0
        g_poly6 = -6.0 * c.poly6 * d**2 if inside else 0.0  # grad = factor * r_vec
        g_spiky = -3.0 * c.spiky * (h - r) ** 2 / r if inside and r > 0 else 0.0
        l_poly6 = -6.0 * c.poly6 * d * (dim * d - 4 * r2) if inside else 0.0
        l_visc = c.visc_lap * (h - r) if inside else 0.0
        rel = 1e-12  # fastmath may reorder a handful of flops: a few ulp
        assert K.poly6(r2, h2, c.poly6) == pytest.approx(w_poly6, rel=rel, abs=1e-300)
        assert K.spiky(r, h, c.spiky) == pytest.approx(w_spiky, rel=rel, abs=1e-300)
        assert K.poly6_grad_factor(r2, h2, c.poly6) == pytest.approx(g_poly6, rel=rel, abs=1e-300)
        assert K.spiky_grad_factor(r, h, c.spiky) == pytest.approx(g_spiky, rel=rel, abs=1e-300)
        assert K.poly6_lap(r2, h2, c.poly6, dim) == pytest.approx(l_poly6, rel=rel, abs=1e-300)
        assert K.visc_lap(r, h, c.visc_lap) == pytest.approx(l_visc, rel=rel, abs=1e-300)
        # and the vectorised wrappers give the same numbers
        assert k.W_poly6(r) == pytest.approx(w_poly6, rel=rel, abs=1e-300)
        assert k.W_spiky(r) == pytest.approx(w_spiky, rel=rel, abs=1e-300)
        assert k.lap_poly6(r) == pytest.approx(l_poly6, rel=rel, abs=1e-300)
        assert k.lap_visc(r) == pytest.approx(l_visc, rel=rel, abs=1e-300)
        assert k.dW_poly6(r) == pytest.approx(g_poly6 * r, rel=rel, abs=1e-300)
        assert k.dW_spiky(r) == pytest.approx(g_spiky * r, rel=rel, abs=1e-300)
        if 0 < r < h:
            # the viscosity profile is a sum of O(1/q) terms that cancel towards r = h:
            # round-off is relative to the terms, not to the result
            terms = c.visc * (h / r + 2.0) * (1.0 if dim == 3 else h**3 * (1 + abs(math.log(h / r))))
            if dim == 3:  # [MCG03] eq. (21) as printed
                paper = 15 / (2 * math.pi * h**3) * (-r**3 / (2 * h**3) + r**2 / h**2 + h / (2 * r) - 1)
            else:  # docs/kernels.md: the solution of (1/r)(r W')' = K (h - r), K = 40 / (pi h^5)
                paper = 40 / (math.pi * h**5) * (h * r**2 / 4 - r**3 / 9 + h**3 / 6 * math.log(h / r)
                                                 - 5 * h**3 / 36)
            assert K.visc(r, h, c.visc, dim) == pytest.approx(paper, rel=0, abs=1e-13 * terms)
            assert k.W_visc(r) == pytest.approx(paper, rel=0, abs=1e-13 * terms)


def test_wrappers_keep_the_input_shape():
    k = Kernels(2, 0.1)
    r = np.full((3, 4), 0.05)
    assert k.W_poly6(r).shape == (3, 4)
    assert k.lap_visc(r).shape == (3, 4)
    assert k.grad_spiky(np.full((3, 4, 2), 0.02)).shape == (3, 4, 2)
