"""The real window, driven by the Dear ImGui Test Engine (engine_driver.py), under Xvfb.

One subprocess runs every engine test in one window (about a minute on two cores with
Mesa's software OpenGL); each pytest test below asserts on one engine test's result.
The benchmark and window-screenshot paths of ``sphfluid.viewer.main`` run too.
"""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).parent
DRIVER = HERE / "engine_driver.py"


def _engine_test_names() -> list[str]:
    # loaded by path: independent of pytest's import mode and of sys.path
    spec = importlib.util.spec_from_file_location("sphfluid_viewer_engine_driver", DRIVER)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.TEST_NAMES


TEST_NAMES = _engine_test_names()


@pytest.fixture(scope="module")
def engine_results(window_env, tmp_path_factory):
    out = tmp_path_factory.mktemp("viewer-engine")
    results = out / "results.json"
    proc = subprocess.run([sys.executable, str(DRIVER), str(results), str(out)], env=window_env,
                          capture_output=True, text=True, timeout=900)
    tail = (proc.stdout[-3000:] + "\n" + proc.stderr[-3000:]).strip()
    assert proc.returncode == 0, f"the viewer window exited with {proc.returncode}:\n{tail}"
    assert results.exists(), f"no results written:\n{tail}"
    return json.loads(results.read_text())


@pytest.mark.parametrize("name", TEST_NAMES)
def test_engine(engine_results, name):
    r = engine_results[name]
    report = "\n".join(r["failures"]) + ("\n--- engine log ---\n" + r.get("log", "") if r.get("engine_error") else "")
    assert not r["failures"], report
    assert r["status"] == "success" and not r.get("engine_error"), f"engine status {r['status']}:\n{report}"


def _run_main(args, env, timeout=300):
    code = "import sys; from sphfluid.viewer import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", code, *args], env=env, capture_output=True, text=True,
                          timeout=timeout)


def _figure(out: str, row: str) -> float:
    """The median (ms) on a row of the benchmark report."""
    match = re.search(rf"^\s*{row}\s+median\s+([0-9.]+) ms", out, re.MULTILINE)
    assert match, f"no {row} row in:\n{out}"
    return float(match.group(1))


def test_benchmark_frames_prints_statistics(window_env):
    proc = _run_main(["dam-break", "--benchmark-frames", "20", "--substeps", "1"], window_env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = proc.stdout
    for word in ("frame", "simulation", "drawing", "idle", "median", "p95", "5000 particles", "unpaced"):
        assert word in out, out
    frame, sim, draw = _figure(out, "frame"), _figure(out, "simulation"), _figure(out, "drawing")
    assert frame > 0 and sim > 0 and draw > 0 and _figure(out, "idle") == 0.0
    if "CPU per frame" in out:  # Linux: CPU time split by thread
        assert re.search(r"simulation [0-9.]+ ms, drawing [0-9.]+ ms", out), out


def test_benchmark_with_frame_pacing_and_gl_points(window_env):
    # --max-fps 30: no frame starts sooner than 1/30 s after the last; the wait is idle time,
    # not drawing. --particle-renderer gl: the GL point sprites, which GPUs get, also work here.
    # muller2003: its cheap fixed steps leave idle time in every frame even on a loaded machine
    # (dfsph's 1-substep frames failed the idle check twice in full-suite runs, never alone)
    proc = _run_main(["dam-break", "--solver", "muller2003", "--benchmark-frames", "20", "--substeps", "1",
                      "--max-fps", "30", "--particle-renderer", "gl"], window_env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = proc.stdout
    assert "paced at 30 fps" in out, out
    # the schedule keeps the mean rate on 30 fps (1 % for timer jitter: sleep() wakes late,
    # never early); one frame's start may come early after a late one, so not each interval
    mean_fps = float(re.search(r"\(mean ([0-9.]+)\)", out).group(1))
    assert mean_fps <= 30.3, out
    assert _figure(out, "idle") > 0, out


def test_window_screenshot_and_set(window_env, tmp_path):
    png = tmp_path / "window.png"
    proc = _run_main(["dam-break", "--set", "viscosity=3", "--set", "gravity=0,-5", "--exit-after-frames", "12",
                      "--window-screenshot", str(png), "--window-size", "1000", "640"], window_env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    assert img.shape[:2] == (640, 1000)
    blue = (img[..., 2] > img[..., 0] + 40) & (img[..., 2] > 90)
    assert blue.sum() > 2000, "the window screenshot shows blue water"


def test_bad_input_exit_code(window_env):
    proc = _run_main(["no-such-scene"], window_env)
    assert proc.returncode == 2 and "no-such-scene" in proc.stderr
    proc = _run_main(["dam-break", "--set", "viscosity=-1"], window_env)
    assert proc.returncode == 2 and "viscosity" in proc.stderr
