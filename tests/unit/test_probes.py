"""Probes and gauges (sphfluid/probes.py) against values that do not come from the code itself."""

from __future__ import annotations

import numpy as np
import pytest

from sphfluid import probes
from sphfluid.physics.kernels_cubic import SplineKernel
from sphfluid.scenes.scene import from_dict
from sphfluid.simulation import Simulation

G = 9.81
RHO0 = 1000.0


def _box_sim(dim=2, solver="dfsph", L=0.2, fill=None, dx=0.01, **params):
    fill = L if fill is None else fill
    upper_fluid = [L] * (dim - 1) + [fill]
    tab = {"dimension": dim, "solver": solver, "end_time": 1.0,
           "domain": {"lower": [0.0] * dim, "upper": [L] * (dim - 1) + [2 * L]},
           "fluid": [{"shape": "box", "lower": [0.0] * dim, "upper": upper_fluid}],
           "parameters": {"particle_spacing": dx, **params}}
    return Simulation(from_dict(tab))


def _accessible_mc(sim, points, samples=200_000, seed=3):
    """The accessible fraction by Monte Carlo, independent of probes.accessible_fraction's lattice
    quadrature: kernel-weighted share of uniform random points of the support that lie inside the
    domain (no obstacles in these tests). Its error is ~1/sqrt(samples) = 0.2 %."""
    k = sim.solver.kernel(sim.params)
    kern = SplineKernel.make(k.kind, sim.dim, k.h)
    rng = np.random.default_rng(seed)
    off = rng.uniform(-k.h, k.h, (samples, sim.dim))
    w = kern.W(np.linalg.norm(off, axis=1))
    lo, hi = np.asarray(sim.geometry.lower), np.asarray(sim.geometry.upper)
    out = []
    for p in np.atleast_2d(points):
        inside = np.all((p + off >= lo) & (p + off <= hi), axis=1)
        out.append(np.sum(w[inside]) / np.sum(w))
    return np.array(out)


def _brute_shepard(sim, points, values):
    """NumPy all-pairs sum_j V_j A_j W / sum_j V_j W with kernels_cubic's tested SplineKernel: the
    reference the grid search must reproduce (pressure solvers only)."""
    k = sim.solver.kernel(sim.params)
    kern = SplineKernel.make(k.kind, sim.dim, k.h)
    r = np.linalg.norm(points[:, None, :] - sim.state.x[None, :, :], axis=-1)
    w = kern.W(r) * (sim.state.mass / sim.state.rho)[None, :]
    c = w.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (w @ values) / c[:, None], c


# --- interpolation --------------------------------------------------------------------------------

@pytest.mark.parametrize("solver", ["dfsph", "muller2003"])
@pytest.mark.parametrize("dim", [2, 3])
def test_linear_field_on_a_lattice(dim, solver):
    """A(x) = a.x + b on the initial lattice. The Shepard error is a . d(x), d = the kernel-weighted
    offset of the neighbours' centroid from x: zero where the lattice is symmetric about x (at a
    site, and at the centre of a lattice cell), and |d| < h anywhere (a convex combination of
    values within h), so the interpolant lies within |a| h of the field everywhere inside."""
    L = 0.1 if dim == 3 else 0.2
    sim = _box_sim(dim, solver, L=L, fill=L)
    a = np.array([3.0, -2.0, 1.5][:dim])
    b = 7.0
    sim.state.p[:] = sim.state.x @ a + b
    h = sim.params.support_radius
    dx = sim.params.particle_spacing
    x = sim.state.x
    # 2h from the free surface: the neighbours' own densities (V_j = m_j / rho_j) are uniform there
    inner = x[np.all((x > 2 * h) & (x < L - 2 * h), axis=1)][:40]
    centres = inner + 0.5 * dx  # the centre of a lattice cell: symmetric under each axis' reflection
    for pts in (inner, centres):
        got = sim.probe(pts, "pressure")
        np.testing.assert_allclose(got, pts @ a + b, rtol=0, atol=1e-10 * b)
    rng = np.random.default_rng(3)
    pts = rng.uniform(0.0, L - h, (100, dim))
    err = np.abs(sim.probe(pts, "pressure") - (pts @ a + b))
    assert np.all(err < np.linalg.norm(a) * h)


