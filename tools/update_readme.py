"""Regenerate the parameter table in README.md from the declarations (params.py).

    python tools/update_readme.py        # tests/unit/test_docs.py checks it is up to date
"""

import re
from pathlib import Path

from sphfluid.params import markdown_table

BEGIN, END = "<!-- params:begin -->", "<!-- params:end -->"


def render(text: str) -> str:
    block = f"{BEGIN}\n{markdown_table()}\n{END}"
    return re.sub(re.escape(BEGIN) + ".*?" + re.escape(END), lambda _: block, text, flags=re.S)


if __name__ == "__main__":
    path = Path(__file__).resolve().parents[1] / "README.md"
    path.write_text(render(path.read_text()))
    print(f"updated {path}")
