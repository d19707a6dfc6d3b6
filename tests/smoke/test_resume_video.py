"""A video of a run interrupted (Ctrl-C) and resumed is the uninterrupted run's, frame for frame.

The colour scale of the rendered outputs is fixed at a run's start; it is carried in the
checkpoint, so the resumed part is not coloured by the speeds at the resume.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

import numpy as np
import pytest

import sphfluid
from sphfluid.io import checkpoint as C
from sphfluid.io import formats as F
from sphfluid.io import render
from sphfluid.io.run import resume_headless, run_headless

END, STOP = 0.6, 0.4


def make_sim():
    return sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.05)


class CtrlCAt:
    """A progress sink that sends this process SIGINT once the run passes ``time`` (what Ctrl-C does)."""

    def __init__(self, time):
        self.time, self.sent = time, False

    def update(self, sim) -> None:
        if not self.sent and sim.time >= self.time:
            self.sent = True
            os.kill(os.getpid(), signal.SIGINT)

    def close(self) -> None:
        pass


@pytest.mark.skipif(not F.available("mp4") or sys.platform == "win32", reason="needs imageio-ffmpeg and SIGINT")
@pytest.mark.skipif(threading.current_thread() is not threading.main_thread(), reason="signals: main thread only")
def test_a_resumed_video_equals_the_uninterrupted_one(tmp_path):
    import imageio.v3 as iio

    ref = run_headless(make_sim(), tmp_path / "ref", end_time=END, formats=["mp4"])
    assert ref.status == "completed"
    cut = run_headless(make_sim(), tmp_path / "cut", end_time=END, formats=["mp4"], progress=CtrlCAt(STOP))
    assert cut.status == "interrupted"
    # the test can fail: at the resume the fluid is fast enough that a scale taken from it differs
    restored = C.restore(C.read(tmp_path / "cut" / C.CHECKPOINT_FILE))
    assert render.speed_scale(restored) != pytest.approx(render.speed_scale(make_sim()), rel=0.05)
    done = resume_headless(tmp_path / "cut")
    assert done.status == "completed"
    a = iio.imread(tmp_path / "ref" / "movie.mp4", index=None)
    b = iio.imread(tmp_path / "cut" / "movie.mp4", index=None)
    assert a.shape == b.shape and a.shape[0] == round(END * 30) + 1
    for k in range(a.shape[0]):
        assert np.array_equal(a[k], b[k]), f"frame {k} differs"