@pytest.mark.parametrize("solver", ["dfsph", "muller2003"])
def test_fluid_fraction_is_one_at_a_particle_with_the_solvers_own_kernel(solver):
    """c(x_i) = sum_j (m_j / rho_j) W_ij = rho_i / rho_j = 1 on a uniform lattice only if the probe
    sums with the kernel the solver's density used (poly6 for muller2003, the cubic spline else)."""
    sim = _box_sim(2, solver)
    h = sim.params.support_radius
    x = sim.state.x
    inner = x[np.all((x > h) & (x < 0.2 - h), axis=1)]
    np.testing.assert_allclose(probes.fluid_fraction(sim, inner), 1.0, atol=1e-9)
    kind = probes.probe_kernel(sim).kind
    assert kind == (probes.POLY6 if solver == "muller2003" else 0)


def test_grid_search_matches_an_all_pairs_sum():
    """Points inside, near walls and outside the fluid; velocity field of random numbers."""
    sim = _box_sim(2, "dfsph", fill=0.1)
    rng = np.random.default_rng(5)
    sim.state.v[:] = rng.normal(size=sim.state.v.shape)
    pts = np.concatenate([rng.uniform([0, 0], [0.2, 0.13], (200, 2)), [[0, 0], [0.2, 0.0], [0.0, 0.05]]])
    ref, c = _brute_shepard(sim, pts, sim.state.v)
    got = sim.probe(pts, "velocity")
    ok = c >= probes.VALID_FRACTION * _accessible_mc(sim, pts)
    assert ok.sum() > 100 and (~ok).sum() > 10
    np.testing.assert_allclose(got[ok], ref[ok], rtol=1e-10, atol=1e-12)
    assert np.all(np.isnan(got[~ok]))
    np.testing.assert_allclose(probes.fluid_fraction(sim, pts), c, rtol=1e-10, atol=1e-14)
    speed = sim.probe(pts, "speed")
    np.testing.assert_allclose(speed[ok], np.linalg.norm(ref[ok], axis=1), rtol=1e-10)


def test_periodic_axis_sees_the_images():
    """A box full of fluid, periodic in x: a point on the periodic face has a full support (c = 1,
    a lattice site's symmetry), and a field periodic in x reads the same on both faces."""
    from sphfluid.simulation import make_periodic

    sim = _box_sim(2, "dfsph", fill=0.2)
    wall = [[0.0, 0.1]]
    assert abs(probes.fluid_fraction(sim, wall)[0] - 0.5) < 0.1  # a wall: half a support
    make_periodic(sim, (0,))
    sim.state.p[:] = np.sin(2 * np.pi * sim.state.x[:, 0] / 0.2)
    c = probes.fluid_fraction(sim, [[0.0, 0.1], [0.2, 0.1], [0.1, 0.1]])  # lattice cell corners, all three
    np.testing.assert_allclose(c[:2], c[2], rtol=1e-9)
    assert abs(c[2] - 1.0) < 0.01
    p = sim.probe([[0.0, 0.1], [0.2, 0.1], [0.05, 0.1]], "pressure")
    assert abs(p[0]) < 1e-9 and abs(p[1]) < 1e-9  # sin is odd about the face: the images cancel it
    assert p[2] == pytest.approx(1.0, abs=0.05)  # the peak, smoothed by the kernel (h = 0.1 period)


