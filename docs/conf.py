"""Sphinx configuration of the sphfluid manual.

    python -m sphinx -W --keep-going -b html docs docs/_build/html
"""

import logging
import os
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent / "src"))  # the checkout's package, for autodoc
sys.path.insert(0, str(DOCS / "_ext"))

project = "sphfluid"
author = "the sphfluid developers"
copyright = "the sphfluid developers, MIT licence"
sys.path.insert(0, str(DOCS.parent / "src" / "sphfluid"))
from _version import __version__  # noqa: E402 - the one place the version is written

release = version = __version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "benchtables",  # docs/_ext/benchtables.py: benchmarks/*.json as tables
    "sphinx_gallery.gen_gallery",  # examples/*.py, run at build time: the gallery
]


# the examples' log lines are not what the gallery shows: their printed results are
logging.getLogger("sphfluid").setLevel(logging.WARNING)
os.environ.setdefault("DASK_LOGGING__DISTRIBUTED", "warning")  # read when the sweep imports distributed

sphinx_gallery_conf = {
    "examples_dirs": str(DOCS.parent / "examples"),
    "gallery_dirs": "gallery",
    "filename_pattern": r"\.py$",  # run every example, not only plot_*.py
    "reset_argv": "gallery_argv.example_argv",  # docs/_ext/gallery_argv.py
    "download_all_examples": False,
    "remove_config_comments": True,
}

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "_ext", "Thumbs.db", ".DS_Store", "gallery/*.py", "gallery/*.ipynb"]

myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_default_options = {"show-inheritance": True}
napoleon_google_docstring = True
napoleon_numpy_docstring = True

html_theme = "furo"
html_title = "sphfluid"
html_static_path = []
