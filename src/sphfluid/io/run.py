"""Run folders and headless runs: what ``sphfluid run`` leaves on disk, and ``sphfluid resume``.

A run folder holds::

    scene.toml            the resolved scene: every parameter's final value, the solver, the
                          end time and the output settings, so `sphfluid run scene.toml`
                          reproduces the run
    frames/...            one file per output frame and format (io/formats.py writers); frame 0
                          is the initial state, then one every 1/frame_rate simulated seconds,
                          and the state the run ended in is always the last frame
    summary.json          scene, dim, solver, particles, steps, simulated and wall time,
                          particle-steps/s, status, final diagnostics (and the message if any)
    checkpoint.npz        the latest checkpoint (io/checkpoint.py): written at the start, every
                          ``checkpoint_every`` steps and/or ``checkpoint_seconds`` of wall time,
                          at Ctrl-C and at the end; `sphfluid resume RUN_DIR` continues from it
    run.log               the run's log (INFO and up; appended to by every resume)
    last_good_state.npz   only after an unstable run: the last state the guard accepted
    probes.csv            only for a scene with [[probe]] entries: the probes' samples (io/sensors.py)
    gauges.csv            only for a scene with [[gauge]] entries: the water levels

``summary.json`` is written with status "running" when the run starts and rewritten at
the end with "completed", "unstable", "interrupted" or "failed", so a folder whose run was
killed outright still says so.

    from sphfluid.io.run import run_headless, resume_headless
    result = run_headless(sim, "runs/mine", end_time=1.0, checkpoint_every=500)
    result.status, result.path / "summary.json"
    result = resume_headless("runs/mine")          # after a kill or Ctrl-C

Resuming is exact: a run killed at any moment (even SIGKILL) and resumed ends in the same
state, bit for bit, as one that was never stopped (at a fixed thread count), and writes the
same frame sequence: frames from the checkpoint's next frame index on are written again,
the ones before it are kept as they are. docs/checkpoints.md explains what makes it exact.

Every file is written atomically (temporary name, then rename), as the frame writers do.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import logging
import math
import signal
import threading
import time as _time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from .. import safenames as _safenames
from .. import parallel
from .._version import __version__
from ..guard import UnstableSimulation
from ..logs import RUN_LOG_FILE, get_logger, run_log
from ..units import diagnostic_units
from . import checkpoint as _checkpoint
from . import formats as _formats
from . import sensors as _sensors
from .render import speed_scale

SCENE_FILE = "scene.toml"
SUMMARY_FILE = "summary.json"
LAST_GOOD_STATE_FILE = "last_good_state.npz"
CHECKPOINT_FILE = _checkpoint.CHECKPOINT_FILE

#: default wall-clock interval between checkpoints (seconds); None or 0 switches it off
DEFAULT_CHECKPOINT_SECONDS = 60.0

COMPLETED = "completed"
UNSTABLE = "unstable"
INTERRUPTED = "interrupted"
FAILED = "failed"
RUNNING = "running"

log = get_logger("run")


class RunFolderError(OSError):
    """The run folder cannot be used (exists and is not empty, or cannot be created)."""

    def __init__(self, path: str | Path, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path = str(path)
        self.reason = reason


class Progress(Protocol):
    """What :func:`run_headless` reports to (the CLI's progress bar implements it)."""

    def update(self, sim) -> None: ...

    def close(self) -> None: ...


@dataclass
class RunResult:
    """How a headless run ended; ``summary`` is what summary.json holds."""

    path: Path
    status: str
    steps: int
    simulated_time: float
    wall_time: float
    particle_steps_per_second: float
    frames: int
    message: str = ""
    summary: dict = field(default_factory=dict)


def default_run_dir(scene_name: str, dim: int, root: str | Path = "runs", now: _dt.datetime | None = None) -> Path:
    """``root/<scene>-<dim>d-<YYYYmmdd-HHMMSS>``, with ``-2``, ``-3``... if that folder exists."""
    stamp = (now or _dt.datetime.now()).strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"{_safenames.slug(scene_name)}-{dim}d-{stamp}"
    if not _safenames.inside(base, root):  # a slug has no separators or '..'; this guards the rule itself
        raise RunFolderError(base, f"the scene name {scene_name!r} would put the run folder outside {root}")
    path, k = base, 1
    while path.exists():
        k += 1
        path = base.with_name(f"{base.name}-{k}")
    return path


def _json_ready(obj: Any) -> Any:
    """numpy scalars/arrays to Python, non-finite floats to null (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): _json_ready(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_ready(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _json_ready(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


class RunFolder:
    """One run's output folder (see the module docstring for its layout)."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._writers: list = []
        self.frames_written = 0
        self.last_frame_step: int | None = None

    @classmethod
    def create(cls, path: str | Path) -> "RunFolder":
        """Make a new run folder; an existing non-empty folder is refused (no mixing of runs)."""
        path = Path(path)
        if path.exists():
            if not path.is_dir():
                raise RunFolderError(path, "exists and is not a folder")
            if any(path.iterdir()):
                raise RunFolderError(path, "the folder exists and is not empty; choose another --out or remove it")
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RunFolderError(path, f"cannot create the run folder: {exc.strerror or exc}") from None
        return cls(path)

    @classmethod
    def open(cls, path: str | Path) -> "RunFolder":
        """An existing run folder with a checkpoint, to resume (RunFolderError otherwise)."""
        path = Path(path)
        if not path.is_dir():
            raise RunFolderError(path, "no such run folder")
        if not (path / CHECKPOINT_FILE).is_file():
            why = ("the run stopped before its first checkpoint" if (path / SUMMARY_FILE).is_file()
                   else "not a run folder")
            raise RunFolderError(path, f"no {CHECKPOINT_FILE} to resume from ({why})")
        return cls(path)

    # --- files ------------------------------------------------------------------------
    def _atomic_write(self, name: str, data: bytes) -> Path:
        path = self.path / name
        with _formats.atomic_file(path) as tmp:
            tmp.write_bytes(data)
        return path

    def write_scene(self, sim, end_time: float, frame_rate: float, formats: list[str]) -> Path:
        """scene.toml: the scene as run (solver, end time, output) with every parameter's value."""
        scene = sim.scene.with_changes(solver=sim.solver_name, end_time=float(end_time),
                                       frame_rate=float(frame_rate), formats=list(formats))
        header = (f"# Resolved scene of a `sphfluid run` (from {sim.scene.source}); every parameter has its final\n"
                  f"# value, so `sphfluid run {SCENE_FILE}` reproduces the run.\n")
        return self._atomic_write(SCENE_FILE, (header + scene.to_toml(sim.params.as_dict())).encode("utf-8"))

    def write_summary(self, summary: dict) -> Path:
        text = json.dumps(_json_ready(summary), indent=2, allow_nan=False) + "\n"
        return self._atomic_write(SUMMARY_FILE, text.encode("utf-8"))

    def read_summary(self) -> dict:
        return json.loads((self.path / SUMMARY_FILE).read_text(encoding="utf-8"))

    def write_state(self, sim, name: str = LAST_GOOD_STATE_FILE) -> Path:
        """Every particle field (in particle-id order) plus time, step and dim, as one .npz."""
        path = self.path / name
        with _formats.atomic_file(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, time=sim.state.time, step=sim.state.step, dim=sim.dim, **_formats.frame_fields(sim))
        return path

    def write_checkpoint(self, sim, run: dict) -> Path:
        """checkpoint.npz (atomic; see io/checkpoint.py); ``run`` is the runner's record."""
        return _checkpoint.write(_checkpoint.capture(sim, run), self.path / CHECKPOINT_FILE)

    def read_checkpoint(self) -> _checkpoint.Checkpoint:
        return _checkpoint.read(self.path / CHECKPOINT_FILE)

    def remove_stale_temporaries(self) -> list[Path]:
        """Temporaries a killed process left (``.name.tmp-PID.ext``): never committed, so garbage."""
        removed = []
        for p in self.path.rglob(".*.tmp-*"):
            if p.is_file():
                with contextlib.suppress(OSError):
                    p.unlink()
                    removed.append(p)
        return removed

    # --- frames -----------------------------------------------------------------------
    def open_writers(self, sim, formats: list[str]) -> None:
        self._writers = [_formats.make(name, self.path, sim) for name in formats]

    def write_frame(self, sim) -> int:
        """Write the current state as the next frame in every format; returns its index."""
        index = self.frames_written
        for w in self._writers:
            w.write(index, sim)
        self.frames_written += 1
        self.last_frame_step = sim.state.step
        return index

    def write_series(self, write) -> None:
        """Let every writer that stores series (the HDF5 file) take them: ``write(h5file)``."""
        for w in self._writers:
            add = getattr(w, "add_series", None)
            if add is not None:
                add(write)

    def close_writers(self, sim, resumable: bool = False) -> None:
        """Finish every writer. ``resumable`` (an interrupted run): writers that can keep
        what a resume continues (``suspend``, e.g. the videos' rendered frames) do so."""
        writers, self._writers = self._writers, []
        for w in writers:
            suspend = getattr(w, "suspend", None) if resumable else None
            (suspend or w.close)(sim)


class FrameSchedule:
    """Frames at a fixed rate in *simulated* time: frame k is due at start + k / rate.

    The run loop lands a step exactly on each frame time (:meth:`next_time`, passed to
    ``Simulation.step(until=...)``), so frame k is written at t = start + k / rate. If one
    step covers several frame times (a run resumed from an older checkpoint), one frame
    is written (never duplicates).
    """

    def __init__(self, frame_rate: float, start_time: float = 0.0):
        if not (frame_rate > 0 and math.isfinite(frame_rate)):
            raise ValueError(f"frame_rate must be a positive number, got {frame_rate!r}")
        self.rate = float(frame_rate)
        self.start = float(start_time)
        self.next_k = 1

    def next_time(self) -> float:
        """The simulated time of the next frame."""
        return self.start + self.next_k / self.rate

    def due(self, time: float, dt: float) -> bool:
        return time + 1e-9 * dt >= self.next_time()

    def advance(self, time: float, dt: float) -> None:
        self.next_k = max(self.next_k + 1, math.floor((time + 1e-9 * dt - self.start) * self.rate) + 1)


@dataclass
class RunPlan:
    """What a run is to do and how far it got, beyond the simulation's own state: the part
    of a checkpoint that belongs to the runner (``Checkpoint.run``).

    Exactly one of ``end_time`` (simulated seconds) and ``end_step`` (absolute step
    count) is set; ``target_steps`` is what the caller asked for (the summary shows it).
    """

    end_time: float | None
    end_step: int | None
    target_steps: int | None
    frame_rate: float
    formats: list[str]
    schedule_start: float
    schedule_next_k: int = 1
    frames_written: int = 0
    last_frame_step: int | None = None
    start_step: int = 0
    start_time: float = 0.0
    started_at: str = ""
    resumes: int = 0
    wall_time_before: float = 0.0  # wall seconds of the earlier invocations of this run (before resumes)
    start_wall: float = 0.0  # sim.wall_time (stepping seconds) when the run started
    checkpoint_every: int | None = None
    checkpoint_seconds: float | None = DEFAULT_CHECKPOINT_SECONDS
    speed_scale: float | None = None  # the colour scale of the rendered outputs, fixed for the run

    def as_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "RunPlan":
        known = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in d.items() if k in known})

    def reached(self, sim) -> bool:
        """Whether the target is met (the same test ``Simulation.run`` stops on: the last step
        lands exactly on the end time)."""
        if self.end_step is not None:
            return sim.step_count >= self.end_step
        return not sim.time < self.end_time


