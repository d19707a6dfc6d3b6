"""The command line and run folders: every built-in scene runs, bad input is one line and exit 2,
an unstable run exits 3 with its last good state, Ctrl-C exits 130, listings work.

Most runs call ``main([...])`` in-process; a few go through ``python -m sphfluid`` to check
the real process's exit code and stderr.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import sphfluid
from sphfluid import scenes
from sphfluid.cli import main
from sphfluid.params import Params, all_parameters
from sphfluid.scenes.sampling import sample_fluid

STEPS = 20
#: 3D smoke runs use a coarser lattice (about 1/3 of the particles) to stay quick on 2 cores
COARSEN_3D = 1.5


def run_cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def run_process(*argv, timeout=120):
    return subprocess.run([sys.executable, "-m", "sphfluid", *map(str, argv)], capture_output=True, text=True,
                          timeout=timeout)


def read_summary(run_dir: Path) -> dict:
    return json.loads((run_dir / "summary.json").read_text())


def frames(run_dir: Path) -> list[Path]:
    return sorted((run_dir / "frames").glob("frame_*.npz"))


def assert_one_error_line(err: str, *needles: str) -> None:
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("sphfluid: error: "), err
    for needle in needles:
        assert needle in lines[0], (needle, err)


# --- every built-in scene, both dimensions ---------------------------------------------

@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("name", scenes.names())
def test_builtin_scene_runs(capsys, tmp_path, name, dim):
    assert scenes.builtin_path(name, dim).exists(), f"the library has no {name}.{dim}d.toml"
    scene = scenes.load(name, dim)
    spacing = Params(dim, scene.parameters).particle_spacing * (COARSEN_3D if dim == 3 else 1.0)
    expected = sample_fluid(scene, spacing)[0].shape[0]
    out = tmp_path / "run"
    rc, stdout, err = run_cli(capsys, "run", name, "--dim", dim, "--steps", STEPS, "--set",
                              f"particle_spacing={spacing!r}", "--out", out)
    assert rc == 0, err
    assert str(out) in stdout

    summary = read_summary(out)
    assert summary["status"] == "completed"
    assert summary["scene"] == name and summary["dim"] == dim and summary["solver"] == scene.solver
    assert summary["particles"] == expected > 0
    assert summary["steps"] == STEPS
    assert summary["diagnostics"]["step"] == STEPS
    assert summary["particle_steps_per_second"] > 0
    assert np.isfinite(summary["diagnostics"]["kinetic_energy"])

    written = frames(out)
    assert len(written) == summary["frames"] >= 2  # the initial state and the end state
    first, last = np.load(written[0]), np.load(written[-1])
    assert int(first["step"]) == 0 and int(last["step"]) == STEPS
    assert first["x"].shape == (expected, dim) and last["x"].shape == (expected, dim)
    assert np.all(np.isfinite(last["x"])) and np.all(np.isfinite(last["v"]))

    resolved = scenes.load_file(out / "scene.toml")
    assert resolved.dim == dim and resolved.name == name
    assert resolved.parameters["particle_spacing"] == spacing


# --- the resolved scene reproduces the run ---------------------------------------------

def test_resolved_scene_reloads_with_the_same_parameters(capsys, tmp_path):
    sets = ["viscosity=2.5", "gravity=0.5,-5", "restitution=0.25", "reorder_interval=10"]
    argv = ["run", "dam-break", "--steps", STEPS, "--out", tmp_path / "a"]
    for s in sets:
        argv += ["--set", s]
    rc, _, err = run_cli(capsys, *argv)
    assert rc == 0, err

    expected = Params(2, scenes.load("dam-break", 2).parameters)
    for s in sets:
        expected.set_from_text(s)
    resolved = scenes.load_file(tmp_path / "a" / "scene.toml")
    # every parameter is written out, not just the overrides
    assert set(resolved.parameters) == {p.name for p in all_parameters()}
    assert Params(2, resolved.parameters).as_dict() == expected.as_dict()
    assert resolved.parameters["gravity"] == (0.5, -5.0)

    # rerunning the resolved file takes the same steps to the same state
    rc, _, err = run_cli(capsys, "run", tmp_path / "a" / "scene.toml", "--out", tmp_path / "b")
    assert rc == 0, err
    a, b = read_summary(tmp_path / "a"), read_summary(tmp_path / "b")
    assert b["steps"] == a["steps"] == STEPS
    xa, xb = np.load(frames(tmp_path / "a")[-1])["x"], np.load(frames(tmp_path / "b")[-1])["x"]
    np.testing.assert_allclose(xb, xa, rtol=0, atol=1e-12)


def test_frames_follow_the_frame_rate_in_simulated_time(capsys, tmp_path):
    # dt = 2e-4 s, 250 frames/s: a frame every 20 steps, t = 0, 0.004, ..., 0.02
    rc, _, err = run_cli(capsys, "run", "dam-break", "--solver", "muller2003", "--time", "0.02", "--frame-rate",
                         "250", "--set", "time_step=2e-4", "--out", tmp_path / "r")
    assert rc == 0, err
    written = frames(tmp_path / "r")
    times = [float(np.load(f)["time"]) for f in written]
    np.testing.assert_allclose(times, np.arange(6) * 0.004, atol=1e-9)
    assert [int(np.load(f)["step"]) for f in written] == [0, 20, 40, 60, 80, 100]
    summary = read_summary(tmp_path / "r")
    assert summary["steps"] == 100 and summary["frames"] == 6
    assert abs(summary["simulated_time"] - 0.02) < 1e-9


# --- bad scene files: one line, the file and the key, exit 2 ---------------------------

VALID = """\
dimension = 2
end_time = 0.1
[domain]
lower = [0.0, 0.0]
upper = [1.0, 1.0]
[[fluid]]
shape = "box"
lower = [0.0, 0.0]
upper = [0.2, 0.2]
"""

BROKEN = {
    "syntax error": ("dimension = 2\n[domain\nlower = [0.0, 0.0]\n", "(syntax)"),
    "missing dimension": (VALID.replace("dimension = 2\n", ""), "dimension"),
    "dimension 4": (VALID.replace("dimension = 2", "dimension = 4"), "dimension"),
    "unknown top-level key": (VALID.replace("end_time = 0.1", "end_tme = 0.1"), "end_tme"),
    "unknown parameter": (VALID + "[parameters]\nviscosty = 1.0\n", "parameters.viscosty"),
    "out-of-range parameter": (VALID + "[parameters]\npressure_constant = -5.0\n", "parameters.pressure_constant"),
    "wrong vector length": (VALID.replace("lower = [0.0, 0.0]\nupper = [1.0, 1.0]",
                                          "lower = [0.0, 0.0, 0.0]\nupper = [1.0, 1.0]"), "domain.lower"),
    "unknown fluid shape": (VALID.replace('shape = "box"', 'shape = "blob"'), "fluid[0].shape"),
    "missing radius": (VALID.replace('shape = "box"\nlower = [0.0, 0.0]\nupper = [0.2, 0.2]',
                                     'shape = "circle"\ncenter = [0.5, 0.5]'), "fluid[0].radius"),
    "non-convex polygon": (VALID + '[[obstacle]]\nshape = "polygon"\n'
                                   'vertices = [[0.5, 0.5], [0.7, 0.5], [0.6, 0.55], [0.7, 0.7], [0.5, 0.7]]\n',
                           "obstacle[0].vertices"),
    "3D shape in 2D": (VALID + '[[obstacle]]\nshape = "sphere"\ncenter = [0.5, 0.5]\nradius = 0.1\n',
                       "obstacle[0].shape"),
    "unknown solver": ('solver = "sph9000"\n' + VALID, "solver"),
    "probe outside the domain": (VALID + '[[probe]]\npoint = [0.5, 1.2]\nquantity = "pressure"\n', "probe[0].point"),
    "gauge point of the wrong length": (VALID + '[[gauge]]\nstart = [0.5, 0.0, 0.0]\nend = [0.5, 1.0]\n',
                                        "gauge[0].start"),
}


def test_the_valid_base_scene_runs(capsys, tmp_path):
    """The broken files below differ from this one only by their fault."""
    path = tmp_path / "ok.toml"
    path.write_text(VALID)
    rc, _, err = run_cli(capsys, "run", path, "--steps", 2, "--out", tmp_path / "run")
    assert rc == 0, err


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_scene_file_error_is_one_line_and_exit_2(capsys, tmp_path, case):
    text, key = BROKEN[case]
    path = tmp_path / "broken.toml"
    path.write_text(text)
    rc, out, err = run_cli(capsys, "run", path, "--steps", 2, "--out", tmp_path / "run")
    assert rc == 2
    assert_one_error_line(err, str(path), f": {key}: ")
    assert not (tmp_path / "run").exists()  # bad input leaves no run folder


def test_missing_file_and_dimension_mismatch(capsys, tmp_path):
    missing = tmp_path / "nope.toml"
    rc, _, err = run_cli(capsys, "run", missing, "--steps", 2, "--out", tmp_path / "r1")
    assert rc == 2
    assert_one_error_line(err, str(missing), "(file)", "no such file")

    ok = tmp_path / "ok.toml"
    ok.write_text(VALID)
    rc, _, err = run_cli(capsys, "run", ok, "--dim", 3, "--steps", 2, "--out", tmp_path / "r2")
    assert rc == 2
    assert_one_error_line(err, str(ok), ": dimension: ")

    rc, _, err = run_cli(capsys, "run", "no-such-scene", "--steps", 2, "--out", tmp_path / "r3")
    assert rc == 2
    assert_one_error_line(err, "no-such-scene", "dam-break")


@pytest.mark.parametrize("case", ["syntax error", "unknown parameter", "non-convex polygon"])
def test_scene_file_error_in_a_real_process(tmp_path, case):
    text, key = BROKEN[case]
    path = tmp_path / "broken.toml"
    path.write_text(text)
    proc = run_process("run", path, "--steps", 2, "--out", tmp_path / "run")
    assert proc.returncode == 2, proc.stderr
    assert_one_error_line(proc.stderr, str(path), f": {key}: ")


def test_missing_file_in_a_real_process(tmp_path):
    missing = tmp_path / "missing.toml"
    proc = run_process("run", missing, "--out", tmp_path / "run")
    assert proc.returncode == 2
    assert_one_error_line(proc.stderr, str(missing), "(file)")


# --- bad command-line values -----------------------------------------------------------

@pytest.mark.parametrize("assignment, key", [
    ("viscosty=1", "viscosty"),                # unknown
    ("pressure_constant=1e9", "pressure_constant"),  # out of range
    ("time_step=fast", "time_step"),           # not a number
    ("gravity=0,-9.81,0", "gravity"),          # 3 components in 2D
    ("viscosity", "viscosity"),                # no '='
])
def test_set_errors_exit_2(capsys, tmp_path, assignment, key):
    rc, _, err = run_cli(capsys, "run", "dam-break", "--set", assignment, "--steps", 2, "--out", tmp_path / "r")
    assert rc == 2
    assert_one_error_line(err, "--set", key)
    assert not (tmp_path / "r").exists()


def test_unknown_solver_format_and_used_out_dir_exit_2(capsys, tmp_path):
    rc, _, err = run_cli(capsys, "run", "dam-break", "--solver", "sph9000", "--steps", 2, "--out", tmp_path / "a")
    assert rc == 2
    assert_one_error_line(err, "--solver", "sph9000", "muller2003")

    rc, _, err = run_cli(capsys, "run", "dam-break", "--format", "bogus", "--steps", 2, "--out", tmp_path / "b")
    assert rc == 2
    assert_one_error_line(err, "--format", "bogus", "npz")

    used = tmp_path / "used"
    used.mkdir()
    (used / "keep.txt").write_text("mine")
    rc, _, err = run_cli(capsys, "run", "dam-break", "--steps", 2, "--out", used)
    assert rc == 2
    assert_one_error_line(err, str(used), "--out", "not empty")
    assert sorted(p.name for p in used.iterdir()) == ["keep.txt"]


def test_usage_errors_exit_2(capsys):
    assert run_cli(capsys, "run", "dam-break", "--time", "1", "--steps", "5")[0] == 2  # exclusive
    assert run_cli(capsys, "run", "dam-break", "--steps", "-1")[0] == 2
    assert run_cli(capsys, "run", "dam-break", "--steps", "0")[0] == 2
    assert run_cli(capsys, "run", "dam-break", "--dim", "4")[0] == 2
    assert run_cli(capsys, "run", "dam-break", "--frame-rate", "0")[0] == 2
    assert run_cli(capsys)[0] == 2  # no command


# --- the stability guard ---------------------------------------------------------------

def test_unstable_run_exits_3_with_the_last_good_state(capsys, tmp_path):
    out = tmp_path / "r"
    rc, stdout, err = run_cli(capsys, "run", "dam-break", "--solver", "muller2003", "--set", "pressure_constant=1e7",
                              "--set", "time_step=1e-3", "--steps", 50, "--out", out)
    assert rc == 3
    assert "Traceback" not in err
    assert "pressure_constant" in err and "time_step" in err
    assert str(out / "last_good_state.npz") in err
    assert str(out) in stdout

    summary = read_summary(out)
    assert summary["status"] == "unstable"
    assert "pressure_constant" in summary["message"] and "time_step" in summary["message"]
    assert summary["last_good_state"] == "last_good_state.npz"

    good = np.load(out / "last_good_state.npz")
    for name in ("x", "v", "rho", "p", "mass"):
        assert np.all(np.isfinite(good[name])), name
    assert good["x"].shape == (summary["particles"], 2)
    assert int(good["step"]) == summary["diagnostics"]["step"]
    # the last frame is that same state
    last = np.load(frames(out)[-1])
    assert int(last["step"]) == int(good["step"])
    np.testing.assert_array_equal(last["x"], good["x"])


def test_unstable_run_in_a_real_process(tmp_path):
    proc = run_process("run", "dam-break", "--solver", "muller2003", "--set", "pressure_constant=1e7",
                       "--set", "time_step=1e-3", "--steps", 50, "--out", tmp_path / "r")
    assert proc.returncode == 3, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "pressure_constant" in proc.stderr and "time_step" in proc.stderr
    assert (tmp_path / "r" / "last_good_state.npz").exists()


# --- Ctrl-C ----------------------------------------------------------------------------

@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child process is POSIX")
def test_ctrl_c_stops_cleanly_with_exit_130(tmp_path):
    out = tmp_path / "r"
    proc = subprocess.Popen([sys.executable, "-m", "sphfluid", "run", "dam-break", "--time", "1000", "--out", out],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not (out / "frames" / "frame_00000.npz").exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "the run never wrote its first frame"
            time.sleep(0.05)
        time.sleep(0.5)  # let it take some steps
        proc.send_signal(signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    summary = read_summary(out)
    assert summary["status"] == "interrupted"
    assert summary["steps"] > 0
    last = np.load(frames(out)[-1])
    assert int(last["step"]) == summary["diagnostics"]["step"]


# --- output on a non-terminal, listings, version ---------------------------------------

def test_no_progress_bar_off_a_terminal_and_quiet_prints_only_the_folder(capsys, tmp_path):
    rc, out, err = run_cli(capsys, "run", "dam-break", "--steps", 5, "--out", tmp_path / "a")
    assert rc == 0
    assert "%|" not in err and "particle-steps/s" not in err  # tqdm stays off when stderr is no terminal
    assert "run folder: " + str(tmp_path / "a") in out

    rc, out, err = run_cli(capsys, "run", "dam-break", "--steps", 5, "--quiet", "--out", tmp_path / "b")
    assert rc == 0
    assert out.strip() == str(tmp_path / "b") and err == ""


def test_default_run_folder_name(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc, out, err = run_cli(capsys, "run", "dam-break", "--steps", 2, "--quiet")
    assert rc == 0, err
    folder = Path(out.strip())
    assert folder.parent == Path("runs")
    assert folder.name.startswith("dam-break-2d-")
    stamp = folder.name[len("dam-break-2d-"):]
    assert len(stamp) == len("YYYYmmdd-HHMMSS") and stamp[8] == "-" and stamp.replace("-", "").isdigit()
    assert (tmp_path / folder / "summary.json").exists()


def test_scenes_lists_every_builtin(capsys):
    rc, out, _ = run_cli(capsys, "scenes")
    assert rc == 0
    lines = out.splitlines()
    for name, description in scenes.describe():
        assert any(ln.startswith(name + " ") and description in ln for ln in lines), name


def test_params_table(capsys):
    rc, out, _ = run_cli(capsys, "params")
    assert rc == 0
    for p in all_parameters():
        assert p.name in out
    rc, out, _ = run_cli(capsys, "params", "--markdown", "--solver", "muller2003")
    assert rc == 0
    assert out.startswith("| name | symbol | unit | default | range | meaning |")
    assert "`pressure_constant`" in out
    rc, _, err = run_cli(capsys, "params", "--solver", "nope")
    assert rc == 2
    assert_one_error_line(err, "--solver", "nope")


def test_version(capsys):
    rc, out, _ = run_cli(capsys, "--version")
    assert rc == 0
    assert sphfluid.__version__ in out


# --- bench helpers (no targets here: they are machine properties, see benchmarks/) -------

def test_bench_builds_the_asked_particle_count_with_a_stable_time_step():
    from sphfluid.bench import throughput as bench

    sim = bench.build(2, 3000)
    assert abs(sim.state.n / 3000 - 1) <= bench.COUNT_TOLERANCE
    assert sim.params.smoothing_ratio == 2.0
    assert sim.params.time_step == pytest.approx(sim.suggested_time_step(safety=1.0))
    rows = [{"dim": 2, "particles": 1000, "step_time": 1.0}, {"dim": 2, "particles": 10000, "step_time": 13.0}]
    (lc,) = bench.linear_cost(rows)
    assert lc["target"] == pytest.approx(12.0) and lc["step_time_ratio"] == 13.0 and not lc["passed"]


def test_bench_throughput_reports_the_median_of_its_windows():
    """Each window is a fresh run of the same start; the row's figure (and verdict) is the median
    window's, and every window's figure is kept."""
    from sphfluid.bench import throughput as bench

    row = bench.measure_throughput(2, 2000, min_wall=0.0, min_steps=3, repeats=3)
    assert len(row["windows"]) == 3
    assert row["particle_steps_per_second"] == sorted(row["windows"])[1]
    assert row["steps"] >= 3
    assert row["particle_steps_per_second"] == pytest.approx(row["particles"] * row["steps"] / row["wall"])
    assert row["passed"] == (row["particle_steps_per_second"] >= bench.THROUGHPUT_TARGET[2])
