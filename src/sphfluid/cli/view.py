"""``sphfluid view``: the real-time viewer; its arguments are the viewer's own (shared with
``python -m sphfluid.viewer``), and the window libraries load only when it opens."""

from __future__ import annotations

import argparse

HELP = "the real-time viewer: every parameter live (needs a display)"
DESCRIPTION = ("Open the real-time viewer. Keys: space pause, s step, r reset, q quit; left-drag pushes the fluid, "
               "Shift+left-drag pulls; right-drag pans (2D) or orbits (3D), the wheel zooms.")


def add_arguments(view: argparse.ArgumentParser) -> None:
    from .. import viewer as _viewer  # light: the window libraries load only when it opens  # noqa: PLC0415

    _viewer.add_view_arguments(view)


def run(args: argparse.Namespace) -> int:
    from .. import viewer as _viewer  # noqa: PLC0415

    return _viewer.run_from_args(args)
