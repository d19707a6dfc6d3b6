"""Layer 2: invariants of the muller2003 model and its integrator.

Momentum (internal forces in equal and opposite pairs), mass, containment by walls and
obstacles, energy that settles instead of growing, the exact symplectic Euler recurrence
for free particles, and the reflection rule v <- v - (1 + c_R)(v.n)n. Also the forces
pass against an independent NumPy transcription of [MCG03] eqs. (3), (10), (12), (14), (19).
Momentum and mass are also checked for every registered solver (a free blob).
"""

from __future__ import annotations

import numpy as np
import pytest

import sphfluid
from sphfluid.kernels.mcg03 import Kernels
from sphfluid.neighbors import NeighborGrid
from sphfluid.physics.density import density_poly6_linear_eos
from sphfluid.physics.forces import muller_accelerations

from sphfluid.scenes import from_dict

def scene_table(dim=2, domain=((0.0, 0.0), (1.0, 1.0)), fluids=(), obstacles=(), **parameters) -> dict:
    """A scene as the TOML table a file would hold; keyword args become [parameters]."""
    table = {"dimension": dim, "solver": "muller2003",
             "domain": {"lower": [float(c) for c in domain[0]], "upper": [float(c) for c in domain[1]]},
             "fluid": [dict(f) for f in fluids], "parameters": dict(parameters)}
    if obstacles:
        table["obstacle"] = [dict(o) for o in obstacles]
    return table


def make_sim(dim=2, domain=((0.0, 0.0), (1.0, 1.0)), fluids=(), obstacles=(), **parameters):
    return sphfluid.Simulation(from_dict(scene_table(dim, domain, fluids, obstacles, **parameters), source="test"))


def single_particles(points) -> list[dict]:
    """Fluid blocks that each sample to exactly one particle at the given point.

    A circle of radius r < dx/2 holds one lattice site, at its centre (sampling.py).
    """
    return [{"shape": "circle" if len(p) == 2 else "sphere", "center": [float(c) for c in p], "radius": 1e-4}
            for p in np.atleast_2d(np.asarray(points, dtype=float))]


# --- forces: momentum and an independent reference -------------------------------------------


def blob(dim, rng, dx=0.02, n_side=None, jitter=0.25):
    """A jittered lattice blob in the middle of [0, 1]^dim: irregular, so forces do not cancel by symmetry."""
    n_side = n_side or (12 if dim == 2 else 6)
    axis = 0.5 + (np.arange(n_side) - (n_side - 1) / 2) * dx
    x = np.stack(np.meshgrid(*([axis] * dim), indexing="ij"), -1).reshape(-1, dim)
    return np.ascontiguousarray(x + rng.uniform(-jitter, jitter, x.shape) * dx)


def evaluate(x, v, mass, h, k=1000.0, rho0=1000.0, mu=5.0, sigma=0.0, threshold=0.5, gravity=(0, 0, 0),
             push=(0, 0, 0, 0, 0)):
    """rho, p, a through the package's Numba passes (grid neighbours)."""
    n, dim = x.shape
    grid = NeighborGrid(np.zeros(dim), np.ones(dim), h)
    grid.update(x)
    kern = Kernels(dim, h)
    c = kern.coef
    rho, p, a = np.zeros(n), np.zeros(n), np.zeros((n, dim))
    density_poly6_linear_eos(x, mass, grid.nbr, grid.nbr_count, h, c.poly6, k, rho0, rho, p)
    muller_accelerations(x, v, mass, rho, p, grid.nbr, grid.nbr_count, h, c.poly6, c.spiky, c.visc_lap, mu,
                         sigma, threshold / h, np.asarray(gravity, float), np.asarray(push, float), a)
    return rho, p, a


