"""The real-time viewer, ``sphfluid view SCENE`` (optional extra: ``pip install sphfluid[viewer]``).

A client of the engine: it reads ``sim.state`` and calls the public API (``step``,
``reset``, ``params.set``, ``set_interaction``), and never owns physics. Nothing
outside this package imports it, and importing this package needs none of the
window libraries (imgui-bundle, moderngl, imageio-ffmpeg, Pillow): they are loaded by
:func:`run_viewer`, which raises :class:`ViewerUnavailable` when they are missing.

    from sphfluid.viewer import run_viewer
    run_viewer("dam-break", dim=2, sets=["viscosity=2"], substeps=4)

Modules: controller.py (the state and actions, headless), panel.py (ImGui widgets,
generated from the parameter declarations), renderer.py (moderngl point sprites),
camera.py, colormap.py, capture.py (PNG, MP4), app.py (hello_imgui window).
"""

from __future__ import annotations

import argparse
import importlib
import os
import socket
import sys
from pathlib import Path
from typing import Sequence

from ..params import ParameterError
from ..scenes import SceneError

REQUIRED_MODULES = ("imgui_bundle", "moderngl", "imageio_ffmpeg", "PIL")
INSTALL_HINT = "install the viewer extra: pip install 'sphfluid[viewer]'"


class ViewerUnavailable(RuntimeError):
    """The viewer's libraries are not installed (the message names them)."""


def missing_modules() -> list[str]:
    """The window libraries that cannot be imported (not installed, or a broken native library)."""
    missing = []
    for name in REQUIRED_MODULES:
        try:
            importlib.import_module(name)
        except Exception:
            missing.append(name)
    return missing


def available() -> bool:
    return not missing_modules()


def _require() -> None:
    missing = missing_modules()
    if missing:
        raise ViewerUnavailable(f"the viewer needs {', '.join(missing)}; {INSTALL_HINT}")


def display_problem(environ=None, platform: str | None = None) -> str | None:
    """Why no window can open here (no display to draw on), or None; checked before GLFW starts.

    On Linux and the BSDs a window needs DISPLAY (X11) or WAYLAND_DISPLAY; a local X display
    (``:N``) also needs its server's socket to accept a connection. macOS and Windows always
    have one.
    """
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    if platform in ("win32", "darwin"):
        return None
    if environ.get("WAYLAND_DISPLAY"):
        return None
    display = environ.get("DISPLAY", "")
    if not display:
        return "no display (DISPLAY and WAYLAND_DISPLAY are unset)"
    if display.startswith(":") and not _x_server_answers(display):
        return f"no display (nothing answers on DISPLAY={display})"
    return None


def _x_server_answers(display: str) -> bool:
    """True if the X server of a local display ``:N[.S]`` accepts a connection on its socket."""
    number = display[1:].split(".")[0]
    if not number.isdigit():
        return True  # not a form we know how to probe: let GLFW decide
    for address in (f"\0/tmp/.X11-unix/X{number}", f"/tmp/.X11-unix/X{number}"):
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
            sock.settimeout(1.0)
            try:
                sock.connect(address)
                return True
            except OSError:
                continue
    return False


def no_display_message(reason: str, scene: str = "dam-break") -> str:
    """The one line `sphfluid view` prints when there is no display: why, and what to run instead."""
    return (f"sphfluid: error: view: {reason}; run headless and get a video instead: "
            f"sphfluid run {scene} --format mp4, or open the viewer in a virtual display: "
            f"xvfb-run -a sphfluid view {scene}")


def run_viewer(scene: str = "dam-break", dim: int | None = None, solver: str | None = None,
               sets: Sequence[str] | None = None, benchmark_frames: int = 0, substeps: int | None = None,
               **options) -> int:
    """Open the window (blocking) and return an exit code; see app.ViewerOptions for ``options``."""
    _require()
    from . import app  # noqa: PLC0415 - the window libraries load only here

    return app.run_viewer(scene, dim, solver, list(sets or []), benchmark_frames,
                          app.DEFAULT_SUBSTEPS if substeps is None else substeps, **options)


