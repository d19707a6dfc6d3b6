"""``sphfluid bench``: the throughput, compile-time and neighbour-search benchmarks (:mod:`sphfluid.bench`)."""

from __future__ import annotations

import argparse

from .. import solvers as _solvers
from .common import EXIT_OK, CliError, particle_count, positive_float

HELP = "throughput, compile-time and neighbour-search benchmarks"
DESCRIPTION = ("Measure particle-steps/s of muller2003 on the dam break, linear cost, JIT compile times and "
               "all-pairs vs grid neighbour search. Targets and PASS/FAIL are printed; the exit code is 0 unless "
               "the benchmark fails to run. The manual's benchmarks page (docs/developer/benchmarks.md) explains every figure.")


def add_arguments(bench: argparse.ArgumentParser) -> None:
    bench.add_argument("--quick", action="store_true",
                       help="small sizes and short timings for CI smoke use (seconds, not minutes)")
    bench.add_argument("--json", metavar="FILE", default=None, help="also write every figure to FILE as JSON")
    bench.add_argument("--dim", type=int, choices=(2, 3), default=None,
                       help="only this dimension in the throughput table (default: both)")
    bench.add_argument("--sizes", type=particle_count, nargs="+", metavar="N", default=None,
                       help="particle counts for the throughput table, e.g. 10000 100000 (or 10k 100k)")
    bench.add_argument("--repeats", type=int, default=None, metavar="N",
                       help="timed windows per throughput row, each on a fresh run; the verdict uses the median "
                            "(default 3, 1 with --quick)")
    bench.add_argument("--solvers", nargs="+", metavar="NAME", default=None,
                       help="instead: particle-simulated-seconds per wall second of these solvers on a 3D "
                            "dam break (4 x 1.5 x 3 m tank, 1 m cube, dx 0.025 m; see docs/solvers.md)")
    bench.add_argument("--span", type=positive_float, default=1.0, metavar="T",
                       help="with --solvers: simulated seconds to time (default 1.0)")


def run(args: argparse.Namespace) -> int:
    if args.solvers:
        unknown = [n for n in args.solvers if n not in _solvers.names()]
        if unknown:
            raise CliError("--solvers", unknown[0], f"unknown solver; choose from {', '.join(_solvers.names())}")
        from ..bench import solvers as _bench_solvers  # noqa: PLC0415 - heavy, and only this command needs it

        results = _bench_solvers.report(args.solvers, args.span)
        if args.json:
            from ..bench import throughput as _throughput  # noqa: PLC0415

            figures = {"machine": _throughput.machine(), "scene": "3D dam break (bench --solvers)",
                       "span_scene": _bench_solvers.SCENE_TITLE, "span": args.span,
                       "solver_runs": [r.as_dict() for r in results]}
            _write_json(_throughput, figures, args.json)
        return EXIT_OK
    from ..bench import throughput as _throughput  # noqa: PLC0415

    dims = (args.dim,) if args.dim else (2, 3)
    results = _throughput.run_all(quick=args.quick, dims=dims, sizes=args.sizes, report=print, repeats=args.repeats)
    if args.json:
        _write_json(_throughput, results, args.json)
    return EXIT_OK


def _write_json(throughput, figures: dict, path: str) -> None:
    try:
        throughput.write_json(figures, path)
    except OSError as exc:
        raise CliError(path, "--json", f"cannot write: {exc.strerror or exc}") from None
    print(f"figures written to {path}")