def reference(x, v, mass, h, k=1000.0, rho0=1000.0, mu=5.0, sigma=0.0, threshold=0.5, gravity=(0, 0, 0),
              push=(0, 0, 0, 0, 0)):
    """[MCG03] transcribed with NumPy over all pairs, on the vectorised kernels of kernels/mcg03.py."""
    n, dim = x.shape
    kern = Kernels(dim, h)
    rij = x[:, None, :] - x[None, :, :]  # r_i - r_j
    r = np.linalg.norm(rij, axis=-1)
    rho = (mass[None, :] * kern.W_poly6(r)).sum(axis=1)  # eq. (3), self term included (r = 0)
    p = k * (rho - rho0)  # eq. (12)
    vol = mass / rho
    gs = kern.grad_spiky(rij)  # zero on the diagonal
    f_press = -(vol[None, :, None] * ((p[:, None] + p[None, :]) / 2)[..., None] * gs).sum(axis=1)  # eq. (10)
    off = ~np.eye(n, dtype=bool)
    lv = np.where(off, kern.lap_visc(r), 0.0)
    f_visc = mu * (vol[None, :, None] * lv[..., None] * (v[None, :, :] - v[:, None, :])).sum(axis=1)  # eq. (14)
    nrm = (vol[None, :, None] * kern.grad_poly6(rij)).sum(axis=1)  # eq. (15): n = grad c_s
    lapc = (vol[None, :] * kern.lap_poly6(r)).sum(axis=1)
    nn = np.linalg.norm(nrm, axis=1)
    f_surf = np.zeros_like(x)
    on = (nn > threshold / h) & (sigma > 0)
    f_surf[on] = -sigma * (lapc[on] / nn[on])[:, None] * nrm[on]  # eq. (19)
    a = (f_press + f_visc + f_surf) / rho[:, None] + np.asarray(gravity[:dim])
    if push[4] != 0:
        e = x - np.asarray(push[:dim])
        er = np.linalg.norm(e, axis=1)
        inside = (er < push[3]) & (er > 0)
        a[inside] += (push[4] * (1 - er[inside] / push[3]) / er[inside])[:, None] * e[inside]
    return rho, p, a


@pytest.mark.parametrize("dim", (2, 3))
def test_forces_match_an_independent_numpy_transcription(dim, rng):
    x = blob(dim, rng)
    n = x.shape[0]
    v = rng.normal(scale=0.5, size=(n, dim))
    mass = np.full(n, 1000.0 * 0.02**dim) * rng.uniform(0.9, 1.1, n)  # unequal masses on purpose
    kw = dict(k=1000.0, mu=5.0, sigma=2.0, gravity=(0.3, -9.81, 0.2), push=(0.5, 0.5, 0.5, 0.06, 300.0))
    rho, p, a = evaluate(x, v, mass, 0.04, **kw)
    rho_r, p_r, a_r = reference(x, v, mass, 0.04, **kw)
    # fastmath reorders sums of ~30 terms: a few 1e-16 relative to the largest term; 1e-9 of
    # the largest |a| (or rho) is far above that and far below a wrong sign, factor or kernel
    np.testing.assert_allclose(rho, rho_r, rtol=1e-12)
    np.testing.assert_allclose(p, p_r, rtol=0, atol=1e-9 * np.abs(p_r).max())
    np.testing.assert_allclose(a, a_r, rtol=0, atol=1e-9 * np.abs(a_r).max())


@pytest.mark.parametrize("dim", (2, 3))
def test_internal_forces_conserve_momentum(dim, rng):
    x = blob(dim, rng)
    n = x.shape[0]
    v = rng.normal(size=(n, dim))
    mass = np.full(n, 1000.0 * 0.02**dim) * rng.uniform(0.8, 1.2, n)
    _, _, a = evaluate(x, v, mass, 0.04, mu=5.0, sigma=0.0)  # gravity 0, no push
    f = mass[:, None] * a
    total = np.abs(f.sum(axis=0)).max()
    scale = np.linalg.norm(f, axis=1).sum()
    assert scale > 0
    # pressure and viscosity pair terms are antisymmetric (forces.py docstring); each pair is
    # evaluated twice with operands in another order, so they cancel to a few ulp of the pair
    # force, summed over ~n * 20 pairs: ~1e-14 of sum |m a|. 1e-10 leaves room; one unpaired
    # neighbour or a non-symmetric term would give ~1e-3.
    assert total <= 1e-10 * scale


@pytest.mark.parametrize("dim", (2, 3))
def test_colour_field_surface_tension_does_not_conserve_momentum(dim, rng):
    """Documents a known property of [MCG03]'s surface tension (forces.py docstring): it is
    not a sum of equal and opposite pair forces, so an irregular blob feels a net force."""
    x = blob(dim, rng, jitter=0.35)
    n = x.shape[0]
    v = np.zeros((n, dim))
    mass = np.full(n, 1000.0 * 0.02**dim)
    _, _, a = evaluate(x, v, mass, 0.04, k=0.0, mu=0.0, sigma=5.0)  # surface tension only
    f = mass[:, None] * a
    assert np.linalg.norm(f, axis=1).sum() > 0  # the blob has a surface, so the force acts
    assert np.abs(f.sum(axis=0)).max() > 1e-6 * np.linalg.norm(f, axis=1).sum()  # far above round-off


