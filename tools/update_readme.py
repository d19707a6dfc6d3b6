"""Regenerate the generated tables: parameters (params.py) and scene shapes and keys (scenes/scene.py).

    python tools/update_readme.py        # tests/unit/test_docs.py checks they are up to date

Rewrites, between their markers:

* ``<!-- params:begin -->`` ... ``<!-- params:end -->``: every parameter, with each
  solver's own defaults noted (README.md, docs/reference/parameters.md);
* ``<!-- params:NAME:begin -->`` ... ``<!-- params:NAME:end -->``: the parameters solver
  NAME reads, with its defaults (docs/solvers/NAME.md);
* ``<!-- scene-keys:begin -->`` ... ``<!-- scene-keys:end -->``: every scene shape and its
  keys, from the schema in scenes/scene.py (README.md, docs/reference/scene-keys.md).
"""

import re
from pathlib import Path

from sphfluid.params import markdown_table
from sphfluid.scenes.scene import shape_table

ROOT = Path(__file__).resolve().parents[1]
BEGIN, END = "<!-- params:begin -->", "<!-- params:end -->"
# markers count only at the start of a line, so text that quotes them inline is left alone
_BLOCK = re.compile(r"^<!-- params:begin -->$.*?^<!-- params:end -->$", re.S | re.M)
_SOLVER_BLOCK = re.compile(r"^<!-- params:([A-Za-z0-9_-]+):begin -->$.*?^<!-- params:\1:end -->$", re.S | re.M)
SHAPES_BEGIN, SHAPES_END = "<!-- scene-keys:begin -->", "<!-- scene-keys:end -->"
_SHAPES_BLOCK = re.compile(r"^<!-- scene-keys:begin -->$.*?^<!-- scene-keys:end -->$", re.S | re.M)


def render(text: str) -> str:
    """``text`` with every parameter block regenerated."""
    block = f"{BEGIN}\n{markdown_table()}\n{END}"
    text = _BLOCK.sub(lambda _: block, text)

    def solver_block(m: re.Match) -> str:
        name = m.group(1)
        return f"<!-- params:{name}:begin -->\n{markdown_table(name)}\n<!-- params:{name}:end -->"

    text = _SOLVER_BLOCK.sub(solver_block, text)
    return _SHAPES_BLOCK.sub(lambda _: f"{SHAPES_BEGIN}\n{shape_table()}\n{SHAPES_END}", text)


def targets() -> list[Path]:
    """Every file that holds a parameter or scene-keys block."""
    docs = sorted((ROOT / "docs").rglob("*.md"))
    return [p for p in [ROOT / "README.md", *docs]
            if "_build" not in p.parts and re.search(r"^<!-- (params|scene-keys):", p.read_text(encoding="utf-8"), re.M)]


if __name__ == "__main__":
    for path in targets():
        text = path.read_text(encoding="utf-8")
        new = render(text)
        if new != text:
            path.write_text(new, encoding="utf-8")
            print(f"updated {path.relative_to(ROOT)}")
