"""The Python API: build, step, run with callbacks, state arrays, reset, push/pull."""

from __future__ import annotations

import numpy as np
import pytest

import sphfluid
from sphfluid.solvers import StepStats

DX = 0.02


@pytest.fixture
def sim():
    # the thesis' solver: its fixed step makes time and the symplectic Euler update exact to check
    return sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=DX, solver="muller2003")


def test_from_scene_builds_the_block(sim):
    # the dam-break column is 0.4 m x 0.8 m: (0.4 / dx) x (0.8 / dx) lattice sites
    assert sim.dim == 2 and sim.state.n == 20 * 40
    assert sim.time == 0.0 and sim.step_count == 0
    assert sim.params.particle_spacing == DX  # the keyword overrode the scene's own value
    default = sphfluid.Simulation.from_scene()
    assert default.scene.name == "dam-break"  # the default scene
    assert default.solver_name == "dfsph" and default.params.solver == "dfsph"  # water's solver
    assert default.params.viscosity == 1e-3  # water's, not the thesis' 10 Pa s


def test_state_shapes_and_dtypes(sim):
    s = sim.state
    n = s.n
    assert s.x.shape == s.v.shape == s.a.shape == (n, 2)
    assert s.rho.shape == s.p.shape == s.mass.shape == s.id.shape == (n,)
    assert s.x.dtype == s.v.dtype == s.rho.dtype == s.p.dtype == np.float64
    assert s.id.dtype == np.int64
    np.testing.assert_array_equal(np.sort(s.id), np.arange(n))
    # densities are computed at build time: interior particles sit at the rest density
    assert np.median(s.rho) == pytest.approx(sim.params.rest_density, rel=1e-6)
    sim3 = sphfluid.Simulation.from_scene("dam-break", dim=3, particle_spacing=0.05)
    assert sim3.state.x.shape == (sim3.state.n, 3) and sim3.state.rho.shape == (sim3.state.n,)


def test_step_advances_time_by_dt(sim):
    dt = sim.params.time_step
    stats = sim.step()
    assert isinstance(stats, StepStats) and stats.dt == dt
    assert sim.time == dt and sim.step_count == 1
    assert stats.max_speed > 0  # gravity acted
    assert sim.last_stats is stats


def test_first_step_from_rest_is_symplectic_euler(sim):
    """From rest: v1 = dt a0 and x1 = x0 + dt v1 (the position uses the new velocity),
    for every particle the walls did not touch; state.a holds that step's a0."""
    dt = sim.params.time_step
    x0 = sim.state.by_id().x
    sim.step()
    s = sim.state.by_id()
    free = (x0[:, 0] > 0.05) & (x0[:, 1] > 0.05)  # away from the floor and the left wall
    np.testing.assert_allclose(s.v[free], dt * s.a[free], rtol=1e-15, atol=0)
    np.testing.assert_allclose(s.x[free], x0[free] + dt * s.v[free], rtol=0, atol=1e-16)  # one FMA at most


def test_run_until_lands_on_the_nearest_step(sim):
    dt = sim.params.time_step
    sim.run(until=0.01)
    assert sim.step_count == round(0.01 / dt)
    assert abs(sim.time - 0.01) <= 0.5 * dt
    sim.run(steps=7)
    assert sim.step_count == round(0.01 / dt) + 7


def test_callback_sees_every_step_and_false_stops(sim):
    seen = []
    sim.run(steps=10, callback=lambda s, st: seen.append((s.step_count, st.dt)))
    assert [k for k, _ in seen] == list(range(1, 11))
    calls = []

    def stop_at_three(s, st):
        calls.append(s.step_count)
        return False if len(calls) == 3 else None  # None (and anything but False) continues

    sim.run(until=1.0, callback=stop_at_three)
    assert calls == [11, 12, 13] and sim.step_count == 13


def test_reset_restores_the_initial_particles(sim):
    x0 = sim.state.by_id().x
    v0 = sim.state.by_id().v
    sim.params.viscosity = 7.0
    sim.run(steps=60)  # long enough to reorder (interval 25) and move everything
    assert not np.allclose(sim.state.by_id().x, x0)
    sim.reset()
    s = sim.state.by_id()
    np.testing.assert_array_equal(s.x, x0)  # exactly: rebuilt from the same scene and spacing
    np.testing.assert_array_equal(s.v, v0)
    assert sim.time == 0.0 and sim.step_count == 0
    assert sim.params.viscosity == 7.0  # parameters survive a reset


def test_reset_to_another_scene_and_dimension(sim):
    sim.reset(scene=sphfluid.scenes.load("dam-break", 3))
    assert sim.dim == 3 and sim.state.x.shape[1] == 3
    assert len(sim.params.gravity) == 3


def _radial(sim_x, center):
    return np.linalg.norm(sim_x - center, axis=1)


@pytest.mark.parametrize("sign", (+1, -1))
def test_interaction_pushes_and_pulls(sign):
    center = np.array([0.2, 0.4])  # inside the column, a metre from any free surface it could feel
    runs = {}
    for forcing in (0, sign):
        sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=DX, solver="muller2003")
        sim.set_interaction(center, forcing)
        x0 = sim.state.by_id().x
        sim.run(steps=50)  # 10 ms
        runs[forcing] = sim.state.by_id().x
    radius = sim.params.interaction_radius
    near = (_radial(x0, center) < 0.8 * radius) & (_radial(x0, center) > 0.2 * radius)
    assert near.sum() > 20
    moved_with = _radial(runs[sign], center)[near] - _radial(x0, center)[near]
    moved_without = _radial(runs[0], center)[near] - _radial(x0, center)[near]
    # push (+1): outward relative to the run without; pull (-1): inward. The forcing peaks at
    # 200 m/s^2 (default strength): over 10 ms that is ~mm of displacement, well above the
    # sub-mm motion of the undisturbed interior. Not every particle: the lattice rearranges
    # around the centre (the innermost ring squeezes between its neighbours), so the
    # displacement is checked on average and for the clear majority
    diff = (moved_with - moved_without) * sign
    assert np.mean(diff) > 1e-4
    assert np.median(diff) > 0 and np.mean(diff > 0) > 0.7
    # switching it off again: sign 0
    sim.set_interaction(center, 0)
    assert sim.forcing.sign == 0


def test_diagnostics(sim):
    sim.run(steps=3)
    d = sim.diagnostics()
    assert d["particles"] == sim.state.n and d["step"] == 3
    assert d["mass"] == pytest.approx(float(sim.state.mass.sum()), rel=1e-15)
    assert d["kinetic_energy"] == pytest.approx(sim.state.kinetic_energy(), rel=1e-15)
    speed = np.linalg.norm(sim.state.v, axis=1).max()
    assert d["max_speed"] == pytest.approx(speed, rel=1e-12)


def test_a_scene_without_particles_is_refused():
    from sphfluid.scenes import from_dict

    # a fluid block thinner than the spacing still gets one row, but one entirely inside an
    # obstacle gets none
    scene = from_dict({"dimension": 2, "domain": {"lower": [0.0, 0.0], "upper": [1.0, 1.0]},
                       "fluid": [{"shape": "box", "lower": [0.1, 0.1], "upper": [0.2, 0.2]}],
                       "obstacle": [{"shape": "box", "lower": [0.0, 0.0], "upper": [0.5, 0.5]}]}, source="x.toml")
    with pytest.raises(ValueError):
        sphfluid.Simulation(scene)
