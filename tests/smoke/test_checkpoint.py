"""Checkpoints and `sphfluid resume`: a run stopped at any moment (SIGKILL, Ctrl-C, a full
disk) and resumed ends bitwise in the state of a run that was never stopped, with the same
frame sequence, and the frames written before the stop are intact.

Three layers:
* in-process: capture -> write -> read -> restore reproduces the continuation bitwise for
  every registered solver, and a restore that sorts the particles by id does not (the
  comparison can fail);
* real processes (``python -m sphfluid``, SPHFLUID_THREADS=2 so the threaded passes run
  at a fixed thread count; 2178 particles, above parallel.SERIAL_BELOW): SIGKILL at two
  different moments and SIGINT, each resumed and compared with one uninterrupted run;
* failures: a checkpoint that cannot be written (disk full) is a one-line error with exit
  1, the previous checkpoint and every frame stay intact and the run resumes from it.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import sphfluid
from sphfluid import solvers
from sphfluid.cli import main
from sphfluid.io import checkpoint as C
from sphfluid.io import formats as F
from sphfluid.io import run as R

# --- in-process: capture / restore ------------------------------------------------------

SPACING = {2: 0.03, 3: 0.08}


def make_sim(solver: str, dim: int = 2) -> sphfluid.Simulation:
    return sphfluid.Simulation.from_scene("dam-break", dim=dim, solver=solver, particle_spacing=SPACING[dim])


def checkpoint_roundtrip(sim, tmp_path: Path) -> sphfluid.Simulation:
    path = C.write(C.capture(sim, run={"note": "test"}), tmp_path / C.CHECKPOINT_FILE)
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name], "a temporary was left behind"
    return C.restore(C.read(path))


@pytest.mark.parametrize("solver", solvers.names())
@pytest.mark.parametrize("at_step", [0, 25, 37])  # 25: the step right after a reorder (interval 25)
def test_restore_continues_bitwise(solver, at_step, tmp_path):
    straight = make_sim(solver)
    stopped = make_sim(solver)
    assert straight.params.reorder_interval == 25
    stopped.run(steps=at_step)
    restored = checkpoint_roundtrip(stopped, tmp_path)
    assert C.same_state(restored, stopped) == []
    assert restored.built_rest_density == stopped.built_rest_density
    assert float(restored.time).hex() == float(stopped.time).hex()
    # 60 more steps cross two reorders (at 50 and 75)
    stopped.run(steps=60)
    restored.run(steps=60)
    straight.run(steps=at_step + 60)
    assert C.same_state(restored, straight) == []
    assert C.same_state(stopped, straight) == []
    assert restored.diagnostics() == straight.diagnostics()


def test_restore_continues_bitwise_in_3d(tmp_path):
    straight, stopped = make_sim("muller2003", 3), make_sim("muller2003", 3)
    stopped.run(steps=30)
    restored = checkpoint_roundtrip(stopped, tmp_path)
    restored.run(steps=25)
    straight.run(steps=55)
    assert C.same_state(restored, straight) == []


def test_restoring_in_id_order_is_detected(tmp_path):
    """Negative control: the particle order is part of the state. Sorting it by id on
    restore (as the frames are) changes the neighbour summation order and so the bits."""
    straight, stopped = make_sim("muller2003"), make_sim("muller2003")
    stopped.run(steps=37)
    assert not np.array_equal(stopped.state.id, np.arange(stopped.state.n)), "no reorder happened"
    restored = checkpoint_roundtrip(stopped, tmp_path)
    restored.state = restored.state.by_id()
    restored.run(steps=60)
    straight.run(steps=97)
    assert C.same_state(restored, straight) != []


def test_restore_keeps_solver_fields_rng_and_stats(tmp_path):
    sim = make_sim("muller2003")
    sim.run(steps=5)
    sim.state.add_field("tag")[:] = sim.state.id * 0.5  # a solver-owned field, in memory order
    sim.set_interaction((0.2, 0.3), -1)
    np.random.seed(7)
    np.random.random(3)
    expected_next = np.random.get_state()
    restored = checkpoint_roundtrip(sim, tmp_path)
    np.testing.assert_array_equal(restored.state.extra["tag"], sim.state.extra["tag"])
    assert restored.forcing == sim.forcing
    assert restored.last_stats == sim.last_stats
    np.random.seed(1)  # restore must put the global RNG back
    C._restore_rng(restored, C.read(tmp_path / C.CHECKPOINT_FILE))
    assert np.array_equal(np.random.get_state()[1], expected_next[1])


def test_unreadable_or_foreign_checkpoints_are_clear_errors(tmp_path):
    with pytest.raises(C.CheckpointError, match="no checkpoint"):
        C.read(tmp_path / "absent.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    with pytest.raises(C.CheckpointError, match="not a sphfluid checkpoint"):
        C.read(tmp_path / "junk.npz")
    sim = make_sim("muller2003")
    ck = C.capture(sim)
    ck.meta["version"] = C.VERSION + 1
    C.write(ck, tmp_path / "future.npz")
    with pytest.raises(C.CheckpointError, match="newer"):
        C.read(tmp_path / "future.npz")


def test_a_failed_checkpoint_write_keeps_the_previous_one(tmp_path, monkeypatch):
    sim = make_sim("muller2003")
    sim.run(steps=3)
    path = C.write(C.capture(sim), tmp_path / C.CHECKPOINT_FILE)
    before = path.read_bytes()
    sim.run(steps=3)

    def full(fh, **arrays):
        fh.write(b"half a checkpoint")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(C.np, "savez", full)
    with pytest.raises(F.OutputError) as exc:
        C.write(C.capture(sim), path)
    monkeypatch.undo()
    assert "ENOSPC" in exc.value.reason and exc.value.path == path
    assert path.read_bytes() == before
    assert C.read(path).step == 3
    assert [p.name for p in tmp_path.iterdir()] == [C.CHECKPOINT_FILE]


# --- real processes: SIGKILL, SIGINT ------------------------------------------------------

STEPS = 3000
RUN_ARGS = ["dam-break", "--steps", str(STEPS), "--set", "particle_spacing=0.012", "--frame-rate", "60"]
ENV = {**os.environ, "SPHFLUID_THREADS": "2"}


def sphfluid_cmd(*argv) -> list[str]:
    return [sys.executable, "-m", "sphfluid", *map(str, argv)]


def run_process(*argv, timeout=180) -> subprocess.CompletedProcess:
    return subprocess.run(sphfluid_cmd(*argv), capture_output=True, text=True, timeout=timeout, env=ENV)


def checkpoint_step(run_dir: Path) -> int:
    """Step of the committed checkpoint, -1 if none yet (the file is always complete: renamed)."""
    try:
        with np.load(run_dir / C.CHECKPOINT_FILE) as z:
            return int(z["step"])
    except (OSError, ValueError, KeyError, EOFError):
        return -1


def start_and_wait(out: Path, min_step: int, *extra) -> subprocess.Popen:
    """Start a run and return once its checkpoint is at ``min_step`` or later."""
    proc = subprocess.Popen(sphfluid_cmd("run", *RUN_ARGS, "--out", out, "--quiet", *extra), env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while checkpoint_step(out) < min_step:
        if proc.poll() is not None:
            raise AssertionError(f"the run ended before step {min_step}: {proc.communicate()}")
        assert time.monotonic() < deadline, "no checkpoint appeared"
        time.sleep(0.02)
    return proc


def frame_arrays(path: Path) -> dict[str, bytes]:
    with np.load(path) as z:
        return {k: z[k].tobytes() for k in z.files}


def frame_files(run_dir: Path) -> list[Path]:
    return sorted((run_dir / "frames").glob("frame_*.npz"))


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """One uninterrupted run (default checkpoint settings: start, every 60 s, end)."""
    out = tmp_path_factory.mktemp("reference") / "run"
    proc = run_process("run", *RUN_ARGS, "--out", out, "--quiet")
    assert proc.returncode == 0, proc.stderr
    return out


def assert_same_run(run_dir: Path, reference: Path) -> None:
    """Same frames (count and every array bitwise) and the same final state in memory order."""
    ours, theirs = frame_files(run_dir), frame_files(reference)
    assert [p.name for p in ours] == [p.name for p in theirs]
    for a, b in zip(ours, theirs):
        assert frame_arrays(a) == frame_arrays(b), f"{a.name} differs from the uninterrupted run's"
    final, expected = C.read(run_dir / C.CHECKPOINT_FILE), C.read(reference / C.CHECKPOINT_FILE)
    assert final.step == expected.step == STEPS
    assert float(final.time).hex() == float(expected.time).hex()
    assert list(final.fields) == list(expected.fields)
    for name in expected.fields:
        assert final.fields[name].tobytes() == expected.fields[name].tobytes(), name
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["steps"] == STEPS and summary["resumes"] >= 1
    assert summary["frames"] == len(theirs)
    assert not [p for p in run_dir.rglob("*") if ".tmp-" in p.name]


def assert_frames_intact(frames_at_stop: dict[str, dict[str, bytes]], reference: Path) -> None:
    """Every frame on disk when the run stopped reads back and is the uninterrupted run's frame."""
    assert frames_at_stop, "no frames were written before the stop"
    for name, arrays in frames_at_stop.items():
        assert arrays == frame_arrays(reference / "frames" / name), name


