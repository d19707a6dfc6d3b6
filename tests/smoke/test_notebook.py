"""Notebook helpers: Simulation.run(progress=True) shows a bar in simulated time, and
sphfluid.notebook.animate gives an inline animation of a simulation or a loaded run."""

from __future__ import annotations

import numpy as np
import pytest

import sphfluid
from sphfluid.io import render
from sphfluid.io.run import run_headless
from sphfluid.notebook import Animation, animate


def small_sim():
    return sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.05)


def test_run_with_progress_shows_a_bar_in_simulated_seconds(capsys):
    sim = small_sim()
    sim.run(until=0.05, progress=True)
    err = capsys.readouterr().err
    assert "0.05/0.05 s simulated" in err and "100%" in err
    assert sim.time == 0.05


def test_animate_a_simulation_one_picture_per_frame_time():
    pytest.importorskip("matplotlib")
    sim = small_sim()
    anim = animate(sim, until=0.2, frame_rate=20, backend="numpy")
    assert isinstance(anim, Animation)
    np.testing.assert_allclose(anim.times, [0.0, 0.05, 0.1, 0.15, 0.2], rtol=0, atol=1e-12)
    assert sim.time == 0.2
    # the last picture is the renderer's picture of the state the simulation is in now, coloured
    # on the scale of the start (fixed, as in a run's video)
    sim.video_speed_scale = render.speed_scale(small_sim())
    assert np.array_equal(anim.frames[-1], render.render_sim(sim, width=480, backend="numpy"))
    assert not np.array_equal(anim.frames[0], anim.frames[-1])  # the fluid moved
    html = anim._repr_html_()
    assert "<script" in html and html.count("data:image/png;base64") == 5


def test_animate_a_loaded_run_and_as_an_html5_video(tmp_path):
    from sphfluid.io import formats

    sim = small_sim()
    run_headless(sim, tmp_path / "r", end_time=0.1, frame_rate=30)
    run = sphfluid.load_run(tmp_path / "r")
    anim = animate(run, backend="numpy", format="mp4" if formats.available("mp4") else "jshtml")
    assert len(anim.frames) == 4 and anim.times[-1] == 0.1 and anim.fps == pytest.approx(30)
    if anim.format == "mp4":
        assert anim.html.startswith("<video") and "data:video/mp4;base64," in anim.html
    with pytest.raises(ValueError, match="max_frames"):
        animate(small_sim(), until=10.0, frame_rate=100)
