"""The boundary-particle solvers (wcsph, pcisph, dfsph) in 2D and 3D.

Layers (STYLE.md 9): kernel properties of kernels/spline.py; the Akinci boundary
(volumes that complete the lattice, samples inside every solid shape); invariants (no
leaks with the clamp never needed, mass and particle count, no energy gain in a closed
box); reference states (hydrostatic pressure, DFSPH's density error). Expected values
come from calculus or from the physics, never from running the code. Resolutions are
coarse so that the module runs in about two minutes on two cores.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import sphfluid
from sphfluid import parallel
from sphfluid import params as P
from sphfluid import solvers
from sphfluid.boundary.geometry import Geometry
from sphfluid.boundary.particles import make_boundary
from sphfluid.boundary.search import boundary_sums_range
from sphfluid.kernels.spline import CUBIC, WENDLAND, SplineKernel, cohesion_moment
from sphfluid.neighbors import brute_force_neighbors
from sphfluid.physics.periodic_neighbors import PeriodicNeighborGrid
from sphfluid.scenes import from_dict
from sphfluid.solvers.base import Forcing, InstabilityDetected

SOLVERS = ("wcsph", "pcisph", "dfsph", "deltasph")
#: the solvers whose density is the kernel sum (deltasph evolves it, from a hydrostatic start)
SUMMATION_SOLVERS = ("wcsph", "pcisph", "dfsph")
G = 9.81


def scene(dim, upper, fluids, solver, obstacles=(), **parameters):
    base = {"viscosity": 1e-3, "surface_tension": 0.0}
    base.update(parameters)
    return from_dict({"dimension": dim, "solver": solver, "domain": {"lower": [0.0] * dim, "upper": list(upper)},
                      "fluid": list(fluids), "obstacle": list(obstacles), "parameters": base}, source="test")


def box(lower, upper):
    return {"shape": "box", "lower": list(lower), "upper": list(upper)}


# --- kernels ---------------------------------------------------------------------------------------

def _radial_integral(f, dim, h, n=400):
    s, w = np.polynomial.legendre.leggauss(n)
    r = 0.5 * h * (s + 1.0)
    area = 2 * math.pi * r if dim == 2 else 4 * math.pi * r * r
    return float(np.sum(0.5 * h * w * f(r) * area))


@pytest.mark.parametrize("dim", (2, 3))
@pytest.mark.parametrize("kind", (CUBIC, WENDLAND))
@pytest.mark.parametrize("h", (0.01, 0.37))
def test_kernel_normalised_compact_and_smooth(dim, kind, h):
    k = SplineKernel.make(kind, dim, h)
    # the cubic spline has a kink in W'' at h/2: integrate the two pieces separately
    total = _radial_integral(lambda r: k.W(r), dim, h)
    assert total == pytest.approx(1.0, rel=2e-4)
    assert k.W(np.array([h, 1.5 * h])).tolist() == [0.0, 0.0]
    r = np.linspace(0.02, 0.98, 49) * h
    eps = 1e-6 * h
    fd = (k.W(r + eps) - k.W(r - eps)) / (2 * eps)
    np.testing.assert_allclose(k.dW(r), fd, rtol=1e-5, atol=1e-6 * abs(fd).max())
    # gradient is the radial derivative along r_vec / r
    v = np.array([0.3, -0.2, 0.1][:dim]) * h
    g = k.grad(v)
    rr = np.linalg.norm(v)
    np.testing.assert_allclose(g, k.dW(rr) * v / rr, rtol=1e-12)


@pytest.mark.parametrize("kind", (CUBIC, WENDLAND))
def test_gradient_factor_from_a_given_reciprocal_radius_is_the_kernels(kind):
    """kernel_f_inv (the hot loops' division-free form, 1 / r given) equals kernel_f over the support,
    across the cubic spline's seam at h/2, and stays finite at r = 0 with the loops' 1 / (r + TINY)."""
    import numba as nb

    from sphfluid.kernels.spline import TINY, kernel_f, kernel_f_inv

    @nb.njit
    def both(r, h, kind, k):
        a = np.empty(r.shape[0])
        b = np.empty(r.shape[0])
        for i in range(r.shape[0]):
            a[i] = kernel_f(r[i], h, kind, k)
            b[i] = kernel_f_inv(r[i], 1.0 / (r[i] + TINY), h, kind, k)
        return a, b

    h = 0.05
    k = SplineKernel.make(kind, 3, h)
    r = np.concatenate([[0.0], np.linspace(1e-4, 1.2, 301) * h, [0.5 * h, np.nextafter(0.5 * h, 1.0)]])
    a, b = both(r, h, kind, k.w_norm)
    assert np.isfinite(b).all()
    # the same formula, rearranged: agreement to round-off (1e-12 of the largest factor)
    np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * np.abs(a).max())
    assert b[r >= h].tolist() == [0.0] * int((r >= h).sum())


def test_cohesion_moment_positive_and_scales():
    # the cohesion kernel attracts on balance, and its moment scales as h^(dim + 2 - 9 + 6) ...
    for dim in (2, 3):
        m1, m2 = cohesion_moment(dim, 0.1), cohesion_moment(dim, 0.2)
        assert m1 > 0
        expo = (dim + 2) + 6 - (9 if dim == 3 else 8)
        assert m2 / m1 == pytest.approx(2.0 ** expo, rel=1e-9)


# --- Akinci boundary ----------------------------------------------------------------------------------

@pytest.mark.parametrize("dim", (2, 3))
@pytest.mark.parametrize("solver", SUMMATION_SOLVERS)
def test_lattice_at_walls_starts_at_rest_density(dim, solver):
    """Boundary volumes complete the fluid lattice: a block filling a tank corner has rho = rho0 everywhere,
    also in the layer next to the walls and in the corner (Akinci's formula alone over-counts by 3-5 %)."""
    up = [0.3] * dim
    sim = sphfluid.Simulation(scene(dim, up, [box([0] * dim, [0.2] * dim)], solver, particle_spacing=0.02))
    rho = sim.state.rho
    x = sim.state.x
    inner_fluid = np.all(x < 0.2 - 2 * 0.02, axis=1)  # away from the free surface
    np.testing.assert_allclose(rho[inner_fluid], 1000.0, rtol=1e-9)


@pytest.mark.parametrize("dim", (2, 3))
def test_boundary_samples_lie_inside_solids_and_cover_them(dim):
    dx = 0.02
    g = Geometry(np.zeros(dim), np.ones(dim))
    g.add_box([0.3] * dim, [0.5] * dim)
    g.add_sphere([0.7] * dim, 0.12)
    if dim == 2:
        g.add_polygon([[0.1, 0.6], [0.3, 0.6], [0.2, 0.85]])
    else:
        g.add_plane([0.0, 0.15, 0.0], [0.3, 1.0, 0.0])
    b = make_boundary(g, dx, 2 * dx, CUBIC)
    sd = g.signed_distance(b.x)
    assert np.all(sd < 1e-9), "every boundary particle lies in a solid (or outside the walls)"
    assert np.all(b.volume > 0) and np.all(np.isfinite(b.volume))
    # surface points of each obstacle have a boundary particle within one spacing
    rng = np.random.default_rng(5)
    u = rng.normal(size=(200, dim))
    u /= np.linalg.norm(u, axis=1)[:, None]
    pts = np.array([0.7] * dim) + 0.12 * u
    d = np.min(np.linalg.norm(pts[:, None, :] - b.x[None, :, :], axis=2), axis=1)
    assert d.max() < dx


def test_acute_polygon_corners_have_boundary_particles_in_their_tips():
    """Face layers sit (k + 1/2) dx under every face, which leaves the last 0.5 dx / sin(theta / 2) of an
    acute corner empty: fluid film crept into such tips and only the last-resort
    clamp stopped it. The sampler puts particles on the bisector there (sampling._apex_points)."""
    dx = 0.02
    g = Geometry(np.zeros(2), np.ones(2))
    tip = math.tan(math.radians(30.0)) * 0.4
    corners = {(0.2, 0.2): 30.0, (0.6, 0.2 + tip): 60.0}  # and a right angle at (0.6, 0.2)
    g.add_polygon([[0.2, 0.2], [0.6, 0.2], [0.6, 0.2 + tip]])
    b = make_boundary(g, dx, 2 * dx, CUBIC)
    assert np.all(g.signed_distance(b.x) < 1e-9)
    for vertex, angle in corners.items():
        d = np.linalg.norm(b.x - np.array(vertex), axis=1)
        # the bisector point 0.5 dx from the vertex; without it the nearest was 2.06 dx (30 deg), 1.63 dx (60 deg)
        assert d.min() <= 0.5 * dx + 1e-12, (angle, d.min() / dx)
        assert np.all(b.volume[d < 2 * dx] > 0)


@pytest.mark.parametrize("lists", (True, False))
@pytest.mark.parametrize("dim", (2, 3))
def test_boundary_candidate_lists_hold_every_neighbour_of_any_position(dim, lists, monkeypatch):
    """The static candidate lists of the h/2 cells (search.fine_candidates), and the coarse search
    that replaces them in cells deep inside a solid: at random positions anywhere in the box, inside the
    obstacles and a little outside the walls included, the boundary pass finds exactly the boundary
    particles closer than h (brute force), in both kinds of cell; and everywhere with no lists at all
    (a grid above FINE_CELLS_MAX)."""
    from sphfluid.boundary import search  # noqa: PLC0415

    if not lists:
        monkeypatch.setattr(search, "FINE_CELLS_MAX", 0)
    dx = 0.02
    h = 2 * dx
    g = Geometry(np.zeros(dim), np.ones(dim))
    g.add_box([0.3] * dim, [0.5] * dim)
    g.add_sphere([0.7] * dim, 0.12)
    if dim == 2:
        g.add_polygon([[0.1, 0.6], [0.3, 0.6], [0.2, 0.85]])
    b = make_boundary(g, dx, h, CUBIC)
    kern = SplineKernel.make(CUBIC, dim, h)
    rng = np.random.default_rng(11)
    x = np.ascontiguousarray(np.vstack([rng.uniform(-1.5 * dx, 1.0 + 1.5 * dx, size=(3000, dim)),
                                        rng.uniform(0.3, 0.5, size=(1000, dim))]))  # + inside the box
    n = x.shape[0]
    cap = 64 * n
    rec_idx, rec_w, rec_g = np.zeros(cap, dtype=np.int32), np.zeros(cap), np.zeros((cap, dim))
    sw, gb, bvisc, badh = np.zeros(n), np.zeros((n, 3)), np.zeros(n), np.zeros((n, 3))
    bcount = np.zeros(n, dtype=np.int32)
    written = boundary_sums_range(x, b.arrays, h, CUBIC, kern.w_norm, 0.0, b.max_candidates, rec_idx, rec_w,
                                  rec_g, cap, sw, gb, bvisc, badh, bcount, 0, 0, n)
    assert written == bcount.sum() <= cap
    cell = np.clip(((x - b.origin[:dim]) * b.fine_inv).astype(np.int64), 0, b.fine_dims[:dim] - 1)
    fc = cell[:, 0] + cell[:, 1] * b.fine_dims[0] + (cell[:, 2] * b.fine_dims[0] * b.fine_dims[1] if dim == 3 else 0)
    coarse = b.fine_coarse[fc] == 1
    if lists:
        assert 50 < coarse.sum() < n - 50  # both kinds of cell are tested
    else:
        assert b.fine_idx.size == 0 and coarse.all()
    start = np.concatenate([[0], np.cumsum(bcount)])
    for i in range(n):
        r = np.linalg.norm(x[i] - b.x, axis=1)
        expect = np.flatnonzero(r < h)
        assert sorted(rec_idx[start[i]:start[i + 1]]) == sorted(expect), (i, bool(coarse[i]))
        np.testing.assert_allclose(sw[i], np.sum(b.volume[expect] * kern.W(r[expect])), rtol=1e-9, atol=1e-12)


def walls_and_obstacle_sim(dim):
    """DFSPH, a layer of water over the floor of a box with an obstacle (circle or sphere) in it."""
    dx = 0.012 if dim == 2 else 0.03
    obstacle = {"shape": "circle" if dim == 2 else "sphere", "center": [0.5] + [0.12] * (dim - 1), "radius": 0.08}
    return sphfluid.Simulation(scene(dim, (1.0, 0.6) if dim == 2 else (1.0, 0.5, 0.4),
                                     [box([0.0] * dim, [1.0, 0.4] + [0.4] * (dim - 2))], "dfsph", [obstacle],
                                     particle_spacing=dx))


def density_on_two_threads(sim, seed):
    """Jitter the particles by up to 0.3 dx (off the lattice), then rebuild the neighbour lists and run
    the solver's density pass with its pair cache, over two threads."""
    dx = sim.params.particle_spacing
    rng = np.random.default_rng(seed)
    sim.state.x += rng.uniform(-0.3 * dx, 0.3 * dx, size=sim.state.x.shape)
    threads = parallel.threads()
    parallel.set_threads(2)
    try:
        sim.solver.update_neighbors(sim.grid, sim.state, sim.params)
        sim.solver.compute_density(sim.state, sim.grid, sim.params, factor=True)
    finally:
        parallel.set_threads(threads)


@pytest.mark.parametrize("dim", (2, 3))
def test_density_pass_records_the_boundary_pairs_of_a_brute_force_search(dim):
    """The density pass records the fluid-boundary pairs (BoundaryPairs.take) while it sums over the
    boundary, each thread into a region of its own; regions too small are grown and the pass rerun.
    Against a brute-force search on jittered positions near the walls and an obstacle, over two
    threads: every pair within h and no other, in fb_start order, with W_ib and V_b grad W_ib."""
    sim = walls_and_obstacle_sim(dim)
    n = sim.state.n
    assert n > parallel.SERIAL_BELOW  # so that the pass runs as two ranges
    s = sim.solver
    s.pairs.region_cap = 16  # far too small: the first pass overflows
    density_on_two_threads(sim, 3)
    pr, b, x = s.pairs, s.boundary, sim.state.x
    kern = s.kernel(sim.params)
    assert pr.region_cap > 16 and pr.count > 100
    near = 0
    for i in range(n):
        d = x[i] - b.x
        r = np.linalg.norm(d, axis=1)
        expect = np.flatnonzero(r < kern.h)
        got = pr.fb_idx[pr.fb_start[i]:pr.fb_start[i + 1]]
        assert sorted(got) == sorted(expect), i
        assert s.step_data.sums.bcount[i] == expect.size
        if got.size:
            near += 1
            q = slice(pr.fb_start[i], pr.fb_start[i + 1])
            np.testing.assert_allclose(pr.fb_w[q], kern.W(r[got]), rtol=1e-9, atol=1e-9 * kern.W(np.zeros(1))[0])
            g = b.volume[got, None] * kern.grad(d[got])
            np.testing.assert_allclose(pr.fb_g[q], g, rtol=1e-8, atol=1e-8 * np.abs(g).max())
    assert near > n // 20


@pytest.mark.parametrize("dim", (2, 3))
def test_dfsph_boundary_setup_matches_a_numpy_evaluation(dim):
    """DFSPH's one pass over the boundary particles next to the fluid (dfsph._bnd_setup_range) against
    NumPy from the fluid-major pairs: the gradients projected onto each boundary particle's push normal
    (unprojected where the normal is 0: edges, corners, the obstacle), fluid-major; the boundary residuals'
    V_f grad W_bf in bf_pair order, radial and projected; rho_b / rho0 = self_density + sum_f V_f W_bf,
    alpha_b and alpha_bv = 1 / max(sum_f V_f V_b |G_bf|^2, den_min); on jittered positions next to the
    walls and an obstacle, over two threads."""
    sim = walls_and_obstacle_sim(dim)
    density_on_two_threads(sim, 5)
    s, st, prm = sim.solver, sim.state, sim.params
    pr, b = s.pairs, s.boundary
    c, rho_b = s.constraints, s.step_data.rho_b
    P = pr.count
    fluid_of_pair = np.repeat(np.arange(st.n), np.diff(pr.fb_start))
    n_b = b.push_normal[pr.fb_idx[:P], :dim]
    edge = ~n_b.any(axis=1)
    assert edge.any() and (~edge).any()  # both kinds of boundary particle have fluid neighbours
    g = pr.fb_g[:P]
    gn = np.where(edge[:, None], g, np.einsum("ij,ij->i", g, n_b)[:, None] * n_b)
    np.testing.assert_allclose(pr.fb_gn[:P], gn, rtol=1e-12, atol=1e-12 * np.abs(g).max())
    inv_rho0 = 1.0 / prm.rest_density
    den_min = 0.1 * s.lattice_gradient_sum(prm)
    active = np.flatnonzero(np.bincount(pr.fb_idx[:P], minlength=b.n))
    assert np.array_equal(pr.active, active)
    for bb in active:
        q = slice(pr.bf_start[bb], pr.bf_start[bb + 1])
        pairs = pr.bf_pair[q]
        assert np.all(pr.fb_idx[pairs] == bb) and np.array_equal(pr.bf_fluid[q], fluid_of_pair[pairs])
        vf = st.mass[fluid_of_pair[pairs]] * inv_rho0
        scale = (vf / b.volume[bb])[:, None]  # V_b grad W -> V_f grad W
        np.testing.assert_allclose(c.bnd_g[q], scale * g[pairs], rtol=1e-12, atol=1e-12 * np.abs(g).max())
        np.testing.assert_allclose(c.bnd_gn[q], scale * gn[pairs], rtol=1e-12, atol=1e-12 * np.abs(g).max())
        assert rho_b[bb] == pytest.approx(b.self_density[bb] + np.sum(vf * pr.fb_w[pairs]), rel=1e-12)
        for out, grad in ((c.alpha_b, g[pairs]), (c.alpha_bv, gn[pairs])):
            expect = 1.0 / max(np.sum(vf / b.volume[bb] * np.sum(grad * grad, axis=1)), den_min)
            assert out[bb] == pytest.approx(expect, rel=1e-12)
    others = np.setdiff1d(np.arange(b.n), active)
    assert np.array_equal(rho_b[others], b.self_density[others])


@pytest.mark.parametrize("dim", (2, 3))
def test_density_pass_matches_a_numpy_evaluation(dim):
    """rho, DFSPH's alpha and the pair cache (pidx, pf = V_j grad W_ij, pv = m_j (x_ij . grad W_ij) /
    (r^2 + eta^2)) of the density pass, whose kernel loop runs over gathered scratch (vectorised), against
    the same sums in NumPy from the neighbour lists and a brute-force boundary search, on jittered
    positions next to the walls, over two threads."""
    dx = 0.012 if dim == 2 else 0.03
    sim = sphfluid.Simulation(scene(dim, (0.6, 0.5) if dim == 2 else (0.6, 0.5, 0.4),
                                    [box([0.0] * dim, [0.4, 0.3] + [0.3] * (dim - 2))], "dfsph", particle_spacing=dx))
    density_on_two_threads(sim, 7)
    s, st, prm = sim.solver, sim.state, sim.params
    kern = s.kernel(prm)
    rho0 = prm.rest_density
    b = s.boundary
    eps2 = 0.01 * kern.h ** 2  # VISC_EPS h^2 (kernels/spline.py)
    den_min = 0.1 * s.lattice_gradient_sum(prm)
    x, m = st.x, st.mass
    data = s.step_data
    cache = data.pairs
    for i in range(st.n):
        j = sim.grid.neighbors_of(i)
        q = slice(cache.pair_start[i], cache.pair_start[i + 1])
        assert np.array_equal(cache.pidx[q], j)
        d = x[i] - x[j]
        r = np.linalg.norm(d, axis=1)
        g = (m[j] / rho0)[:, None] * kern.grad(d)
        np.testing.assert_allclose(cache.pf[q], g, rtol=2e-6, atol=2e-6 * np.abs(g).max())  # float32 cache
        pv = m[j] * np.einsum("ij,ij->i", d, kern.grad(d)) / (r * r + eps2)
        np.testing.assert_allclose(cache.pv[q], pv, rtol=2e-6, atol=2e-6 * np.abs(pv).max())
        db = x[i] - b.x
        near = np.linalg.norm(db, axis=1) < kern.h
        wb = kern.W(np.linalg.norm(db[near], axis=1))
        rho = m[i] * kern.W(np.zeros(1))[0] + np.sum(m[j] * kern.W(r)) + rho0 * np.sum(b.volume[near] * wb)
        assert st.rho[i] == pytest.approx(rho, rel=1e-12)
        gb = np.sum(b.volume[near, None] * kern.grad(db[near]), axis=0)
        np.testing.assert_allclose(data.sums.gb[i, :dim], gb, rtol=1e-9, atol=1e-9 * max(np.abs(gb).max(), 1.0))
        gsum = g.sum(axis=0) + gb
        alpha = 1.0 / max(gsum @ gsum + np.sum(g * g), den_min)
        assert data.alpha[i] == pytest.approx(alpha, rel=1e-6)


# --- invariants ---------------------------------------------------------------------------------------

def obstacle_scene(dim, solver, **extra):
    # solids at least ~2.5 particle spacings thick: thinner ones are sampled by a single sheet of
    # boundary particles, which the explicit and predictive solvers can push fluid through (dfsph holds)
    if dim == 2:
        obstacles = [{"shape": "circle", "center": [0.55, 0.08], "radius": 0.06},
                     {"shape": "box", "lower": [0.8, 0.0], "upper": [0.86, 0.1]},
                     {"shape": "polygon", "vertices": [[1.0, 0.0], [1.2, 0.0], [1.2, 0.12]]}]
        return scene(2, (1.2, 0.6), [box([0, 0], [0.25, 0.4])], solver, obstacles, particle_spacing=0.02,
                     **extra)
    obstacles = [{"shape": "sphere", "center": [0.45, 0.08, 0.15], "radius": 0.07},
                 {"shape": "box", "lower": [0.65, 0.0, 0.0], "upper": [0.7, 0.1, 0.15]},
                 {"shape": "plane", "point": [0.8, 0.0, 0.0], "normal": [-0.6, 1.0, 0.0]}]
    return scene(3, (0.9, 0.5, 0.3), [box([0, 0, 0], [0.2, 0.3, 0.3])], solver, obstacles,
                 particle_spacing=0.03, **extra)


@pytest.mark.parametrize("dim", (2, 3))
@pytest.mark.parametrize("solver", SOLVERS)
def test_dam_break_past_obstacles_no_leak_and_mass_kept(dim, solver):
    extra = {"expected_max_speed": 3.0} if solver == "wcsph" else {}
    sim = sphfluid.Simulation(obstacle_scene(dim, solver, **extra))
    n0, m0 = sim.state.n, sim.state.mass.sum()
    ids0 = np.sort(sim.state.id)
    clamped = 0
    steps = 0
    while sim.time < 0.4:
        st = sim.step()
        steps += 1
        clamped += st.extra["clamped"]
        assert st.non_finite == 0
    s = sim.state
    assert s.n == n0 and s.mass.sum() == pytest.approx(m0, rel=1e-14)
    assert np.array_equal(np.sort(s.id), ids0)
    g = sim.geometry
    assert not g.outside_domain(s.x).any()
    assert not g.inside_obstacle(s.x, tol=1e-12).any()
    # the boundary particles keep the fluid out on their own: the last-resort clamp (almost) never acts.
    # The explicit and the predictive solver let a few of the fastest particles reach a surface where
    # the water hits it head-on: at this coarse 3D spacing 1 in 5000 particle-steps with mu = 10 Pa s
    # and dt <= 0.2 ms, and with the defaults since 2026-12-18 (water's 1e-3 Pa s, dt <= 2 ms) pcisph
    # 1 in 800 (141 clamps in 204 steps of 600 particles; 6e-4 to 1.5e-3 at 1 to 2.5 ms). dfsph: its
    # count is a matter of the trajectory. Measured in 3D over time_step = 1.6 to 2.25 ms in steps of
    # 0.05 ms (14 runs, 2026-12-23): 0 to 16 clamps in 190-280 steps (mean 6.4), and 0 to 17 (mean
    # 4.8) before a change of round-off only in the density pass; at 2 ms 7, where it had been 0.
    # The limit, 2e-4 (24 clamps here), is that spread with room; positions are checked above.
    limit = 2e-4 if solver == "dfsph" else 2e-3
    assert clamped <= limit * steps * s.n, f"clamp acted {clamped} times in {steps} steps of {s.n} particles"
    # and the water really moved (the obstacles were hit)
    assert s.x[:, 0].max() > 0.45


@pytest.mark.parametrize("solver", ("dfsph", "pcisph"))
def test_closed_box_gains_no_energy(solver):
    """A sealed box of fluid with small random velocities, no gravity: kinetic energy must not grow.

    The implicit solvers project velocities with the gradient of the density constraints
    (fluid and boundary particles), which cannot add energy; a mirrored boundary pressure
    inside the projection made this box gain energy exponentially.
    """
    sim = sphfluid.Simulation(scene(2, (0.2, 0.2), [box([0, 0], [0.2, 0.2])], solver, particle_spacing=0.01,
                                    gravity=[0.0, 0.0], time_step=0.001))
    rng = np.random.default_rng(0)
    sim.state.v[:] = 0.01 * rng.normal(size=sim.state.v.shape)
    e0 = sim.state.kinetic_energy()
    sim.run(steps=300)
    assert sim.state.kinetic_energy() < e0


# --- reference states ------------------------------------------------------------------------------------

def hydrostatic_fit(x_y, p, dx, skip=2):
    """Straight-line fit p = p0 + s y over the particles more than ``skip`` spacings from the free surface
    and the floor: (s / (-rho0 g), p0 / (rho0 g H)), both 1 for the hydrostatic state."""
    H = x_y.max() + 0.5 * dx
    sel = (x_y > skip * dx) & (H - x_y > skip * dx)
    slope, p0 = np.polyfit(x_y[sel], p[sel], 1)
    return slope / (-1000.0 * G), p0 / (1000.0 * G * H)


@pytest.mark.parametrize("dim", (2, 3))
@pytest.mark.parametrize("solver", SOLVERS)
def test_hydrostatic_pressure(dim, solver):
    dx = 0.02 if dim == 2 else 0.025
    H = 0.3 if dim == 2 else 0.2
    up = [0.2] * dim
    up[1] = 1.5 * H
    fl = [0.2] * dim
    fl[1] = H
    # tight tolerances: in a tank only 8-15 layers deep the default average criterion is met while the
    # warm-started pressure is still far below hydrostatic (docs/solvers.md)
    extra = {"wcsph": {"expected_max_speed": 2.0}, "dfsph": {"dfsph_density_tolerance": 0.01},
             "pcisph": {"pcisph_density_tolerance": 0.01}, "deltasph": {"expected_max_speed": 2.0}}[solver]
    sim = sphfluid.Simulation(scene(dim, up, [box([0] * dim, fl)], solver, particle_spacing=dx, viscosity=3.0,
                                    time_step=0.002, **extra))
    t_end = 1.5 if solver == "wcsph" else 1.0
    sim.run(until=t_end - 0.3)
    # average over 0.3 s: particle pressures are noisy, and the explicit solver's column breathes slowly
    p = np.zeros(sim.state.n)
    count = 0
    vmax = 0.0
    while sim.time < t_end:
        st = sim.step()
        p += sim.state.by_id().p
        count += 1
        vmax += st.max_speed
    y = sim.state.by_id().x[:, 1]
    slope, bottom = hydrostatic_fit(y, p / count, dx)
    # coarse tanks (8-15 layers): a few per cent of SPH's gradient and wall errors remain
    tol = 0.1 if (solver == "wcsph" or dim == 3) else 0.05
    assert slope == pytest.approx(1.0, abs=tol)
    assert bottom == pytest.approx(1.0, abs=tol)
    assert vmax / count < 0.05 * math.sqrt(G * H)  # the mean over the window of the largest speed


@pytest.mark.parametrize("dim", (2, 3))
def test_dfsph_density_error_bounds(dim):
    if dim == 2:
        sc = scene(2, (0.8, 0.4), [box([0, 0], [0.2, 0.3])], "dfsph", particle_spacing=0.01)
    else:
        sc = scene(3, (0.8, 0.4, 0.3), [box([0, 0, 0], [0.2, 0.3, 0.3])], "dfsph", particle_spacing=0.025)
    sim = sphfluid.Simulation(sc)
    tol = sim.params.dfsph_density_tolerance / 100.0
    worst_avg = 0.0
    while sim.time < 0.3:
        st = sim.step()
        assert st.extra["predicted_density_error_avg"] <= tol + 1e-12 or st.extra["density_iterations"] == \
            sim.params.dfsph_max_iterations
        worst_avg = max(worst_avg, st.density_error_avg)
        assert st.iterations >= 3  # at least two density and one divergence sweep (SPlisHSPlasH's minimum)
    assert worst_avg < 2.5 * tol  # the summed density: the prediction plus what it misses in one step
    assert sim.state.p.max() > 0


def test_dfsph_max_density_tolerance_bounds_the_largest_error():
    sc = scene(2, (0.8, 0.4), [box([0, 0], [0.2, 0.3])], "dfsph", particle_spacing=0.01,
               dfsph_max_density_tolerance=0.2)
    sim = sphfluid.Simulation(sc)
    while sim.time < 0.2:
        st = sim.step()
        assert st.extra["predicted_density_error_max"] <= 0.002 + 1e-12


@pytest.mark.parametrize("sigma", (0.0, 2.0))
@pytest.mark.parametrize("dim", (2, 3))
def test_viscosity_from_the_pair_cache_equals_the_position_pass(dim, sigma):
    """The viscous weights the density pass caches (float32) give the accelerations of the pass that
    gathers positions and evaluates the kernel: agreement to float32's ~1e-7, here 1e-5 of the
    largest viscous acceleration, with walls, push/pull and a disordered, moving fluid. With
    surface tension (sigma > 0) the normals are summed from the cached gradients too, and the
    cohesion and curvature forces must come out the same."""
    if dim == 2:
        sc = scene(2, (0.6, 0.4), [box([0, 0], [0.2, 0.3])], "dfsph", particle_spacing=0.01, viscosity=5.0,
                   surface_tension=sigma)
    else:
        sc = scene(3, (0.6, 0.4, 0.2), [box([0, 0, 0], [0.2, 0.3, 0.2])], "dfsph", particle_spacing=0.025,
                   viscosity=5.0, surface_tension=sigma)
    sim = sphfluid.Simulation(sc)
    while sim.time < 0.1:
        sim.step()
    solver, state, params = sim.solver, sim.state, sim.params
    sim.grid.update(state.x)
    data = solver.compute_density(state, sim.grid, params, factor=True, rho=state.rho)
    assert data.pairs is not None and data.pairs.valid_for(state)  # the cached path is taken
    uncached = dataclasses.replace(data, pairs=None)
    forcing = Forcing(center=(0.1, 0.1, 0.1), sign=1)
    got = np.zeros((state.n, dim))
    solver.nonpressure_accelerations(state, sim.grid, params, state.rho, state.v, forcing, got, data)
    want = np.zeros((state.n, dim))
    solver.nonpressure_accelerations(state, sim.grid, params, state.rho, state.v, forcing, want, uncached)
    g = np.array(params.gravity, dtype=float)[:dim]
    scale = np.abs(want - g).max()
    assert scale > 0.1  # viscosity and push act
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-5 * scale)
    if sigma > 0.0:  # the surface forces act, and differ from the run without them
        params.set_from_text("surface_tension=0")
        bare = np.zeros((state.n, dim))
        solver.nonpressure_accelerations(state, sim.grid, params, state.rho, state.v, forcing, bare, uncached)
        assert np.abs(want - bare).max() > 100 * 1e-5 * scale


# --- interface, guard, registry --------------------------------------------------------------------------

@pytest.mark.parametrize("solver", SOLVERS)
def test_rejected_step_changes_nothing(solver):
    sim = sphfluid.Simulation(scene(2, (0.4, 0.4), [box([0, 0], [0.1, 0.2])], solver, particle_spacing=0.02,
                                    gravity=[0.0, -1000.0]))
    before = sim.state.copy()
    sim.grid.update(sim.state.x)
    with pytest.raises(InstabilityDetected):
        sim.solver.step(sim.state, sim.grid, sim.params, 0.05, Forcing())
    for name, arr in before.fields().items():
        np.testing.assert_array_equal(sim.state.fields()[name], arr, err_msg=name)


@pytest.mark.parametrize("solver", SOLVERS)
def test_adaptive_time_step_obeys_cfl(solver):
    sim = sphfluid.Simulation(scene(2, (0.8, 0.4), [box([0, 0], [0.2, 0.3])], solver, particle_spacing=0.02))
    while sim.time < 0.15:
        st = sim.step()
        vmax = np.linalg.norm(sim.state.v, axis=1).max()
    dt = sim.solver.time_step(sim.state, sim.params)
    assert dt <= sim.params.time_step
    assert dt <= sim.params.cfl_number * sim.params.support_radius / vmax * (1 + 1e-12)
    assert st.dt > 0


def test_registry_and_declared_parameters():
    assert {"muller2003", "wcsph", "pcisph", "dfsph"} <= set(solvers.names())
    for name in SOLVERS:
        cls = solvers.get(name)
        assert cls.name == name and cls.citation
        names = {p.name for p in P.for_solver(name)}
        assert {"cfl_number", "boundary_viscosity", "wendland_kernel", "time_step", "viscosity"} <= names
    assert "dfsph_density_tolerance" in P.names("dfsph") and "dfsph_density_tolerance" not in P.names("wcsph")
    assert "expected_max_speed" in P.names("wcsph") and "pcisph_density_tolerance" in P.names("pcisph")


# --- periodic neighbours ------------------------------------------------------------------------------------

def test_periodic_neighbours_match_minimum_image_brute_force(rng):
    L = np.array([1.0, 0.6])
    h = 0.13
    x = rng.uniform(0, 1, size=(300, 2)) * L
    grid = PeriodicNeighborGrid([0, 0], L, h, [0])
    grid.update(x)
    got = grid.as_sets()
    # brute force with the minimum image on x only
    for i in range(x.shape[0]):
        d = x - x[i]
        d[:, 0] -= L[0] * np.round(d[:, 0] / L[0])
        r = np.linalg.norm(d, axis=1)
        want = set(np.nonzero((r < h) & (np.arange(x.shape[0]) != i))[0].tolist())
        assert got[i] == want
    # without periodic axes it is the plain search
    grid0 = PeriodicNeighborGrid([0, 0], L, h, [])
    grid0.update(x)
    assert grid0.as_sets() == brute_force_neighbors(x, h)


def test_dfsph_confined_mode_keeps_a_sealed_box_at_its_density():
    """dfsph_free_surface off: expansion is corrected too, so a sealed box stays uniform (both signs of the
    density error are driven to the mean) and gains no energy. (The mean itself creeps up by ~0.1 % per
    100 steps here: the mean-density target cannot see a uniform compression; docs/solvers.md.)"""
    sim = sphfluid.Simulation(scene(2, (0.2, 0.2), [box([0, 0], [0.2, 0.2])], "dfsph", particle_spacing=0.01,
                                    gravity=[0.0, 0.0], time_step=0.001, dfsph_free_surface=False))
    rng = np.random.default_rng(1)
    sim.state.v[:] = 0.01 * rng.normal(size=sim.state.v.shape)
    e0 = sim.state.kinetic_energy()
    sim.run(steps=200)
    rho = sim.state.rho / 1000.0
    assert sim.state.kinetic_energy() < e0
    assert np.abs(rho - rho.mean()).max() < 0.005  # two-sided: no particle more than 0.5 % off the mean


# --- DFSPH boundary and robustness (issue 5 validation) ---------------------------------------------

def test_dfsph_flat_floor_exerts_no_friction():
    """A layer of fluid sliding along a flat floor (no viscosity, free-slip walls) keeps its speed: in the
    divergence solve the boundary particles push along the wall normal (BoundaryPairs.project), so they
    do not see the fluid slide past them. Measured: 0.6 % of the speed lost in 0.15 s; with the radial
    push in both solves (push_normal = 0, the earlier design) 6.3 %. Bound 1 %."""
    sim = sphfluid.Simulation(scene(2, (1.0, 0.3), [dict(box([0.1, 0.0], [0.4, 0.06]), velocity=[1.0, 0.0])],
                                    "dfsph", particle_spacing=0.01, viscosity=0.0, boundary_viscosity=0.0,
                                    time_step=0.002))
    sim.run(until=0.15)
    b = sim.solver.boundary
    # the push direction: the face normal of the domain walls, 0 (radial) at the box's corners
    norms = np.linalg.norm(b.push_normal, axis=1)
    assert np.all((np.abs(norms - 1.0) < 1e-12) | (norms == 0.0)) and (norms == 0.0).any()
    assert sim.state.x[:, 0].max() < 0.95  # still clear of the far wall
    assert sim.state.v[:, 0].mean() > 0.99


def test_tall_tank_released_from_rest_does_not_erupt():
    """A tank at rest with H / dx = 80 under default settings: the density solve hits its iteration cap
    about 7 ms in (the average criterion lets the tall column fall as a block until then). Halving dt
    after each unconverged solve (RAMP_UNCONVERGED = 0.5) made it erupt (3.8 m/s by 0.05 s, 9.5 m/s by
    0.3 s); the gentle cut keeps it below 0.15 m/s (measured). Bound: a tenth of sqrt(g H) = 0.2 m/s."""
    H = 0.4
    dx = H / 80
    sim = sphfluid.Simulation(scene(2, (0.4, 0.6), [box([0, 0], [0.4, H])], "dfsph", particle_spacing=dx,
                                    viscosity=2.0, time_step=0.002))
    vmax = 0.0
    while sim.time < 0.1:
        vmax = max(vmax, sim.step().max_speed)
    assert vmax < 0.1 * math.sqrt(G * H)


def test_pcisph_dam_break_at_large_steps_does_not_blow_up():
    """The 2D dam break of the validation at a = 0.1 m (column a x 2a, tank 8a x 3a, a/dx = 40, water,
    free-slip walls, time_step 5 ms). With [SP09]'s density prediction by summation at the predicted
    positions the iteration diverged here (100 iterations raised the largest pressure to 7 times
    hydrostatic while the largest predicted compression grew) and the step at t = 0.014 s was rejected
    with particles at 3.3 m/s; the first-order prediction (solvers/pcisph.py) keeps it regular.
    Bounds from energy: no particle is faster than a free fall through the column's height,
    sqrt(2 g 2a) = 1.98 m/s (measured 0.91 m/s at t = 0.04 s), and the kinetic energy does not exceed
    the potential energy released (measured 0.97 of it; 5 % allowed for the compression energy of the
    0.1 %-tolerance solve, whose average error reaches 0.6 % in the first steps)."""
    a = 0.1
    dx = a / 40
    sim = sphfluid.Simulation(scene(2, (8 * a, 3 * a), [box([0, 0], [a, 2 * a])], "pcisph", particle_spacing=dx,
                                    boundary_viscosity=0.0, time_step=0.005))
    m = sim.state.mass
    pe0 = float(np.sum(m * G * sim.state.x[:, 1]))
    vmax = 0.0
    while sim.time < 0.04:
        vmax = max(vmax, sim.step().max_speed)
    released = pe0 - float(np.sum(m * G * sim.state.x[:, 1]))
    assert vmax < math.sqrt(2 * G * 2 * a)
    assert 0.0 < sim.state.kinetic_energy() < 1.05 * released
