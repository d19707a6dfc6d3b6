"""`sphfluid view` without a display: exit 2 and one line saying what to run instead."""

from __future__ import annotations

import subprocess
import sys

from sphfluid import viewer
from sphfluid.cli import main


def test_view_with_display_unset_exits_2_with_one_line(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    rc = main(["view", "dam-break"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, err
    assert lines[0].startswith("sphfluid: error: view: no display")
    assert "sphfluid run dam-break --format mp4" in lines[0]
    assert "xvfb-run -a sphfluid view dam-break" in lines[0]


def test_the_real_process_never_reaches_glfw():
    env = {"PATH": "/usr/bin:/bin", "PYTHONPATH": ":".join(sys.path)}
    proc = subprocess.run([sys.executable, "-m", "sphfluid", "view"], capture_output=True, text=True, env=env,
                          timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "IM_ASSERT" not in proc.stderr and "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0


def test_a_local_display_nobody_answers_on_counts_as_none():
    assert "DISPLAY=:93" in viewer.display_problem({"DISPLAY": ":93"}, "linux")


def test_wayland_macos_and_windows_count_as_displays():
    assert viewer.display_problem({"WAYLAND_DISPLAY": "wayland-0"}, "linux") is None
    assert viewer.display_problem({}, "darwin") is None
    assert viewer.display_problem({}, "win32") is None
