"""Nothing from a scene or sweep file's content puts output outside the run root."""

from __future__ import annotations

import datetime as dt
from pathlib import Path

import pytest

from sphfluid import safenames, scenes
from sphfluid.cli import main
from sphfluid.io.run import default_run_dir

SCENE = """
dimension = 2
end_time = 0.01
{name}
[domain]
lower = [0.0, 0.0]
upper = [0.3, 0.3]
[[fluid]]
shape = "box"
lower = [0.0, 0.0]
upper = [0.1, 0.1]
[parameters]
particle_spacing = 0.02
"""

BAD_NAMES = ["../../escape", "..", ".", "/tmp/abs", "a/b", "a\\\\b", "C:evil", "x..y", "nul\\u0000byte",
             "tab\\tname", "n" * (safenames.MAX_LENGTH + 1), "   ", "???"]


@pytest.mark.parametrize("name", BAD_NAMES)
def test_a_scene_name_that_could_escape_is_refused_with_exit_2(tmp_path, capsys, monkeypatch, name):
    monkeypatch.chdir(tmp_path)
    f = tmp_path / "s.toml"
    f.write_text(SCENE.format(name=f'name = "{name}"'))
    rc = main(["run", str(f), "--steps", "1", "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"sphfluid: error: {f}: name: "), err
    assert "Traceback" not in err
    # nothing was written anywhere: no runs/ here, nothing above
    assert not (tmp_path / "runs").exists()
    assert not (tmp_path.parent / "escape").exists()


def test_the_scene_library_loader_refuses_it_too():
    with pytest.raises(scenes.SceneError) as exc:
        scenes.loads(SCENE.format(name='name = "../../escape"'), source="x.toml")
    assert exc.value.key == "name" and ".." in exc.value.reason


def test_a_harmless_name_becomes_a_slug_inside_the_run_root(tmp_path):
    scene = scenes.loads(SCENE.format(name='name = "My tank (v2)"'), source="x.toml")
    assert scene.name == "My tank (v2)"  # the name itself is kept for titles and logs
    path = default_run_dir(scene.name, 2, root=tmp_path / "runs", now=dt.datetime(2026, 1, 2, 3, 4, 5))
    assert path.parent == tmp_path / "runs"
    assert path.name == "My-tank-v2-2d-20260102-030405"


def test_a_file_name_becomes_the_slug_when_the_scene_has_no_name(tmp_path):
    f = tmp_path / "my tank;rm -rf.toml"
    f.write_text(SCENE.format(name=""))
    scene = scenes.load(f)
    assert safenames.problem(scene.name) is None
    assert "/" not in scene.name and " " not in scene.name and ";" not in scene.name


@pytest.mark.parametrize("name", ["../../escape", "..", "/etc", "a/b", "nul\x00", "x" * 500, "..hidden", "-rf"])
def test_default_run_dir_never_leaves_its_root_even_for_names_it_is_handed(tmp_path, name):
    root = tmp_path / "runs"
    path = default_run_dir(name, 3, root=root)
    assert safenames.inside(path, root) and path.parent == root
    assert not path.name.startswith((".", "-"))
    assert len(path.name) < 120


def test_slug_keeps_ordinary_names():
    assert safenames.slug("dam-break") == "dam-break"
    assert safenames.slug("tank_v2.1") == "tank_v2.1"
    assert safenames.problem("dam-break") is None


def test_a_sweep_name_that_could_escape_is_refused(tmp_path):
    from sphfluid import sweep

    f = tmp_path / "s.toml"
    f.write_text('name = "../up"\nscene = "dam-break"\nsteps = 2\n[grid]\nviscosity = [1.0, 2.0]\n')
    with pytest.raises(sweep.SweepError) as exc:
        sweep.load(f)
    assert exc.value.key == "name"


def test_a_sweep_without_a_name_gets_a_slug_of_its_file_name(tmp_path):
    from sphfluid import sweep

    f = tmp_path / "my sweep!.toml"
    f.write_text('scene = "dam-break"\nsteps = 2\n[grid]\nviscosity = [1.0, 2.0]\n')
    s = sweep.load(f)
    assert s.name == "my-sweep" and Path(f"sweep-{s.name}").parent == Path(".")
