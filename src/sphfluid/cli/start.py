"""``sphfluid start``: the main job of ./run.sh: the viewer where there is a display, otherwise a
headless dam break that writes a video and a ParaView series."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ..io import formats as _formats
from ..io import run as _run
from .common import EXIT_OK, positive_float
from .run import run_scene

#: simulated seconds of `sphfluid start`'s headless dam break (the whole collapse and first splash)
START_TIME = 2.0

HELP = "the main job: the viewer where there is a display, otherwise a headless dam break writing a video and a " \
       "ParaView series"
DESCRIPTION = None


def add_arguments(start: argparse.ArgumentParser) -> None:
    start.add_argument("--dim", type=int, choices=(2, 3), default=2)
    start.add_argument("--out", metavar="DIR", default=None, help="run folder for the headless run")
    start.add_argument("--headless", action="store_true", help="skip the viewer even if a display exists")
    start.add_argument("--time", type=positive_float, metavar="T", default=START_TIME,
                       help=f"simulated seconds of the headless run (default {START_TIME:g})")


def display_available() -> bool:
    if sys.platform in ("win32", "darwin"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def run(args: argparse.Namespace) -> int:
    """The README's main command: the viewer, or a headless dam break with video + ParaView."""
    from .. import viewer as _viewer  # noqa: PLC0415

    if not args.headless and display_available():
        if _viewer.available():
            try:
                return _viewer.run_viewer("dam-break", args.dim)
            except RuntimeError as exc:  # a DISPLAY that cannot be opened: fall back to the headless job
                print(f"sphfluid: cannot open a window ({_viewer.window_error_hint(exc)}); running headless "
                      "instead", file=sys.stderr)
        print(f"sphfluid: the viewer is not installed ({', '.join(_viewer.missing_modules())}); "
              "running headless instead", file=sys.stderr)
    else:
        print("sphfluid: no display found: running the dam break headless (video + ParaView series)",
              file=sys.stderr)
    formats = [f for f in ("vtk", "mp4") if f in _formats.names()] + ["npz"]
    folder = Path(args.out) if args.out else _run.default_run_dir("dam-break", args.dim)
    code = run_scene("dam-break", dim=args.dim, formats=formats, out=str(folder), time=args.time)
    if code == EXIT_OK:
        print_outputs(folder)
    return code


def print_outputs(folder: Path) -> None:
    videos = sorted(folder.glob("**/*.mp4"))
    for pvd in sorted(folder.glob("**/*.pvd")):
        print(f"ParaView series: {pvd}  (open it in ParaView: paraview {pvd})")
    for v in videos:
        print(f"video: {v}")
