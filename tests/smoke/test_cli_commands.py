"""Every subcommand through ``sphfluid.cli.main``, including ``start`` (the main job of ./run.sh).

``start`` runs without a display, as on a server: a short headless dam break (``--time``)
that must leave an MP4 which decodes (imageio) with one picture per frame and a ParaView
series (.pvd naming every .vtu). The others run their smallest useful case: run, resume (a
run interrupted by Ctrl-C mid-way, resumed to the end state of one never stopped), scenes,
params, bench (one tiny size), view (no display: a short message, no traceback, in a child
process since a window library may abort), sweep (one case on a one-worker LocalCluster)
and validate (the case list, a bad case, and the arguments it forwards).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import sphfluid
from sphfluid.cli import main
from sphfluid.io import checkpoint as C


def run_cli(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return rc, out, err


def no_display(monkeypatch):
    for name in ("DISPLAY", "WAYLAND_DISPLAY"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(sys, "platform", "linux")  # cli._display_available asks the platform first


# --- start ------------------------------------------------------------------------------------

def test_start_without_a_display_writes_a_video_and_a_paraview_series(capsys, tmp_path, monkeypatch):
    pytest.importorskip("imageio")
    from sphfluid.io import formats as F

    if not (F.available("mp4") and F.available("vtk")):
        pytest.skip("start writes mp4 and vtk; their packages are not installed")
    import imageio.v2 as imageio

    no_display(monkeypatch)
    out = tmp_path / "start"
    rc, stdout, err = run_cli(capsys, "start", "--time", 0.1, "--out", out)
    assert rc == 0, err
    assert "no display found" in err
    video, pvd = out / "movie.mp4", out / "vtk" / "particles.pvd"
    assert f"video: {video}" in stdout and str(pvd) in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "completed" and summary["scene"] == "dam-break" and summary["dim"] == 2
    assert summary["simulated_time"] >= 0.1
    # frames at t = 0, 1/30, 2/30 and the end state (>= 3/30 = 0.1 s: also the one due there)
    assert summary["frame_rate"] == 30.0
    n_frames = 4
    npz = sorted((out / "frames").glob("frame_*.npz"))
    assert len(npz) == n_frames
    # the video: it decodes, one picture per frame, and the fluid moved between first and last
    with imageio.get_reader(video) as reader:
        pictures = [np.asarray(p) for p in reader]
    assert len(pictures) == n_frames
    assert pictures[0].ndim == 3 and pictures[0].shape[2] == 3 and pictures[0].shape[0] > 100
    assert np.abs(pictures[0].astype(int) - pictures[-1].astype(int)).mean() > 0.5
    # the ParaView series: every frame listed in time order, every .vtu there, the particle count in each
    root = ET.parse(pvd).getroot()
    sets = [(float(d.get("timestep")), d.get("file")) for d in root.iter("DataSet")]
    assert [name for _, name in sets] == [f"frame_{k:05d}.vtu" for k in range(n_frames)]
    assert [t for t, _ in sets] == sorted(t for t, _ in sets) and sets[0][0] == 0.0
    assert sets[-1][0] == pytest.approx(summary["simulated_time"], rel=1e-12)
    for _, name in sets:
        piece = ET.parse(out / "vtk" / name).getroot().find("./UnstructuredGrid/Piece")
        assert int(piece.get("NumberOfPoints")) == summary["particles"]


def test_start_rejects_a_non_positive_time(capsys):
    rc, _, err = run_cli(capsys, "start", "--time", "0")
    assert rc == 2 and "--time" in err


# --- run and resume -----------------------------------------------------------------------------

RUN = ["dam-break", "--solver", "muller2003", "--steps", 40, "--set", "particle_spacing=0.04", "--quiet"]


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to itself is POSIX")
def test_run_interrupted_then_resumed_ends_where_an_uninterrupted_run_does(capsys, tmp_path, monkeypatch):
    rc, _, err = run_cli(capsys, "run", *RUN, "--out", tmp_path / "straight")
    assert rc == 0, err
    real_step = sphfluid.Simulation.step

    def step(self, *args, **kwargs):  # Ctrl-C during step 26: the run stops after it, on a consistent state
        if self.step_count == 25:
            os.kill(os.getpid(), signal.SIGINT)
        return real_step(self, *args, **kwargs)

    monkeypatch.setattr(sphfluid.Simulation, "step", step)
    rc, _, _ = run_cli(capsys, "run", *RUN, "--out", tmp_path / "stopped")
    monkeypatch.undo()
    assert rc == 130
    stopped = json.loads((tmp_path / "stopped" / "summary.json").read_text())
    assert stopped["status"] == "interrupted" and stopped["steps"] == 26
    rc, stdout, err = run_cli(capsys, "resume", tmp_path / "stopped")
    assert rc == 0, err
    assert "from step 26" in stdout
    a, b = C.read(tmp_path / "straight" / C.CHECKPOINT_FILE), C.read(tmp_path / "stopped" / C.CHECKPOINT_FILE)
    assert a.step == b.step == 40
    assert all(a.fields[k].tobytes() == b.fields[k].tobytes() for k in a.fields)
    # resuming a completed run does nothing and says so
    rc, stdout, _ = run_cli(capsys, "resume", tmp_path / "stopped")
    assert rc == 0 and "completed" in stdout
    rc, _, err = run_cli(capsys, "resume", tmp_path / "nothing-here")
    assert rc == 2 and err.startswith("sphfluid: error: ")


# --- listings -------------------------------------------------------------------------------------

def test_scenes_and_params(capsys):
    rc, out, _ = run_cli(capsys, "scenes")
    assert rc == 0
    for name in sphfluid.scenes.names():
        assert any(line.startswith(name + " ") and "[2D, 3D]" in line for line in out.splitlines()), name
    rc, out, _ = run_cli(capsys, "params", "--solver", "muller2003")
    assert rc == 0
    row = next(line for line in out.splitlines() if line.startswith("viscosity "))
    assert " 10 " in row  # muller2003's own default, 10 Pa s
    assert "dfsph_max_density_tolerance" not in out  # another solver's parameter


# --- bench --------------------------------------------------------------------------------------------

def test_bench_tiny(capsys, tmp_path):
    report = tmp_path / "bench.json"
    rc, out, err = run_cli(capsys, "bench", "--quick", "--dim", "2", "--sizes", "500", "--repeats", "1",
                           "--json", report)
    assert rc == 0, err
    figures = json.loads(report.read_text())
    (row,) = figures["throughput"]
    assert "error" not in row, row["error"]
    assert row["dim"] == 2 and row["particles"] > 0 and row["steps"] > 0
    assert row["particle_steps_per_second"] == pytest.approx(row["particles"] * row["steps"] / row["wall"])
    assert all(r["mismatched_particles"] == 0 for r in figures["scaling"])  # grid and all-pairs agree
    # the solvers side by side: every solver on the same particles, ratios to muller2003's rate
    rows = {r["solver"]: r for r in figures["solvers"]}
    assert set(rows) == set(sphfluid.solvers.names()) and rows["muller2003"]["ratio"] == 1.0
    assert len({r["particles"] for r in rows.values()}) == 1
    assert rows["deltasph"]["particle_steps_per_second"] > 0 and "error" not in rows["deltasph"]
    assert f"figures written to {report}" in out


# --- view -------------------------------------------------------------------------------------------------

def test_view_without_a_display_exits_with_a_message_not_a_traceback(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run([sys.executable, "-c", "import sys; from sphfluid.cli import main; "
                           "sys.exit(main(['view', 'dam-break', '--exit-after-frames', '1']))"],
                          capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr  # no display, or the viewer not installed: both bad input
    assert "Traceback" not in proc.stderr
    assert proc.stderr.startswith("sphfluid: error: view: ") and proc.stderr.count("\n") == 1


# --- sweep --------------------------------------------------------------------------------------------------

def test_sweep_one_case(capsys, tmp_path):
    pytest.importorskip("distributed")
    pytest.importorskip("pandas")
    sweep = tmp_path / "s.toml"
    sweep.write_text(textwrap.dedent("""
        name = "tiny"
        scene = "dam-break"
        solver = "muller2003"
        dim = 2
        steps = 20
        metrics = ["max_density_error", "stable"]
        [parameters]
        particle_spacing = 0.05
        [grid]
        viscosity = [10.0]
    """))
    rc, out, err = run_cli(capsys, "sweep", sweep, "--workers", "1", "--out", tmp_path / "o", "--no-plot", "--quiet")
    assert rc == 0, err
    assert "1 cases run" in out
    assert len(list((tmp_path / "o" / "cases").glob("*.json"))) == 1
    rc, _, err = run_cli(capsys, "sweep", tmp_path / "missing.toml", "--quiet")
    assert rc == 2 and "missing.toml" in err


# --- validate -----------------------------------------------------------------------------------------------

def test_validate_lists_its_cases_refuses_unknown_ones_and_forwards_its_arguments(capsys, tmp_path, monkeypatch):
    from sphfluid import validation as V

    rc, out, _ = run_cli(capsys, "validate", "--help")
    assert rc == 0 and "--solver" in out
    rc, _, err = run_cli(capsys, "validate", "no-such-case")
    assert rc == 2 and "no-such-case" in err
    rc, _, err = run_cli(capsys, "validate", "--solver", "nope")
    assert rc == 2 and "--solver" in err
    # the cases themselves are tests/reference/test_validation.py's; here only what reaches run_case
    seen = []

    def record(name, solver, out, **kw):
        seen.append((name, solver, out, kw))
        return V.CaseResult(name, [V.Check("q", 0.0, 1.0, "s")])

    monkeypatch.setattr(V, "run_case", record)
    rc, out, _ = run_cli(capsys, "validate", "hydrostatic", "--solver", "wcsph", "--out", tmp_path / "plots")
    assert rc == 0 and "all checks pass" in out
    assert seen == [("hydrostatic", "wcsph", tmp_path / "plots", {})]
    # --resolution reaches the cases that declare it, --compare-dfsph only lobovsky; no --solver: each case's own
    seen.clear()
    rc, _, _ = run_cli(capsys, "validate", "incompressibility", "lobovsky", "poiseuille", "--resolution", "12",
                       "--compare-dfsph")
    assert rc == 0
    assert [(n, s, kw) for n, s, _, kw in seen] == [
        ("incompressibility", None, {}), ("lobovsky", None, {"resolution": 12, "compare_dfsph": True}),
        ("poiseuille", None, {"resolution": 12})]
    # the default: every registered case, in the registry's order
    seen.clear()
    assert run_cli(capsys, "validate")[0] == 0
    assert [n for n, *_ in seen] == list(V.CASES) == ["dam-break", "hydrostatic", "poiseuille", "droplet",
                                                       "taylor-green", "incompressibility", "lobovsky"]