class _InterruptFlag:
    """Turn the first Ctrl-C (or SIGTERM) into a flag checked between steps, so a run stops
    on a consistent state and can write a checkpoint; a second one interrupts at once. Only
    the main thread can own signal handlers, elsewhere KeyboardInterrupt is simply caught
    by the caller."""

    SIGNALS = tuple(s for s in (getattr(signal, "SIGINT", None), getattr(signal, "SIGTERM", None)) if s is not None)

    def __init__(self):
        self.set = False
        self.signum: int | None = None
        self._old: dict = {}

    def _handler(self, signum, frame):
        if self.set:
            raise KeyboardInterrupt
        self.set = True
        self.signum = signum

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name if self.signum else "SIGINT"

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in self.SIGNALS:
                self._old[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, *exc):
        for s, old in self._old.items():
            signal.signal(s, old if old is not None else (signal.default_int_handler if s == signal.SIGINT
                                                          else signal.SIG_DFL))
        self._old = {}
        return False


class _StepWatch:
    """Warnings about the steps: the time step clamped below ``time_step`` by the solver's
    limits (CFL, viscosity), and the last-resort wall clamp acting. Each is logged as a
    warning the first time, then counted; :meth:`report` sums them up at the end."""

    def __init__(self):
        self.dt_clamped = 0
        self.min_dt = math.inf
        self.wall_clamped_steps = 0
        self.wall_clamped_particles = 0

    def observe(self, sim, stats) -> None:
        limit = sim.params.time_step
        # the step the solver chose; a step shortened to land on a frame time is no clamp
        dt = sim.free_dt if getattr(sim, "free_dt", None) is not None else stats.dt
        if dt < limit * (1.0 - 1e-12):
            if not self.dt_clamped:
                # for the adaptive solvers time_step is only the upper bound: a shorter step is the
                # design (the CFL limit, the start's ramp), worth a line in run.log, not a warning
                log.log(logging.INFO if sim.solver.adaptive_step else logging.WARNING,
                        "time step clamped: dt = %.4g s < time_step = %.4g s by the solver's stability "
                        "limits (CFL, viscosity) at t = %.4g s (step %d); run.log counts further clamps",
                        dt, limit, sim.time, sim.step_count)
            self.dt_clamped += 1
            self.min_dt = min(self.min_dt, dt)
        clamped = int(stats.extra.get("clamped", 0) or 0)
        if clamped:
            if not self.wall_clamped_steps:
                # measured on the obstacles scene (2D, dfsph): a smaller time_step or cfl_number makes it
                # act more often, not less (66 -> 392 and 104 clamps in 2 s), so no parameter is advised
                log.warning("the last-resort wall clamp moved %d particle(s) out of the solids at t = %.4g s "
                            "(step %d): the boundary particles did not hold them, so they were put back on the "
                            "surface (none is left inside); it happens where fluid is squeezed into a concave "
                            "corner or flows over a sharp edge", clamped, sim.time, sim.step_count)
            self.wall_clamped_steps += 1
            self.wall_clamped_particles += clamped

    def report(self) -> None:
        if self.dt_clamped:
            log.info("time step clamped in %d step(s) since this process started, smallest dt = %.4g s",
                     self.dt_clamped, self.min_dt)
        if self.wall_clamped_steps:
            log.info("wall clamp acted in %d step(s) on %d particle(s) in all",
                     self.wall_clamped_steps, self.wall_clamped_particles)


