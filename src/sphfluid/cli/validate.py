"""``sphfluid validate [CASE...]``: the cases of :mod:`sphfluid.validation`, then their table.

Exit 0 when every check passes, 1 otherwise, 2 for bad input. matplotlib loads only when a
case draws its plot.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import solvers as _solvers
from .common import CliError

HELP = "physics checks against experiments and analytic solutions"
DESCRIPTION = ("Run validation cases (all by default), write a PNG plot per case against its reference and print "
               "quantity, error, tolerance (with its source) and pass/fail. Exit 0 when every check passes, "
               "1 otherwise.")


def add_arguments(validate: argparse.ArgumentParser) -> None:
    validate.add_argument("cases", nargs="*", metavar="CASE", help="cases to run (default: all)")
    validate.add_argument("--solver", default=None,
                          help="solver for the cases (default: each case's own; dfsph, lobovsky: deltasph)")
    validate.add_argument("--out", default="validation", help="folder for the PNG plots (default ./validation)")
    validate.add_argument("--resolution", type=int, default=None, metavar="N",
                          help="resolution of the cases that take one (particles across the column or tank)")
    validate.add_argument("--compare-dfsph", action="store_true",
                          help="lobovsky: also run dfsph on the case and report its smoothness beside")


def run(args: argparse.Namespace) -> int:
    from .. import validation  # noqa: PLC0415

    if args.solver is not None and args.solver not in _solvers.names():
        raise CliError("--solver", args.solver, f"unknown solver; choose one of {', '.join(_solvers.names())}")
    if args.resolution is not None and args.resolution < 4:
        raise CliError("--resolution", str(args.resolution), "needs at least 4 particles across")
    names = args.cases or validation.names()
    for name in names:
        if name not in validation.CASES:
            raise CliError("CASE", name, f"unknown validation case; choose from {', '.join(validation.names())}")
    options = {"resolution": args.resolution, "compare_dfsph": args.compare_dfsph or None}
    results = []
    for name in names:
        print(f"running {name} ...", flush=True)
        case = validation.CASES[name]
        kw = {key: value for key, value in options.items() if value is not None and case.takes(key)}
        results.append(validation.run_case(name, args.solver, Path(args.out), **kw))
    print(validation.format_table(results))
    ok = all(r.passed for r in results)
    print("all checks pass" if ok else "some checks FAIL")
    return 0 if ok else 1