def test_one_step_conserves_momentum_away_from_walls(rng):
    """Through Simulation.step: with gravity 0 and no wall contact, total momentum is unchanged."""
    sim = make_sim(2, domain=((0.0, 0.0), (1.0, 1.0)),
                   fluids=[{"shape": "box", "lower": [0.4, 0.4], "upper": [0.6, 0.6]}],
                   particle_spacing=0.02, gravity=[0.0, 0.0], surface_tension=0.0)
    sim.state.v[:] = rng.normal(scale=0.2, size=sim.state.v.shape)
    p0 = sim.state.momentum()
    scale = float(np.sum(sim.state.mass * np.linalg.norm(sim.state.v, axis=1)))
    for _ in range(5):
        sim.step()
    # same round-off budget as above, relative to sum m |v|
    assert np.abs(sim.state.momentum() - p0).max() <= 1e-10 * scale


#: solvers whose surface tension is not a sum of equal and opposite pair forces run the
#: momentum check below without it: [MCG03]'s colour-field force (forces.py docstring, and
#: test_colour_field_surface_tension_does_not_conserve_momentum above)
SURFACE_TENSION_NOT_PAIRWISE = {"muller2003"}


@pytest.mark.parametrize("dim", (2, 3))
@pytest.mark.parametrize("solver", sphfluid.solvers.names())
def test_every_solver_conserves_momentum_and_mass_of_a_free_blob(solver, dim, rng):
    """A blob without gravity, far from the walls, stirred with random velocities: every
    solver's internal forces (pressure, viscosity, and surface tension where it is pairwise)
    come in equal and opposite pairs, so total momentum stays put; masses never change."""
    lo, hi, dx = (0.4, 0.6, 0.0125) if dim == 2 else (0.38, 0.62, 0.04)  # 256 / 216 particles
    table = scene_table(dim, ((0.0,) * dim, (1.0,) * dim), [{"shape": "box", "lower": [lo] * dim,
                                                              "upper": [hi] * dim}],
                        particle_spacing=dx, gravity=[0.0] * dim,
                        surface_tension=0.0 if solver in SURFACE_TENSION_NOT_PAIRWISE else 5.0)
    table["solver"] = solver
    sim = sphfluid.Simulation(from_dict(table, source="test"))
    sim.state.v[:] = rng.normal(scale=0.1, size=sim.state.v.shape)
    start = sim.state.by_id()
    p0 = sim.state.momentum()
    scale = float(np.sum(sim.state.mass * np.linalg.norm(sim.state.v, axis=1)))
    sim.run(steps=40)
    end = sim.state.by_id()
    h = sim.params.support_radius
    # the walls (and their boundary particles, within h of them) never came into reach
    assert end.x.min() > 2 * h and end.x.max() < 1.0 - 2 * h
    assert np.abs(end.v - start.v).max() > 1e-3  # the forces acted (not a vacuous check)
    np.testing.assert_array_equal(end.mass, start.mass)  # mass: exactly, particle by particle
    assert end.n == start.n
    # each pair term is antisymmetric up to a few ulp (fastmath reorders): over 40 steps of
    # ~20-30 neighbours that is ~40 * 30 * 2.2e-16 = 3e-13 of sum m |v|; measured ~1e-16.
    # One unpaired or non-symmetric term gives >= 1e-6 (muller2003's surface tension: 3e-6-1e-3)
    assert np.abs(end.momentum() - p0).max() <= 1e-12 * scale


# --- runs: mass, containment, energy ------------------------------------------------------


THESIS_SUCTION = pytest.mark.xfail(
    strict=True,
    reason="known cost of the thesis' law at the default negative_pressure_factor = 1: p = k (rho - rho0) is "
           "strongly negative where the kernel support is cut by a wall or the free surface (rho ~ 0.62 rho0, "
           "p ~ -0.38 k rho0, tens of times hydrostatic), and the tensile instability it drives creates energy "
           "(dam break: +19 % of E0 at dx = 0.02) and moves a blob at rest by 2 dx; factor 0 (p >= 0) does neither")