def _now() -> str:
    return _dt.datetime.now().astimezone().isoformat(timespec="seconds")


def _positive_or_none(value, name: str, kind=float):
    if value is None or value == 0:
        return None
    value = kind(value)
    if not (value > 0 and math.isfinite(value)):
        raise ValueError(f"{name} must be positive, got {value!r}")
    return value


def run_headless(sim, out_dir: "RunFolder | str | Path", end_time: float | None = None, steps: int | None = None,
                 frame_rate: float | None = None, formats: list[str] | None = None,
                 progress: Progress | None = None, checkpoint_every: int | None = None,
                 checkpoint_seconds: float | None = DEFAULT_CHECKPOINT_SECONDS) -> RunResult:
    """Run ``sim`` to simulated time ``end_time`` (default: the scene's) or for ``steps`` steps,
    writing a run folder at ``out_dir`` (a new or empty folder, or a :class:`RunFolder`).

    Frames are written at ``frame_rate`` per simulated second (default: the scene's
    [output] frame_rate) in ``formats`` (default: the scene's [output] formats).
    Checkpoints are written at the start, every ``checkpoint_every`` steps (counted from
    step 0) and every ``checkpoint_seconds`` of wall time (None switches either off), at
    an interruption and at the end.
    Never raises for an unstable or interrupted run: the result's ``status`` says how it
    ended ("completed", "unstable", "interrupted"). Other errors (OutputError for a full
    disk or an unwritable folder) are recorded in summary.json as "failed" and re-raised.
    """
    if end_time is not None and steps is not None:
        raise ValueError("give end_time or steps, not both")
    if steps is not None and steps < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    if end_time is None and steps is None:
        end_time = sim.scene.end_time
    every = _positive_or_none(checkpoint_every, "checkpoint_every", int)
    seconds = _positive_or_none(checkpoint_seconds, "checkpoint_seconds")
    rate = float(frame_rate if frame_rate is not None else sim.scene.frame_rate)
    fmts = list(formats if formats else sim.scene.formats)
    for name in fmts:
        if name not in _formats.names():
            raise ValueError(f"unknown output format {name!r}; choose from {', '.join(_formats.names())}")
    FrameSchedule(rate)  # validates the rate before anything is written
    folder = out_dir if isinstance(out_dir, RunFolder) else RunFolder.create(out_dir)
    dt0 = sim.solver.time_step(sim.state, sim.params)
    # the end time that `sphfluid run scene.toml` needs to take the same number of steps
    resolved_end = end_time if end_time is not None else sim.time + steps * dt0
    if not resolved_end > 0:  # steps=0 from t=0: a scene file needs end_time > 0
        resolved_end = sim.scene.end_time
    plan = RunPlan(end_time=None if end_time is None else float(end_time),
                   end_step=None if steps is None else sim.step_count + int(steps), target_steps=steps,
                   frame_rate=rate, formats=fmts, schedule_start=float(sim.time), start_step=sim.step_count,
                   start_time=float(sim.time), started_at=_now(), start_wall=float(sim.wall_time),
                   checkpoint_every=every, checkpoint_seconds=seconds)
    return _execute(sim, folder, plan, progress, resolved_end=resolved_end)


