"""The viewer's model: what the window shows and does, with no window at all.

:class:`ViewerController` holds the :class:`~sphfluid.Simulation` and everything the
panel edits (pause, substeps, pending parameters, display settings) and turns the
panel's and the mouse's actions into calls on the simulation's public API. It never
computes physics: each frame it calls ``sim.step()`` a fixed number of times
(``substeps``), so what a user sees is reproducible, and it reads ``sim.state`` and
``sim.last_stats`` for the statistics. No ImGui or GL import here, so the tests drive
it headless too.

Instability: ``sim.step()`` raises :class:`~sphfluid.UnstableSimulation` with advice
naming the parameter to change, and keeps the last good state. The controller pauses
and keeps that message in :attr:`ViewerController.error` for the panel. Reset then
recovers: it puts back the parameters that were changed since the values last ran
stably (see :meth:`ViewerController.reset`) and rebuilds the particles.
"""

from __future__ import annotations

import math
import os
import threading
import time
import traceback
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import colormaps
from .. import params as _params
from .. import probes as _probes
from .. import scenes as _scenes
from .. import solvers as _solvers
from ..guard import UnstableSimulation
from ..params import Param, ParameterError

#: Steps a changed parameter set must survive before Reset stops putting it back.
STABLE_AFTER_STEPS = 200

#: Parameters whose instability a rebuild itself cures, so Reset keeps the new value: the
#: particle masses follow rest_density when they are made (the guard's advice says so).
CURED_BY_REBUILD = frozenset({"rest_density"})

#: Sprite diameter / particle spacing: overlapping discs read as a continuum in 2D; in 3D,
#: touching spheres show the structure and draw a third fewer pixels.
DEFAULT_PARTICLE_SCALE = {2: 1.3, 3: 1.0}


@dataclass
class DisplaySettings:
    """How the particles are drawn (nothing here reaches the simulation)."""

    quantity: str = "speed"            # colour by: speed, density or pressure
    colormap: str = "water"
    auto_range: bool = True            # follow the data (colormaps.AutoRange) or use value_range
    value_range: tuple[float, float] = (0.0, 2.0)
    particle_scale: float = 1.3        # sprite diameter in particle spacings (see DEFAULT_PARTICLE_SCALE)
    show_obstacles: bool = True


class History:
    """Ring buffers of what the strip charts plot, against simulated time."""

    def __init__(self, capacity: int = 1200):
        self.capacity = capacity
        self.clear()

    def clear(self) -> None:
        self.time: deque[float] = deque(maxlen=self.capacity)
        self.density_error: deque[float] = deque(maxlen=self.capacity)
        self.kinetic_energy: deque[float] = deque(maxlen=self.capacity)

    def append(self, t: float, density_error: float, kinetic_energy: float) -> None:
        self.time.append(t)
        self.density_error.append(density_error)
        self.kinetic_energy.append(kinetic_energy)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (np.fromiter(self.time, np.float64), np.fromiter(self.density_error, np.float64),
                np.fromiter(self.kinetic_energy, np.float64))

    def __len__(self) -> int:
        return len(self.time)


class SensorHistory:
    """Ring buffers of the scene's probes and gauges (sphfluid/probes.py) against simulated time.

    The viewer samples every sensor once per frame that stepped (its own rate, not the scene's
    ``rate``/``every``, which set what ``sphfluid run`` writes); ``capacity`` bounds the memory.
    """

    def __init__(self, sensors: "_probes.SensorSet | None", capacity: int = 1200):
        self.sensors = sensors
        self.capacity = capacity
        self.columns = ([] if sensors is None else list(sensors.probe_columns) + list(sensors.gauge_columns))
        self.clear()

    def clear(self) -> None:
        self.time: deque[float] = deque(maxlen=self.capacity)
        self.values: list[deque[float]] = [deque(maxlen=self.capacity) for _ in self.columns]

    def sample(self, sim) -> None:
        if self.sensors is None:
            return
        prow, grow = self.sensors.sample(sim, None)  # no previous time: every sensor is due
        row = (prow or []) + (grow or [])
        self.time.append(sim.time)
        for buf, v in zip(self.values, row):
            buf.append(math.nan if v is None else v)

    def series(self) -> list[tuple[str, str, np.ndarray]]:
        """(column header, unit, values) per column, oldest first; NaN where the point was dry."""
        return [(c.header, c.unit, np.fromiter(b, np.float64)) for c, b in zip(self.columns, self.values)]

    def times(self) -> np.ndarray:
        return np.fromiter(self.time, np.float64)

    def markers(self) -> list[tuple[str, str, tuple]]:
        """What the view marks: ("probe", name, (point,)) and ("gauge", name, (start, end))."""
        if self.sensors is None:
            return []
        return ([("probe", p["name"], (tuple(p["point"]),)) for p in self.sensors.probes]
                + [("gauge", g["name"], (tuple(g["start"]), tuple(g["end"]))) for g in self.sensors.gauges])

    def __len__(self) -> int:
        return len(self.time)


