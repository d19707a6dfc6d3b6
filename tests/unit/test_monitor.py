"""Warnings a user must see on the console (and in run.log), once each: the time step cut by one
runaway particle, and a solver's broken premise (wcsph's expected_max_speed, its density variation)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

import sphfluid
from sphfluid.cli import main
from sphfluid.solvers.wcsph import WCSPH

COARSE = {"particle_spacing": 0.05}


def warnings_of(caplog, text):
    return [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING and text in r.getMessage()]


def test_a_runaway_particle_that_cuts_the_time_step_is_named_once(caplog):
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver="dfsph", **COARSE)
    slot = 7
    sim.state.v[slot] = [1e6, 0.0]
    pid = int(sim.state.id[slot])
    with caplog.at_level(logging.WARNING, logger="sphfluid"):
        for _ in range(3):
            sim.step()
    (msg,) = warnings_of(caplog, "cuts the time step")
    assert f"particle id {pid} moves at 1e+06 m/s" in msg
    assert sim.last_stats.dt < 1e-7  # the clamp really acted: cfl h / 1e6 m/s
    assert "time_step = " in msg and "cfl_number" in msg


def test_ordinary_flows_do_not_warn(caplog):
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver="wcsph", expected_max_speed=14.0, **COARSE)
    with caplog.at_level(logging.WARNING, logger="sphfluid"):
        sim.run(until=0.15)
    assert not [r for r in caplog.records if r.levelno >= logging.WARNING], caplog.text


def test_wcsph_faster_than_expected_max_speed_says_so_once(caplog):
    # expected_max_speed 0.5 m/s: the column falls faster within 0.1 s, and the sound speed
    # (5 m/s) is far too low to hold 0.8 m of water within 3 x density_variation
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver="wcsph", expected_max_speed=0.5, **COARSE)
    top = []
    with caplog.at_level(logging.WARNING, logger="sphfluid"):
        sim.run(until=0.15, callback=lambda s, st: top.append(st.max_speed))
    (speed,) = warnings_of(caplog, "expected_max_speed = 0.5 m/s")
    assert "set expected_max_speed = " in speed
    advised = float(speed.split("set expected_max_speed = ")[1].split()[0])
    first = next(v for v in top if v > 0.5)
    assert advised == pytest.approx(1.5 * first, rel=1e-2)  # 1.5 x the largest speed when it passed
    (density,) = warnings_of(caplog, "density_variation = 0.01")
    compressed = float(density.split("compressed by ")[1].split()[0]) / 100
    assert compressed > 3 * 0.01
    assert "expected_max_speed" in density


def test_the_premise_lookup_is_generic(caplog):
    """Any solver with premise_speed / premise_density_variation is watched (overriding the base class's None)."""

    class Strict(WCSPH):
        name = "strict-test"
        premise_parameter = "my_speed"

        def premise_speed(self, params):
            return 0.05

        def premise_density_variation(self, params):
            return None

    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver="wcsph", **COARSE)
    sim.solver.__class__ = Strict
    with caplog.at_level(logging.WARNING, logger="sphfluid"):
        sim.run(until=0.05)
    (msg,) = warnings_of(caplog, "passed my_speed = 0.05 m/s")
    assert "set my_speed = " in msg and not warnings_of(caplog, "compressed by")


def test_the_cli_prints_the_premise_warning_and_run_log_keeps_it(capsys, tmp_path):
    rc = main(["run", "dam-break", "--solver", "wcsph", "--set", "expected_max_speed=0.5", "--set",
               "particle_spacing=0.05", "--time", "0.1", "--out", str(tmp_path / "r"), "--quiet"])
    _, err = capsys.readouterr()
    assert rc == 0, err
    lines = [ln for ln in err.splitlines() if "expected_max_speed = 0.5 m/s" in ln]
    assert len(lines) == 1 and lines[0].startswith("sphfluid: warning: the flow's largest speed")
    log = (tmp_path / "r" / "run.log").read_text()
    assert log.count("WARNING sphfluid.monitor: the flow's largest speed, ") == 1
    # the flow kept accelerating after the warning: the end of the run gives the run's maximum
    (grew,) = [ln for ln in err.splitlines() if "largest speed grew to" in ln]
    top = float(grew.split("grew to ")[1].split()[0])
    assert top > 0.5 * 1.5 and f"set expected_max_speed = {1.5 * top:.3g}" in grew
    assert log.count("largest speed grew to") == 1
    with np.load(tmp_path / "r" / "frames" / "frame_00003.npz") as z:
        assert float(z["time"]) == 0.1  # and --time 0.1 ends at 0.1
