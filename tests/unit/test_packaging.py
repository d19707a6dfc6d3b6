"""Packaging: one version (printed by --version), the license, py.typed, the changelog, the install line."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import sphfluid
from sphfluid.cli import main

ROOT = next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").exists())
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_version_is_written_once_and_printed(capsys):
    project = PYPROJECT["project"]
    assert "version" not in project and "version" in project["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "sphfluid._version.__version__"}
    assert re.fullmatch(r"\d+\.\d+\.\d+([ab]|rc)?\d*", sphfluid.__version__)
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"sphfluid {sphfluid.__version__}"


def test_build_system_floor_supports_a_string_license():
    floor = next(r for r in PYPROJECT["build-system"]["requires"] if r.startswith("setuptools"))
    major = int(re.search(r">=\s*(\d+)", floor).group(1))
    assert isinstance(PYPROJECT["project"]["license"], str)
    assert major >= 77  # PEP 639 string licenses arrived in setuptools 77


def test_license_file():
    text = (ROOT / "LICENSE").read_text()
    assert text.startswith("MIT License") and "Copyright (c) 2026 the sphfluid developers" in text
    assert "LICENSE" in PYPROJECT["project"]["license-files"]


def test_py_typed_ships():
    assert (ROOT / "src" / "sphfluid" / "py.typed").is_file()
    assert "py.typed" in PYPROJECT["tool"]["setuptools"]["package-data"]["sphfluid"]


def test_changelog_has_this_version_and_unreleased():
    text = (ROOT / "CHANGELOG.md").read_text()
    assert "## Unreleased" in text
    assert f"## {sphfluid.__version__}" in text


def test_readme_says_how_to_install():
    text = (ROOT / "README.md").read_text()
    assert 'pip install -e ".[all]"' in text


def test_no_help_text_speaks_of_issues():
    from sphfluid.cli import build_parser

    parser = build_parser()
    texts = [parser.format_help()]
    for action in parser._subparsers._group_actions:  # every subcommand's --help
        texts += [p.format_help() for p in action.choices.values()]
    assert not any(re.search(r"\bissues?\b", t, re.I) for t in texts)