@dataclass
class Resumption:
    """A run folder ready to continue: the restored simulation, its folder and plan."""

    sim: Any
    folder: RunFolder
    plan: RunPlan
    checkpoint: _checkpoint.Checkpoint

    @property
    def finished(self) -> bool:
        """The checkpoint is of a run that needs no more steps (completed, or at its target)."""
        return self.plan.reached(self.sim) and self.plan.last_frame_step == self.sim.step_count

    @property
    def status(self) -> str:
        return self.checkpoint.run.get("status", RUNNING)


def load_resumption(run_dir: str | Path) -> Resumption:
    """Read ``run_dir``'s checkpoint and rebuild its simulation (RunFolderError, CheckpointError)."""
    folder = RunFolder.open(run_dir)
    ck = folder.read_checkpoint()
    sim = _checkpoint.restore(ck)
    plan = RunPlan.from_dict(ck.run)
    folder.frames_written = plan.frames_written
    folder.last_frame_step = plan.last_frame_step
    return Resumption(sim=sim, folder=folder, plan=plan, checkpoint=ck)


def resume_headless(run: "Resumption | str | Path", progress: Progress | None = None,
                    checkpoint_every: int | None = None, checkpoint_seconds: float | None = None) -> RunResult:
    """Continue a run folder from its checkpoint to the run's original target.

    ``checkpoint_every``/``checkpoint_seconds`` replace the run's own settings if given.
    A run whose checkpoint is already at its target only rewrites its summary.
    """
    r = run if isinstance(run, Resumption) else load_resumption(run)
    plan = r.plan
    if r.finished and r.status == COMPLETED and _summary_status(r.folder) == COMPLETED:
        summary = r.folder.read_summary()  # nothing left to do, nothing to rewrite
        return RunResult(path=r.folder.path, status=COMPLETED, steps=summary.get("steps", 0),
                         simulated_time=r.sim.time, wall_time=summary.get("wall_time", 0.0),
                         particle_steps_per_second=summary.get("particle_steps_per_second", 0.0),
                         frames=r.folder.frames_written, message="the run had already completed", summary=summary)
    if checkpoint_every is not None:
        plan.checkpoint_every = _positive_or_none(checkpoint_every, "checkpoint_every", int)
    if checkpoint_seconds is not None:
        plan.checkpoint_seconds = _positive_or_none(checkpoint_seconds, "checkpoint_seconds")
    plan.resumes += 1
    return _execute(r.sim, r.folder, plan, progress, resumed_from=r.checkpoint)


