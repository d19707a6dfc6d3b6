"""Regenerate the README's generated tables: parameters (params.py) and scene shapes (scenes/scene.py).

    python tools/update_readme.py        # tests/test_docs.py checks it is up to date
"""

import re
from pathlib import Path

from sphfluid.params import markdown_table
from sphfluid.scenes.scene import shape_table

BEGIN, END = "<!-- params:begin -->", "<!-- params:end -->"
SHAPES_BEGIN, SHAPES_END = "<!-- shapes:begin -->", "<!-- shapes:end -->"


def _replace(text: str, begin: str, end: str, table: str) -> str:
    block = f"{begin}\n{table}\n{end}"
    return re.sub(re.escape(begin) + ".*?" + re.escape(end), lambda _: block, text, flags=re.S)


def render(text: str) -> str:
    text = _replace(text, BEGIN, END, markdown_table())
    return _replace(text, SHAPES_BEGIN, SHAPES_END, shape_table())


if __name__ == "__main__":
    path = Path(__file__).resolve().parents[1] / "README.md"
    path.write_text(render(path.read_text()))
    print(f"updated {path}")
