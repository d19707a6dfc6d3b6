"""The viewer's model without a window: stepping, the guard, reset recovery, parameters."""

from __future__ import annotations

import numpy as np
import pytest

import sphfluid
from sphfluid.viewer.controller import STABLE_AFTER_STEPS, FrameClock, ViewerController


@pytest.fixture
def controller():
    # the thesis' solver: its guard names pressure_constant and time_step (the cases below)
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.02, solver="muller2003")
    return ViewerController(sim, "dam-break", substeps=3)


def test_fixed_substeps_per_frame_are_reproducible():
    runs = []
    for _ in range(2):
        sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.02)
        c = ViewerController(sim, "dam-break", substeps=3)
        for _ in range(4):
            assert c.advance() == 3
        runs.append(sim.state.by_id().x)
    assert sim.step_count == 12
    np.testing.assert_array_equal(runs[0], runs[1])


def test_pause_step_run(controller):
    c = controller
    c.pause()
    assert c.advance() == 0
    assert c.step_once() == 1 and c.sim.step_count == 1 and c.paused
    c.run()
    assert c.advance() == 3


def test_guard_pauses_with_message_and_reset_recovers(controller):
    c = controller
    c.advance()
    k = c.sim.params.pressure_constant
    assert c.set_parameter("pressure_constant", 1e8)
    c.advance()
    assert c.paused and c.error and "pressure_constant" in c.error
    assert np.isfinite(c.sim.state.x).all()
    assert c.advance() == 0  # stays stopped until reset
    c.reset()
    assert c.error is None and not c.paused
    assert c.sim.params.pressure_constant == k and "pressure_constant" in c.notice
    assert c.advance() == 3 and c.error is None


def test_reset_keeps_values_that_ran_stably(controller):
    c = controller
    c.set_parameter("viscosity", 20.0)
    while c.sim.step_count < STABLE_AFTER_STEPS + 10:
        c.advance()
    c.set_parameter("time_step", 1e-2)
    c.advance()
    assert c.error and "time_step" in c.error
    c.reset()
    assert c.sim.params.viscosity == 20.0  # survived long enough: kept
    assert c.sim.params.time_step == pytest.approx(2e-4)


def test_reset_keeps_a_new_rest_density_the_rebuild_cures(controller):
    c = controller
    c.advance()
    c.set_parameter("rest_density", 1e5)
    c.advance()
    assert c.error and "rest_density" in c.error
    c.reset()
    assert c.sim.params.rest_density == 1e5 and c.error is None
    for _ in range(10):
        c.advance()
    assert c.error is None


def test_rebuild_parameters_wait_for_reset(controller):
    c = controller
    n = c.sim.state.n
    assert c.set_parameter("particle_spacing", 0.03)
    assert c.sim.state.n == n and c.value("particle_spacing") == 0.03
    c.reset()
    assert c.sim.state.n < n and not c.pending


def test_rejected_value_is_a_notice_not_a_crash(controller):
    assert not controller.set_parameter("viscosity", -1.0)
    assert "viscosity" in controller.notice


def test_switch_scene_dimension_solver(controller):
    c = controller
    gen = c.scene_generation
    assert c.switch_dim(3) and c.dim == 3 and c.sim.state.x.shape[1] == 3
    assert c.scene_generation == gen + 1
    assert c.switch_scene("drop") and c.scene_name == "drop"
    assert c.switch_solver(sphfluid.solvers.names()[0])
    assert not c.switch_scene("no-such-scene") and "no-such-scene" in c.notice


def test_interaction_reaches_the_simulation(controller):
    c = controller
    c.set_interaction([0.2, 0.3], +1)
    assert c.sim.forcing.sign == 1 and c.sim.forcing.center[:2] == (0.2, 0.3)
    c.set_interaction(None, 0)
    assert c.sim.forcing.sign == 0


def test_colour_values_and_auto_range(controller):
    c = controller
    for _ in range(3):
        c.advance()
    for q in ("speed", "density", "pressure"):
        c.set_quantity(q)
        values, (lo, hi) = c.color_values()
        assert values.shape == (c.sim.state.n,) and values.dtype == np.float32
        assert lo <= values.min() + 1e-6 and hi >= values.max() - 1e-6 * max(1, abs(values.max()))
    c.set_quantity("speed")
    assert c.display.colormap == "water"


