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

Warnings (time step clamped, the stability guard tripping, an interruption) are logged
through the ``sphfluid`` logger: to stderr at ``--log-level`` (default warning) and to the
run folder's ``run.log`` (INFO and up).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time as _time
from pathlib import Path

from . import __version__
from . import logs as _logs
from . import params as _params
from . import preflight as _preflight
from . import scenes as _scenes
from . import solvers as _solvers
from .io import checkpoint as _checkpoint
from .io import formats as _formats
from .io import run as _run
from .params import ParameterError
from .scenes import SceneError

# io/formats.py turns OSErrors of the writers into OutputError (FormatUnavailable: a missing package)
_OUTPUT_ERRORS = tuple(e for e in (getattr(_formats, "OutputError", None),) if e is not None) + (OSError,)
_FORMAT_UNAVAILABLE = getattr(_formats, "FormatUnavailable", ())

EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_UNSTABLE = 3
EXIT_INTERRUPTED = 130
#: simulated seconds of `sphfluid start`'s headless dam break (the whole collapse and first splash)
START_TIME = 2.0


class CliError(Exception):
    """Bad input, reported as ``<source>: <key>: <reason>`` like a SceneError."""

    def __init__(self, source: str, key: str, reason: str):
        super().__init__(f"{source}: {key}: {reason}")
        self.source, self.key, self.reason = source, key, reason


# --- argument types (argparse turns their errors into "usage ... error", exit 2) -------