@pytest.mark.parametrize("dim", (2, 3))
def test_accessible_fraction_at_walls_corners_and_obstacles(dim):
    """a(x) = 1 in the interior, 1/2 on a flat wall and 2^-k in a corner of k walls, exactly, by the
    symmetry of a radial kernel about each wall plane; Monte Carlo agrees elsewhere (its 0.2 % error)."""
    sim = _box_sim(dim, "dfsph", fill=0.1)
    mid = [0.1] * (dim - 1)
    pts = np.array([mid + [0.2], mid[:-1] + [0.0, 0.2] if dim == 3 else [0.0, 0.2], [0.1] * (dim - 1) + [0.0],
                    [0.0] * dim, [0.0] * (dim - 1) + [0.2]])
    a = probes.accessible_fraction(sim, pts)
    np.testing.assert_allclose(a, [1.0, 0.5, 0.5, 0.5 ** dim, 0.5 ** (dim - 1)], atol=1e-12)
    h = sim.params.support_radius
    rng = np.random.default_rng(1)
    near = rng.uniform(0.0, h, (6, dim))  # near the corner at the origin: between the exact cases
    np.testing.assert_allclose(probes.accessible_fraction(sim, near), _accessible_mc(sim, near), atol=0.01)
    # a circle/sphere obstacle of radius 10 h: a point on its surface sees a little more than half
    tab = {"dimension": dim, "solver": "dfsph", "end_time": 1.0,
           "domain": {"lower": [0.0] * dim, "upper": [2.0] * dim},
           "fluid": [{"shape": "box", "lower": [0.0] * dim, "upper": [0.2] * dim}],
           "obstacle": [{"shape": "circle" if dim == 2 else "sphere", "center": [1.0] * dim, "radius": 10 * h}],
           "parameters": {"particle_spacing": 0.01}}
    obs = Simulation(from_dict(tab))
    a = probes.accessible_fraction(obs, [[1.0] * (dim - 1) + [1.0 + 10 * h]])
    assert 0.5 < a[0] < 0.55


def test_a_thin_film_on_a_wall_is_read():
    """Sparse fluid along the floor (a surge's leading film: a third of one particle layer): its fluid
    fraction at the floor, about 0.1-0.2, is under VALID_FRACTION = 0.2 of the full support but over 0.2
    of the half support the wall leaves, so the floor sensor reads the film's pressure; a dry stretch
    of the floor stays NaN."""
    sim = _box_sim(2, "deltasph", fill=0.01)  # one particle layer, 1 cm, on a 0.2 m floor
    order = np.argsort(sim.state.x[:, 0])
    lifted = order[np.arange(order.size) % 3 != 0]
    sim.state.x[lifted, 1] = 0.35  # two particles in three out of reach, up in the air
    sim.state.p[:] = 500.0
    floor = np.array([[0.1, 0.0], [0.1, 0.1]])
    c = probes.fluid_fraction(sim, floor)
    assert 0.05 < c[0] < probes.VALID_FRACTION  # the full-support rule (c >= 0.2) would read NaN here
    p = sim.probe(floor, "pressure")
    assert p[0] == pytest.approx(500.0, rel=1e-9) and np.isnan(p[1])


def test_nan_outside_the_fluid_and_shapes():
    sim = _box_sim(2, "dfsph", fill=0.1)
    h = sim.params.support_radius
    air = np.array([[0.1, 0.1 + h], [0.05, 0.3], [0.15, 0.39]])
    for q in ("pressure", "density", "speed"):
        out = sim.probe(air, q)
        assert out.shape == (3,) and np.all(np.isnan(out))
    vel = sim.probe(air, "velocity")
    assert vel.shape == (3, 2) and np.all(np.isnan(vel))
    assert sim.probe([0.1, 0.05], "density").shape == (1,)
    np.testing.assert_allclose(sim.probe([[0.1, 0.05]], "density"), RHO0, rtol=1e-3)
    with pytest.raises(ValueError, match="unknown probe quantity"):
        sim.probe(air, "temperature")
    with pytest.raises(ValueError, match=r"shape \(n, 2\)"):
        sim.probe([[0.1, 0.1, 0.1]], "pressure")