@dataclass
class FrameClock:
    """Per-frame wall-clock times: the live fps and the ``--benchmark-frames`` figures.

    ``frame`` is the interval between the starts of consecutive frames, ``sim`` the time
    spent in ``sim.step()`` during the frame, ``idle`` the time the frame pacing waited
    before the next frame (``--max-fps``), ``particles`` the CPU time of the particle
    pass; everything that is neither simulation nor waiting is drawing (the panels,
    ImGui, the particles, the buffer swap, which on a software rasteriser is where the
    pixels are filled).
    """

    keep: int = 100_000
    frame: list[float] = field(default_factory=list)
    sim: list[float] = field(default_factory=list)
    idle: list[float] = field(default_factory=list)
    particles: list[float] = field(default_factory=list)
    kept: list[bool] = field(default_factory=list)   # the frame kept last frame's pixels, not a full frame (compositor.py)
    fps: float = 0.0
    steps_per_second: float = 0.0
    sim_main_cpu: float = 0.0   # CPU seconds the main thread spent in sim.step(), in total (CpuMeter)
    _last_start: float | None = None
    _pending_sim: float = 0.0
    _pending_idle: float = 0.0
    _pending_particles: float = 0.0
    _pending_steps: int = 0
    _pending_kept: bool = False

    def frame_started(self, now: float | None = None) -> None:
        now = time.perf_counter() if now is None else now
        if self._last_start is not None:
            dt = now - self._last_start
            if len(self.frame) < self.keep:
                self.frame.append(dt)
                self.sim.append(self._pending_sim)
                self.idle.append(self._pending_idle)
                self.particles.append(self._pending_particles)
                self.kept.append(self._pending_kept)
            if dt > 0:
                a = 0.1 if self.fps else 1.0
                self.fps += a * (1.0 / dt - self.fps)
                self.steps_per_second += a * (self._pending_steps / dt - self.steps_per_second)
        self._last_start = now
        self._pending_sim = self._pending_particles = self._pending_idle = 0.0
        self._pending_steps = 0
        self._pending_kept = False

    @property
    def last_start(self) -> float | None:
        return self._last_start

    def add_sim(self, seconds: float, steps: int, main_cpu: float = 0.0) -> None:
        self._pending_sim += seconds
        self._pending_steps += steps
        self.sim_main_cpu += main_cpu

    def add_idle(self, seconds: float) -> None:
        self._pending_idle += seconds

    def add_particles(self, seconds: float) -> None:
        self._pending_particles += seconds

    def mark_kept(self, kept: bool) -> None:
        self._pending_kept = bool(kept)

    def last(self) -> tuple[float, float, float]:
        """(frame, simulation, drawing) seconds of the last finished frame."""
        if not self.frame:
            return 0.0, 0.0, 0.0
        f, s, i = self.frame[-1], self.sim[-1], self.idle[-1]
        return f, s, max(0.0, f - s - i)

    def summary(self, skip: int = 0) -> dict[str, float]:
        """Median, 95th percentile and mean (ms) of frame, simulation, drawing and idle time."""
        f = np.array(self.frame[skip:]) * 1e3
        s = np.array(self.sim[skip:]) * 1e3
        i = np.array(self.idle[skip:]) * 1e3
        p = np.array(self.particles[skip:]) * 1e3
        if f.size == 0:
            return {"frames": 0}
        d = np.maximum(f - s - i, 0.0)
        out: dict[str, float] = {"frames": int(f.size)}
        for name, arr in (("frame", f), ("sim", s), ("draw", d), ("idle", i), ("particles", p)):
            out[f"{name}_median_ms"] = float(np.median(arr))
            out[f"{name}_p95_ms"] = float(np.percentile(arr, 95))
            out[f"{name}_mean_ms"] = float(arr.mean())
        out["fps_median"] = 1e3 / out["frame_median_ms"] if out["frame_median_ms"] > 0 else math.inf
        out["fps_mean"] = 1e3 / out["frame_mean_ms"] if out["frame_mean_ms"] > 0 else math.inf
        total = f.sum()
        out["draw_share"] = float(d.sum() / total) if total > 0 else 0.0      # of the frame time
        busy = d.sum() + s.sum()
        out["draw_share_busy"] = float(d.sum() / busy) if busy > 0 else 0.0  # of simulation + drawing
        out["kept_fraction"] = float(np.mean(self.kept[skip:])) if self.kept[skip:] else 0.0
        return out


