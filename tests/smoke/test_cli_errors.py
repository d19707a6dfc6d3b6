"""Every subcommand's bad input: one line starting ``sphfluid: error:``, exit 2, no traceback."""

from __future__ import annotations

import pytest

from sphfluid.cli import main


def one_error_line(capsys, argv, code=2):
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:  # pragma: no cover - main never lets argparse exit
        pytest.fail(f"main raised SystemExit({exc.code})")
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == code, (rc, err)
    assert "Traceback" not in err
    assert len(lines) == 1 and lines[0].startswith("sphfluid: error: "), err
    return lines[0]


@pytest.fixture
def bad_sweep(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('scene = "dam-break"\nsteps = 2\n[grid]\nno_such_parameter = [1.0, 2.0]\n')
    return f


CASES = {
    "run: unknown scene": (["run", "no-such-scene"], "no-such-scene"),
    "run: bad --set": (["run", "dam-break", "--set", "viscosity=abc"], "viscosity"),
    "run: bad --dim (argparse)": (["run", "dam-break", "--dim", "4"], "--dim"),
    "run: unknown format": (["run", "dam-break", "--format", "bmp"], "bmp"),
    "resume: no such folder": (["resume", "/nonexistent/run"], "/nonexistent/run"),
    "scenes: unknown --show": (["scenes", "--show", "no-such-scene"], "no-such-scene"),
    "params: unknown solver": (["params", "--solver", "nope"], "nope"),
    "bench: unknown solver": (["bench", "--solvers", "nope"], "nope"),
    "bench: bad size (argparse)": (["bench", "--sizes", "3"], "--sizes"),
    "validate: unknown case": (["validate", "no-such-case"], "no-such-case"),
    "validate: unknown solver": (["validate", "--solver", "nope"], "nope"),
    "start: bad --dim (argparse)": (["start", "--dim", "5"], "--dim"),
    "no such command": (["frobnicate"], "frobnicate"),
}


@pytest.mark.parametrize("case", CASES)
def test_bad_input_is_one_line_and_exit_2(capsys, tmp_path, monkeypatch, case):
    monkeypatch.chdir(tmp_path)
    argv, needle = CASES[case]
    line = one_error_line(capsys, argv)
    assert needle in line


def test_sweep_bad_file(capsys, bad_sweep):
    line = one_error_line(capsys, ["sweep", bad_sweep])
    assert str(bad_sweep) in line and "no_such_parameter" in line


def test_sweep_missing_file(capsys, tmp_path):
    line = one_error_line(capsys, ["sweep", tmp_path / "none.toml"])
    assert "no such file" in line


def test_sweep_bad_workers(capsys, bad_sweep):
    line = one_error_line(capsys, ["sweep", bad_sweep, "--workers", "0"])
    assert "--workers" in line


def test_view_unknown_scene_with_a_display(capsys, monkeypatch):
    from sphfluid import viewer

    monkeypatch.setattr(viewer, "display_problem", lambda: None)
    monkeypatch.setattr(viewer, "_require", lambda: None)
    monkeypatch.setattr(viewer, "missing_modules", lambda: [])
    line = one_error_line(capsys, ["view", "no-such-scene"])
    assert "no-such-scene" in line