def test_3d_velocity_probe_is_a_vector():
    sim = _box_sim(3, "dfsph", L=0.1, fill=0.05)
    sim.state.v[:] = [0.5, -1.0, 2.0]  # a uniform field is reproduced exactly (Shepard)
    out = sim.probe([[0.05, 0.05, 0.02], [0.05, 0.05, 0.15]], "velocity")
    assert out.shape == (2, 3)
    np.testing.assert_allclose(out[0], [0.5, -1.0, 2.0], rtol=1e-12)
    assert np.all(np.isnan(out[1]))


# --- a hydrostatic tank -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tank():
    """2D DFSPH tank 0.2 m wide, 0.2 m of water (dx = 1 cm), settled for 0.3 s (viscous, as the
    hydrostatic validation case, so that it comes to rest quickly)."""
    sim = _box_sim(2, "dfsph", fill=0.2, viscosity=6.0, surface_tension=0.0, time_step=0.002)
    sim.run(until=0.3)
    H = float(sim.state.mass.sum() / (RHO0 * 0.2))  # mass-conserving free-surface height (validation/hydrostatic.py)
    return sim, H


def _mean_pressure(sim, points, steps=20):
    """The probe's pressure averaged over ``steps`` further steps. DFSPH's pressure at rest varies from
    step to step (its solve stops at the density tolerance: measured 1614-2046 Pa at the floor of this
    tank over three consecutive steps), so a single step is no hydrostatic reading; the mean is."""
    total = np.zeros(len(points))
    for _ in range(steps):
        sim.step()
        total += sim.probe(points, "pressure")
    return total / steps


def test_hydrostatic_pressure_reads_rho_g_depth(tank):
    """p(d) = rho0 g d within rho0 g dx: the free surface's height is resolved to about one particle
    spacing (the top layer settles 0.15-0.3 dx below H; validation.hydrostatic.case_hydrostatic's docstring)."""
    sim, H = tank
    dx = sim.params.particle_spacing
    h = sim.params.support_radius
    y = np.linspace(h, H - h, 12)
    pts = np.stack([np.full_like(y, 0.1), y], axis=1)
    p = _mean_pressure(sim, pts)
    np.testing.assert_allclose(p, RHO0 * G * (H - y), rtol=0, atol=RHO0 * G * dx)


def test_wall_sensor_under_still_water(tank):
    """A sensor on the floor: the fluid fills half its support (c ~ 0.5, a half-space), which must be
    valid. With no boundary pressures (dfsph returns None) it reads a Shepard average of fluid particles
    within h of the wall, so between rho0 g (H - h) and rho0 g H (plus the rho0 g dx of the test above)."""
    sim, H = tank
    dx = sim.params.particle_spacing
    h = sim.params.support_radius
    assert sim.solver.boundary_pressure() is None
    floor = np.array([[0.05, 0.0], [0.1, 0.0], [0.15, 0.0]])
    c = probes.fluid_fraction(sim, floor)
    assert np.all(np.abs(c - 0.5) < 0.1) and np.all(c > 2 * probes.VALID_FRACTION)
    side = np.array([[0.0, 0.1], [0.2, 0.05]])
    assert np.all(probes.fluid_fraction(sim, side) > 2 * probes.VALID_FRACTION)
    p = _mean_pressure(sim, floor)
    assert np.all(p > RHO0 * G * (H - h - dx)) and np.all(p < RHO0 * G * (H + dx))
    assert np.all(np.isnan(sim.probe([[0.0, 0.35]], "pressure")))  # the dry part of the wall


