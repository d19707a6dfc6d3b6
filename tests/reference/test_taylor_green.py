"""Particle shifting (physics/shifting.py) and a quick Taylor-Green vortex (validation/taylor_green.py).

The shifting pass is checked on lattices with known answers: nothing moves on a perfect
lattice, disorder relaxes, the centre of mass stays, the velocity correction follows a smooth
field, walls are seen through the boundary particles. The vortex runs coarse and short with
the full case's code and must pass stated, looser tolerances.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sphfluid import validation as V
from sphfluid.physics.kernels_cubic import CUBIC, SplineKernel
from sphfluid.physics.periodic_neighbors import PeriodicNeighborGrid
from sphfluid.physics.shifting import MAX_SHIFT, shift_pass
from sphfluid.simulation import shift_particles
from sphfluid.validation.taylor_green import (
    case_taylor_green,
    field_max_speed,
    field_speed,
    mode_amplitude,
    sample_grid,
    taylor_green_pressure,
    taylor_green_velocity,
)

N = 24
DX = 1.0 / N
RHO0 = 1000.0
PERIOD = np.array([1.0, 1.0, 0.0])


def lattice(perturbation=0.0, seed=0):
    axis = (np.arange(N) + 0.5) * DX
    x = np.stack(np.meshgrid(axis, axis, indexing="ij"), -1).reshape(-1, 2)
    rng = np.random.default_rng(seed)
    return np.mod(x + rng.uniform(-perturbation, perturbation, x.shape) * DX, 1.0)


def setup(x):
    kern = SplineKernel.make(CUBIC, 2, 2.5 * DX)
    grid = PeriodicNeighborGrid([0.0, 0.0], [1.0, 1.0], kern.h, [0, 1])
    grid.update(x)
    return kern, grid, np.full(x.shape[0], RHO0 * DX * DX)


def concentration(x, kern, grid):
    """C_i = sum_j V_j W_ij (self included), minimum image, in NumPy."""
    grid.update(x)
    c = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        d = x[i] - x[grid.neighbors_of(i)]
        d -= np.round(d)
        c[i] = (kern.W(np.linalg.norm(d, axis=1)).sum() + kern.w_zero) * DX * DX
    return c


def one_pass(x, v, kern, grid, mass, **kw):
    grid.update(x)
    return shift_pass(x, v, mass, grid.nbr, grid.nbr_count, PERIOD, [0.0, 0.0], kern, RHO0, DX, 1e-3, **kw)


def test_shift_does_nothing_on_a_perfect_lattice():
    x = lattice()
    kern, grid, mass = setup(x)
    v = np.random.default_rng(1).normal(size=x.shape)
    x0, v0 = x.copy(), v.copy()
    st = one_pass(x, v, kern, grid, mass, diffusion_number=0.1)
    assert st.max_shift < 1e-9 and st.capped == 0
    # the local-speed coefficient [SLSR13] too, with large speeds
    one_pass(x, 100.0 * v, kern, grid, mass)
    np.testing.assert_allclose(x, x0, rtol=0, atol=1e-9 * DX)
    np.testing.assert_allclose(v, v0, rtol=0, atol=1e-12)  # round-off of the velocity correction


def test_shift_relaxes_a_perturbed_lattice():
    x = lattice(0.1)
    kern, grid, mass = setup(x)
    v = np.zeros_like(x)
    before = concentration(x, kern, grid).std()
    for _ in range(10):
        one_pass(x, v, kern, grid, mass, diffusion_number=0.1)
    after = concentration(x, kern, grid).std()
    # measured: 0.031 -> 0.005; the plain Fickian pass (R = 0) relaxes too
    assert after < 0.3 * before
    assert np.all((x >= 0.0) & (x < 1.0))  # wrapped into the periodic box
    x = lattice(0.1)
    for _ in range(10):
        one_pass(x, v, kern, grid, mass, diffusion_number=0.1, tensile_r=0.0)
    assert concentration(x, kern, grid).std() < 0.3 * before


def test_shift_keeps_the_centre_of_mass():
    # one D for all particles: the pair terms cancel, whatever the anti-clumping factor
    x = lattice(0.1, seed=3)
    kern, grid, mass = setup(x)
    x0 = x.copy()
    st = one_pass(x, np.zeros_like(x), kern, grid, mass, diffusion_number=0.1)
    assert st.capped == 0 and st.mean_shift > 1e-3
    d = x - x0
    d -= np.round(d)  # minimum image of the wrapped ones
    assert np.abs(d.sum(axis=0)).max() < 1e-9 * np.abs(d).sum()


def test_velocity_correction_follows_the_field():
    def field(p):
        return np.stack([np.sin(2 * math.pi * p[:, 1]), np.cos(2 * math.pi * p[:, 0])], 1)

    x = lattice(0.15, seed=4)
    kern, grid, mass = setup(x)
    v = field(x)
    moved = x.copy()
    v_plain = v.copy()
    one_pass(moved, v_plain, kern, grid, mass, diffusion_number=0.2, correct_velocity=False)
    v_corr = v.copy()
    x_corr = x.copy()
    one_pass(x_corr, v_corr, kern, grid, mass, diffusion_number=0.2)
    np.testing.assert_array_equal(moved, x_corr)
    err_plain = np.abs(v_plain - field(moved)).mean()
    err_corr = np.abs(v_corr - field(moved)).mean()
    assert err_plain > 1e-4  # the particles did move through the field
    assert err_corr < 0.5 * err_plain  # first-order Taylor correction [LXSR12]


def test_shift_is_capped():
    x = lattice(0.1, seed=5)
    kern, grid, mass = setup(x)
    st = one_pass(x, np.zeros_like(x), kern, grid, mass, diffusion_number=50.0)
    assert st.capped > 0 and st.max_shift == pytest.approx(MAX_SHIFT)


def test_walls_enter_through_the_boundary_particles():
    # a block filling a walled tank is at rest: the boundary sums complete the lattice, so the
    # shift is small; without them the particles next to the walls are pulled into the walls
    dx = 0.02
    sim = V.make_simulation(V.make_scene(2, (0, 0), (0.4, 0.4), [{"shape": "box", "lower": [0, 0], "upper": [0.4, 0.4]}], "dfsph",
                          particle_spacing=dx, gravity=[0.0, 0.0]))
    s = sim.state
    x0 = s.x.copy()
    with_walls = shift_particles(sim, dt=0.01, diffusion_number=0.1)
    s.x[:] = x0
    fluid_only = shift_pass(s.x, s.v, s.mass, sim.grid.nbr, sim.grid.nbr_count, sim.solver.period, sim.geometry.lower,
                            sim.solver.kernel(sim.params), sim.params.rest_density, dx, 0.01, diffusion_number=0.1)
    assert fluid_only.max_shift > 0.03  # measured 0.07 dx
    assert with_walls.max_shift < 0.25 * fluid_only.max_shift  # measured 0.0096 dx


def test_shift_particles_needs_a_boundary_particle_solver():
    sim = V.make_simulation(V.make_scene(2, (0, 0), (0.2, 0.2), [{"shape": "box", "lower": [0, 0], "upper": [0.1, 0.1]}],
                          "muller2003", particle_spacing=0.01))
    with pytest.raises(ValueError, match="boundary-particle solver"):
        shift_particles(sim, dt=0.001)


def test_exact_solution_helpers():
    # the helpers solve Navier-Stokes: u_t + (u . grad) u = -grad p / rho + nu lap u, by central differences
    nu, rho, t, e = 0.01, 1000.0, 0.7, 1e-4
    p0 = np.random.default_rng(6).uniform(0, 1, (50, 2))

    def at(dxy, dt=0.0):
        return taylor_green_velocity(p0 + np.array(dxy), t + dt, nu=nu)

    def p_at(dxy):
        return taylor_green_pressure(p0 + np.array(dxy), t, rho=rho, nu=nu)

    u = at((0, 0))
    ux, uy = (at((e, 0)) - at((-e, 0))) / (2 * e), (at((0, e)) - at((0, -e))) / (2 * e)
    lap = (at((e, 0)) + at((-e, 0)) + at((0, e)) + at((0, -e)) - 4 * u) / (e * e)
    grad_p = np.stack([p_at((e, 0)) - p_at((-e, 0)), p_at((0, e)) - p_at((0, -e))], 1) / (2 * e)
    residual = (at((0, 0), e) - at((0, 0), -e)) / (2 * e) + u[:, :1] * ux + u[:, 1:] * uy + grad_p / rho - nu * lap
    assert np.abs(residual).max() < 1e-4
    assert np.abs(ux[:, 0] + uy[:, 1]).max() < 1e-6  # divergence-free
    # the largest speed is U f(t), at the vortex edges; the fitted amplitude of the exact field is f(t)
    f = math.exp(-8 * math.pi ** 2 * nu * t)
    np.testing.assert_allclose(taylor_green_velocity(np.array([[0.0, 0.25]]), t), [[-f, 0.0]], atol=1e-12)
    x = lattice()
    assert mode_amplitude(x, taylor_green_velocity(x, t)) == pytest.approx(f)


def test_field_max_of_the_exact_field():
    # the checked measure: the largest speed of the Shepard-interpolated field of an exact
    # Taylor-Green field sampled on a jittered lattice, at the case's resolution and h = 2.5 dx
    n, t = 50, 0.4
    dx = 1.0 / n
    axis = (np.arange(n) + 0.5) * dx
    x = np.stack(np.meshgrid(axis, axis, indexing="ij"), -1).reshape(-1, 2)
    x = np.mod(x + np.random.default_rng(7).uniform(-0.1, 0.1, x.shape) * dx, 1.0)
    kern = SplineKernel.make(CUBIC, 2, 2.5 * dx)
    v = taylor_green_velocity(x, t)
    vol = np.full(x.shape[0], dx * dx)
    f = math.exp(-8 * math.pi ** 2 * 0.01 * t)
    samples = sample_grid(2 * n)
    fmax = field_max_speed(x, v, vol, kern, samples)
    # the interpolant is the field smoothed by the kernel: at the peak (wavenumber |k| = 2 pi sqrt 2)
    # by W^(|k|) = int W(r) cos(k . r) dA, 0.9922 for this h (so -0.8 %, the kernel's bias, also
    # in the case); the jitter adds a little (measured +0.02 to +0.09 % at 0.1 dx, seeds 0..3 and 7;
    # up to +0.25 % at 0.3 dx), the sample
    # spacing dx / 2 at most ~0.1 % (the peaks (0, 1/4) etc. are sample points). Hence 1 % around U f
    # and 0.3 % around W^ f. The peak (0, 1/4) lies on the periodic faces: the wrap is exercised.
    g = np.linspace(-kern.h, kern.h, 801)
    gx, gy = np.meshgrid(g, g, indexing="ij")
    w_hat = float(np.sum(kern.W(np.hypot(gx, gy)) * np.cos(2 * math.pi * (gx + gy))) * (g[1] - g[0]) ** 2)
    assert w_hat == pytest.approx(0.9922, abs=5e-4)
    assert abs(fmax / f - 1.0) < 0.01
    assert abs(fmax / (w_hat * f) - 1.0) < 0.003
    # the largest speed sits at a vortex edge (0 or 1/2, 1/4 or 3/4) or a transpose, within a spacing
    speed = field_speed(x, v, vol, kern, samples)
    d = samples[int(np.argmax(speed))] - np.array([[a, b] for a in (0.0, 0.5) for b in (0.25, 0.75)] +
                                                  [[b, a] for a in (0.0, 0.5) for b in (0.25, 0.75)])
    assert np.hypot(*(d - np.round(d)).T).min() <= dx
    # Shepard normalisation: a uniform field is reproduced exactly, whatever the volumes
    u0 = np.tile([0.3, -0.4], (x.shape[0], 1))
    wobbly = vol * np.random.default_rng(8).uniform(0.8, 1.2, vol.shape)
    np.testing.assert_allclose(field_speed(x, u0, wobbly, kern, samples), 0.5, rtol=1e-12)


def test_taylor_green_case_quick(tmp_path):
    res = case_taylor_green(out=tmp_path, resolution=30, t_end=1.0)
    table = V.format_table([res])
    field, density = (c.error for c in res.checks)
    speed, amplitude = res.metrics["particle_max_error"], res.metrics["mode_amplitude_error"]
    l2 = res.metrics["velocity_l2"]
    # 30 particles a side, 1 s (the full case: 50, 2 s, 5 % on the field maximum); measured: field
    # maximum 4.4 % (at t = 0.09, the start-up transient), particle maximum 7.1 %, mode amplitude
    # 2.9 %, L2 7.3 %, density 0.3 %. The field bound is looser than the case's: the kernel, wider
    # here (h = 2.5 / 30), alone lowers the peak by 2.1 % instead of 0.8 %
    assert field < 0.08, table
    assert speed < 0.15, table
    assert amplitude < 0.05, table
    assert l2 < 0.15, table
    assert density < 0.01, table
    assert (tmp_path / "validation-taylor-green.png").stat().st_size > 1000


def test_taylor_green_clumps_without_shifting(tmp_path):
    # the reason for the shifting: the same case without it loses the vortex
    res = case_taylor_green(out=tmp_path, resolution=30, t_end=0.5, shifting=False)
    assert res.metrics["mode_amplitude_error"] > 0.1, V.format_table([res])