def _summary_status(folder: RunFolder) -> str | None:
    try:
        return folder.read_summary().get("status")
    except (OSError, ValueError, AttributeError):
        return None


def _execute(sim, folder: RunFolder, plan: RunPlan, progress: Progress | None, resolved_end: float | None = None,
             resumed_from: _checkpoint.Checkpoint | None = None) -> RunResult:
    """The run loop shared by a new run and a resumed one."""


    schedule = FrameSchedule(plan.frame_rate, plan.schedule_start)
    schedule.next_k = plan.schedule_next_k
    session_step, session_wall = sim.step_count, sim.wall_time
    t0 = _time.perf_counter()
    watch = _StepWatch()
    last_checkpoint = {"wall": _time.perf_counter(), "step": None}

    def wall_total() -> float:
        return plan.wall_time_before + (_time.perf_counter() - t0)

    def summary(status: str, message: str = "") -> dict:
        n_steps = sim.step_count - plan.start_step
        step_wall = sim.wall_time - plan.start_wall
        session_steps = sim.step_count - session_step
        session_step_wall = sim.wall_time - session_wall
        d = {
            "sphfluid_version": __version__,
            "scene": sim.scene.name,
            "scene_source": sim.scene.source,
            "dim": sim.dim,
            "solver": sim.solver_name,
            "particles": sim.state.n,
            "steps": n_steps,
            "simulated_time": sim.time,
            "start_time": plan.start_time,
            "end_time": plan.end_time,
            "target_steps": plan.target_steps,
            "time_step": sim.params.time_step,
            "wall_time": wall_total(),
            "step_wall_time": step_wall,
            "particle_steps_per_second": (sim.state.n * session_steps / session_step_wall
                                          if session_step_wall > 0 else
                                          (sim.state.n * n_steps / step_wall if step_wall > 0 else 0.0)),
            "frames": folder.frames_written,
            "frame_rate": plan.frame_rate,
            "formats": plan.formats,
            "status": status,
            "started_at": plan.started_at,
            "finished_at": None if status == RUNNING else _now(),
            "resumes": plan.resumes,
            "checkpoint": CHECKPOINT_FILE if (folder.path / CHECKPOINT_FILE).exists() else None,
            "diagnostics": sim.diagnostics(),
            "units": diagnostic_units(sim.dim),  # of the diagnostics; 2D extensive ones per metre of depth
        }
        if message:
            d["message"] = message
        if status == UNSTABLE:
            d["last_good_state"] = LAST_GOOD_STATE_FILE
        return d

    def checkpoint(status: str) -> None:
        plan.schedule_next_k = schedule.next_k
        plan.frames_written = folder.frames_written
        plan.last_frame_step = folder.last_frame_step
        record = plan.as_dict()
        record.update(status=status, wall_time_before=wall_total())
        path = folder.write_checkpoint(sim, record)
        last_checkpoint.update(wall=_time.perf_counter(), step=sim.step_count)
        log.info("checkpoint at step %d, t = %.6g s (%s, %d frames): %s", sim.step_count, sim.time, status,
                 folder.frames_written, path.name)

    def checkpoint_due() -> bool:
        if plan.checkpoint_every and sim.step_count % plan.checkpoint_every == 0:
            return True
        return bool(plan.checkpoint_seconds) and _time.perf_counter() - last_checkpoint["wall"] >= plan.checkpoint_seconds

    try:
        log_cm = run_log(folder.path)
        log_cm.__enter__()
    except OSError as exc:
        raise _formats.OutputError(folder.path / RUN_LOG_FILE, _formats.os_reason(exc)) from exc
    status, message = COMPLETED, ""
    try:
        if resumed_from is None:
            target = (f"{plan.target_steps} steps" if plan.end_step is not None else f"until t = {plan.end_time:g} s")
            log.info("run %s (%dD, %s): %d particles, dt %s %g s, %s, frames at %g/s as %s -> %s", sim.scene.name,
                     sim.dim, sim.solver_name, sim.state.n, "<=" if sim.solver.adaptive_step else "=",
                     sim.params.time_step, target, plan.frame_rate, ", ".join(plan.formats), folder.path)
            folder.write_scene(sim, resolved_end if resolved_end is not None else sim.scene.end_time,
                               plan.frame_rate, plan.formats)
        else:
            stale = folder.remove_stale_temporaries()
            log.info("resume %s from %s: step %d, t = %.6g s, %d frames kept (resume %d)%s", folder.path,
                     CHECKPOINT_FILE, sim.step_count, sim.time, folder.frames_written, plan.resumes,
                     f"; removed {len(stale)} stale temporary file(s)" if stale else "")
            saved = resumed_from.meta
            if saved.get("sphfluid_version") != __version__:
                log.warning("the checkpoint was written by sphfluid %s, this is %s: the continuation may differ "
                            "from an uninterrupted run", saved.get("sphfluid_version"), __version__)
            if saved.get("threads") != parallel.threads():
                log.info("the checkpoint was written with %s threads, this process uses %d (results do not "
                         "depend on it)", saved.get("threads"), parallel.threads())
        folder.write_summary(summary(RUNNING))
        interrupted_by_flag = False
        sensors = None
        try:
            with _InterruptFlag() as interrupt:
                if plan.speed_scale is None:  # a new run (or a checkpoint from before it was kept)
                    plan.speed_scale = speed_scale(sim)
                # the rendered outputs colour by this scale, the same after a resume (io/render.py)
                sim.video_speed_scale = plan.speed_scale
                folder.open_writers(sim, plan.formats)
                # probes.csv / gauges.csv: a resume drops the rows after its checkpoint's step
                sensors = _sensors.RunSensors.for_run(sim, folder.path,
                                                      None if resumed_from is None else sim.step_count)
                if resumed_from is None:
                    if sensors is not None:
                        sensors.sample(sim, None)
                    folder.write_frame(sim)
                    checkpoint(RUNNING)  # a run killed from here on can always be resumed

                def after_step(s, stats):
                    watch.observe(s, stats)
                    if sensors is not None:  # before a checkpoint of this step: its rows precede it
                        sensors.sample(s, s.time - stats.dt)
                    if schedule.due(s.time, stats.dt):
                        folder.write_frame(s)
                        schedule.advance(s.time, stats.dt)
                    if checkpoint_due() and not plan.reached(s):  # at the target the final one follows
                        checkpoint(RUNNING)
                    if progress is not None:
                        progress.update(s)
                    return not interrupt.set

                def next_stop() -> tuple[float, bool]:
                    # steps are shortened only to land exactly on the next frame time (the last two
                    # before it evenly) or the end time (only the last: the end of a run of N steps,
                    # written to its scene.toml, is reached again in the same N steps)
                    t = schedule.next_time()
                    if plan.end_time is None or t <= plan.end_time:
                        return t, True
                    return plan.end_time, False

                try:
                    while not plan.reached(sim):
                        stop, even = next_stop()
                        if after_step(sim, sim.step(until=stop, even=even)) is False:
                            break
                    if interrupt.set and not plan.reached(sim):
                        interrupted_by_flag = True
                        status = INTERRUPTED
                        message = (f"interrupted ({interrupt.name}) at t = {sim.time:.4g} s (step {sim.step_count}); "
                                   f"`sphfluid resume {folder.path}` continues")
                except UnstableSimulation as exc:
                    status, message = UNSTABLE, exc.message
                except KeyboardInterrupt:
                    # a second Ctrl-C: the state may be mid-step, so no checkpoint of it; the last one stands
                    status, message = INTERRUPTED, (f"interrupted at t = {sim.time:.4g} s (step {sim.step_count}); "
                                                    f"`sphfluid resume {folder.path}` continues from the last "
                                                    "checkpoint")
                if interrupted_by_flag:
                    # before the end frame below: a resume writes the frames from this index on again,
                    # so the resumed frame sequence is the uninterrupted one
                    checkpoint(INTERRUPTED)
                if folder.last_frame_step != sim.state.step:
                    folder.write_frame(sim)  # the end state (for unstable runs: the last good one)
                if status == INTERRUPTED:
                    log.warning("%s", message)
                if status == UNSTABLE:
                    log.warning("the stability guard stopped the run: %s", message)
                    folder.write_state(sim, LAST_GOOD_STATE_FILE)
                    log.warning("the last good state (t = %.4g s, step %d) is in %s", sim.time, sim.step_count,
                                folder.path / LAST_GOOD_STATE_FILE)
                elif status == COMPLETED:
                    if plan.end_step is not None and sim.time > 0.0:
                        # a run of N steps: with an adaptive step only the time it reached makes
                        # `sphfluid run scene.toml` take the same N steps (t + N dt0 does for a fixed one)
                        folder.write_scene(sim, sim.time, plan.frame_rate, plan.formats)
                    checkpoint(COMPLETED)
        finally:
            if progress is not None:
                progress.close()
            if sensors is not None:
                sensors.close()
                folder.write_series(sensors.write_hdf5)
            folder.close_writers(sim, resumable=status == INTERRUPTED)
        watch.report()
        sim.monitor.report(sim)
        final = summary(status, message)
        folder.write_summary(final)
        log.info("%s: %d steps to t = %.6g s, %d frames, %.3g s wall%s", status, final["steps"], sim.time,
                 final["frames"], final["wall_time"], f" ({message})" if message and status not in (UNSTABLE, INTERRUPTED) else "")
    except BaseException as exc:
        # record what happened, then let the caller see the error itself
        if isinstance(exc, KeyboardInterrupt):
            log.warning("interrupted at t = %.4g s (step %d)", sim.time, sim.step_count)
        else:
            log.error("the run failed at t = %.4g s (step %d): %s: %s", sim.time, sim.step_count,
                      type(exc).__name__, exc, extra={"sphfluid_file_only": True})
        try:
            folder.write_summary(summary(FAILED if not isinstance(exc, KeyboardInterrupt) else INTERRUPTED,
                                         f"{type(exc).__name__}: {exc}"))
        except Exception:  # noqa: BLE001 - the original error matters more
            pass
        raise
    finally:
        log_cm.__exit__(None, None, None)
    return RunResult(path=folder.path, status=status, steps=final["steps"], simulated_time=sim.time,
                     wall_time=final["wall_time"], particle_steps_per_second=final["particle_steps_per_second"],
                     frames=folder.frames_written, message=message, summary=final)
