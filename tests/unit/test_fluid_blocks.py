"""Fluid blocks that cross the domain or overlap an obstacle are clipped with a warning, the same
in the CLI, the API and the viewer's rebuild; the guard never blames the time step for an overlap."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from sphfluid import Simulation, UnstableSimulation, scenes
from sphfluid.cli import main

CROSSING = """
dimension = 2
end_time = 0.05
[domain]
lower = [0.0, 0.0]
upper = [1.0, 1.0]
[[fluid]]
shape = "box"
lower = [0.8, 0.0]
upper = [1.5, 0.3]
[parameters]
particle_spacing = 0.03
"""


def test_a_block_across_the_wall_is_clipped_off_the_wall():
    sim = Simulation(scenes.loads(CROSSING, source="c.toml"))
    dx = 0.03
    # the centred lattice of [0.8, 1.5] at dx = 0.03 has a column at x = 1.0, on the wall itself
    assert sim.geometry.signed_distance(sim.state.x).min() >= 0.5 * dx * (1 - 1e-6)
    assert len(sim.build_warnings) == 1
    w = sim.build_warnings[0]
    assert w.startswith("fluid[0]: ") and "particles dropped" in w and "0.5 m past the upper x wall" in w


def test_the_cli_warns_once_and_runs(tmp_path, capsys):
    f = tmp_path / "c.toml"
    f.write_text(CROSSING)
    rc = main(["run", str(f), "--steps", "3", "--out", str(tmp_path / "r"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 0, err
    warns = [ln for ln in err.splitlines() if "particles dropped" in ln]
    assert len(warns) == 1 and warns[0].startswith("sphfluid: warning: ") and str(f) in warns[0]


def test_the_api_logs_the_same_warning(caplog):
    with caplog.at_level(logging.WARNING, logger="sphfluid"):
        Simulation(scenes.loads(CROSSING, source="c.toml"))
    assert any("fluid[0]" in r.getMessage() and "dropped" in r.getMessage() for r in caplog.records)


def test_the_viewer_rebuild_clips_and_shows_the_notice():
    from sphfluid.viewer.controller import ViewerController

    c = ViewerController(Simulation(scenes.loads(CROSSING, source="c.toml")))
    c.reset()
    assert c.notice is not None and "particles dropped" in c.notice
    assert c.sim.geometry.signed_distance(c.sim.state.x).min() >= 0.015 * (1 - 1e-6)


def test_a_block_overlapping_an_obstacle_is_clipped():
    text = CROSSING.replace("lower = [0.8, 0.0]\nupper = [1.5, 0.3]", "lower = [0.0, 0.0]\nupper = [0.6, 0.6]") + \
        '[[obstacle]]\nshape = "circle"\ncenter = [0.3, 0.3]\nradius = 0.1\n'
    text = text.replace("[parameters]", "[[obstacle]]\nshape = \"box\"\nlower = [0.5, 0.0]\nupper = [0.7, 0.1]\n"
                                        "[parameters]")
    sim = Simulation(scenes.loads(text, source="o.toml"))
    assert sim.geometry.signed_distance(sim.state.x).min() >= 0.015 * (1 - 1e-6)
    assert "inside an obstacle" in sim.build_warnings[0]


def test_a_block_inside_the_domain_gives_no_warning():
    assert Simulation.from_scene("dam-break", particle_spacing=0.04).build_warnings == []


def test_overlapping_blocks_on_different_lattices_do_not_stack():
    text = CROSSING.replace("lower = [0.8, 0.0]\nupper = [1.5, 0.3]", "lower = [0.0, 0.0]\nupper = [0.4, 0.4]") + \
        '[[fluid]]\nshape = "box"\nlower = [0.215, 0.0]\nupper = [0.6, 0.3]\n'
    sc = scenes.loads(text, source="t.toml")
    from sphfluid.scenes.sampling import sample_fluid
    from scipy.spatial import cKDTree

    x, _ = sample_fluid(sc, 0.03)
    d, _ = cKDTree(x).query(x, k=2)
    assert d[:, 1].min() >= 0.5 * 0.03 * (1 - 1e-6)


def test_the_guard_blames_the_placement_not_the_time_step(capsys):
    sim = Simulation.from_scene("dam-break", particle_spacing=0.04)
    # pile a tenth of the particles onto one spot against the wall, as an unclipped block did
    k = sim.state.n // 10
    sim.state.x[:k] = [0.0005, 0.02]
    sim.solver.update_neighbors(sim.grid, sim.state, sim.params)
    with pytest.raises(UnstableSimulation) as exc:
        for _ in range(5):
            sim.step()
    msg = str(exc.value)
    assert exc.value.step == 0
    assert "initial placement overlaps" in msg and "time_step" not in msg  # no dt advice of any kind
    assert np.all(sim.state.x[:k] == [0.0005, 0.02])  # the last good state: the initial one
