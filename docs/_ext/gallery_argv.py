"""sphinx-gallery's ``reset_argv`` for the examples: each writes into the build folder, not the checkout."""

from pathlib import Path

BUILD = Path(__file__).resolve().parents[1] / "_build" / "gallery-output"


def example_argv(gallery_conf, script_vars):
    return ["--out", str(BUILD / Path(script_vars["src_file"]).stem)]
