"""Imports point downwards (docs/architecture.md): kernels/ below boundary/ and physics/, and
physics/ never importing boundary/. Read from the source files' import statements (ast), so the
check needs no import of the package and names the module and the line that breaks a rule."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "src" / "sphfluid"


def _imported(path: Path, root: Path = PACKAGE.parent) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in ``path`` (a module under ``root``),
    relative imports resolved."""
    package = list(path.relative_to(root).with_suffix("").parts)[:-1]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else []
            module = ".".join(base + ([node.module] if node.module else []))
            if node.module is None:  # from .. import name: the names are modules of that package
                out += [(node.lineno, f"{module}.{a.name}") for a in node.names]
            else:
                out.append((node.lineno, module))
    return out


def _offences(folder: str, forbidden: tuple[str, ...], package: Path = PACKAGE) -> list[str]:
    bad = []
    for path in sorted((package / folder).glob("*.py")):
        for line, module in _imported(path, package.parent):
            if module.startswith(forbidden):
                bad.append(f"{path.relative_to(package)}:{line} imports {module}")
    return bad


@pytest.mark.parametrize("folder, forbidden", [
    ("physics", ("sphfluid.boundary", "sphfluid.solvers", "sphfluid.viewer", "sphfluid.io")),
    ("boundary", ("sphfluid.physics", "sphfluid.solvers", "sphfluid.viewer", "sphfluid.io")),
])
def test_lower_layers_do_not_import_higher_ones(folder, forbidden):
    assert _offences(folder, forbidden) == []


def test_kernels_import_nothing_else_of_the_package():
    assert _offences("kernels", ("sphfluid",)) == []


def test_the_import_reader_resolves_relative_imports(tmp_path):
    """The reader itself, on a module written for the test: relative imports one and two levels up
    name the package's modules, and a forbidden one is reported with its line."""
    physics = tmp_path / "sphfluid" / "physics"
    physics.mkdir(parents=True)
    (physics / "probe.py").write_text("import math\nfrom .collide import y\nfrom .. import parallel\n"
                                      "from ..boundary.search import x\n")
    assert [m for _, m in _imported(physics / "probe.py", tmp_path)] == [
        "math", "sphfluid.physics.collide", "sphfluid.parallel", "sphfluid.boundary.search"]
    assert _offences("physics", ("sphfluid.boundary",), tmp_path / "sphfluid") == [
        "physics/probe.py:4 imports sphfluid.boundary.search"]
