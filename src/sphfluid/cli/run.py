"""``sphfluid run``: a scene headless, into a run folder (scene.toml, frames, summary.json).

:func:`run_scene` is the command as a function of its options, which ``sphfluid start`` calls
too; :class:`ProgressBar` and :func:`finish` serve ``sphfluid resume`` as well.
"""

from __future__ import annotations

import argparse
import os
import sys
import time as _time
from pathlib import Path

from .. import params as _params
from .. import preflight as _preflight
from .. import scenes as _scenes
from .. import solvers as _solvers
from ..io import formats as _formats
from ..io import run as _run
from ..params import ParameterError
from .common import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_UNSTABLE,
    CliError,
    add_checkpoint_and_log_arguments,
    error,
    isatty,
    positive_float,
    step_count,
)

# io/formats.py turns OSErrors of the writers into OutputError (FormatUnavailable: a missing package)
_OUTPUT_ERRORS = tuple(e for e in (getattr(_formats, "OutputError", None),) if e is not None) + (OSError,)
_FORMAT_UNAVAILABLE = getattr(_formats, "FormatUnavailable", ())

HELP = "run a scene headless and write a run folder"
DESCRIPTION = "Run a scene headless: scene.toml (resolved), frames and summary.json in a run folder."


def add_arguments(run: argparse.ArgumentParser) -> None:
    run.add_argument("scene", metavar="SCENE_OR_FILE",
                     help=f"a built-in scene ({', '.join(_scenes.names())}) or a scene file (.toml)")
    run.add_argument("--dim", type=int, choices=(2, 3), default=None,
                     help="2 or 3 (built-in scenes: default 2; files: must match the file's dimension)")
    run.add_argument("--solver", metavar="NAME", default=None,
                     help=f"override the scene's solver ({', '.join(_solvers.names())})")
    until = run.add_mutually_exclusive_group()
    until.add_argument("--time", type=positive_float, metavar="T", default=None,
                       help="simulated seconds to run (default: the scene's end_time)")
    until.add_argument("--steps", type=step_count, metavar="N", default=None, help="number of time steps to run")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="assignments",
                     help="override a parameter (repeatable); `sphfluid params` lists them; vectors as 0,-9.81")
    run.add_argument("--out", metavar="DIR", default=None,
                     help="run folder (default: runs/<scene>-<dim>d-<YYYYmmdd-HHMMSS>); must be new or empty")
    run.add_argument("--frame-rate", type=positive_float, metavar="F", default=None,
                     help="frames per simulated second (default: the scene's [output] frame_rate)")
    run.add_argument("--format", action="append", default=None, metavar="NAME", dest="formats",
                     help=f"frame format, repeatable ({', '.join(_formats.names())}; default: the scene's "
                          "[output] formats)")
    add_checkpoint_and_log_arguments(run, defaults=True)
    run.add_argument("--dry-run", action="store_true",
                     help="print the pre-flight estimate (particles, memory, disk per frame, steps) and exit "
                          "without running")
    run.add_argument("--no-progress", action="store_true", help="no progress bar (it is off anyway when "
                                                                "stderr is not a terminal)")
    run.add_argument("--quiet", "-q", action="store_true",
                     help="print only the run folder's path (and errors)")


def run(args: argparse.Namespace) -> int:
    return run_scene(args.scene, dim=args.dim, solver=args.solver, assignments=args.assignments,
                     formats=args.formats, out=args.out, time=args.time, steps=args.steps,
                     frame_rate=args.frame_rate, checkpoint_every=args.checkpoint_every,
                     checkpoint_seconds=args.checkpoint_seconds, dry_run=args.dry_run,
                     no_progress=args.no_progress, quiet=args.quiet)


