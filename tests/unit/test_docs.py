"""The docs say what the code does: the README's parameter table and scene list are current."""

import sys
from pathlib import Path

import sphfluid.scenes
from sphfluid.params import markdown_table

ROOT = next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").exists())  # at any depth in tests/
sys.path.insert(0, str(ROOT / "tools"))
import update_readme  # noqa: E402


def test_readme_parameter_table_matches_the_declarations():
    text = (ROOT / "README.md").read_text()
    # regenerate with: python tools/update_readme.py
    assert update_readme.render(text) == text
    assert markdown_table() in text


def test_readme_names_every_built_in_scene():
    text = (ROOT / "README.md").read_text()
    for name in sphfluid.scenes.names():
        assert f"`{name}`" in text, name
