"""`sphfluid scenes --show`: a complete, commented template that loads back to the same scene;
the scene schema drives validation, the template and the README's shape table."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

from sphfluid import scenes
from sphfluid.cli import main
from sphfluid.scenes import scene as S

ROOT = next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").exists())


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("name", scenes.names())
def test_the_printed_template_loads_back_to_the_same_scene(capsys, name, dim):
    assert main(["scenes", "--show", name, "--dim", str(dim)]) == 0
    text = capsys.readouterr().out
    again = scenes.loads(text, source="template.toml")
    original = scenes.load(name, dim)
    assert again.to_dict() == original.to_dict()


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("name", scenes.names())
def test_every_key_the_scene_uses_has_a_comment(capsys, name, dim):
    main(["scenes", "--show", name, "--dim", str(dim)])
    lines = capsys.readouterr().out.splitlines()
    settings = [ln for ln in lines if re.match(r"^[a-z_]+ = ", ln) or re.match(r"^\[", ln)]
    assert settings
    for ln in settings:
        assert " # " in ln and ln.split(" # ", 1)[1].strip(), ln
    # the keys themselves: every one of the scene's, top level and in each block
    d = scenes.load(name, dim).to_dict()
    keys = {ln.split(" =")[0] for ln in settings if " = " in ln.split(" # ")[0]}
    expected = {k for k, v in d.items() if not isinstance(v, (dict, list)) or k == "description"}
    for section in ("domain", "parameters", "output"):
        expected |= set(d[section])
    for block in d["fluid"] + d.get("obstacle", []):
        expected |= set(block)
    assert expected <= keys, expected - keys


def test_an_edited_template_is_an_ordinary_scene_file(capsys, tmp_path):
    main(["scenes", "--show", "dam-break"])
    text = capsys.readouterr().out.replace("# velocity = [0.0, 0.0]", "velocity = [1.0, 0.0]")
    f = tmp_path / "my.toml"
    f.write_text(text)
    assert scenes.load(f).fluids[0]["velocity"] == (1.0, 0.0)


def test_the_schema_documents_every_top_level_key_and_shape_key():
    assert set(S.TOP_KEY_DOCS) >= S.TOP_KEYS
    assert set(S.OUTPUT_KEY_DOCS) >= S.OUTPUT_KEYS
    for section, by_dim in S.SHAPES.items():
        for shapes in by_dim.values():
            for shape, keys in shapes.items():
                assert shape in S.SHAPE_DOCS
                assert all(k in S.SHAPE_KEYS for k in (*keys, *S.OPTIONAL_KEYS[section]))


def test_validation_follows_the_schema(monkeypatch):
    # a key the schema adds to a shape is accepted and checked by its declared kind
    monkeypatch.setitem(S.SHAPES["obstacle"][2], "circle", ("center", "radius", "point"))
    text = ('dimension = 2\n[domain]\nlower = [0.0, 0.0]\nupper = [1.0, 1.0]\n[[fluid]]\nshape = "box"\n'
            'lower = [0.0, 0.0]\nupper = [0.2, 0.2]\n[[obstacle]]\nshape = "circle"\ncenter = [0.5, 0.5]\n'
            'radius = 0.1\npoint = [1.0]\n')
    with pytest.raises(S.SceneError) as exc:
        scenes.loads(text, source="x.toml")
    assert exc.value.key == "obstacle[0].point" and "list of 2 numbers" in exc.value.reason


def test_the_readme_shape_table_is_current():
    sys.path.insert(0, str(ROOT / "tools"))
    import update_readme

    text = (ROOT / "README.md").read_text()
    assert S.shape_table() in text  # regenerate with: python tools/update_readme.py
    assert update_readme.render(text) == text
    for shapes in S.SHAPES["obstacle"].values():
        for shape in shapes:
            assert f"`{shape}`" in S.shape_table()
