"""The worked examples in examples/ run as a user runs them (a fresh process each), at reduced
lengths, and show what their docstrings promise."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sphfluid

ROOT = next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").exists())
EXAMPLES = ROOT / "examples"
# the examples import the sphfluid this test imports (a checkout's src/ or the installed one)
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(sphfluid.__file__).parents[1]),
                                                     os.environ.get("PYTHONPATH", "")]),
       "MPLBACKEND": "Agg"}


def run_example(name: str, *args, timeout=120) -> str:
    proc = subprocess.run([sys.executable, str(EXAMPLES / name), *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=ENV, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr
    return proc.stdout


def test_dam_break_probe(tmp_path):
    pytest.importorskip("matplotlib")
    out = run_example("dam_break_probe.py", "--out", tmp_path, "--time", 0.6)
    assert "completed" in out and (tmp_path / "dam_break_probe.png").stat().st_size > 5000
    with open(tmp_path / "probe.csv") as fh:
        rows = list(csv.DictReader(fh))
    t = np.array([float(r["time_s"]) for r in rows])
    p = np.array([float(r["probe_pressure_Pa"]) for r in rows])
    # the scene's [[probe]] sampled at every step, from t = 0 to the end time exactly
    assert t[0] == 0.0 and np.all(np.diff(t) > 0) and t[-1] == pytest.approx(0.6, abs=1e-12) and len(t) > 100
    # Martin & Moyce 1952 (a = 0.4 m): the front is at x = 3.2 a = 1.28 m at t = 0.25 s, short of the
    # probe on the wall at 1.6 m; by 0.5 s it has reached the wall and loads it (tens of kPa is rho v^2
    # at ~4 m/s)
    assert np.all(np.isnan(p[t <= 0.25]))
    assert np.all(np.isfinite(p[t >= 0.5])) and np.nanmax(p) > 1000.0


def test_muller2003_sensitivity_sweep(tmp_path):
    pytest.importorskip("dask.distributed")
    out = run_example("muller2003_sensitivity.py", "--out", tmp_path / "s", timeout=240)
    assert "9 case(s) run" in out
    import pandas as pd

    table = pd.read_csv(tmp_path / "s" / "results.csv")
    assert len(table) == 9 and table["stable"].all()
    spacing = table.pivot(index="pressure_constant", columns="rest_density", values="mean_spacing")
    # the thesis' finding: a stiffer fluid settles wider, a denser rest state packs closer
    assert (np.diff(spacing.to_numpy(), axis=0) > 0).all(), spacing
    assert (np.diff(spacing.to_numpy(), axis=1) < 0).all(), spacing
    again = run_example("muller2003_sensitivity.py", "--out", tmp_path / "s", timeout=240)
    assert "0 case(s) run, 9 found finished" in again  # resumable


def test_animate_drop(tmp_path):
    pytest.importorskip("matplotlib")
    out = run_example("animate_drop.py", "--out", tmp_path, "--until", 0.3)
    html = (tmp_path / "drop.html").read_text()
    assert "<Animation: 6 frames" in out  # 0.1 s to 0.3 s at 25 per second: 0.1, 0.14, ..., 0.3
    assert html.count("data:image/png;base64") == 6
