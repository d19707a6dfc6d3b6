"""The stability guard: a blowing-up run stops with advice naming the parameter to change,
and ``sim.state`` is the last good state.

The unstable settings below break a textbook limit by a large factor (see guard.py's
table), so they blow up within a few steps; no test depends on the exact step count.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

import sphfluid

MAX_STEPS = 200  # far more than any of these needs to blow up (they break their limit 10-200x)


def run_until_unstable(sim, max_steps=MAX_STEPS):
    """Step until the guard trips; return (exception, by-id copy of the state before that step)."""
    for _ in range(max_steps):
        before = sim.state.by_id()
        try:
            sim.step()
        except sphfluid.UnstableSimulation as exc:
            return exc, before
    pytest.fail(f"the guard did not trip within {max_steps} steps")


def number_after(text: str, key: str) -> float:
    """The first number after ``key <=`` in the advice, e.g. 'time_step <= 5e-06'."""
    m = re.search(re.escape(key) + r"\s*<=\s*([-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?)", text)
    assert m, f"no '{key} <= value' in: {text}"
    return float(m.group(1))


@pytest.fixture
def stiff_sim():
    # dt = 1e-3 against the sound-speed CFL limit 0.4 h / sqrt(k) = 0.4 * 0.04 / 3162 = 5e-6 s: 200x
    return sphfluid.Simulation.from_scene("dam-break", dim=2, solver="muller2003", pressure_constant=1e7,
                                          time_step=1e-3, particle_spacing=0.02)


def test_stiff_fluid_raises_with_advice_naming_k_and_dt(stiff_sim):
    exc, _ = run_until_unstable(stiff_sim, max_steps=10)  # brief: "within a few steps"
    msg = str(exc)
    assert "pressure_constant" in msg and "time_step" in msg
    # the advised values must actually satisfy the limit the guard quotes (h = 2 dx = 0.04 m)
    h, k = 0.04, 1e7
    dt_ok = number_after(msg, "time_step")
    assert 0 < dt_ok <= 0.4 * h / np.sqrt(k) * (1 + 1e-9)
    k_ok = number_after(msg, "pressure_constant")
    assert 0 < k_ok <= (0.4 * h / 1e-3) ** 2 * (1 + 1e-9)
    assert exc.step == stiff_sim.state.step and exc.time == stiff_sim.state.time


def test_the_advised_time_step_is_stable():
    """Following the advice (dt for k = 1e7) must give a run the guard accepts."""
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver="muller2003", pressure_constant=1e7, time_step=1e-3,
                                         particle_spacing=0.02)
    exc, _ = run_until_unstable(sim, max_steps=10)
    sim.params.time_step = number_after(str(exc), "time_step")
    sim.reset()
    sim.run(steps=50)  # raises if the guard trips
    assert np.isfinite(sim.state.x).all()


def test_position_and_velocity_are_the_last_good_ones(stiff_sim):
    stiff_sim.params.pressure_constant = 1000.0  # start benign so that good steps come first
    stiff_sim.params.time_step = 2e-4
    stiff_sim.run(steps=3)
    stiff_sim.params.pressure_constant = 1e7
    stiff_sim.params.time_step = 1e-3
    exc, before = run_until_unstable(stiff_sim, max_steps=10)
    after = stiff_sim.state.by_id()  # particles may have been reordered: compare by id
    for name in ("x", "v", "mass", "id"):
        assert np.isfinite(getattr(after, name)).all(), name
        np.testing.assert_array_equal(getattr(after, name), getattr(before, name), err_msg=name)  # exact: untouched
    assert after.time == before.time and after.step == before.step


def test_every_field_is_the_last_good_one(stiff_sim):
    """rho, p and a too (regression: they used to be written before the guard ran)."""
    stiff_sim.params.pressure_constant = 1000.0
    stiff_sim.params.time_step = 2e-4
    stiff_sim.run(steps=3)
    stiff_sim.params.pressure_constant = 1e7
    stiff_sim.params.time_step = 1e-3
    exc, before = run_until_unstable(stiff_sim, max_steps=10)
    after = stiff_sim.state.by_id()
    for name, arr in after.fields().items():
        np.testing.assert_array_equal(arr, before.fields()[name], err_msg=name)


def test_excessive_viscosity_is_named():
    # viscous limit 0.125 h^2 rho0 / mu = 0.125 * 0.04^2 * 1000 / 1e4 = 2e-5 s; dt = 2e-4 is 10x over,
    # while the sound-speed limit (5e-4 s) and the force limit (0.016 s) both hold
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver="muller2003", viscosity=1e4, particle_spacing=0.02)
    exc, _ = run_until_unstable(sim)
    msg = str(exc)
    assert "viscosity" in msg
    mu_ok = number_after(msg, "viscosity")
    assert 0 < mu_ok <= 0.125 * 0.04**2 * 1000 / 2e-4 * (1 + 1e-9)


def test_rest_density_raised_after_building_is_named():
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver="muller2003", particle_spacing=0.02)
    sim.params.rest_density = 10000.0  # the masses were made for 1000 kg/m^3: the fluid is stretched 10x
    exc, _ = run_until_unstable(sim)
    # guard.py lists it as a cause; nothing else is out of range here (k, mu, g are defaults)
    assert "rest_density was changed from 1000 to 10000" in str(exc)


def test_rest_density_lowered_after_building_does_not_trip_the_guard():
    """Masses for 1000 kg/m^3 under rho0 = 100: the fluid is compressed 10x and expands until
    the box confines it, at speeds bounded by the sound speed sqrt(k) = 22 m/s, about a tenth
    of the guard's 1 h per step (h / dt = 0.04 / 2e-4 = 200 m/s): no instability to report."""
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver="muller2003", particle_spacing=0.02)
    sim.params.rest_density = 100.0
    sim.run(steps=MAX_STEPS)
    assert sim.state.step == MAX_STEPS
    assert np.isfinite(sim.state.x).all() and np.isfinite(sim.state.v).all()
    assert not sim.geometry.outside_domain(sim.state.x, tol=1e-12).any()
    assert np.abs(sim.state.v).max() < 0.5 * 0.04 / 2e-4  # well inside the guard's limit


