"""What the subcommands share: exit codes, CliError, argument types, the one-line error form."""

from __future__ import annotations

import argparse
import math
import sys

from .. import logs as _logs
from ..io import run as _run

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_UNSTABLE = 3
EXIT_INTERRUPTED = 130


class CliError(Exception):
    """Bad input, reported as ``<source>: <key>: <reason>`` like a SceneError."""

    def __init__(self, source: str, key: str, reason: str):
        super().__init__(f"{source}: {key}: {reason}")
        self.source, self.key, self.reason = source, key, reason


def error(text: str) -> None:
    """Print the command line's one error line, ``sphfluid: error: TEXT``, on stderr."""
    print(f"sphfluid: error: {text}", file=sys.stderr)


def isatty(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


# --- argument types (argparse turns their errors into "usage ... error", exit 2) -------

def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def step_count(text: str) -> int:
    value = count(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def seconds_or_off(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (value >= 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be >= 0 (0: off), got {text!r}")
    return value


def particle_count(text: str) -> int:
    value = count(text.replace("_", "").lower().replace("k", "000"))
    if value < 10:
        raise argparse.ArgumentTypeError(f"a benchmark size needs at least 10 particles, got {text!r}")
    return value


def add_checkpoint_and_log_arguments(p: argparse.ArgumentParser, defaults: bool) -> None:
    """--checkpoint-every/--checkpoint-seconds (run: with defaults; resume: the run's own) and --log-level."""
    every_default = "default off" if defaults else "default: the run's own setting"
    seconds_default = f"default {_run.DEFAULT_CHECKPOINT_SECONDS:g}" if defaults else "default: the run's own setting"
    p.add_argument("--checkpoint-every", type=count, metavar="N", default=None,
                   help=f"also write a checkpoint every N steps (0: off; {every_default})")
    p.add_argument("--checkpoint-seconds", type=seconds_or_off, metavar="S",
                   default=_run.DEFAULT_CHECKPOINT_SECONDS if defaults else None,
                   help=f"write a checkpoint every S seconds of wall time (0: off; {seconds_default}); one is "
                        "always written at the start, at Ctrl-C and at the end")
    p.add_argument("--log-level", choices=_logs.LEVELS, default="warning", type=str.lower,
                   help="what the log shows on stderr (default: warning); run.log in the run folder "
                        "always has info and up")