def _dam_break(negative_pressure_factor):
    """A coarse 2 s dam break, checked at every step (positions, energy)."""
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver="muller2003", particle_spacing=0.02,
                                         negative_pressure_factor=negative_pressure_factor)
    g = -sim.params.gravity[1]
    state0 = sim.state.by_id()
    record = {"outside": 0, "inside_obstacle": 0, "energy": [], "n": []}

    def check(s, stats):
        x = s.state.x
        record["outside"] += int(s.geometry.outside_domain(x, tol=1e-12).sum())
        record["inside_obstacle"] += int(s.geometry.inside_obstacle(x, tol=1e-12).sum())
        record["energy"].append(s.state.kinetic_energy() + float(np.sum(s.state.mass * g * x[:, 1])))
        record["n"].append(s.state.n)

    sim.run(until=2.0, callback=check)
    return sim, state0, record


@pytest.fixture(scope="module")
def dam_break_2s():
    return _dam_break(sphfluid.Params(2, solver="muller2003").negative_pressure_factor)  # the defaults


@pytest.fixture(scope="module")
def dam_break_2s_no_suction():
    return _dam_break(0.0)


@pytest.mark.slow
def test_dam_break_stays_in_the_domain(dam_break_2s):
    sim, _, record = dam_break_2s
    assert sim.time == pytest.approx(2.0, abs=sim.params.time_step)
    assert len(record["n"]) == round(2.0 / sim.params.time_step)  # the callback saw every step
    assert record["outside"] == 0  # tolerance 1e-12 m: positions are clamped to the walls exactly
    assert record["inside_obstacle"] == 0


@pytest.mark.slow
def test_mass_is_constant(dam_break_2s):
    sim, state0, record = dam_break_2s
    assert set(record["n"]) == {state0.n}
    np.testing.assert_array_equal(sim.state.by_id().mass, state0.mass)  # exact: nothing ever writes it
    np.testing.assert_array_equal(sim.state.by_id().id, state0.id)


def _assert_no_energy_created(record):
    """Walls (c_R <= 1) and viscosity only dissipate: KE + PE never exceeds its initial value.

    The SPH internal (compression) energy is not counted; under hydrostatic load it is of
    order m g H * rho g H / k ~ 1 % of E0 (k = 500, H = 0.8 m), hence 2 % slack.
    """
    e = np.array(record["energy"])
    assert e.max() <= 1.02 * e[0], (e.max() / e[0])


@pytest.mark.slow
@THESIS_SUCTION
def test_dam_break_does_not_create_energy(dam_break_2s):
    _assert_no_energy_created(dam_break_2s[2])


@pytest.mark.slow
def test_dam_break_without_suction_does_not_create_energy(dam_break_2s_no_suction):
    sim, _, record = dam_break_2s_no_suction
    _assert_no_energy_created(record)
    assert record["outside"] == 0 and record["inside_obstacle"] == 0
    assert np.array(record["energy"])[-1] < 0.5 * record["energy"][0]  # and the flow really dissipated


def _check_every_step(sim, until):
    bad = []

    def check(s, stats):
        out = s.geometry.outside_domain(s.state.x, tol=1e-12)
        ins = s.geometry.inside_obstacle(s.state.x, tol=1e-12)
        if out.any() or ins.any():
            bad.append((s.state.step, int(out.sum()), int(ins.sum())))

    sim.run(until=until, callback=check)
    return bad


@pytest.mark.slow
@pytest.mark.parametrize("dim,dx,until", ((2, 0.02, 0.6), (3, 0.05, 0.35)))
def test_obstacles_scene_keeps_particles_out_of_solids(dim, dx, until):
    sim = sphfluid.Simulation.from_scene("obstacles", dim=dim, solver="muller2003", particle_spacing=dx)
    assert sim.geometry.n_polytopes + sim.geometry.spheres.shape[0] > 0
    assert _check_every_step(sim, until) == []  # (step, n outside, n inside an obstacle)
    # the flow really passed the first obstacle (it ends at x = 0.85 in 2D, 0.87 in 3D),
    # so the check was not vacuous
    assert sim.state.x[:, 0].max() > 0.9


def _settling_tank(**parameters):
    """A block at rest filling the floor of a tank (no dam-break flow): it should come to rest."""
    return make_sim(2, domain=((0.0, 0.0), (0.6, 0.6)),
                    fluids=[{"shape": "box", "lower": [0.0, 0.0], "upper": [0.6, 0.3]}],
                    particle_spacing=0.02, **parameters)


def _window_means(sim, until, n_windows):
    ke = []
    sim.run(until=until, callback=lambda s, st: ke.append(s.state.kinetic_energy()))
    ke = np.array(ke)
    return ke, np.array([w.mean() for w in np.array_split(ke, n_windows)])


