"""deltasph (solvers/fourtakas2019.py): its pair sums against NumPy evaluations of the module's
formulas, the hydrostatic correction of the density diffusion, Adami's wall pressure, momentum
and mass conservation, the probe figures of the Lobovsky case against the experiment's record.

The NumPy references write the Wendland C2 kernel out from its definition (Wendland 1995;
2D normalisation 7 / (pi h^2), 3D 21 / (2 pi h^3) on the support radius h), independent of
kernels/spline.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import sphfluid
from sphfluid import parallel
from sphfluid.simulation import make_periodic
from sphfluid.scenes import from_dict
from sphfluid.solvers.base import Forcing
from sphfluid.solvers.fourtakas2019 import TAIT_GAMMA, _adami_range, hydrostatic_density

EPS = np.finfo(np.float64).eps


def scene(dim, upper, lower_fluid, upper_fluid, **parameters):
    return from_dict({"dimension": dim, "solver": "deltasph", "domain": {"lower": [0.0] * dim, "upper": list(upper)},
                      "fluid": [{"shape": "box", "lower": list(lower_fluid), "upper": list(upper_fluid)}],
                      "parameters": parameters}, source="test")


def wendland(r, h, dim):
    """(W, f = W'(r) / r) of Wendland's C2 kernel on the support radius h."""
    k = 7.0 / (math.pi * h * h) if dim == 2 else 21.0 / (2.0 * math.pi * h ** 3)
    q = np.minimum(r / h, 1.0)
    return k * (1 - q) ** 4 * (1 + 4 * q), -20.0 * k * (1 - q) ** 3 / (h * h)


def pair_terms(x, v, m, rho, p, params, c0, period=None):
    """Per pair (i, j), i != j within h: the momentum terms a_ij (n, n, dim) and the density rate terms
    (n, n) of the module doc's formulas, fluid pairs only (NumPy, all pairs)."""
    n, dim = x.shape
    h = params.support_radius
    hs = 0.5 * h
    d = x[:, None, :] - x[None, :, :]
    if period is not None:
        d -= period * np.round(d / period)
    r2 = np.sum(d * d, axis=-1)
    r = np.sqrt(r2)
    near = (r < h) & ~np.eye(n, dtype=bool)
    _, f = wendland(r, h, dim)
    f = np.where(near, f, 0.0)
    vij = v[:, None, :] - v[None, :, :]
    vx = np.sum(vij * d, axis=-1)
    g = np.array(params.gravity[:dim], dtype=np.float64)
    rho_h = -rho0(params) / c0 ** 2 * (d @ g)  # rho^H_ji = rho0 g . (x_j - x_i) / c0^2
    Vj = (m / rho)[None, :]
    delta = params.density_diffusion
    drho = m[None, :] * f * vx - 2 * delta * hs * c0 * Vj * (rho[None, :] - rho[:, None] - rho_h) * f
    alpha = params.artificial_viscosity
    rho_bar = 0.5 * (rho[:, None] + rho[None, :])
    pi = np.where(vx < 0, -alpha * hs * c0 * vx / (rho_bar * (r2 + 0.01 * hs * hs)), 0.0)
    s = p[:, None] / rho[:, None] ** 2 + p[None, :] / rho[None, :] ** 2 + pi
    acc = -(m[None, :] * s * f)[..., None] * d
    mu = params.viscosity / sim_lap(params, dim)
    lam = 2 * mu * m[None, :] * f * r2 / (rho[:, None] * rho[None, :] * (r2 + 0.01 * h * h))
    acc += lam[..., None] * vij
    return acc * near[..., None], drho * near


def rho0(params):
    return params.rest_density


_LAP = {}


def sim_lap(params, dim):
    return _LAP[dim]


def blob_sim(dim, seed=1):
    """A perturbed block far from every wall (no boundary neighbours), random velocities and densities."""
    dx = 0.02
    side = 8 * dx
    up = [1.0] * dim
    lo = [0.5 - side / 2] * dim
    hi = [0.5 + side / 2] * dim
    sim = sphfluid.Simulation(scene(dim, up, lo, hi, particle_spacing=dx, viscosity=0.5, expected_max_speed=2.0,
                                    surface_tension=0.0))
    rng = np.random.default_rng(seed)
    s = sim.state
    s.x += rng.uniform(-0.2, 0.2, s.x.shape) * dx
    s.v[:] = rng.normal(0.0, 0.5, s.v.shape)
    s.rho[:] = sim.params.rest_density * (1.0 + rng.uniform(-0.01, 0.01, s.n))
    sim.grid.update(s.x)
    _LAP[dim] = sim.solver.laplacian_normalisation(sim.params)
    return sim


@pytest.mark.parametrize("dim", (2, 3))
def test_pair_sums_match_numpy(dim):
    sim = blob_sim(dim)
    s, pr, sol = sim.state, sim.params, sim.solver
    a = np.zeros_like(s.x)
    drho = np.zeros(s.n)
    p, _ = sol.accelerations(s, sim.grid, pr, Forcing(), a, drho)
    assert sol.step_data.sums.bcount.max() == 0  # no wall within reach: fluid pairs only
    c0 = sol.sound_speed(pr)
    B = pr.rest_density * c0 ** 2 / TAIT_GAMMA
    np.testing.assert_allclose(p, np.maximum(B * ((s.rho / pr.rest_density) ** 7 - 1), 0.0), rtol=1e-12, atol=1e-9)
    acc, dr = pair_terms(s.x, s.v, s.mass, s.rho, p, pr, c0)
    a_ref = acc.sum(axis=1) + np.array(pr.gravity[:dim])
    dr_ref = dr.sum(axis=1)
    # the sums differ by round-off only (fast-math reassociation): 1e-9 of their scale
    np.testing.assert_allclose(a, a_ref, atol=1e-9 * np.abs(a_ref).max())
    np.testing.assert_allclose(drho, dr_ref, atol=1e-9 * np.abs(dr_ref).max())


@pytest.mark.parametrize("dim", (2, 3))
def test_diffusion_vanishes_for_hydrostatic_density(dim):
    """[F19]'s correction: with rho_j - rho_i equal to the hydrostatic difference every pair's diffusion
    vanishes; Molteni & Colagrossi's plain term (here: the same call with the correction's gravity 0)
    does not."""
    dx = 0.02
    up = [1.0] * dim
    lo = [0.4] * dim
    hi = [0.6] * dim
    sim = sphfluid.Simulation(scene(dim, up, lo, hi, particle_spacing=dx, viscosity=0.0, expected_max_speed=2.0))
    s, pr, sol = sim.state, sim.params, sim.solver
    c0 = sol.sound_speed(pr)
    g = abs(pr.gravity[1])
    s.v[:] = 0.0
    s.rho[:] = pr.rest_density * (1.0 + g * (0.6 - s.x[:, 1]) / c0 ** 2)  # linear: dp/dy = -rho0 g
    a = np.zeros_like(s.x)
    corrected = np.zeros(s.n)
    sol.accelerations(s, sim.grid, pr, Forcing(), a, corrected)
    pr.gravity = [0.0] * dim
    plain = np.zeros(s.n)
    sol.accelerations(s, sim.grid, pr, Forcing(), a, plain)
    assert np.abs(plain).max() > 1.0  # kg/m^3/s: the plain term diffuses the hydrostatic gradient
    # each pair's rho_j - rho_i - rho^H_ji cancels to the round-off of densities ~ rho0: 1e-12 relative
    assert np.abs(corrected).max() <= 1e-9 * np.abs(plain).max()


def test_wall_diffusion_keeps_the_hydrostatic_state_at_walls():
    """The density diffusion against the wall's extrapolated density (module doc): in the solver's own
    hydrostatic state (rho from the Tait equation of the linear pressure) what is left of the diffusion
    is the residual of the first-order rho^H; with the wall term it is as small beside the walls as
    inside (measured 0.28 against 0.21 kg/m^3/s), without it the stencil is one-sided there and the
    residual does not cancel (2.4: a drift of the near-wall density). Bound: twice the interior's."""
    dx = 0.02
    sim = sphfluid.Simulation(scene(2, [0.4, 0.6], [0.0, 0.0], [0.4, 0.3], particle_spacing=dx, viscosity=0.0,
                                    expected_max_speed=2.0))
    s, pr, sol = sim.state, sim.params, sim.solver
    s.v[:] = 0.0
    s.rho[:], _ = hydrostatic_density(s.x, dx, pr.gravity, pr.rest_density, sol.stiffness(pr))
    a = np.zeros_like(s.x)
    rate = np.zeros(s.n)
    sol.accelerations(s, sim.grid, pr, Forcing(), a, rate)
    h = pr.support_radius
    deep = s.x[:, 1] < 0.3 - h  # the free surface's own diffusion is not the subject
    wall = (s.x[:, 1] < h) | (s.x[:, 0] < h) | (s.x[:, 0] > 0.4 - h)
    inner = np.abs(rate[deep & ~wall]).max()
    assert 0.0 < inner < 1.0  # kg/m^3/s: the expansion's residual, not a diffusing gradient
    assert np.abs(rate[deep & wall]).max() <= 2.0 * inner


def test_adami_wall_pressure():
    """[AHA12] eq. (27): a linear hydrostatic field of uniform density extrapolates exactly,
    p_b = rho0 g (H - y_b), at the floor and the side walls; and random fields match the formula in NumPy."""
    dx = 0.02
    sim = sphfluid.Simulation(scene(2, (0.4, 0.6), (0.0, 0.0), (0.4, 0.3), particle_spacing=dx, expected_max_speed=2.0))
    s, pr, sol = sim.state, sim.params, sim.solver
    sol._boundary_pass(s, pr)
    b, pairs = sol.boundary, sol.pairs
    g3 = np.array([0.0, -9.81, 0.0])
    rho0 = pr.rest_density
    B = sol.stiffness(pr)
    Htop = 0.5  # above the fluid: every pressure positive (no clamp)
    rho = np.full(s.n, rho0)
    p = rho0 * 9.81 * (Htop - s.x[:, 1])
    p_b = np.zeros(b.n)
    rho_b = np.zeros(b.n)
    parallel.run(_adami_range, pairs.active.shape[0], pairs.active, pairs.bf_start, pairs.bf_pair, pairs.bf_fluid,
                 pairs.fb_w, s.x, b.x, rho, p, g3, rho0, B, p_b, rho_b)
    act = pairs.active
    assert act.shape[0] > 50
    np.testing.assert_allclose(p_b[act], rho0 * 9.81 * (Htop - b.x[act, 1]), rtol=1e-11)
    np.testing.assert_allclose(rho_b[act], rho0 * (1 + p_b[act] / B) ** (1 / 7), rtol=1e-12)
    # random fields against the formula evaluated in NumPy over all fluid particles
    rng = np.random.default_rng(3)
    rho = rho0 * (1 + rng.uniform(-0.01, 0.01, s.n))
    p = rng.uniform(0.0, 3000.0, s.n)
    parallel.run(_adami_range, act.shape[0], act, pairs.bf_start, pairs.bf_pair, pairs.bf_fluid, pairs.fb_w, s.x, b.x,
                 rho, p, g3, rho0, B, p_b, rho_b)
    h = pr.support_radius
    d = b.x[act][:, None, :] - s.x[None, :, :]
    W, _ = wendland(np.linalg.norm(d, axis=-1), h, 2)
    ref = (W @ p + (d @ g3[:2] * rho[None, :] * W).sum(axis=1)) / W.sum(axis=1)
    np.testing.assert_allclose(p_b[act], np.maximum(ref, 0.0), rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_momentum_conserved_in_a_periodic_box():
    """No gravity, no walls: the pair forces are antisymmetric, so the total momentum changes by round-off
    only. Bound: each pair term is evaluated twice (from i and from j) with relative error <= K eps for a
    chain of K ~ 40 operations (Higham, Accuracy and Stability, Lemma 3.1, gamma_K), so per step
    |dP| <= (sum of the step's kicks) 2 K eps sum_ij m_i |a_ij| + 4 eps sum_i m_i |v_i| (the update's own
    four roundings); the pair sums a' of the previous step enter through dt'/2 as well (counted with a)."""
    dx = 0.02
    L = 0.32
    sim = sphfluid.Simulation(scene(2, (L, L), (0.0, 0.0), (L, L), particle_spacing=dx, gravity=[0.0, 0.0],
                                    viscosity=0.01, expected_max_speed=1.0, surface_tension=0.0))
    make_periodic(sim, [0, 1])
    rng = np.random.default_rng(7)
    s = sim.state
    s.v[:] = rng.normal(0.0, 0.3, s.v.shape)
    _LAP[2] = sim.solver.laplacian_normalisation(sim.params)
    K = 40
    P0 = (s.mass[:, None] * s.v).sum(axis=0)
    bound = 0.0
    for _ in range(30):
        v_before = s.v.copy()
        p_now = np.maximum(sim.solver.stiffness(sim.params) * ((s.rho / 1000.0) ** 7 - 1), 0.0)
        acc, _ = pair_terms(s.x, s.v, s.mass, s.rho, p_now, sim.params, sim.solver.sound_speed(sim.params),
                            period=np.array([L, L]))
        prev = sim.solver._last_dt
        st = sim.step()
        # the velocity update v - dt'/2 a' + (dt' + dt)/2 a + dt/2 a: the pair sums enter with (dt' + dt)/2 + dt/2
        # and dt'/2, each rounding once more per operation (4 of them)
        weight = 0.5 * (prev + st.dt) + 0.5 * st.dt + 0.5 * prev
        bound += weight * 2 * K * EPS * float((s.mass[:, None, None] * np.abs(acc)).sum()) \
            + 4 * EPS * float((s.mass[:, None] * np.abs(v_before)).sum())
    P1 = (s.mass[:, None] * s.v).sum(axis=0)
    assert np.abs(P1 - P0).max() <= bound
    assert bound < 1e-9 * float((s.mass[:, None] * np.abs(s.v)).sum())  # the bound is round-off, not slack


def test_mass_exact_and_diffusion_conservative():
    """sum_i V_i D_i over the diffusion term alone is 0 (antisymmetric pairs): it redistributes sum m."""
    sim = blob_sim(2, seed=4)
    s, pr = sim.state, sim.params
    s.v[:] = 0.0
    _, dr = pair_terms(s.x, s.v, s.mass, s.rho, np.zeros(s.n), pr, sim.solver.sound_speed(pr))
    vol_rate = (s.mass / s.rho) @ dr.sum(axis=1)
    scale = float(((s.mass / s.rho)[:, None] * np.abs(dr)).sum())
    assert abs(vol_rate) <= 1e-12 * scale
    m0 = s.mass.copy()
    for _ in range(20):
        sim.step()
    assert np.array_equal(np.sort(sim.state.mass), np.sort(m0))


def test_boundary_pressure_and_premise():
    sim = sphfluid.Simulation(scene(2, (0.4, 0.6), (0.0, 0.0), (0.4, 0.3), particle_spacing=0.02,
                                    expected_max_speed=2.5))
    assert sim.solver.boundary_pressure() is None
    assert sim.solver.premise_speed(sim.params) == 2.5
    assert sim.solver.sound_speed(sim.params) == pytest.approx(25.0)
    sim.step()
    xb, vb, pb = sim.solver.boundary_pressure()
    nb = sim.solver.boundary.n
    assert xb.shape == (nb, 2) and vb.shape == (nb,) and pb.shape == (nb,) and pb.dtype == np.float64
    floor = (xb[:, 1] < 0) & (xb[:, 0] > 0.05) & (xb[:, 0] < 0.35) & (xb[:, 1] > -0.02)
    # the floor carries the column: within 15 % of rho0 g H at this coarse H/dx = 15, first step
    assert np.mean(pb[floor]) == pytest.approx(1000 * 9.81 * 0.3, rel=0.15)


def test_hydrostatic_start_density():
    x = np.array([[0.0, 0.05], [0.0, 0.15], [0.0, 0.25], [0.0, 0.75], [0.1, 0.05]])
    rho, p = hydrostatic_density(x, 0.1, (0.0, -10.0, 0.0), 1000.0, 1e6)
    # the column at x = 0: three particles (top 0.25 + dx/2 = 0.3), then a gap and a drop of one
    np.testing.assert_allclose(p, 1000 * 10 * np.array([0.25, 0.15, 0.05, 0.05, 0.05]))
    np.testing.assert_allclose(rho, 1000 * (1 + p / 1e6) ** (1 / 7))


def test_lobovsky_figures_of_the_experiment():
    """The case's fluctuation and impact definitions applied to the experiment's raw record give the
    reference README's figures (computed independently when the data were collected)."""
    from sphfluid.validation import read_reference
    from sphfluid.validation.lobovsky import first_rise, fluctuation, window_mean

    d = read_reference("dam_break_lobovsky2014_H300_pressure.csv")
    T = d["T"]
    assert [round(100 * fluctuation(T, d[c]), 1) for c in ("p1_y3mm", "p3_y30mm", "p4_y80mm")] == [0.7, 2.9, 1.1]
    assert [round(first_rise(T, d[c]), 3) for c in ("p1_y3mm", "p3_y30mm", "p4_y80mm")] == [2.444, 2.509, 2.754]
    assert [round(window_mean(T, d[c]), 3) for c in ("p1_y3mm", "p2_y15mm", "p3_y30mm", "p4_y80mm")] == \
        [0.671, 0.662, 0.589, 0.520]


def test_level_rms_is_a_time_average():
    """level_rms integrates over the simulation's samples: a constant offset gives itself, and a spike of
    one step out of N weighs 1/N (not the weight of the nearest experimental sample)."""
    from sphfluid.validation.lobovsky import level_rms

    T_exp = np.linspace(0.0, 6.0, 61)
    h_exp = 0.1 + 0.02 * T_exp
    T = np.linspace(0.0, 5.5, 5501)
    h = np.interp(T, T_exp, h_exp) + 0.02
    assert level_rms(T, h, T_exp, h_exp) == pytest.approx(0.02, rel=1e-12)
    h = np.interp(T, T_exp, h_exp)
    h[2000] += 1.0  # one step of spray over the gauge, on an experimental sample time (T = 2.0)
    assert level_rms(T, h, T_exp, h_exp) == pytest.approx(math.sqrt(1.0 / 5501), rel=0.01)


def test_fused_cohesion_matches_the_shared_pass():
    """The cohesion and curvature of [AAT13] summed in deltasph's force loop equal those of the shared
    non-pressure pass (physics/sph_passes.py, itself checked in tests/invariants/test_solvers.py), and
    its gathered normals those of normals_pass."""
    from sphfluid.physics.sph_passes import nonpressure_pass, normals_pass
    from sphfluid.solvers.base import gravity3

    sim = blob_sim(2, seed=5)
    s, pr, sol = sim.state, sim.params, sim.solver
    kern = sol.kernel(pr)
    pr.surface_tension = 0.5
    a_st = np.zeros_like(s.x)
    sol.accelerations(s, sim.grid, pr, Forcing(), a_st, np.zeros(s.n))
    ref_n = np.zeros((s.n, 3))
    normals_pass(s.x, s.mass, s.rho, sim.grid.nbr, sim.grid.nbr_count, sol.period, kern, ref_n)
    np.testing.assert_allclose(sol.normals, ref_n, atol=1e-12 * np.abs(ref_n).max())
    pr.surface_tension = 0.0
    a_0 = np.zeros_like(s.x)
    sol.accelerations(s, sim.grid, pr, Forcing(), a_0, np.zeros(s.n))
    pr.surface_tension = 0.5
    gamma, c_coh, _, _ = sol.surface_tension_coefficients(pr)
    zero = np.zeros(s.n)
    push = Forcing().packed(pr.interaction_radius, pr.interaction_strength)
    ref = []
    for gm in (gamma, 0.0):
        out = np.zeros_like(s.x)
        nonpressure_pass(s.x, s.v, s.mass, s.rho, sim.grid.nbr, sim.grid.nbr_count, sol.period, kern, pr.rest_density,
                         0.0, 0.0, zero, ref_n, gm, c_coh, np.zeros((s.n, 3)), 0.0, gravity3(pr), push, out)
        ref.append(out)
    coh = a_st - a_0
    ref_coh = ref[0] - ref[1]
    assert np.abs(ref_coh).max() > 0.1  # the cohesion acts
    np.testing.assert_allclose(coh, ref_coh, atol=1e-9 * np.abs(a_st).max())


def test_unstable_step_names_the_premise_and_keeps_the_state():
    from sphfluid.guard import UnstableSimulation

    sim = sphfluid.Simulation(scene(2, (0.4, 0.6), (0.0, 0.0), (0.4, 0.3), particle_spacing=0.02,
                                    expected_max_speed=2.0))
    sim.step()
    sim.state.v[5, 0] = np.nan  # a non-finite velocity: the guard rejects the step
    x0 = sim.state.x.copy()
    with pytest.raises(UnstableSimulation) as info:
        sim.step()
    assert "expected_max_speed" in str(info.value) and "cfl_number" in str(info.value)
    np.testing.assert_array_equal(sim.state.x, x0)  # the last good state is kept


def test_leapfrog_is_second_order():
    """The step's update (_kick_range, then x += dt v^(n+1/2), then the prediction) on a damped
    oscillator a = -w^2 x - c v, whose damping reads the predicted velocity as the force pass does:
    halving dt divides the error at t = 2 by 4 (second order; first order would give 2), also with
    smoothly varying steps. Tolerance: the ratio within 3.6-4.4 (the next term of the error, O(dt^3))."""
    from sphfluid.solvers.fourtakas2019 import _kick_range

    w, c = 2.0 * math.pi, 0.5

    def exact(t):
        wd = math.sqrt(w * w - c * c / 4)
        return math.exp(-c * t / 2) * (math.cos(wd * t) + c / (2 * wd) * math.sin(wd * t))

    def run(dt0, vary):
        x = np.array([[1.0]])
        v = np.zeros((1, 1))
        a_prev = np.zeros((1, 1))
        rho = np.ones(1)
        d_prev = np.zeros(1)
        t, dt_prev = 0.0, 0.0
        while t < 2.0 - 1e-12:
            dt = dt0 * (1 + 0.3 * math.sin(t)) if vary else dt0
            dt = min(dt, 2.0 - t)
            a = -w * w * x - c * v  # at x^n with the predicted v^n
            v_new = np.zeros_like(v)
            rho_new = np.zeros(1)
            _kick_range(v, a_prev, rho, d_prev, a, np.zeros(1), dt_prev, dt, -1.0, v_new, rho_new, 0, 1)
            x = x + dt * v_new
            v = v_new + 0.5 * dt * a
            a_prev, dt_prev, t = a, dt, t + dt
        return abs(x[0, 0] - exact(2.0))

    for vary in (False, True):
        e1, e2 = run(1e-3, vary), run(5e-4, vary)
        assert 3.6 < e1 / e2 < 4.4, (vary, e1, e2)