def run_scene(scene: str, *, dim: int | None = None, solver: str | None = None, assignments=(), formats=None,
              out: str | None = None, time: float | None = None, steps: int | None = None,
              frame_rate: float | None = None, checkpoint_every: int | None = None,
              checkpoint_seconds: float = _run.DEFAULT_CHECKPOINT_SECONDS, dry_run: bool = False,
              no_progress: bool = False, quiet: bool = False) -> int:
    """``sphfluid run`` with these options; returns the exit code (bad input raises CliError / SceneError)."""
    formats = formats or None
    sim, estimate = build_simulation(scene, dim, solver, assignments, formats, time, steps, frame_rate,
                                     quiet=quiet, dry_run=dry_run)
    if sim is None:  # --dry-run: the estimate, nothing built or written
        print(f"sphfluid run --dry-run: {scene} ({estimate.dim}D, {estimate.solver})")
        for line in estimate.lines():
            print(f"  {line}")
        for warning in estimate.clip_warnings:
            print(f"  note: {warning}")
        if estimate.available_bytes is not None:
            print(f"  memory check: {'fits' if estimate.fits else 'does NOT fit (the run would be refused)'}")
        return EXIT_OK
    folder_path = Path(out) if out else _run.default_run_dir(sim.scene.name, sim.dim)
    try:
        folder = _run.RunFolder.create(folder_path)
    except _run.RunFolderError as exc:
        raise CliError(exc.path, "--out", exc.reason) from None
    end_time = None if steps is not None else (time if time is not None else sim.scene.end_time)
    if not quiet:
        until = f"{steps} steps" if steps is not None else f"until t = {end_time:g} s"
        step = (f"dt <= {sim.params.time_step:g} s (CFL)" if sim.solver.adaptive_step
                else f"dt = {sim.params.time_step:g} s")
        print(f"sphfluid run: {sim.scene.name} ({sim.dim}D, {sim.solver_name}), {sim.state.n} particles, "
              f"{step}, {until} -> {folder.path}", flush=True)
        print("  pre-flight: " + "; ".join(estimate.lines()[1:]), flush=True)
    bar = ProgressBar(sim, end_time, steps, enabled=not (no_progress or quiet))
    return finish(quiet, folder.path, lambda: _run.run_headless(
        sim, folder, end_time=end_time, steps=steps, frame_rate=frame_rate, formats=formats,
        progress=bar, checkpoint_every=checkpoint_every, checkpoint_seconds=checkpoint_seconds))


def build_simulation(scene_name: str, dim, solver, assignments, formats, time, steps, frame_rate,
                     quiet: bool = False, dry_run: bool = False):
    """Scene, solver and parameters from the command line, validated: (the Simulation, the estimate);
    with ``dry_run`` the Simulation is None (nothing is built)."""
    from ..simulation import Simulation  # noqa: PLC0415

    scene = _scenes.load(scene_name, dim)
    solver = solver or scene.solver
    if solver not in _solvers.names():
        raise CliError("--solver", solver, f"unknown solver; choose one of {', '.join(_solvers.names())}")
    try:
        params = _params.Params(scene.dim, scene.parameters, solver)
    except ParameterError as exc:  # the scene validated them already; defensive
        raise CliError(scene.source, f"parameters.{exc.key}", exc.reason) from None
    for assignment in assignments:
        try:
            params.set_from_text(assignment)
        except ParameterError as exc:
            raise CliError("--set", exc.key, exc.reason) from None
        key = assignment.split("=", 1)[0].strip()
        if not _params.reads(solver, key) and not quiet:
            print(f"sphfluid: note: --set {key}: the {solver} solver does not read this parameter",
                  file=sys.stderr)
    for name in formats or []:
        if name not in _formats.names():
            raise CliError("--format", name, f"unknown format; choose from {', '.join(_formats.names())}")
    end_time = None if steps is not None else (time if time is not None else scene.end_time)
    estimate = _preflight.estimate(scene, params, formats=formats, end_time=end_time, steps=steps,
                                   frame_rate=frame_rate, solver=solver)
    if dry_run:
        return None, estimate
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
    return sim, estimate


def finish(quiet: bool, folder: Path, execute) -> int:
    """Run ``execute()`` (a headless run or resume), report how it ended, return the exit code."""
    try:
        result = execute()
    except _FORMAT_UNAVAILABLE as exc:  # a format whose package is not installed
        raise CliError("--format", getattr(exc, "format", "?"), exc.reason) from None
    except _OUTPUT_ERRORS as exc:  # disk full, permissions: summary.json says "failed" where it could be written
        path, reason = getattr(exc, "path", folder), getattr(exc, "reason", None) or str(exc)
        error(f"{path}: (write): {reason}")
        return 1
    # the unstable and interrupted messages went to the log (stderr and run.log) already
    if quiet:
        print(folder)
    else:
        print(f"{result.status}: {result.steps} steps to t = {result.simulated_time:.4g} s in "
              f"{result.wall_time:.3g} s wall ({result.particle_steps_per_second:.3g} particle-steps/s), "
              f"{result.frames} frames")
        print(f"run folder: {folder}")
    return {_run.COMPLETED: EXIT_OK, _run.UNSTABLE: EXIT_UNSTABLE,
            _run.INTERRUPTED: EXIT_INTERRUPTED}.get(result.status, 1)


class ProgressBar:
    """tqdm bar in simulated time (or steps) with particle-steps/s; off when stderr is no terminal."""

    def __init__(self, sim, end_time: float | None, steps: int | None, enabled: bool):
        from tqdm import tqdm  # noqa: PLC0415 - only runs need it

        self.sim = sim
        self.by_steps = steps is not None
        self.start_step, self.start_time = sim.step_count, sim.time
        enabled = enabled and isatty(sys.stderr)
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


