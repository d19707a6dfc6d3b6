"""The docs say what the code does: the parameter tables are current, every built-in scene is
named, and every page of the manual is reachable from its table of contents."""

import re
import sys
from pathlib import Path

import pytest

import sphfluid.scenes
import sphfluid.solvers
from sphfluid.params import markdown_table

ROOT = next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").exists())  # at any depth in tests/
DOCS = ROOT / "docs"
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(DOCS / "_ext"))
import benchtables  # noqa: E402
import update_readme  # noqa: E402


def test_parameter_table_page_matches_the_declarations():
    text = (DOCS / "reference" / "parameters.md").read_text()
    # regenerate with: python tools/update_readme.py
    assert update_readme.render(text) == text
    assert markdown_table() in text


@pytest.mark.parametrize("path", update_readme.targets(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_parameter_block_is_current(path):
    text = path.read_text()
    assert update_readme.render(text) == text, "run: python tools/update_readme.py"


@pytest.mark.parametrize("solver", sphfluid.solvers.names())
def test_each_solver_page_lists_its_own_parameters(solver):
    page = DOCS / "solvers" / f"{solver}.md"
    if not page.exists():
        pytest.skip(f"no reference page for {solver} yet")
    assert markdown_table(solver) in page.read_text()


def test_render_fills_a_solver_block_and_leaves_inline_markers_alone():
    text = ("quoted `<!-- params:begin -->` inline\n"
            "<!-- params:dfsph:begin -->\nstale\n<!-- params:dfsph:end -->\n")
    out = update_readme.render(text)
    assert out.startswith("quoted `<!-- params:begin -->` inline\n")
    assert "stale" not in out
    assert "`dfsph_density_tolerance`" in out and "`viscosity`" in out
    assert "`pcisph_max_iterations`" not in out  # another solver's parameter


def test_readme_names_every_built_in_scene():
    text = (ROOT / "README.md").read_text()
    for name in sphfluid.scenes.names():
        assert f"`{name}`" in text, name


def _toctree_entries() -> set[str]:
    entries = set()
    for page in DOCS.rglob("*.md"):
        if "_build" in page.parts:
            continue
        for block in re.findall(r"```\{toctree\}\n(.*?)```", page.read_text(), flags=re.S):
            for line in block.splitlines():
                line = line.strip()
                if line and not line.startswith(":"):
                    entries.add(str((page.parent / line).relative_to(DOCS)))
    return entries


def test_every_page_of_the_manual_is_in_a_toctree():
    entries = _toctree_entries()
    pages = {str(p.relative_to(DOCS).with_suffix("")) for p in DOCS.rglob("*.md") if "_build" not in p.parts}
    assert pages - entries - {"index"} == set()


def test_benchmarks_page_renders_every_results_file_with_its_machine():
    import json

    files = sorted((ROOT / "benchmarks").glob("*.json"))
    assert files, "benchmarks/ holds no results file"
    text = benchtables.render_all()
    for f in files:
        d = json.loads(f.read_text())
        assert f"`{f.name}`" in text
        assert f"{d['machine']['cpus']} cores" in text and f"Numba {d['machine']['numba']}" in text
        for row in d.get("throughput", []):
            assert f"{row['particles']:,}" in text
        for row in d.get("solvers", []) + d.get("solver_runs", []):  # side by side; bench --solvers
            assert f"`{row['solver']}`" in text
    assert (DOCS / "developer" / "benchmarks.md").read_text().count(benchtables.MARKER) == 1
