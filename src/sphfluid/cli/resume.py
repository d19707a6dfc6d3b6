"""``sphfluid resume RUN_DIR``: continue a run folder from its checkpoint to the original end."""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import preflight as _preflight
from ..io import checkpoint as _checkpoint
from ..io import run as _run
from ..scenes import SceneError
from .common import CliError, add_checkpoint_and_log_arguments
from .run import ProgressBar, finish

HELP = "continue a run folder from its checkpoint (after a kill or Ctrl-C)"
DESCRIPTION = ("Continue a run from RUN_DIR/checkpoint.npz to its original end. The result is bitwise the same "
               "as a run that was never stopped (same thread count); frames from the checkpoint on are written "
               "again.")


def add_arguments(resume: argparse.ArgumentParser) -> None:
    resume.add_argument("run_dir", metavar="RUN_DIR", help="the run folder of `sphfluid run`")
    add_checkpoint_and_log_arguments(resume, defaults=False)
    resume.add_argument("--no-progress", action="store_true", help="no progress bar")
    resume.add_argument("--quiet", "-q", action="store_true", help="print only the run folder's path (and errors)")


def run(args: argparse.Namespace) -> int:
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
    return finish(args.quiet, path, lambda: _run.resume_headless(
        resumption, progress=bar, checkpoint_every=args.checkpoint_every,
        checkpoint_seconds=args.checkpoint_seconds))

