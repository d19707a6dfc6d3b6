"""``sphfluid scenes``: the built-in scenes, or one of them as a commented TOML template."""

from __future__ import annotations

import argparse

from .. import scenes as _scenes
from .common import EXIT_OK, CliError

HELP = "list the built-in scenes, or print one as a commented template"
DESCRIPTION = ("List the built-in scenes; --show NAME prints one as a complete, commented TOML scene file to "
               "copy and edit.")


def add_arguments(scenes: argparse.ArgumentParser) -> None:
    scenes.add_argument("--show", metavar="NAME", default=None,
                        help="print this built-in scene as a commented TOML template")
    scenes.add_argument("--dim", type=int, choices=(2, 3), default=2, help="with --show: 2D or 3D (default 2)")


def run(args: argparse.Namespace) -> int:
    if args.show is not None:
        from ..scenes.template import scene_template  # noqa: PLC0415

        if args.show not in _scenes.names():
            raise CliError("--show", args.show, f"not a built-in scene; choose from {', '.join(_scenes.names())}")
        print(scene_template(_scenes.load(args.show, args.dim)), end="")
        return EXIT_OK
    rows = []
    for name, description in _scenes.describe():
        dims = [f"{d}D" for d in (2, 3) if _scenes.builtin_path(name, d).exists()]
        rows.append((name, ", ".join(dims), description))
    width = max(len(r[0]) for r in rows)
    for name, dims, description in rows:
        print(f"{name:<{width}}  [{dims}]  {description}")
    return EXIT_OK