def add_view_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """The ``view`` subcommand's arguments (shared by the CLI and ``python -m sphfluid.viewer``)."""
    parser.add_argument("scene", nargs="?", default="dam-break",
                        help="a built-in scene name (sphfluid scenes) or a scene file (default: dam-break)")
    parser.add_argument("--dim", type=int, choices=(2, 3), default=None, help="2D or 3D (default: the scene's; 2)")
    parser.add_argument("--solver", default=None, help="solver name (default: the scene's)")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                        help="override a parameter (repeatable), e.g. --set viscosity=2 --set gravity=0,-9.81")
    parser.add_argument("--substeps", type=int, default=None,
                        help="simulation steps per drawn frame (default 4); fixed, so a run of clicks is reproducible")
    parser.add_argument("--paused", action="store_true", help="start paused")
    parser.add_argument("--benchmark-frames", type=int, default=0, metavar="N",
                        help="run N frames, print frame-time statistics (simulation vs drawing), exit")
    parser.add_argument("--exit-after-frames", type=int, default=0, metavar="N", help="quit after N frames")
    parser.add_argument("--window-size", type=int, nargs=2, default=(1280, 800), metavar=("W", "H"))
    parser.add_argument("--window-screenshot", type=Path, default=None, metavar="PNG",
                        help="save the whole window as PNG when it closes")
    parser.add_argument("--output-dir", type=Path, default=Path("."),
                        help="folder for the Screenshot and Record buttons (default: current folder)")
    parser.add_argument("--max-fps", type=float, default=None, metavar="F",
                        help="frame pacing: at most F frames a second, 0 for none "
                             "(default 60; none with --benchmark-frames)")
    parser.add_argument("--particle-renderer", choices=("auto", "gl", "cpu"), default="auto",
                        help="particles as GL point sprites or splatted on the CPU (2D discs, 3D depth-tested spheres) "
                             "(default auto: cpu on software OpenGL, where GL points are slow)")
    parser.add_argument("--full-redraw", action="store_true",
                        help="draw every frame in full (on software OpenGL the viewer otherwise keeps "
                             "the last frame's unchanged pixels)")
    return parser


def run_from_args(args: argparse.Namespace) -> int:
    """Run the viewer from parsed ``add_view_arguments`` arguments; prints errors, returns an exit code.

    Exit codes as the CLI's: 0 ok, 2 bad input (unknown scene or parameter) or viewer not installed.
    """
    missing = missing_modules()  # the missing extra first: a display would not help without it
    if missing:
        print(f"sphfluid: error: view: the viewer needs {', '.join(missing)}; {INSTALL_HINT}", file=sys.stderr)
        return 2
    reason = display_problem()
    if reason is not None:
        print(no_display_message(reason, args.scene), file=sys.stderr)
        return 2
    try:
        return run_viewer(args.scene, args.dim, args.solver, args.sets, args.benchmark_frames, args.substeps,
                          paused=args.paused, exit_after_frames=args.exit_after_frames,
                          max_fps=args.max_fps, particle_renderer=args.particle_renderer,
                          full_redraw=args.full_redraw,
                          window_size=tuple(args.window_size), window_screenshot=args.window_screenshot,
                          output_dir=args.output_dir)
    except ViewerUnavailable as exc:
        print(f"sphfluid: error: view: {exc}", file=sys.stderr)
        return 2
    except (SceneError, ParameterError, KeyError, ValueError) as exc:
        print(f"sphfluid: error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:  # GLFW/OpenGL could not open a window (a display that does not work)
        print(no_display_message(f"cannot open a window ({window_error_hint(exc)})", args.scene), file=sys.stderr)
        return 2


def window_error_hint(exc: BaseException) -> str:
    """A one-line reason for a window that would not open."""
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    where = f"DISPLAY={display}" if display else "no DISPLAY set"
    return f"{where}: {text}"


def main(argv: Sequence[str] | None = None) -> int:
    """``sphfluid view`` as a stand-alone entry point: ``python -m sphfluid.viewer [args]``."""
    parser = add_view_arguments(argparse.ArgumentParser(prog="sphfluid view", description=__doc__.splitlines()[0]))
    return run_from_args(parser.parse_args(argv))


__all__ = ["display_problem", "no_display_message", "window_error_hint", "run_viewer", "main", "add_view_arguments", "run_from_args", "available", "missing_modules",
           "ViewerUnavailable"]
