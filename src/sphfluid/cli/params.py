"""``sphfluid params``: every declared parameter (name, symbol, unit, default, range, meaning)."""

from __future__ import annotations

import argparse

from .. import params as _params
from .. import solvers as _solvers
from .common import EXIT_OK, CliError

HELP = "list every parameter: name, symbol, unit, default, range, meaning"
DESCRIPTION = None


def add_arguments(params: argparse.ArgumentParser) -> None:
    params.add_argument("--solver", metavar="NAME", default=None, help="only the parameters this solver reads")
    params.add_argument("--markdown", action="store_true", help="as a Markdown table (for the docs)")


def run(args: argparse.Namespace) -> int:
    if args.solver is not None and args.solver not in _solvers.names():
        raise CliError("--solver", args.solver, f"unknown solver; choose one of {', '.join(_solvers.names())}")
    if args.markdown:
        print(_params.markdown_table(args.solver))
        return EXIT_OK
    rows = [("name", "symbol", "unit", "default", "range", "meaning")] + list(_params.table_rows(args.solver))
    widths = [max(len(r[c]) for r in rows) for c in range(5)]
    for r in rows:
        print("  ".join(f"{r[c]:<{widths[c]}}" for c in range(5)) + "  " + r[5])
    return EXIT_OK