@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL is POSIX")
@pytest.mark.parametrize("moment", ["early", "late-mid-checkpoint"])
def test_sigkill_then_resume_equals_an_uninterrupted_run(reference, tmp_path, moment):
    out = tmp_path / "run"
    if moment == "early":
        # checkpoints every 200 steps; killed somewhere between two of them
        proc = start_and_wait(out, 400, "--checkpoint-every", "200")
        time.sleep(0.15)
    else:
        # a checkpoint every 5 steps (each one fsynced): the kill lands in or near a write
        proc = start_and_wait(out, 600, "--checkpoint-every", "5")
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    stopped_at = checkpoint_step(out)
    assert 0 < stopped_at < STEPS
    assert json.loads((out / "summary.json").read_text())["status"] == "running"
    frames_at_kill = {p.name: frame_arrays(p) for p in frame_files(out)}
    assert_frames_intact(frames_at_kill, reference)

    resumed = run_process("resume", out, "--checkpoint-every", "0", "--checkpoint-seconds", "0")
    assert resumed.returncode == 0, resumed.stderr
    assert "Traceback" not in resumed.stderr
    assert f"from step {stopped_at}" in resumed.stdout
    assert_same_run(out, reference)
    log = (out / "run.log").read_text()
    assert log.count("INFO    sphfluid.run: run dam-break") == 1 and f"resume {out}" in log


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process is POSIX")
def test_ctrl_c_writes_a_checkpoint_and_resume_completes_the_run(reference, tmp_path):
    out = tmp_path / "run"
    proc = start_and_wait(out, 600, "--checkpoint-every", "300")
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert "sphfluid resume" in stderr
    ck = C.read(out / C.CHECKPOINT_FILE)
    assert ck.run["status"] == "interrupted"
    assert 600 <= ck.step < STEPS
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["diagnostics"]["step"] == ck.step
    frames = frame_files(out)
    with np.load(frames[-1]) as last:  # the state it stopped in is the last frame, as before
        assert int(last["step"]) == ck.step
    # every scheduled frame before the stop is the uninterrupted run's
    assert_frames_intact({p.name: frame_arrays(p) for p in frames[:ck.run["frames_written"]]}, reference)

    resumed = run_process("resume", out)
    assert resumed.returncode == 0, resumed.stderr
    assert_same_run(out, reference)  # the extra end-of-interruption frame was replaced in sequence

    again = run_process("resume", out)  # a completed run: nothing to do, nothing rewritten
    assert again.returncode == 0, again.stderr
    assert "completed" in again.stdout
    assert_same_run(out, reference)