class CpuMeter:
    """CPU time of this process's threads between two readings, split into simulation and drawing.

    Wall-clock figures on a shared machine mostly measure the other jobs: with the load
    average at 5 on two cores a thread waits for a core more than it runs. CPU time
    does not. The split: the solver's worker threads (parallel.py's "sphfluid-N")
    and the main thread's time inside sim.step() are simulation; the rasteriser's
    threads (Mesa's "llvmpipe-N"), the renderer's splat helper ("viewer-splat") and
    the rest of the main thread are drawing; other
    threads (BLAS pools, ...) are reported apart. The X server's own work (copying
    the frame to the screen) is another process and not counted. Linux only (/proc);
    elsewhere ``available`` is False.
    """

    def __init__(self):
        self.available = os.path.isdir("/proc/self/task")
        self._start: dict[str, float] | None = None
        self._start_sim_main = 0.0

    @staticmethod
    def _threads() -> dict[str, float]:
        tick = os.sysconf("SC_CLK_TCK")
        main = str(os.getpid())
        # Python does not name its threads for the OS: find the solver's workers (and the
        # renderer's splat helper, renderer.py) by their ids
        workers = {str(t.native_id) for t in threading.enumerate() if t.name.startswith("sphfluid-")}
        helpers = {str(t.native_id) for t in threading.enumerate() if t.name.startswith("viewer-")}
        out: dict[str, float] = {"main": 0.0, "sim": 0.0, "draw": 0.0, "other": 0.0}
        for tid in os.listdir("/proc/self/task"):
            try:
                with open(f"/proc/self/task/{tid}/stat") as f:
                    stat = f.read()
            except OSError:  # the thread ended
                continue
            name = stat[stat.index("(") + 1: stat.rindex(")")]
            fields = stat[stat.rindex(")") + 2:].split()
            cpu = (int(fields[11]) + int(fields[12])) / tick   # utime + stime
            if tid == main:
                out["main"] += cpu
            elif tid in workers:
                out["sim"] += cpu
            elif name.startswith("llvmpipe") or tid in helpers:
                out["draw"] += cpu
            else:
                out["other"] += cpu
        return out

    def start(self, clock: FrameClock) -> None:
        if self.available:
            self._start = self._threads()
            self._start_sim_main = clock.sim_main_cpu

    def stop(self, clock: FrameClock, frames: int) -> dict[str, float]:
        """CPU milliseconds per frame since start(): sim, draw, other (empty if unavailable)."""
        if not self.available or self._start is None or frames <= 0:
            return {}
        now = self._threads()
        d = {k: now[k] - self._start.get(k, 0.0) for k in now}
        sim_main = clock.sim_main_cpu - self._start_sim_main
        per = 1e3 / frames
        return {"cpu_sim_ms": (d["sim"] + sim_main) * per,
                "cpu_draw_ms": (d["draw"] + max(d["main"] - sim_main, 0.0)) * per,
                "cpu_other_ms": d["other"] * per}


#: How often the panels' live figures (fps, times, step, energy, strip charts) change.
PANEL_REFRESH_HZ = 2.0