def test_guard_accepts_a_benign_run():
    """No false alarm: the default physics at a coarse resolution runs without tripping."""
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver="muller2003", particle_spacing=0.04)
    sim.run(steps=200)
    assert sim.state.step == 200


# (inf in x is left out: the wall clamp legitimately maps it back onto the wall, and a step
# can only produce an infinite position from an infinite velocity, which is covered)
@pytest.mark.parametrize("solver", ("muller2003", "wcsph", "pcisph", "dfsph"))
@pytest.mark.parametrize("field,bad", (("x", np.nan), ("v", np.nan), ("v", np.inf)))
def test_non_finite_input_is_caught(field, bad, solver):
    """A NaN/inf in the state must stop the run, not propagate silently (guard.py: 'non-finite values').

    Regression: the fused force pass tested math.isfinite() under fastmath {nsz, reassoc},
    which LLVM folds to True. The pressure solvers count in their advection kernel
    (sph_passes.advect_pass), on the stored bits.
    """
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.04, solver=solver)
    getattr(sim.state, field)[0, 0] = bad
    with pytest.raises(sphfluid.UnstableSimulation):
        sim.run(steps=5)


def _pool(solver, time_step, **extra):
    """A 0.5 m wide pool 0.3 m deep at rest (30 layers at dx = 1 cm)."""
    from sphfluid.scenes import from_dict  # noqa: PLC0415

    return sphfluid.Simulation(from_dict({
        "dimension": 2, "solver": solver, "domain": {"lower": [0, 0], "upper": [0.5, 0.6]},
        "fluid": [{"shape": "box", "lower": [0, 0], "upper": [0.5, 0.3]}],
        "parameters": {"particle_spacing": 0.01, "time_step": time_step, **extra}}))


def test_a_pool_compressed_by_a_long_step_stops_with_the_step_to_use():
    """PCISPH, a pool at rest, time_step 10 ms: gravity compresses it by 5 % of dx a step, more than
    the pressure solve undoes, and the bottom particles are squeezed until the run explodes with a CFL
    step shrinking towards zero. The guard stops it at DENSITY_COLLAPSE (30 %) with the last good
    state (measured: step 32, t = 0.125 s) and names time_step; the advised step holds."""
    sim = _pool("pcisph", 0.01)
    exc, before = run_until_unstable(sim)
    assert "compressed" in str(exc) and "The last good state is kept" in str(exc)
    advised = number_after(str(exc), "use time_step")
    assert advised <= 0.005
    now = sim.state.by_id()
    np.testing.assert_array_equal(now.x, before.x)
    assert (now.rho / 1000.0 - 1.0).max() <= 0.3  # compression; the free surface is below rho0
    sim = _pool("pcisph", advised)
    sim.run(until=1.0)  # no guard stop
    assert (sim.state.rho / 1000.0 - 1.0).max() < 0.05


