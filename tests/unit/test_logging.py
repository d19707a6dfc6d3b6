"""Logging: the ``sphfluid`` logger, ``--log-level``, and the run folder's ``run.log``.

Warnings of a run (time step clamped, the wall clamp acting, the stability guard tripping)
reach both stderr and run.log; INFO lines (start, checkpoints, end) reach run.log always and
stderr only with ``--log-level info``; a run log that cannot be written never prints
tracebacks over the run's output.
"""

from __future__ import annotations

import logging

import pytest

import sphfluid
from sphfluid import logs, solvers
from sphfluid.cli import main
from sphfluid.io import run as R
from sphfluid.solvers.muller2003 import Muller2003

COARSE = ["--set", "particle_spacing=0.03"]


def run_cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def lines_with(text: str, needle: str) -> list[str]:
    return [ln for ln in text.splitlines() if needle in ln]


def test_run_log_has_the_run_and_stderr_follows_the_log_level(capsys, tmp_path):
    rc, out, err = run_cli(capsys, "run", "dam-break", "--steps", 40, *COARSE, "--checkpoint-every", 20,
                           "--out", tmp_path / "a", "--quiet")
    assert rc == 0 and err == ""  # default level warning: a clean run says nothing on stderr
    log = (tmp_path / "a" / logs.RUN_LOG_FILE).read_text()
    assert len(lines_with(log, "INFO    sphfluid.run: run dam-break (2D, dfsph)")) == 1
    assert [ln.split("checkpoint at step ")[1].split(",")[0] for ln in lines_with(log, "checkpoint at step")] == \
        ["0", "20", "40"]
    assert len(lines_with(log, "INFO    sphfluid.run: completed: 40 steps")) == 1

    rc, out, err = run_cli(capsys, "run", "dam-break", "--steps", 40, *COARSE, "--out", tmp_path / "b",
                           "--quiet", "--log-level", "info")
    assert rc == 0
    assert lines_with(err, "sphfluid: checkpoint at step 0") and lines_with(err, "sphfluid: completed: 40 steps")
    assert "Traceback" not in err
    # main() leaves no handler behind
    assert not [h for h in logs.logger.handlers if getattr(h, "_sphfluid_cli", False)]


def test_log_level_is_validated(capsys):
    rc, _, err = run_cli(capsys, "run", "dam-break", "--log-level", "loud")
    assert rc == 2 and "--log-level" in err


@pytest.fixture
def unstable_args():
    return ["dam-break", "--solver", "muller2003", "--set", "pressure_constant=1e7", "--set", "time_step=1e-3",
            "--steps", 50]


def test_guard_warning_in_stderr_and_run_log(capsys, tmp_path, unstable_args):
    rc, _, err = run_cli(capsys, "run", *unstable_args, "--out", tmp_path / "r", "--quiet")
    assert rc == 3
    (warning,) = lines_with(err, "sphfluid: warning: the stability guard stopped the run")
    assert "pressure_constant" in warning and "time_step" in warning
    assert lines_with(err, "last_good_state.npz")
    log = (tmp_path / "r" / logs.RUN_LOG_FILE).read_text()
    (logged,) = lines_with(log, "WARNING sphfluid.run: the stability guard stopped the run")
    assert "pressure_constant" in logged

    # --log-level error: off stderr, still in run.log
    rc, _, err = run_cli(capsys, "run", *unstable_args, "--out", tmp_path / "q", "--quiet", "--log-level", "error")
    assert rc == 3 and "stability guard" not in err
    assert lines_with((tmp_path / "q" / logs.RUN_LOG_FILE).read_text(), "WARNING sphfluid.run: the stability guard")


class HalfStep(Muller2003):
    """muller2003 whose time step a stability limit halves, and whose wall clamp acts once."""

    name = "test-half-step"

    def time_step(self, state, params) -> float:
        return 0.5 * params.time_step

    def step(self, state, neighbors, params, dt, forcing):
        stats = super().step(state, neighbors, params, dt, forcing)
        stats.extra["clamped"] = 3 if state.step in (10, 11) else 0
        return stats


@pytest.fixture
def half_step_solver():
    solvers.register(HalfStep)  # muller2003's defaults come with it (params.declare_defaults)
    yield HalfStep.name
    solvers.unregister(HalfStep.name)


def test_time_step_clamped_and_wall_clamp_warn_once_in_both(capsys, tmp_path, half_step_solver):
    rc, _, err = run_cli(capsys, "run", "dam-break", "--solver", half_step_solver, "--steps", 30, *COARSE,
                         "--out", tmp_path / "r", "--quiet")
    assert rc == 0, err
    (clamped,) = lines_with(err, "sphfluid: warning: time step clamped")  # once, not every step
    assert "dt = 0.0001 s < time_step = 0.0002 s" in clamped
    (wall,) = lines_with(err, "sphfluid: warning: the last-resort wall clamp moved 3 particle(s)")
    log = (tmp_path / "r" / logs.RUN_LOG_FILE).read_text()
    assert len(lines_with(log, "WARNING sphfluid.run: time step clamped")) == 1
    assert lines_with(log, "INFO    sphfluid.run: time step clamped in 30 step(s)")
    assert lines_with(log, "wall clamp acted in 2 step(s) on 6 particle(s)")
    assert len(lines_with(log, "WARNING sphfluid.run: the last-resort wall clamp")) == 1


def test_api_runs_get_a_full_run_log_and_the_logger_is_left_as_it_was(tmp_path):
    assert logs.logger.level == logging.NOTSET  # as a library leaves it (main() restores it too)
    sim = sphfluid.Simulation.from_scene("dam-break", 2, particle_spacing=0.03)
    R.run_headless(sim, tmp_path / "r", steps=5)
    log = (tmp_path / "r" / logs.RUN_LOG_FILE).read_text()
    assert lines_with(log, "INFO    sphfluid.run: checkpoint at step 0")
    assert logs.logger.level == logging.NOTSET
    assert not [h for h in logs.logger.handlers if isinstance(h, logging.FileHandler)]


class BrokenStream:
    def write(self, text):
        raise OSError(28, "No space left on device")

    def flush(self):
        raise OSError(28, "No space left on device")


def test_a_run_log_that_cannot_be_written_prints_no_tracebacks(capsys, tmp_path):
    sim = sphfluid.Simulation.from_scene("dam-break", 2, particle_spacing=0.03)

    class BreakTheLog:
        def update(self, s):
            for h in logs.logger.handlers:
                if isinstance(h, logging.FileHandler):
                    h.stream = BrokenStream()

        def close(self):
            pass

    with logs.cli_logging("warning"):
        result = R.run_headless(sim, tmp_path / "r", steps=20, checkpoint_every=5, progress=BreakTheLog())
    assert result.status == R.COMPLETED
    _, err = capsys.readouterr()
    assert "Logging error" not in err and "Traceback" not in err, err