# --- failures -----------------------------------------------------------------------------

def run_cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def one_error_line(err: str) -> str:
    assert "Traceback" not in err and "Logging error" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("sphfluid: error: "), err
    return lines[0]


def test_full_disk_at_a_checkpoint_is_one_line_exit_1_and_resumable(capsys, tmp_path, monkeypatch):
    # muller2003's fixed step: a frame every 50 steps at 100 frames/s
    args = ["dam-break", "--solver", "muller2003", "--steps", 400, "--set", "particle_spacing=0.03", "--frame-rate",
            "100"]
    rc, _, err = run_cli(capsys, "run", *args, "--out", tmp_path / "reference", "--quiet")
    assert rc == 0, err

    real_savez = np.savez
    calls = {"n": 0}

    def savez(fh, *a, **kw):  # frames use np.savez too: only the checkpoint's third write fails
        if C.CHECKPOINT_FILE in str(getattr(fh, "name", fh)):
            calls["n"] += 1
            if calls["n"] == 3:
                fh.write(b"half a checkpoint")
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real_savez(fh, *a, **kw)

    out = tmp_path / "run"
    monkeypatch.setattr(np, "savez", savez)
    rc, _, err = run_cli(capsys, "run", *args, "--out", out, "--checkpoint-every", 100)
    monkeypatch.undo()
    assert rc == 1
    line = one_error_line(err)
    assert str(out / C.CHECKPOINT_FILE) in line and "ENOSPC" in line
    assert json.loads((out / "summary.json").read_text())["status"] == "failed"
    assert C.read(out / C.CHECKPOINT_FILE).step == 100  # the second one (steps 0, 100) is intact
    frames = frame_files(out)
    assert [p.name for p in frames] == [f"frame_{k:05d}.npz" for k in range(5)]  # steps 0, 50, ..., 200
    for p in frames:  # earlier frames intact and the reference's
        assert frame_arrays(p) == frame_arrays(tmp_path / "reference" / "frames" / p.name)
    assert not [p for p in out.rglob("*") if ".tmp-" in p.name]
    assert "ENOSPC" in (out / "run.log").read_text()

    rc, stdout, err = run_cli(capsys, "resume", out)  # the disk has room again
    assert rc == 0, err
    assert "from step 100" in stdout
    ref, ours = C.read(tmp_path / "reference" / C.CHECKPOINT_FILE), C.read(out / C.CHECKPOINT_FILE)
    assert ours.step == ref.step == 400
    assert all(ours.fields[k].tobytes() == ref.fields[k].tobytes() for k in ref.fields)
    reference_frames = frame_files(tmp_path / "reference")
    assert [p.name for p in frame_files(out)] == [p.name for p in reference_frames]
    for p in reference_frames:
        assert frame_arrays(out / "frames" / p.name) == frame_arrays(p), p.name


