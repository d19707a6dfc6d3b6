"""The ``sphfluid`` command line: argument parsing, the progress bar and exit codes.

    sphfluid run SCENE_OR_FILE [--dim 2|3] [--solver NAME] [--time T | --steps N] [--dry-run]
                 [--set key=value]... [--out DIR] [--frame-rate F] [--format NAME]...
                 [--checkpoint-every N] [--checkpoint-seconds S] [--log-level LEVEL]
                 [--no-progress] [--quiet]
    sphfluid resume RUN_DIR [--checkpoint-every N] [--checkpoint-seconds S] [--log-level LEVEL]
                 [--no-progress] [--quiet]
    sphfluid scenes [--show NAME [--dim 2|3]]
    sphfluid params [--solver NAME] [--markdown]
    sphfluid bench [--quick] [--json FILE] [--dim 2|3] [--sizes N ...]
    sphfluid view [SCENE] [--dim 2|3] [--set key=value]... [--benchmark-frames N]
    sphfluid sweep SWEEP.toml [--scheduler ADDRESS] [--workers N] [--out DIR]
    sphfluid validate [CASE...] [--solver NAME] [--out DIR] [--resolution N] [--compare-dfsph]
    sphfluid start [--out DIR]     the main job: the viewer with a display, else a headless
                                   dam break writing a video and a ParaView series
    sphfluid --version

Exit codes: 0 done, 1 an output could not be written (full disk, unwritable folder: one
line ``sphfluid: error: <path>: (write): <reason>``), 2 bad input (one line
``sphfluid: error: <file>: <key>: <reason>`` on stderr, never a traceback), 3 the
stability guard stopped the run, 130 interrupted (Ctrl-C or SIGTERM; a checkpoint is
written, ``sphfluid resume RUN_DIR`` continues). The run folder itself is written by
:mod:`sphfluid.io.run`, checkpoints by :mod:`sphfluid.io.checkpoint` (docs/checkpoints.md).

Each subcommand is a module of this package (:data:`COMMANDS`) with ``HELP``, ``DESCRIPTION``,
``add_arguments(parser)`` and ``run(args) -> exit code``; :func:`build_parser` only registers
them. A subcommand raises :class:`CliError` (or a SceneError) for bad input, which
:func:`main` prints as one ``sphfluid: error:`` line with exit code 2.

Warnings (time step clamped, the stability guard tripping, an interruption) are logged
through the ``sphfluid`` logger: to stderr at ``--log-level`` (default warning) and to the
run folder's ``run.log`` (INFO and up).
"""


from __future__ import annotations

import argparse
import os
import sys

from .. import __version__
from .. import logs as _logs
from ..scenes import SceneError
from . import bench, params, resume, run, scenes, start, sweep, validate, view
from .common import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OK, EXIT_UNSTABLE, CliError, error

__all__ = ["COMMANDS", "EXIT_BAD_INPUT", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_UNSTABLE", "CliError", "build_parser",
           "main"]

#: the subcommands in the order ``sphfluid --help`` lists them
COMMANDS = {"run": run, "resume": resume, "scenes": scenes, "params": params, "bench": bench, "view": view,
            "sweep": sweep, "validate": validate, "start": start}


class _Parser(argparse.ArgumentParser):
    """argparse with the command line's error form: one line ``sphfluid: error: ...``, exit 2."""

    def error(self, message: str):
        command = self.prog.split(" ", 1)[1] if " " in self.prog else "(arguments)"
        self.exit(EXIT_BAD_INPUT, f"sphfluid: error: {command}: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="sphfluid", description="Smoothed Particle Hydrodynamics fluids in 2D and 3D.",
        epilog="Exit codes: 0 done, 1 an output could not be written, 2 bad input, 3 unstable run (the guard "
               "stopped it), 130 interrupted (a checkpoint was written: `sphfluid resume RUN_DIR` continues).")
    parser.add_argument("--version", action="version", version=f"sphfluid {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, command in COMMANDS.items():
        p = sub.add_parser(name, help=command.HELP, description=command.DESCRIPTION)
        command.add_arguments(p)
        p.set_defaults(func=command.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors: keep argparse's code
        return exc.code if isinstance(exc.code, int) else (EXIT_OK if exc.code is None else EXIT_BAD_INPUT)
    if args.command is None:
        parser.print_help(sys.stderr)
        return EXIT_BAD_INPUT
    with _logs.cli_logging(getattr(args, "log_level", None) or "warning"):
        return _dispatch(args)


def _dispatch(args) -> int:
    try:
        return args.func(args)
    except (CliError, SceneError) as exc:
        error(str(exc))
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("sphfluid: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # `sphfluid params | head`: the reader left; do not print a traceback at exit
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