def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def _step_count(text: str) -> int:
    value = _count(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def _seconds_or_off(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not (value >= 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be >= 0 (0: off), got {text!r}")
    return value


def _add_checkpoint_and_log_arguments(p: argparse.ArgumentParser, defaults: bool) -> None:
    """--checkpoint-every/--checkpoint-seconds (run: with defaults; resume: the run's own) and --log-level."""
    every_default = "default off" if defaults else "default: the run's own setting"
    seconds_default = f"default {_run.DEFAULT_CHECKPOINT_SECONDS:g}" if defaults else "default: the run's own setting"
    p.add_argument("--checkpoint-every", type=_count, metavar="N", default=None,
                   help=f"also write a checkpoint every N steps (0: off; {every_default})")
    p.add_argument("--checkpoint-seconds", type=_seconds_or_off, metavar="S",
                   default=_run.DEFAULT_CHECKPOINT_SECONDS if defaults else None,
                   help=f"write a checkpoint every S seconds of wall time (0: off; {seconds_default}); one is "
                        "always written at the start, at Ctrl-C and at the end")
    p.add_argument("--log-level", choices=_logs.LEVELS, default="warning", type=str.lower,
                   help="what the log shows on stderr (default: warning); run.log in the run folder "
                        "always has info and up")


def _particle_count(text: str) -> int:
    value = _count(text.replace("_", "").lower().replace("k", "000"))
    if value < 10:
        raise argparse.ArgumentTypeError(f"a benchmark size needs at least 10 particles, got {text!r}")
    return value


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

    run = sub.add_parser("run", help="run a scene headless and write a run folder",
                         description="Run a scene headless: scene.toml (resolved), frames and summary.json "
                                     "in a run folder.")
    run.add_argument("scene", metavar="SCENE_OR_FILE",
                     help=f"a built-in scene ({', '.join(_scenes.names())}) or a scene file (.toml)")
    run.add_argument("--dim", type=int, choices=(2, 3), default=None,
                     help="2 or 3 (built-in scenes: default 2; files: must match the file's dimension)")
    run.add_argument("--solver", metavar="NAME", default=None,
                     help=f"override the scene's solver ({', '.join(_solvers.names())})")
    until = run.add_mutually_exclusive_group()
    until.add_argument("--time", type=_positive_float, metavar="T", default=None,
                       help="simulated seconds to run (default: the scene's end_time)")
    until.add_argument("--steps", type=_step_count, metavar="N", default=None, help="number of time steps to run")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="assignments",
                     help="override a parameter (repeatable); `sphfluid params` lists them; vectors as 0,-9.81")
    run.add_argument("--out", metavar="DIR", default=None,
                     help="run folder (default: runs/<scene>-<dim>d-<YYYYmmdd-HHMMSS>); must be new or empty")
    run.add_argument("--frame-rate", type=_positive_float, metavar="F", default=None,
                     help="frames per simulated second (default: the scene's [output] frame_rate)")
    run.add_argument("--format", action="append", default=None, metavar="NAME", dest="formats",
                     help=f"frame format, repeatable ({', '.join(_formats.names())}; default: the scene's "
                          "[output] formats)")
    _add_checkpoint_and_log_arguments(run, defaults=True)
    run.add_argument("--dry-run", action="store_true",
                     help="print the pre-flight estimate (particles, memory, disk per frame, steps) and exit "
                          "without running")
    run.add_argument("--no-progress", action="store_true", help="no progress bar (it is off anyway when "
                                                                "stderr is not a terminal)")
    run.add_argument("--quiet", "-q", action="store_true",
                     help="print only the run folder's path (and errors)")
    run.set_defaults(func=cmd_run)

    resume = sub.add_parser("resume", help="continue a run folder from its checkpoint (after a kill or Ctrl-C)",
                            description="Continue a run from RUN_DIR/checkpoint.npz to its original end. The "
                                        "result is bitwise the same as a run that was never stopped (same "
                                        "thread count); frames from the checkpoint on are written again.")
    resume.add_argument("run_dir", metavar="RUN_DIR", help="the run folder of `sphfluid run`")
    _add_checkpoint_and_log_arguments(resume, defaults=False)
    resume.add_argument("--no-progress", action="store_true", help="no progress bar")
    resume.add_argument("--quiet", "-q", action="store_true", help="print only the run folder's path (and errors)")
    resume.set_defaults(func=cmd_resume)

    scenes = sub.add_parser("scenes", help="list the built-in scenes, or print one as a commented template",
                            description="List the built-in scenes; --show NAME prints one as a complete, "
                                        "commented TOML scene file to copy and edit.")
    scenes.add_argument("--show", metavar="NAME", default=None,
                        help="print this built-in scene as a commented TOML template")
    scenes.add_argument("--dim", type=int, choices=(2, 3), default=2, help="with --show: 2D or 3D (default 2)")
    scenes.set_defaults(func=cmd_scenes)

    params = sub.add_parser("params", help="list every parameter: name, symbol, unit, default, range, meaning")
    params.add_argument("--solver", metavar="NAME", default=None, help="only the parameters this solver reads")
    params.add_argument("--markdown", action="store_true", help="as a Markdown table (for the docs)")
    params.set_defaults(func=cmd_params)

    bench = sub.add_parser("bench", help="throughput, compile-time and neighbour-search benchmarks",
                           description="Measure particle-steps/s of muller2003 on the dam break, linear cost, "
                                       "JIT compile times and all-pairs vs grid neighbour search. Targets and "
                                       "PASS/FAIL are printed; the exit code is 0 unless the benchmark fails "
                                       "to run. benchmarks/README.md explains every figure.")
    bench.add_argument("--quick", action="store_true",
                       help="small sizes and short timings for CI smoke use (seconds, not minutes)")
    bench.add_argument("--json", metavar="FILE", default=None, help="also write every figure to FILE as JSON")
    bench.add_argument("--dim", type=int, choices=(2, 3), default=None,
                       help="only this dimension in the throughput table (default: both)")
    bench.add_argument("--sizes", type=_particle_count, nargs="+", metavar="N", default=None,
                       help="particle counts for the throughput table, e.g. 10000 100000 (or 10k 100k)")
    bench.add_argument("--repeats", type=int, default=None, metavar="N",
                       help="timed windows per throughput row, each on a fresh run; the verdict uses the median "
                            "(default 3, 1 with --quick)")
    bench.add_argument("--solvers", nargs="+", metavar="NAME", default=None,
                       help="instead: particle-simulated-seconds per wall second of these solvers on a 3D "
                            "dam break (4 x 1.5 x 3 m tank, 1 m cube, dx 0.025 m; see docs/solvers.md)")
    bench.add_argument("--span", type=_positive_float, default=1.0, metavar="T",
                       help="with --solvers: simulated seconds to time (default 1.0)")
    bench.set_defaults(func=cmd_bench)

    from . import viewer as _viewer  # light: the window libraries load only when it opens  # noqa: PLC0415

    view = sub.add_parser("view", help="the real-time viewer: every parameter live (needs a display)",
                          description="Open the real-time viewer. Keys: space pause, s step, r reset, q quit; "
                                      "left-drag pushes the fluid, Shift+left-drag pulls; right-drag pans (2D) or orbits "
                                      "(3D), the wheel zooms.")
    _viewer.add_view_arguments(view)
    view.set_defaults(func=_viewer.run_from_args)

    from . import sweep as _sweep  # noqa: PLC0415  (dask loads only when a sweep runs)

    sweep = sub.add_parser("sweep", help="a parameter study on Dask (LocalCluster, or --scheduler ADDRESS)")
    _sweep.build_parser(sweep)
    sweep.set_defaults(func=_sweep.run_args)

    validate = sub.add_parser("validate", help="physics checks against experiments and analytic solutions",
                              description="Run validation cases (all by default), write a PNG plot per case "
                                          "against its reference and print quantity, error, tolerance (with its "
                                          "source) and pass/fail. Exit 0 when every check passes, 1 otherwise.")
    validate.add_argument("cases", nargs="*", metavar="CASE", help="cases to run (default: all)")
    validate.add_argument("--solver", default=None,
                          help="solver for the cases (default: each case's own; dfsph, lobovsky: deltasph)")
    validate.add_argument("--out", default="validation", help="folder for the PNG plots (default ./validation)")
    validate.add_argument("--resolution", type=int, default=None, metavar="N",
                          help="resolution of the cases that take one (particles across the column or tank)")
    validate.add_argument("--compare-dfsph", action="store_true",
                          help="lobovsky: also run dfsph on the case and report its smoothness beside")
    validate.set_defaults(func=cmd_validate)

    start = sub.add_parser("start", help="the main job: the viewer where there is a display, otherwise a "
                                         "headless dam break writing a video and a ParaView series")
    start.add_argument("--dim", type=int, choices=(2, 3), default=2)
    start.add_argument("--out", metavar="DIR", default=None, help="run folder for the headless run")
    start.add_argument("--headless", action="store_true", help="skip the viewer even if a display exists")
    start.add_argument("--time", type=_positive_float, metavar="T", default=START_TIME,
                       help=f"simulated seconds of the headless run (default {START_TIME:g})")
    start.set_defaults(func=cmd_start)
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
        _error(str(exc))
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("sphfluid: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # `sphfluid params | head`: the reader left; do not print a traceback at exit
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141


def _error(text: str) -> None:
    print(f"sphfluid: error: {text}", file=sys.stderr)


# --- run -------------------------------------------------------------------------------

class ProgressBar:
    """tqdm bar in simulated time (or steps) with particle-steps/s; off when stderr is no terminal."""

    def __init__(self, sim, end_time: float | None, steps: int | None, enabled: bool):
        from tqdm import tqdm  # noqa: PLC0415 - only runs need it

        self.sim = sim
        self.by_steps = steps is not None
        self.start_step, self.start_time = sim.step_count, sim.time
        enabled = enabled and _isatty(sys.stderr)
        if self.by_steps:
            total = steps
            fmt = "{desc}{percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} steps [{elapsed}<{remaining}{postfix}]"
        else:
            total = max(end_time - sim.time, 0.0)
            fmt = "{desc}{percentage:3.0f}%|{bar}| t {n:.3f}/{total:.3f} s [{elapsed}<{remaining}{postfix}]"
        # a terminal that reports no size (e.g. under `script`) would get an empty bar
        try:
            size = os.get_terminal_size(sys.stderr.fileno())
            sized = size.columns > 0 and size.lines > 0
        except (OSError, ValueError, AttributeError):
            sized = False
        self.bar = tqdm(total=total, desc=f"{sim.scene.name} {sim.dim}D ", file=sys.stderr, bar_format=fmt,
                        disable=not enabled, dynamic_ncols=sized, ncols=None if sized else 100,
                        nrows=None if sized else 24, leave=True)
        self._mark = (_time.perf_counter(), sim.step_count, sim.wall_time)

    def update(self, sim) -> None:
        if self.bar.disable:
            return
        if self.by_steps:
            done = sim.step_count - self.start_step
        else:
            done = min(sim.time - self.start_time, self.bar.total)
            if self.bar.total - done < 1e-9 * self.bar.total:  # round-off in the summed dt
                done = self.bar.total
        self.bar.update(done - self.bar.n)
        now = _time.perf_counter()
        if now - self._mark[0] > 0.5:
            # the recent rate (stepping time only, frame writing excluded), not the average since start
            _, step0, wall0 = self._mark
            self._mark = (now, sim.step_count, sim.wall_time)
            wall = sim.wall_time - wall0
            rate = sim.state.n * (sim.step_count - step0) / wall if wall > 0 else 0.0
            text = f"{rate:.3g} particle-steps/s"
            if self.by_steps:
                text = f"t {sim.time:.4g} s, " + text
            self.bar.set_postfix_str(text, refresh=False)

    def close(self) -> None:
        self.bar.close()


def _isatty(stream) -> bool:
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False


def _build_simulation(args):
    """Scene, solver and parameters from the command line, validated; the Simulation."""
    from .simulation import Simulation  # noqa: PLC0415

    scene = _scenes.load(args.scene, args.dim)
    solver = args.solver or scene.solver
    if solver not in _solvers.names():
        raise CliError("--solver", solver, f"unknown solver; choose one of {', '.join(_solvers.names())}")
    try:
        params = _params.Params(scene.dim, scene.parameters, solver)
    except ParameterError as exc:  # the scene validated them already; defensive
        raise CliError(scene.source, f"parameters.{exc.key}", exc.reason) from None
    for assignment in args.assignments:
        try:
            params.set_from_text(assignment)
        except ParameterError as exc:
            raise CliError("--set", exc.key, exc.reason) from None
        key = assignment.split("=", 1)[0].strip()
        if not _params.declaration(key).applies_to(solver) and not args.quiet:
            print(f"sphfluid: note: --set {key}: the {solver} solver does not read this parameter",
                  file=sys.stderr)
    formats = args.formats or None
    for name in formats or []:
        if name not in _formats.names():
            raise CliError("--format", name, f"unknown format; choose from {', '.join(_formats.names())}")
    end_time = None if args.steps is not None else (args.time if args.time is not None else scene.end_time)
    estimate = _preflight.estimate(scene, params, formats=formats, end_time=end_time, steps=args.steps,
                                   frame_rate=args.frame_rate, solver=solver)
    if getattr(args, "dry_run", False):
        return None, formats, estimate
    try:
        estimate.check(scene.source)
        sim = Simulation(scene, params, solver)
    except _preflight.PreflightError as exc:
        raise CliError(exc.source, exc.key, exc.reason) from None
    except MemoryError:
        raise CliError(scene.source, "particle_spacing",
                       f"particle_spacing = {params.particle_spacing:g} m makes too many particles for memory") from None
    except ValueError as exc:  # no particles at this spacing, or a grid too large
        key = "particle_spacing" if "spacing" in str(exc) else "(scene)"
        raise CliError(scene.source, key, str(exc)) from None
    return sim, formats, estimate


def cmd_run(args) -> int:
    sim, formats, estimate = _build_simulation(args)
    if sim is None:  # --dry-run: the estimate, nothing built or written
        print(f"sphfluid run --dry-run: {args.scene} ({estimate.dim}D, {estimate.solver})")
        for line in estimate.lines():
            print(f"  {line}")
        for warning in estimate.clip_warnings:
            print(f"  note: {warning}")
        if estimate.available_bytes is not None:
            print(f"  memory check: {'fits' if estimate.fits else 'does NOT fit (the run would be refused)'}")
        return EXIT_OK
    out = Path(args.out) if args.out else _run.default_run_dir(sim.scene.name, sim.dim)
    try:
        folder = _run.RunFolder.create(out)
    except _run.RunFolderError as exc:
        raise CliError(exc.path, "--out", exc.reason) from None
    end_time = None if args.steps is not None else (args.time if args.time is not None else sim.scene.end_time)
    if not args.quiet:
        until = f"{args.steps} steps" if args.steps is not None else f"until t = {end_time:g} s"
        step = (f"dt <= {sim.params.time_step:g} s (CFL)" if sim.solver.adaptive_step
                else f"dt = {sim.params.time_step:g} s")
        print(f"sphfluid run: {sim.scene.name} ({sim.dim}D, {sim.solver_name}), {sim.state.n} particles, "
              f"{step}, {until} -> {folder.path}", flush=True)
        print("  pre-flight: " + "; ".join(estimate.lines()[1:]), flush=True)
    bar = ProgressBar(sim, end_time, args.steps, enabled=not (args.no_progress or args.quiet))
    checkpoints = dict(checkpoint_every=getattr(args, "checkpoint_every", None),
                       checkpoint_seconds=getattr(args, "checkpoint_seconds", _run.DEFAULT_CHECKPOINT_SECONDS))
    return _finish(args, folder.path, lambda: _run.run_headless(
        sim, folder, end_time=end_time, steps=args.steps, frame_rate=args.frame_rate, formats=formats,
        progress=bar, **checkpoints))


def cmd_resume(args) -> int:
    path = Path(args.run_dir)
    try:
        resumption = _run.load_resumption(path)
    except _run.RunFolderError as exc:
        raise CliError(exc.path, "RUN_DIR", exc.reason) from None
    except _checkpoint.CheckpointError as exc:
        raise CliError(str(exc.path), "checkpoint", exc.reason) from None
    except (OSError, MemoryError) as exc:
        raise CliError(str(path), "checkpoint", f"cannot be read: {exc}") from None
    except SceneError:
        raise
    except _preflight.PreflightError as exc:  # the run does not fit in this machine's memory
        raise CliError(exc.source, exc.key, exc.reason) from None
    except (KeyError, TypeError, ValueError, IndexError) as exc:  # a record that read() let through
        raise CliError(str(path / _checkpoint.CHECKPOINT_FILE), "checkpoint",
                       f"does not fit this sphfluid ({type(exc).__name__}: {' '.join(str(exc).split())})") from None
    sim, plan = resumption.sim, resumption.plan
    summary_status = _run._summary_status(resumption.folder)
    if summary_status == _run.UNSTABLE:
        raise CliError(str(path), "status", "the run was stopped by the stability guard; resuming would repeat "
                                            "that: change the parameters and start a new run")
    if not args.quiet:
        until = (f"{plan.target_steps} steps" if plan.end_step is not None else f"until t = {plan.end_time:g} s")
        print(f"sphfluid resume: {sim.scene.name} ({sim.dim}D, {sim.solver_name}), {sim.state.n} particles, "
              f"from step {sim.step_count} (t = {sim.time:.4g} s), {until} -> {path}", flush=True)
    steps_left = None if plan.end_step is None else max(plan.end_step - sim.step_count, 0)
    bar = ProgressBar(sim, plan.end_time, steps_left, enabled=not (args.no_progress or args.quiet))
    return _finish(args, path, lambda: _run.resume_headless(
        resumption, progress=bar, checkpoint_every=args.checkpoint_every,
        checkpoint_seconds=args.checkpoint_seconds))


def _finish(args, folder: Path, execute) -> int:
    """Run ``execute()`` (a headless run or resume), report how it ended, return the exit code."""
    try:
        result = execute()
    except _FORMAT_UNAVAILABLE as exc:  # a format whose package is not installed
        raise CliError("--format", getattr(exc, "format", "?"), exc.reason) from None
    except _OUTPUT_ERRORS as exc:  # disk full, permissions: summary.json says "failed" where it could be written
        path, reason = getattr(exc, "path", folder), getattr(exc, "reason", None) or str(exc)
        _error(f"{path}: (write): {reason}")
        return 1
    # the unstable and interrupted messages went to the log (stderr and run.log) already
    if args.quiet:
        print(folder)
    else:
        print(f"{result.status}: {result.steps} steps to t = {result.simulated_time:.4g} s in "
              f"{result.wall_time:.3g} s wall ({result.particle_steps_per_second:.3g} particle-steps/s), "
              f"{result.frames} frames")
        print(f"run folder: {folder}")
    return {_run.COMPLETED: EXIT_OK, _run.UNSTABLE: EXIT_UNSTABLE,
            _run.INTERRUPTED: EXIT_INTERRUPTED}.get(result.status, 1)


# --- listings --------------------------------------------------------------------------

def cmd_scenes(args) -> int:
    if getattr(args, "show", None) is not None:
        from .scenes.template import scene_template  # noqa: PLC0415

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


def cmd_params(args) -> int:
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


def cmd_validate(args) -> int:
    from . import validate as _validate  # noqa: PLC0415 - matplotlib loads only for this command

    if args.solver is not None and args.solver not in _solvers.names():
        raise CliError("--solver", args.solver, f"unknown solver; choose one of {', '.join(_solvers.names())}")
    if args.resolution is not None and args.resolution < 4:
        raise CliError("--resolution", str(args.resolution), "needs at least 4 particles across")
    argv = [*args.cases]
    if args.solver is not None:
        argv += ["--solver", args.solver]
    argv += ["--out", args.out]
    if args.resolution is not None:
        argv += ["--resolution", str(args.resolution)]
    if args.compare_dfsph:
        argv.append("--compare-dfsph")
    return _validate.main(argv)


def _display_available() -> bool:
    if sys.platform in ("win32", "darwin"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def cmd_start(args) -> int:
    """The README's main command: the viewer, or a headless dam break with video + ParaView."""
    from . import viewer as _viewer  # noqa: PLC0415

    if not args.headless and _display_available():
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
    run_args = argparse.Namespace(scene="dam-break", dim=args.dim, solver=None, assignments=[], formats=formats,
                                  out=str(folder), time=args.time, steps=None, frame_rate=None, no_progress=False,
                                  quiet=False, checkpoint_every=None,
                                  checkpoint_seconds=_run.DEFAULT_CHECKPOINT_SECONDS)
    code = cmd_run(run_args)
    if code == EXIT_OK:
        _print_outputs(folder)
    return code


def _print_outputs(folder: Path) -> None:
    videos = sorted(folder.glob("**/*.mp4"))
    for pvd in sorted(folder.glob("**/*.pvd")):
        print(f"ParaView series: {pvd}  (open it in ParaView: paraview {pvd})")
    for v in videos:
        print(f"video: {v}")


def cmd_bench(args) -> int:
    from . import bench  # noqa: PLC0415 - heavy, and only this command needs it

    if args.solvers:
        from . import bench_solvers  # noqa: PLC0415

        unknown = [n for n in args.solvers if n not in _solvers.names()]
        if unknown:
            raise CliError("--solvers", unknown[0], f"unknown solver; choose from {', '.join(_solvers.names())}")
        argv = [a for n in args.solvers for a in ("--solver", n)] + ["--span", str(args.span)]
        return bench_solvers.main(argv)
    dims = (args.dim,) if args.dim else (2, 3)
    results = bench.run_all(quick=args.quick, dims=dims, sizes=args.sizes, report=print, repeats=args.repeats)
    if args.json:
        try:
            bench.write_json(results, args.json)
        except OSError as exc:
            raise CliError(args.json, "--json", f"cannot write: {exc.strerror or exc}") from None
        print(f"figures written to {args.json}")
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