def test_gauge_reads_the_fill_height(tank):
    """Still tank: the 0.5 crossing of the fluid fraction is the free surface within dx (the lattice
    spacing), on the initial lattice (surface at exactly 0.12 m) and on the settled tank (H from mass)."""
    fresh = _box_sim(2, "dfsph", fill=0.12)
    dx = fresh.params.particle_spacing
    lines = [[[0.1, 0.0], [0.1, 0.4]], [[0.02, 0.0], [0.02, 0.3]], [[0.1, 0.05], [0.1, 0.3]]]
    lv = fresh.water_level(lines)
    np.testing.assert_allclose(lv, [0.12, 0.12, 0.07], atol=dx)
    sim, H = tank
    np.testing.assert_allclose(sim.water_level(lines[:2]), H, atol=dx)
    # dry everywhere -> 0; wet to the end -> the line's length; a single line as (2, dim)
    np.testing.assert_array_equal(sim.water_level([[[0.1, 0.3], [0.1, 0.4]]]), [0.0])
    np.testing.assert_allclose(sim.water_level([[0.1, 0.02], [0.1, 0.1]]), [0.08])
    assert sim.water_level(np.zeros((0, 2, 2))).shape == (0,)


def test_3d_gauge_reads_the_fill_height():
    """A 3D lattice 0.05 m deep: vertical and slanted gauges within dx (the lattice spacing)."""
    sim = _box_sim(3, "dfsph", L=0.1, fill=0.05)
    dx = sim.params.particle_spacing
    lv = sim.water_level([[[0.05, 0.05, 0.0], [0.05, 0.05, 0.2]], [[0.03, 0.03, 0.0], [0.07, 0.07, 0.2]]])
    slant = np.hypot(np.hypot(0.04, 0.04), 0.2) / 0.2  # the slanted line's length per metre of height
    np.testing.assert_allclose(lv, [0.05, 0.05 * slant], atol=dx * slant)


def test_level_from_profile_takes_the_last_wet_to_dry_crossing():
    s = np.arange(6.0)
    c = np.array([0.3, 0.9, 0.1, 0.8, 0.6, 0.0])  # wet again after a gap (a splash above the sheet)
    assert probes.level_from_profile(s, c) == pytest.approx(4.0 + 0.1 / 0.6)
    assert probes.level_from_profile(s, np.zeros(6)) == 0.0
    assert probes.level_from_profile(s, np.ones(6)) == 5.0


# --- wall pressure from the solver -----------------------------------------------------------------

def test_boundary_pressure_joins_the_pressure_sum_but_not_validity():
    """A solver that reports (x_b, V_b, p_b): the pressure sum runs over fluid and boundary particles,
    validity over the fluid alone. Checked against an all-pairs NumPy sum."""
    sim = _box_sim(2, "dfsph", fill=0.1)
    b = sim.solver.boundary
    rng = np.random.default_rng(2)
    pb = rng.uniform(500.0, 1500.0, b.n)
    sim.state.p[:] = rng.uniform(0.0, 1000.0, sim.state.n)
    sim.solver.boundary_pressure = lambda: (b.x, b.volume, pb)
    pts = np.array([[0.1, 0.0], [0.0, 0.05], [0.1, 0.05], [0.0, 0.3], [0.1, 0.1]])
    kern = SplineKernel.make(sim.solver.kernel(sim.params).kind, 2, sim.params.support_radius)
    wf = kern.W(np.linalg.norm(pts[:, None] - sim.state.x[None], axis=-1)) * (sim.state.mass / sim.state.rho)
    wb = kern.W(np.linalg.norm(pts[:, None] - b.x[None], axis=-1)) * b.volume
    ref = (wf @ sim.state.p + wb @ pb) / (wf.sum(1) + wb.sum(1))
    got = sim.probe(pts, "pressure")
    valid = wf.sum(1) >= probes.VALID_FRACTION * _accessible_mc(sim, pts)
    assert list(valid) == [True, True, True, False, True]
    np.testing.assert_allclose(got[valid], ref[valid], rtol=1e-10)
    assert np.isnan(got[3])  # a dry wall: boundary particles alone do not make a reading
    # the boundary does not enter the velocity
    sim.state.v[:] = 1.0
    np.testing.assert_allclose(sim.probe(pts[:3], "velocity"), 1.0, rtol=1e-12)