def test_the_density_guard_stops_dfsph_with_the_last_good_state(monkeypatch):
    """DFSPH's step control holds the pool of the test above (next test), so its guard is checked
    with the threshold lowered to 0.2 %, which the first steps of a dam break exceed."""
    from sphfluid.solvers import pressure_base  # noqa: PLC0415

    monkeypatch.setattr(pressure_base, "DENSITY_COLLAPSE", 0.002)
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.02)
    # the boundary particles' warm start lives in the solver, in buffers the step must not write into
    # before it is committed (DFSPH._solve): after the stop it is the last good step's too
    for _ in range(MAX_STEPS):
        before = sim.state.by_id()
        carried = {k: v.copy() for k, v in sim.solver.carried_state().items()}
        try:
            sim.step()
        except sphfluid.UnstableSimulation as e:
            exc = e
            break
    else:
        pytest.fail("the guard did not trip")
    assert "compressed" in str(exc) and "time_step" in str(exc)
    np.testing.assert_array_equal(sim.state.by_id().v, before.v)
    assert sim.last_stats is None or sim.last_stats.density_error_max <= 0.002
    assert sim.state.step > 0 and {"kappa_b", "kappa_bv"} <= set(carried) and carried["kappa_b"].any()
    for k, v in sim.solver.carried_state().items():
        np.testing.assert_array_equal(v, carried[k], err_msg=k)


def test_dfsph_holds_a_pool_at_rest_whatever_the_time_step():
    """A pool at rest sets no CFL limit, and with time_step 10 ms it would need hundreds of
    iterations a step (11.7 / 41 / 82 at 1 / 2 / 3 ms for a 0.3 m pool at dx = 8 mm, measured) and
    then explode. The step follows the density solve's iterations (TARGET_ITERATIONS = 30) instead:
    no guard stop, the compression stays below 1 %, and the step settles where the solve takes
    ~30 iterations."""
    sim = _pool("dfsph", 0.01)
    iterations, steps = [], []
    sim.run(until=1.0, callback=lambda s, st: (iterations.append(st.extra["density_iterations"]),
                                                steps.append(st.dt)))
    assert (sim.state.rho / 1000.0 - 1.0).max() < 0.01
    late = slice(len(steps) // 2, None)
    assert 15 <= np.mean(iterations[late]) <= 45
    assert 1e-3 < np.mean(steps[late]) < 5e-3


def test_suggested_time_step_satisfies_every_limit():
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver="muller2003", particle_spacing=0.02,
                                         pressure_constant=1e6, viscosity=100.0)
    dt = sim.suggested_time_step()
    h, rho0 = 0.04, 1000.0
    assert dt <= 0.4 * h / np.sqrt(1e6) * (1 + 1e-12)  # sound-speed CFL
    assert dt <= 0.125 * h * h * rho0 / 100.0 * (1 + 1e-12)  # viscous
    assert dt <= 0.25 * np.sqrt(h / 9.81) * (1 + 1e-12)  # force


def test_run_continues_from_the_last_good_state_after_fixing_the_parameter(stiff_sim):
    """The viewer's workflow: the guard trips, the user lowers dt, stepping goes on (no reset)."""
    exc, before = run_until_unstable(stiff_sim, max_steps=10)
    stiff_sim.params.time_step = number_after(str(exc), "time_step")
    stiff_sim.step()
    assert stiff_sim.state.step == before.step + 1
    assert stiff_sim.state.time == pytest.approx(before.time + stiff_sim.params.time_step, rel=1e-12)
    # one small step from the last good state: nobody moved more than guard_cfl * h
    moved = np.abs(stiff_sim.state.by_id().x - before.x).max()
    assert moved <= stiff_sim.params.guard_cfl * stiff_sim.params.support_radius


@pytest.mark.parametrize("contiguous", (True, False))
def test_advect_pass_counts_non_finite_rows(contiguous):
    """advect_pass counts rows of x_out or v with a NaN or inf, in the kernel (contiguous arrays,
    bit test) or with NumPy (other layouts), and the two agree with an independent count."""
    from sphfluid.boundary.geometry import Geometry  # noqa: PLC0415
    from sphfluid.physics.sph_passes import advect_pass  # noqa: PLC0415

    rng = np.random.default_rng(3)
    n = 4000  # above parallel.SERIAL_BELOW: both threads' counts are summed
    x = rng.uniform(0.2, 0.8, (n, 3))
    v = rng.normal(0.0, 1.0, (n, 3))
    v[10, 1] = np.nan
    v[2500, 2] = np.inf
    x[3999, 0] = np.nan
    if not contiguous:
        v = np.asfortranarray(v)
    x_out = np.zeros_like(x)
    geometry = Geometry(np.zeros(3), np.ones(3))
    expected = int((~np.isfinite(x + 0.01 * v)).any(axis=1).sum())
    _, bad, _ = advect_pass(x, v, 0.01, np.zeros(3), geometry, 1.0, x_out)
    assert expected == 3
    assert bad == expected