class PanelFigures:
    """The live figures the panels print, refreshed a few times a second, not every frame.

    On a software rasteriser the panels are drawn only when their pixels change
    (compositor.py): figures that changed every frame would redraw them every frame.
    And a number that changes sixty times a second cannot be read anyway. A rebuild,
    a pause or run, a step while paused or an instability refreshes them at once.
    """

    def __init__(self, hz: float = PANEL_REFRESH_HZ, plot_points: int = 300):
        self.period = 1.0 / hz if hz > 0 else 0.0
        self.plot_points = plot_points
        self._at: float | None = None
        self._key = None
        self.values: dict[str, Any] = {}

    def get(self, controller: ViewerController, now: float | None = None) -> dict[str, Any]:
        now = time.perf_counter() if now is None else now
        c = controller
        key = (c.paused, c.error, c.build_generation, c.substeps, c.sim.step_count if c.paused else None)
        if self._at is None or key != self._key or now - self._at >= self.period:
            self._at, self._key = now, key
            self.values = self._compute(c)
        return self.values

    def _compute(self, c: ViewerController) -> dict[str, Any]:
        s = c.stats()
        frame, sim, draw = c.clock.last()
        t, derr, ke = c.history.arrays()
        if len(t) > self.plot_points:  # a strip chart a few hundred pixels wide needs no more points
            step = -(-len(t) // self.plot_points)
            t, derr, ke = t[::-1][::step][::-1], derr[::-1][::step][::-1], ke[::-1][::step][::-1]
        s.update(frame_ms=frame * 1e3, sim_ms=sim * 1e3, draw_ms=draw * 1e3,
                 plot_time=np.ascontiguousarray(t), plot_density_error=np.ascontiguousarray(derr * 100.0),
                 plot_kinetic_energy=np.ascontiguousarray(ke))
        # the probes and gauges, grouped by unit (one chart each): {unit: (time, [(header, values)])}
        st = c.sensor_history.times()
        step = -(-len(st) // self.plot_points) if len(st) > self.plot_points else 1
        groups: dict[str, tuple[np.ndarray, list]] = {}
        for header, unit, vals in c.sensor_history.series():
            tt = np.ascontiguousarray(st[::-1][::step][::-1])
            groups.setdefault(unit, (tt, []))[1].append((header, np.ascontiguousarray(vals[::-1][::step][::-1])))
        s["plot_sensors"] = groups
        return s


class ViewerController:
    """The simulation plus the viewer's own state, and every action the panel offers."""

    def __init__(self, sim, scene_name: str | None = None, substeps: int = 1, paused: bool = False):
        self.sim = sim
        self.scene_name = scene_name if scene_name is not None else sim.scene.name
        self.builtin = self.scene_name in _scenes.names()
        self.substeps = max(1, int(substeps))
        self.paused = paused
        self.error: str | None = None      # the guard's message (or an internal error), shown in red
        self.notice: str | None = None     # a one-line note (a rejected value, a restored parameter, a file saved)
        if getattr(sim, "build_warnings", None):  # fluid blocks the sampler clipped
            self.notice = "; ".join(sim.build_warnings)
        self.preflight = sim.estimate(formats=[])  # particles and memory of what is built (Estimate)
        self.pending: dict[str, Any] = {}  # rebuild=True parameters, applied by reset()
        self.display = DisplaySettings(particle_scale=DEFAULT_PARTICLE_SCALE[sim.dim])
        self.history = History()
        self.sensor_history = SensorHistory(_probes.SensorSet.from_scene(sim.scene))
        self.clock = FrameClock()
        self.figures = PanelFigures()
        self.auto_range = colormaps.AutoRange()
        self.interaction_sign = 0
        self.interaction_center: np.ndarray | None = None
        self.scene_generation = 0  # bumps when the scene or dimension changes (the camera refits)
        self.build_generation = 0  # bumps on every rebuild of the particles
        self._paused_by_error = False
        self._parameters: list[Param] = []
        self._parameters_for: str | None = None
        self._good_values = self.sim.params.as_dict()
        self._candidate_version = self.sim.params.version
        self._candidate_step = self.sim.step_count
        self._record_history()

    # --- what is shown --------------------------------------------------------------
    @property
    def dim(self) -> int:
        return self.sim.dim

    @property
    def solver_name(self) -> str:
        return self.sim.solver_name

    def parameters(self) -> list[Param]:
        """The declarations the panel shows: those the active solver reads (looked up once a solver)."""
        if self._parameters_for != self.solver_name:
            self._parameters, self._parameters_for = _params.for_solver(self.solver_name), self.solver_name
        return self._parameters

    def value(self, name: str) -> Any:
        """The value a widget shows: a pending (rebuild) edit, else the live one."""
        return self.pending.get(name, self.sim.params[name])

    def stats(self) -> dict[str, float]:
        st = self.sim.last_stats
        return {
            "fps": self.clock.fps,
            "time": self.sim.time,
            "particles": self.sim.state.n,
            "steps_per_second": self.clock.steps_per_second,
            "density_error_max": st.density_error_max if st else 0.0,
            "kinetic_energy": self.sim.state.kinetic_energy(),
            "step": self.sim.step_count,
        }

    # --- parameters -----------------------------------------------------------------
    def set_parameter(self, name: str, value: Any) -> bool:
        """Validate and apply a widget's value; rebuild parameters wait for reset(). False if rejected."""
        decl = _params.declaration(name)
        try:
            value = decl.validate(value, self.dim)
        except ParameterError as exc:
            self.notice = str(exc)
            return False
        if decl.rebuild:
            if value == self.sim.params[name]:
                self.pending.pop(name, None)
            else:
                self.pending[name] = value
            return True
        if value != self.sim.params[name]:
            self.sim.params.set(name, value)
        return True

    def reset_parameters(self) -> None:
        """Back to the scene's values (and the declared defaults), then rebuild."""
        # assign, not set: the defaults stay defaults, so a later solver switch re-defaults them
        self.sim.params.assign(_params.Params(self.dim, self.sim.scene.parameters, self.solver_name))
        self.pending.clear()
        self.reset()
        self.notice = "parameters reset to the scene's values"

    # --- running --------------------------------------------------------------------
    def run(self) -> None:
        if self.error is None:
            self.paused = False

    def pause(self) -> None:
        self.paused = True

    def toggle(self) -> None:
        if self.paused:
            self.run()
        else:
            self.pause()

    def advance(self) -> int:
        """One frame's worth of simulation: ``substeps`` steps unless paused. Returns steps done."""
        if self.paused or self.error is not None:
            return 0
        return self._steps(self.substeps)

    def step_once(self) -> int:
        """One step while paused (the panel's Step button and the s key)."""
        if self.error is not None:
            return 0
        self.paused = True
        return self._steps(1)

    def _steps(self, count: int) -> int:
        t0, c0 = time.perf_counter(), time.thread_time()
        done = 0
        try:
            for _ in range(count):
                self.sim.step()
                done += 1
        except UnstableSimulation as exc:
            self._fail(exc.message)
        except Exception as exc:  # an engine bug must not take the window down with it
            tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
            self._fail(f"the simulation raised {tb}; reset to rebuild the particles")
        self.clock.add_sim(time.perf_counter() - t0, done, time.thread_time() - c0)
        if done:
            self._record_history()
            self._track_stable_values()
        return done

    def _fail(self, message: str) -> None:
        self.error = message
        self._paused_by_error = not self.paused
        self.paused = True
        self.set_interaction(None, 0)

    def _track_stable_values(self) -> None:
        params = self.sim.params
        if params.version != self._candidate_version:
            self._candidate_version = params.version
            self._candidate_step = self.sim.step_count
        elif self.sim.step_count - self._candidate_step >= STABLE_AFTER_STEPS:
            self._good_values = params.as_dict()

    def _record_history(self) -> None:
        st = self.sim.last_stats
        self.history.append(self.sim.time, st.density_error_max if st else 0.0, self.sim.state.kinetic_energy())
        try:
            self.sensor_history.sample(self.sim)
        except Exception as exc:  # a probe must never take the window down
            self.notice = f"probes switched off: {type(exc).__name__}: {exc}"
            self.sensor_history = SensorHistory(None)

    # --- rebuilding -----------------------------------------------------------------
    def reset(self) -> None:
        """Rebuild the particles from the scene, applying pending rebuild parameters.

        After an instability, the parameters changed since the values last ran stably
        for STABLE_AFTER_STEPS steps are put back first (the notice says which), so
        Reset recovers; a pause that the instability caused is lifted. A new
        rest_density is kept: the rebuilt particles' masses follow it (CURED_BY_REBUILD).
        """
        restored = []
        if self.error is not None:
            for k, good in self._good_values.items():
                now = self.sim.params.as_dict()[k]
                if now != good and not _params.declaration(k).rebuild and k not in CURED_BY_REBUILD:
                    self.sim.params.set(k, good)
                    restored.append(f"{k} = {_fmt(good)}")
        try:
            for k, v in self.pending.items():
                self.sim.params.set(k, v)
            self.pending.clear()
            self.sim.reset()
        except Exception as exc:  # e.g. a spacing too coarse to place any particle
            self.error = f"reset failed: {exc}"
            self.paused = True
            return
        resume = self._paused_by_error
        self.error = None
        self._paused_by_error = False
        if resume:
            self.paused = False
        self.notice = f"restored {', '.join(restored)} (the last values that ran stably)" if restored else None
        self._rebuilt()

    def switch_scene(self, name: str, dim: int | None = None) -> bool:
        """Load a built-in scene (in ``dim``, default the current one) and rebuild."""
        dim = dim or self.dim
        old_scene, old_dim, old_params = self.sim.scene, self.dim, self.sim.params.as_dict()
        try:
            scene = _scenes.load(name, dim)
            self.sim.reset(scene=scene)
        except Exception as exc:
            self.notice = f"cannot load scene {name!r} in {dim}D: {exc}"
            if self.sim.scene is not old_scene:  # reset got half way: go back to what ran
                self.sim.reset(scene=old_scene)
                self.sim.params.update(old_params)
                self.sim.reset()
            return False
        if self.dim != old_dim:
            self.display.particle_scale = DEFAULT_PARTICLE_SCALE[self.dim]
        self.scene_name, self.builtin = name, name in _scenes.names()
        self.pending.clear()
        self.error = None
        self.scene_generation += 1
        self._rebuilt()
        return True

    def switch_dim(self, dim: int) -> bool:
        if dim == self.dim:
            return True
        if not self.builtin:
            self.notice = "a scene file has one dimension; pick a built-in scene to switch between 2D and 3D"
            return False
        return self.switch_scene(self.scene_name, dim)

    def switch_solver(self, name: str) -> bool:
        try:
            _solvers.get(name)
            self.sim.reset(solver=name)
        except Exception as exc:
            self.notice = f"cannot switch to solver {name!r}: {exc}"
            return False
        self.error = None
        self._rebuilt()
        return True

    def _rebuilt(self) -> None:
        # the pre-flight figures of what was just built, and the blocks the sampler clipped
        self.preflight = self.sim.estimate(formats=[])
        notes = list(getattr(self.sim, "build_warnings", []))
        if notes:
            self.notice = "; ".join(([self.notice] if self.notice else []) + notes)
        self.history.clear()
        self.sensor_history = SensorHistory(_probes.SensorSet.from_scene(self.sim.scene), self.sensor_history.capacity)
        self.auto_range.reset()
        self.build_generation += 1
        self._good_values = self.sim.params.as_dict()
        self._candidate_version = self.sim.params.version
        self._candidate_step = self.sim.step_count
        self._record_history()

    # --- the mouse ------------------------------------------------------------------
    def set_interaction(self, center, sign: int) -> None:
        """Push (+1) or pull (-1) around ``center`` (metres); sign 0 or center None stops."""
        if center is None or sign == 0:
            self.interaction_sign, self.interaction_center = 0, None
            self.sim.set_interaction((0.0,) * self.dim, 0)
            return
        c = np.asarray(center, float)[: self.dim]
        self.interaction_sign, self.interaction_center = int(np.sign(sign)), c
        self.sim.set_interaction(tuple(c), self.interaction_sign)

    # --- colours --------------------------------------------------------------------
    def set_quantity(self, quantity: str) -> None:
        if quantity != self.display.quantity:
            self.display.quantity = quantity
            self.display.colormap = colormaps.QUANTITIES[quantity].colormap
            self.auto_range.reset()

    def color_values(self, out: np.ndarray | None = None) -> tuple[np.ndarray, tuple[float, float]]:
        """The per-particle values to colour by, and the range the colour bar spans."""
        values = colormaps.scalar(self.sim.state, self.display.quantity, out)
        if self.display.auto_range:
            rng = self.auto_range.update(values, self.display.quantity)
            self.display.value_range = rng
        return values, tuple(self.display.value_range)


def _fmt(v: Any) -> str:
    if isinstance(v, (list, tuple)):
        return "(" + ", ".join(f"{c:g}" for c in v) + ")"
    return f"{v:g}" if isinstance(v, float) else str(v)
