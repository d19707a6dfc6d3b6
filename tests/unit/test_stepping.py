"""Steps land exactly on frame times and end times; shortening a step does not throttle the next one.

The expected times are the schedule's own definition (frame k at k / frame_rate, the run's
end time), independent of the stepping code.
"""

from __future__ import annotations

import glob

import numpy as np
import pytest

import sphfluid
from sphfluid.io.run import run_headless
from sphfluid.simulation import landing_step


@pytest.mark.parametrize("solver", ["dfsph", "wcsph", "muller2003"])
def test_frames_land_on_k_over_frame_rate_and_the_run_on_its_end_time(solver, tmp_path):
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver=solver, particle_spacing=0.05)
    end, rate = 0.2, 30.0
    result = run_headless(sim, tmp_path / "r", end_time=end, frame_rate=rate)
    times = [float(np.load(p)["time"]) for p in sorted(glob.glob(str(tmp_path / "r" / "frames" / "*.npz")))]
    assert len(times) == 7
    # to round-off: 1e-12 s is ~1e4 ulp of 0.2 s and a million times below the 1e-4 s-scale steps
    np.testing.assert_allclose(times, np.arange(7) / rate, rtol=0, atol=1e-12)
    assert times[-1] == end and sim.time == end and result.summary["simulated_time"] == end


def test_run_until_ends_at_that_time():
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.05)
    sim.run(until=0.05)
    assert sim.time == 0.05
    sim.run(until=0.05)  # already there: no step
    assert sim.time == 0.05


def test_a_fixed_step_is_shortened_only_to_land():
    """muller2003's fixed time_step: full steps, then at most two shorter ones before the stop."""
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver="muller2003", particle_spacing=0.05)
    dts = []
    sim.run(until=0.0105, callback=lambda s, st: dts.append(st.dt))
    full = sim.params.time_step
    assert sim.time == 0.0105
    assert all(dt == full for dt in dts[:-2]) and all(0 < dt < full for dt in dts[-2:]), dts[-4:]
    assert min(dts) >= 0.5 * full  # no sliver of a step


def test_landing_step_rules():
    assert landing_step(0.0, 0.1, until=1.0) == (0.1, False)
    assert landing_step(0.95, 0.1, until=1.0) == (pytest.approx(0.05), True)
    dt, land = landing_step(0.85, 0.1, until=1.0)  # 0.15 left: two steps of 0.075, not 0.1 + 0.05
    assert dt == pytest.approx(0.075) and not land
    assert landing_step(0.85, 0.1, until=1.0, even=False) == (0.1, False)  # full steps, then what remains
    assert landing_step(0.0, 0.1, max_dt=0.01) == (0.01, False)
    assert landing_step(1.0, 0.1, until=1.0) == (0.1, False)  # already there: an ordinary step


def test_a_shortened_step_does_not_throttle_the_next(tmp_path):
    """The adaptive solvers' ramp grows each step at most 1.5 times the last: it must grow from
    the step the solver chose, not from one shortened to land on a frame."""
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver="wcsph", particle_spacing=0.05)
    sim.run(steps=40)  # past the start-up ramp
    free = sim.solver.time_step(sim.state, sim.params)
    tiny = 0.01 * free
    sim.step(max_dt=tiny)
    assert sim.last_stats.dt == tiny
    after = sim.solver.time_step(sim.state, sim.params)
    assert after > 10 * tiny, (after, free)  # 1.5 x tiny without the fix
    assert after == pytest.approx(free, rel=0.2)  # the flow barely changed in a hundredth of a step
