"""CSF surface tension (physics/csf.py) and the square-droplet case (validation/droplet.py).

Layers (STYLE.md 9): the curvature and the delta function of the CSF passes on shapes whose
answer is geometry (rings and shells of particles: kappa = (dim - 1) / r; a flat lattice:
kappa = 0, the delta function integrates to 1 per unit area; the bulk: no normal); then
the droplet at low resolution against Young-Laplace, and the reason the case needs CSF
(the default Akinci model's cohesion pressure).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sphfluid.neighbors import BruteForceNeighbors
from sphfluid.physics import csf
from sphfluid.physics.kernels_cubic import CUBIC, WENDLAND, SplineKernel
from sphfluid.validation.droplet import case_droplet, outer_radius_spread

RHO0 = 1000.0


def rings(R, dx):
    """2D disc of radius R as concentric rings dx apart (outer ring at R - dx/2), each with the
    particle count closest to its circumference / dx, alternate rings offset by half a spacing."""
    pts = [np.zeros(2)]
    for k in range(int(R / dx)):
        r = R - (k + 0.5) * dx
        if r < 0.6 * dx:
            break
        m = round(2 * math.pi * r / dx)
        th = 2 * math.pi * (np.arange(m) + 0.5 * (k % 2)) / m
        pts.extend(np.c_[r * np.cos(th), r * np.sin(th)])
    return np.array(pts)


def shells(R, dx):
    """3D ball as concentric shells dx apart, each a Fibonacci lattice of ~area / dx^2 points."""
    pts = [np.zeros(3)]
    for k in range(int(R / dx)):
        r = R - (k + 0.5) * dx
        if r < 0.6 * dx:
            break
        m = round(4 * math.pi * r * r / dx ** 2)
        i = np.arange(m) + 0.5
        phi = np.arccos(1 - 2 * i / m)
        th = math.pi * (1 + math.sqrt(5)) * i + k
        pts.extend(np.c_[r * np.cos(th) * np.sin(phi), r * np.sin(th) * np.sin(phi), r * np.cos(phi)])
    return np.array(pts)


def csf_fields(x, dx, kind=CUBIC):
    """(kappa, delta, grad c, rest volume) of the CSF passes for particles x of spacing dx, h = 2 dx."""
    n, dim = x.shape
    kern = SplineKernel.make(kind, dim, 2 * dx)
    nb = BruteForceNeighbors(kern.h)
    nb.update(x)
    mass = np.full(n, RHO0 * dx ** dim)
    grad_c = np.zeros((n, 3))
    kappa = np.zeros(n)
    delta = np.zeros(n)
    csf.colour_gradient_pass(x, mass, RHO0, nb.nbr, nb.nbr_count, np.zeros(3), kern, np.zeros((n, 3)), grad_c)
    csf.curvature_pass(x, mass, RHO0, nb.nbr, nb.nbr_count, np.zeros(3), kern, grad_c, kappa, delta)
    return kappa, delta, grad_c, dx ** dim


@pytest.mark.parametrize("kind", (CUBIC, WENDLAND))
@pytest.mark.parametrize("radius_over_dx", (10, 20))
def test_curvature_of_a_disc_of_rings(kind, radius_over_dx):
    R = 0.1
    dx = R / radius_over_dx
    x = rings(R, dx)
    kappa, delta, _, vol = csf_fields(x, dx, kind)
    r = np.linalg.norm(x, axis=1)
    outer = r > R - dx
    # the outer ring's curvature is 1 / its radius: measured mean 1.00001, standard deviation
    # 0.02-0.04 and at most 7.4 % off for single particles (the next ring has a different
    # count, so the particles' surroundings vary along the ring): 0.1 % on the mean, 10 % each
    kr = kappa[outer] * r[outer]
    assert kr.mean() == pytest.approx(1.0, abs=1e-3)
    np.testing.assert_allclose(kr, 1.0, atol=0.1)
    # only the outer ring passes the normal filter (the rings below have h |grad c| < 0.02)
    assert np.all(kappa[(r < R - 1.5 * dx) & (r > 0.3 * R)] == 0.0)
    # the delta function integrates to the outer ring's circumference (measured 0.998-1.000): 1 %
    assert np.sum(vol * delta[outer]) / (2 * math.pi * (R - 0.5 * dx)) == pytest.approx(1.0, abs=0.01)


def test_curvature_of_a_ball_of_shells():
    R, dx = 0.1, 0.01
    x = shells(R, dx)
    kappa, delta, _, vol = csf_fields(x, dx)
    r = np.linalg.norm(x, axis=1)
    outer = r > R - dx
    # two principal curvatures 1/r: kappa r / 2 = 1; measured mean 1.002, standard deviation
    # 0.05 (a Fibonacci shell is less regular than a ring: single particles up to 38 % off):
    # 1 % on the mean, 0.08 on the standard deviation
    kr = kappa[outer] * r[outer] / 2
    assert kr.mean() == pytest.approx(1.0, abs=0.01)
    assert kr.std() < 0.08
    # delta integrates to the outer shell's area: measured 0.996
    area = 4 * math.pi * (R - 0.5 * dx) ** 2
    assert np.sum(vol * delta[outer]) / area == pytest.approx(1.0, abs=0.02)


@pytest.mark.parametrize("dim", (2, 3))
def test_flat_lattice_surface_has_no_curvature_and_a_unit_delta(dim):
    dx = 0.01
    width, depth = 16, 8
    axes = [np.arange(width) * dx] * (dim - 1) + [-(np.arange(depth) + 0.5) * dx]
    x = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, dim)
    kappa, delta, grad_c, vol = csf_fields(x, dx)
    # particles of the top layer far from the slab's sides (a support radius and one more spacing)
    inner = np.all((x[:, : dim - 1] > 3 * dx) & (x[:, : dim - 1] < (width - 4) * dx), axis=1)
    top = inner & (x[:, -1] > -dx)
    assert np.abs(kappa[top]).max() < 1e-9  # flat: no curvature (up to round-off)
    # the normal points into the fluid, along -y (-z)
    np.testing.assert_allclose(grad_c[top, dim - 1] / np.linalg.norm(grad_c[top], axis=1), -1.0, atol=1e-12)
    # per unit area the delta function integrates to 1: exactly the lattice sum of the surface
    # kernel, which is 1 in 1D at h = 2 dx and 1.0009 in 2D (computed: sum_k W_s(|k| dx) dx^2)
    expected = 1.0
    if dim == 3:
        k = np.arange(-2, 3) * dx
        rr = np.hypot(*np.meshgrid(k, k))
        q = rr / (2 * dx)
        ws = np.where(q <= 0.5, 6 * q ** 3 - 6 * q ** 2 + 1, np.where(q < 1, 2 * (1 - q) ** 3, 0.0))
        expected = 1.0 / float(np.sum(40 / (7 * math.pi * (2 * dx) ** 2) * ws) * dx * dx)
    assert vol * delta[top] / dx ** (dim - 1) == pytest.approx(np.full(top.sum(), expected), rel=1e-9)
    # below the surface layer, no normal survives the filter
    assert np.all(delta[inner & (x[:, -1] < -1.5 * dx) & (x[:, -1] > -(depth - 2) * dx)] == 0.0)


def test_outer_radius_spread_of_a_square_and_a_circle():
    dx = 0.005
    ax = (np.arange(32) + 0.5) * dx - 0.08
    square = np.stack(np.meshgrid(ax, ax, indexing="ij"), -1).reshape(-1, 2)
    rb = outer_radius_spread(square, np.zeros(2), dx)
    R = 0.16 / math.sqrt(math.pi)
    # corners at ~a/sqrt(2), sides at a/2 (the sector maxima sample the square's outline)
    assert (rb.max() - rb.min()) / R == pytest.approx((0.08 * math.sqrt(2) - 0.08) / R, abs=0.03)
    disc = rings(R, dx)
    rb = outer_radius_spread(disc, np.zeros(2), dx)
    assert (rb.max() - rb.min()) / R < 0.01  # a ring: all sectors see the same radius


@pytest.mark.parametrize("solver", ("dfsph", "pcisph", "wcsph"))
def test_square_droplet_quick(solver, tmp_path: Path):
    # a / dx = 16 (R / dx = 9) for 1.5 s instead of 32 for 2 s; measured jump errors 7.1 %
    # (dfsph), 5.4 % (pcisph, wcsph) and roundness 0.03-0.04: the coarse case keeps the
    # full case's 15 % and 0.1
    res = case_droplet(solver, tmp_path, resolution=16, t_end=1.5)
    jump, roundness = res.checks
    assert jump.error < 0.15, res.notes
    assert roundness.error < 0.1, res.notes
    assert (tmp_path / "validation-droplet.png").stat().st_size > 1000


def test_akinci_cohesion_pressure_hides_the_laplace_jump(tmp_path: Path):
    # the default model: the mean-field pressure of the cohesion (docs/solvers.md, K / sigma
    # ~ 1 / h) dwarfs sigma / R, which is why the droplet case uses CSF; measured: the inner
    # pressure is 31 sigma / R here (a/dx = 16, first 0.5 s), 79 sigma / R in the full case
    res = case_droplet("dfsph", tmp_path, resolution=16, t_end=0.5, csf_surface_tension=False)
    assert res.checks[0].error > 5.0, res.notes