def test_frame_clock_summary():
    clock = FrameClock()
    t = 0.0
    for _ in range(30):
        clock.frame_started(t)
        clock.add_sim(0.010, 1)
        clock.add_particles(0.002)
        t += 0.030
    s = clock.summary(skip=5)
    assert s["frames"] == 24
    assert s["frame_median_ms"] == pytest.approx(30.0)
    assert s["sim_median_ms"] == pytest.approx(10.0) and s["draw_median_ms"] == pytest.approx(20.0)
    assert s["draw_share"] == pytest.approx(2 / 3)


def test_switching_solver_gives_it_its_own_defaults_and_keeps_what_was_set():
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.05)  # dfsph, the default
    c = ViewerController(sim, "dam-break", substeps=2)
    assert (sim.params.time_step, sim.params.viscosity) == (2e-3, 1e-3)
    assert c.set_parameter("gravity", (0.0, -5.0))
    assert c.switch_solver("muller2003")
    p = c.sim.params
    # the thesis' solver is stable only with its own step and viscosity: a dfsph value would blow it up
    assert (p.time_step, p.viscosity, p.gravity) == (2e-4, 10.0, (0.0, -5.0))
    assert c.advance() == 2 and c.error is None
    c.reset_parameters()
    assert c.switch_solver("dfsph") and c.sim.params.time_step == 2e-3  # defaults stay defaults after a reset


SENSOR_SCENE = """\
dimension = 2
solver = "dfsph"
[domain]
lower = [0.0, 0.0]
upper = [0.4, 0.4]
[[fluid]]
shape = "box"
lower = [0.0, 0.0]
upper = [0.4, 0.1]
[parameters]
particle_spacing = 0.02
[[probe]]
name = "floor"
point = [0.2, 0.0]
quantity = ["pressure", "velocity"]
[[probe]]
name = "air"
point = [0.2, 0.35]
quantity = "density"
[[gauge]]
name = "h1"
start = [0.2, 0.0]
end = [0.2, 0.4]
rate = 10.0
"""


def test_probe_and_gauge_series_are_exposed_and_bounded():
    from sphfluid.scenes import loads

    sim = sphfluid.Simulation(loads(SENSOR_SCENE, source="sensors.toml"))
    c = ViewerController(sim, substeps=2)
    c.sensor_history.capacity = 5  # a small bound, to see it hold
    c._rebuilt()
    for _ in range(8):
        c.advance()
    h = c.sensor_history
    assert len(h) == 5 and all(len(b) == 5 for b in h.values)  # one sample per frame, the oldest dropped
    series = {name: (unit, v) for name, unit, v in h.series()}
    assert list(series) == ["floor_pressure_Pa", "floor_velocity_x_m/s", "floor_velocity_y_m/s", "air_density_kg/m^3",
                            "h1_level_m"]
    assert series["floor_pressure_Pa"][0] == "Pa" and series["h1_level_m"][0] == "m"
    np.testing.assert_allclose(h.times()[-1], sim.time)
    # the newest sample is the state on screen; the gauge is sampled every frame, whatever its file rate
    assert series["floor_pressure_Pa"][1][-1] == sim.probe([[0.2, 0.0]], "pressure")[0]
    assert series["h1_level_m"][1][-1] == sim.water_level([[[0.2, 0.0], [0.2, 0.4]]])[0]
    assert abs(series["h1_level_m"][1][-1] - 0.1) < 0.02  # still water, 0.1 m deep (lattice spacing 0.02 m)
    assert np.all(np.isnan(series["air_density_kg/m^3"][1]))
    assert h.markers() == [("probe", "floor", ((0.2, 0.0),)), ("probe", "air", ((0.2, 0.35),)),
                           ("gauge", "h1", ((0.2, 0.0), (0.2, 0.4)))]
    groups = c.figures.get(c)["plot_sensors"]
    assert set(groups) == {"Pa", "m/s", "kg/m^3", "m"} and len(groups["m/s"][1]) == 2
    assert groups["Pa"][0].shape == (5,)
    # a built-in scene has no sensors: nothing sampled, nothing marked
    assert c.switch_scene("dam-break")
    c.advance()
    assert c.sensor_history.series() == [] and c.sensor_history.markers() == []