def _assert_settles(ke, windows):
    # After the first window (the start-up transient: the uniform block sags onto the floor,
    # whose particles lack neighbours below) viscosity and the walls only dissipate, so the
    # mean KE of successive windows must not grow (25 % slack for noise; once below 1e-3 of
    # the peak the fluid is at rest and the residual jitter is not growth) and must fall
    # overall (last < half the second); the end is a small fraction of the peak.
    floor = 1e-3 * ke.max()
    for k in range(1, len(windows) - 1):
        assert windows[k + 1] <= max(1.25 * windows[k], floor), windows
    assert windows[-1] < 0.5 * windows[1], windows
    assert ke[-1] <= 0.05 * ke.max(), (ke[-1], ke.max())


@pytest.mark.slow
def test_viscous_settling_tank_comes_to_rest():
    sim = _settling_tank(viscosity=50.0)  # viscous enough to dominate the tensile forces
    ke, windows = _window_means(sim, 1.5, 6)
    _assert_settles(ke, windows)


@pytest.mark.slow
def test_settling_tank_comes_to_rest_with_default_parameters():
    """Regression: with k = 1000, mu = 5 (the first defaults) this tank boiled at ~10 m/s for ever."""
    sim = _settling_tank()
    ke, windows = _window_means(sim, 1.5, 6)
    _assert_settles(ke, windows)


@pytest.mark.parametrize("factor", (pytest.param(1.0, marks=THESIS_SUCTION), 0.0))
def test_blob_at_rest_without_forces_stays_put(factor):
    """No gravity, no surface tension, no wall contact: nothing should move."""
    sim = make_sim(2, domain=((0.0, 0.0), (1.0, 1.0)),
                   fluids=[{"shape": "box", "lower": [0.35, 0.35], "upper": [0.65, 0.65]}],
                   particle_spacing=0.02, gravity=[0.0, 0.0], surface_tension=0.0, negative_pressure_factor=factor)
    x0 = sim.state.by_id().x
    sim.run(until=0.2)
    x = sim.state.by_id().x
    # interior particles sit at rest density by construction (particle_mass), so no force acts
    # there; a quarter of the spacing leaves room for a slight relaxation of the surface layer
    assert np.abs(x - x0).max() < 0.25 * sim.params.particle_spacing


# --- the integrator, exactly ---------------------------------------------------------------


@pytest.mark.parametrize("dim", (2, 3))
def test_free_fall_follows_symplectic_euler_exactly(dim):
    """Particles 5 h apart have no neighbours: a = g, and symplectic Euler gives
    v_n = v_0 + n dt g,  x_n = x_0 + n dt v_0 + dt^2 g n (n + 1) / 2."""
    dx = 0.02  # h = 0.04
    pts = [(0.3 + 0.2 * i, 0.8) + ((0.5,) if dim == 3 else ()) for i in range(3)]
    domain = ((0.0,) * dim, (1.0,) * dim)
    g = (0.0, -9.81, 0.0)[:dim] if dim == 3 else (0.0, -9.81)
    sim = make_sim(dim, domain=domain, fluids=single_particles(pts), particle_spacing=dx, gravity=list(g),
                   time_step=1e-3)
    assert sim.state.n == 3
    v0 = np.array([(0.3, 0.5, -0.2)[:dim], (-0.1, 0.0, 0.1)[:dim], (0.0, 1.0, 0.0)[:dim]])
    sim.state.v[:] = v0[sim.state.id]
    s0 = sim.state.by_id()
    n, dt = 100, 1e-3
    sim.run(steps=n)
    s = sim.state.by_id()
    g = np.asarray(g)
    v_exact = s0.v + n * dt * g
    x_exact = s0.x + n * dt * s0.v + dt * dt * g * n * (n + 1) / 2
    # the recurrence is exact; only the summation round-off of 100 steps differs (~100 ulp)
    np.testing.assert_allclose(s.v, v_exact, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.x, x_exact, rtol=0, atol=1e-12)
    assert s.time == pytest.approx(n * dt, rel=1e-12)


# --- reflection --------------------------------------------------------------------------


