"""``sphfluid sweep SWEEP.toml``: a parameter study on Dask (:mod:`sphfluid.sweep`).

Exit codes: 0 every case done, 1 some cases failed, 2 bad input or an unwritable output.
"""

from __future__ import annotations

import argparse

from .common import EXIT_BAD_INPUT, CliError, error

HELP = "a parameter study on Dask (LocalCluster, or --scheduler ADDRESS)"
DESCRIPTION = None


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("sweep", metavar="SWEEP.toml", help="the sweep file (see docs/outputs.md)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="Dask scheduler address (tcp://host:8786); default: a LocalCluster on this machine")
    p.add_argument("--workers", type=int, default=2, metavar="N",
                   help="LocalCluster worker processes, one thread each (default 2)")
    p.add_argument("--out", metavar="DIR", default=None, help="results folder (default ./sweep-NAME)")
    p.add_argument("--no-plot", action="store_true", help="skip metrics.png")
    p.add_argument("--quiet", action="store_true", help="no progress lines")


def run(args: argparse.Namespace) -> int:
    from .. import sweep as _sweep  # noqa: PLC0415  (dask loads only when a sweep runs)
    from ..io.formats import OutputError  # noqa: PLC0415

    if args.workers < 1:
        raise CliError("--workers", str(args.workers), "must be >= 1")
    try:
        res = _sweep.run_sweep(args.sweep, scheduler=args.scheduler, workers=args.workers, out=args.out,
                               quiet=args.quiet, plot=not args.no_plot)
    except _sweep.SweepError as exc:
        error(str(exc))
        return EXIT_BAD_INPUT
    except OutputError as exc:
        error(f"{exc.path}: (write): {exc.reason}")
        return EXIT_BAD_INPUT
    except ImportError as exc:  # dask or pandas missing
        error(f"sweep: needs {exc.name or exc}; pip install 'sphfluid[sweep]'")
        return EXIT_BAD_INPUT
    print(f"{res.ran} cases run, {res.skipped} reused, {len(res.failed)} failed; results in {res.out}"
          + (f", plot {res.plot}" if res.plot else ""))
    return 1 if res.failed else 0