def test_unwritable_output_folder_is_a_clear_message_and_nonzero_exit(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("a file where the run folder's parent should be")
    proc = run_process("run", "dam-break", "--steps", 5, "--set", "particle_spacing=0.05", "--out", blocker / "run")
    assert proc.returncode != 0
    line = one_error_line(proc.stderr)
    assert str(blocker / "run") in line and "Not a directory" in line


def test_unwritable_run_log_is_an_output_error(tmp_path):
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / "run.log").mkdir()  # something that is not a writable file where run.log goes
    sim = make_sim("muller2003")
    with pytest.raises(F.OutputError) as exc:
        R.run_headless(sim, R.RunFolder(folder), steps=3)
    assert exc.value.path == folder / "run.log"


def test_resume_refuses_what_it_cannot_continue(capsys, tmp_path):
    rc, _, err = run_cli(capsys, "resume", tmp_path / "nothing")
    assert rc == 2 and "no such run folder" in one_error_line(err)

    unstable = tmp_path / "unstable"
    rc, _, err = run_cli(capsys, "run", "dam-break", "--solver", "muller2003", "--set", "pressure_constant=1e7",
                         "--set", "time_step=1e-3", "--steps", 50, "--out", unstable, "--quiet")
    assert rc == 3, err
    rc, _, err = run_cli(capsys, "resume", unstable)
    assert rc == 2 and "stability guard" in one_error_line(err)

    empty = tmp_path / "before-first-checkpoint"
    empty.mkdir()
    (empty / "summary.json").write_text('{"status": "running"}')
    rc, _, err = run_cli(capsys, "resume", empty)
    assert rc == 2 and "before its first checkpoint" in one_error_line(err)

    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / C.CHECKPOINT_FILE).write_bytes(b"garbage")
    rc, _, err = run_cli(capsys, "resume", broken)
    assert rc == 2 and "not a sphfluid checkpoint" in one_error_line(err)


def test_resume_removes_stale_temporaries(capsys, tmp_path):
    out = tmp_path / "run"
    rc, _, err = run_cli(capsys, "run", "dam-break", "--steps", 60, "--set", "particle_spacing=0.03",
                         "--checkpoint-every", 20, "--out", out, "--quiet")
    assert rc == 0, err
    # what a SIGKILL during a checkpoint and a frame write leaves: committed files untouched
    stale = [out / f".{C.CHECKPOINT_FILE}.tmp-99999.npz", out / "frames" / ".frame_00001.npz.tmp-99999.npz"]
    for p in stale:
        p.write_bytes(b"half")
    ck = C.read(out / C.CHECKPOINT_FILE)
    ck.run.update(status="running")
    C.write(ck, out / C.CHECKPOINT_FILE)
    rc, _, err = run_cli(capsys, "resume", out, "--quiet")
    assert rc == 0, err
    assert not any(p.exists() for p in stale)