def one_particle(dim, point, velocity, obstacles=(), restitution=0.5, dt=2e-3):
    """One particle at ``point`` with ``velocity``. It is sampled at a site clear of the walls and of
    these tests' obstacles (the sampler drops sites closer than dx/2 to a surface) and then moved."""
    clear = (0.1, 0.9, 0.1)[:dim]
    sim = make_sim(dim, domain=((0.0,) * dim, (1.0,) * dim), fluids=single_particles([clear]),
                   obstacles=obstacles, particle_spacing=0.02, gravity=[0.0] * dim, restitution=restitution,
                   time_step=dt, reorder_interval=0)
    assert sim.state.n == 1
    sim.state.x[0] = point
    sim.state.v[0] = velocity
    return sim


@pytest.mark.parametrize("restitution", (0.0, 0.3, 0.5, 1.0))
@pytest.mark.parametrize("dim", (2, 3))
def test_floor_reflection(dim, restitution):
    vin = np.array((0.4, -1.5, 0.2)[:dim])
    point = np.array((0.5, 0.001, 0.5)[:dim])  # 1 mm above the floor; one 2 ms step goes 3 mm down
    sim = one_particle(dim, point, vin, restitution=restitution)
    sim.step()
    x, v = sim.state.x[0], sim.state.v[0]
    assert x[1] == 0.0  # put back on the wall, exactly
    assert v[1] == -restitution * vin[1]  # gravity 0 and no neighbours: v_in is exactly the old v
    np.testing.assert_array_equal(np.delete(v, 1), np.delete(vin, 1))  # tangential part untouched
    np.testing.assert_allclose(np.delete(x, 1), np.delete(point + 2e-3 * vin, 1), rtol=0, atol=1e-15)


@pytest.mark.parametrize("dim", (2, 3))
def test_upper_wall_reflection(dim):
    vin = np.array((2.0, 0.1, 0.0)[:dim])
    sim = one_particle(dim, np.array((0.999, 0.5, 0.5)[:dim]), vin, restitution=0.8)
    sim.step()
    assert sim.state.x[0, 0] == 1.0
    assert sim.state.v[0, 0] == -0.8 * 2.0


def reflected(v, n, restitution):
    return v - (1 + restitution) * np.dot(v, n) * n


@pytest.mark.parametrize("restitution", (0.5, 1.0))
@pytest.mark.parametrize("dim", (2, 3))
def test_sphere_obstacle_reflects_about_the_normal(dim, restitution):
    c = np.array((0.5, 0.5, 0.5)[:dim])
    radius = 0.1
    direction = np.array((0.6, 0.8, 0.0)[:dim]) if dim == 2 else np.array((0.48, 0.64, 0.6))
    point = c + (radius + 0.001) * direction  # 1 mm outside, off-axis
    vin = np.array((-1.0, -2.0, 0.3)[:dim])  # into the sphere, at an angle to the normal
    shape = "circle" if dim == 2 else "sphere"
    sim = one_particle(dim, point, vin, obstacles=[{"shape": shape, "center": list(c), "radius": radius}],
                       restitution=restitution)
    sim.step()
    x_pen = point + 2e-3 * vin  # where symplectic Euler put it, inside the sphere
    assert np.linalg.norm(x_pen - c) < radius
    n = (x_pen - c) / np.linalg.norm(x_pen - c)
    x, v = sim.state.x[0], sim.state.v[0]
    # sqrt and divisions: a few ulp
    np.testing.assert_allclose(x, c + radius * n, rtol=0, atol=1e-14)
    np.testing.assert_allclose(v, reflected(vin, n, restitution), rtol=0, atol=1e-14)
    if restitution == 1.0:
        assert np.linalg.norm(v) == pytest.approx(np.linalg.norm(vin), rel=1e-14)  # pure reflection
    assert not sim.geometry.inside_obstacle(sim.state.x, tol=1e-12).any()


@pytest.mark.parametrize("dim", (2, 3))
def test_box_obstacle_reflects_off_its_nearest_face(dim):
    lo = np.array((0.4, 0.2, 0.4)[:dim])
    hi = np.array((0.6, 0.4, 0.6)[:dim])
    point = np.array((0.45, 0.401, 0.5)[:dim])  # 1 mm above the top face
    vin = np.array((0.5, -1.0, -0.2)[:dim])
    sim = one_particle(dim, point, vin, obstacles=[{"shape": "box", "lower": list(lo), "upper": list(hi)}],
                       restitution=0.5)
    sim.step()
    x, v = sim.state.x[0], sim.state.v[0]
    assert x[1] == pytest.approx(0.4, abs=1e-15)
    n = np.zeros(dim)
    n[1] = 1.0
    np.testing.assert_allclose(v, reflected(vin, n, 0.5), rtol=0, atol=1e-15)
