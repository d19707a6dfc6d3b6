"""Simulation: owns one Scene, its Params, a State, a neighbour grid and a Solver.

    sim = sphfluid.Simulation.from_scene("dam-break", dim=2)
    sim.step()                                 # one time step
    sim.run(until=1.0, callback=print_stats)   # callback(sim, stats) after every step
    sim.state.x, sim.state.v, sim.state.rho, sim.state.p   # NumPy arrays

One step: (1) rebuild the cell list and cached neighbour lists, reordering particles
by cell every ``reorder_interval`` steps; (2-7) the solver's step; (8) diagnostics
and the stability guard. A rejected step raises :class:`UnstableSimulation` and
leaves ``sim.state`` at the last good state.
"""

from __future__ import annotations

import time as _time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import overlap as _overlap
from . import preflight as _preflight
from . import probes as _probes
from . import scenes as _scenes
from . import solvers as _solvers
from .guard import UnstableSimulation, diagnose, suggest_time_step
from .logs import get_logger
from .monitor import StepMonitor
from .neighbors import NeighborGrid
from .params import Params
from .physics.periodic_neighbors import PeriodicNeighborGrid
from .physics.shifting import ShiftStats, shift_pass
from .scenes.sampling import sample_fluid_report
from .solvers.base import Forcing, InstabilityDetected, StepStats
from .state import State

_log = get_logger()


class Simulation:
    def __init__(self, scene: _scenes.Scene, params: Params | None = None, solver: str | None = None):
        self.scene = scene
        self.dim = scene.dim
        self.solver_name = solver or scene.solver
        self.params = params if params is not None else Params(scene.dim, scene.parameters, self.solver_name)
        if self.params.solver != self.solver_name:
            self.params.use_solver(self.solver_name)  # that solver's defaults for whatever nobody set
        self.forcing = Forcing(center=(0.0,) * 3, sign=0)
        self.last_stats: StepStats | None = None
        self.wall_time = 0.0
        self._build()

    # --- construction -----------------------------------------------------------------
    @classmethod
    def from_scene(cls, scene: str | Path | _scenes.Scene = _scenes.DEFAULT_SCENE, dim: int | None = None,
                   solver: str | None = None, **parameters: Any) -> "Simulation":
        """Build from a built-in scene name, a scene file, or a Scene; keyword args override parameters."""
        sc = scene if isinstance(scene, _scenes.Scene) else _scenes.load(scene, dim)
        params = Params(sc.dim, sc.parameters, solver or sc.solver)
        params.update(parameters)
        return cls(sc, params, solver)

    def _build(self) -> None:
        self.geometry = self.scene.geometry()
        self.solver = _solvers.get(self.solver_name)(self.geometry, self.dim)
        # the pre-flight memory check: refuse (PreflightError) before making a particle
        _preflight.estimate(self.scene, self.params, solver=self.solver_name).check(self.scene.source)
        x, v, reports = sample_fluid_report(self.scene, self.params.particle_spacing)
        self.build_warnings = [w for w in (r.warning(self.params.particle_spacing) for r in reports) if w]
        for w in self.build_warnings:
            _log.warning("%s: %s", self.scene.source, w)
        if x.shape[0] == 0:
            raise ValueError(f"scene {self.scene.name!r} has no fluid particles at particle_spacing = "
                             f"{self.params.particle_spacing:g} m")
        self.built_rest_density = self.params.rest_density
        self.state = State.from_positions(x, v, self.solver.particle_mass(self.params))
        self.solver.prepare(self.state, self.params)
        self.grid = self._new_grid()
        self.solver.update_neighbors(self.grid, self.state, self.params)
        self.solver.initialize_fields(self.state, self.grid, self.params)
        self.wall_time = 0.0
        self.last_stats = None
        self.free_dt: float | None = None
        self.monitor = StepMonitor(self)

    def _new_grid(self) -> NeighborGrid:
        return NeighborGrid(self.geometry.lower, self.geometry.upper, self.params.support_radius)

    def reset(self, solver: str | None = None, scene: _scenes.Scene | None = None) -> None:
        """Rebuild the particles from the scene, keeping the current parameter values.

        Passing ``scene`` (of the same or another dimension) or ``solver`` switches them.
        """
        if solver is not None:
            _solvers.get(solver)
            self.solver_name = solver
        if scene is not None:
            keep = self.params.explicit() if scene.dim == self.dim else {}
            self.scene, self.dim = scene, scene.dim
            self.params = Params(scene.dim, scene.parameters, self.solver_name)
            for k in ("time_step", "viscosity", "surface_tension", "restitution"):
                if k in keep and k not in scene.parameters:
                    self.params.set(k, keep[k])
        elif self.params.solver != self.solver_name:
            self.params.use_solver(self.solver_name)
        self._build()

    def estimate(self, formats=None, end_time: float | None = None, steps: int | None = None,
                 frame_rate: float | None = None) -> "_preflight.Estimate":
        """The pre-flight estimate (particles, memory, disk per frame, steps) for the current parameters."""
        return _preflight.estimate(self.scene, self.params, formats=formats, end_time=end_time, steps=steps,
                                   frame_rate=frame_rate, solver=self.solver_name)

    # --- stepping ---------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self.state.time

    @property
    def step_count(self) -> int:
        return self.state.step

    def _neighbors(self) -> None:
        h = self.params.support_radius
        if self.grid.h != h:  # smoothing ratio changed live
            self.grid = self._new_grid()
        interval = self.params.reorder_interval
        if interval and self.state.step % interval == 0:
            self.grid.sort(self.state.x)
            self.state.permute(self.grid.order)
        self.solver.update_neighbors(self.grid, self.state, self.params)

    def step(self, max_dt: float | None = None, until: float | None = None, even: bool = True) -> StepStats:
        """Advance by one time step; raises UnstableSimulation (state kept) if the guard trips.

        ``max_dt`` caps the step; ``until`` makes it land exactly on that time if the step
        the solver chose reaches it (``state.time`` becomes ``until``, not a rounded sum),
        and with ``even`` take half the remaining time if a full step would leave less than
        a step behind, so no sliver of a step is left (see :func:`landing_step`). The
        solver's own choice (its CFL step, or muller2003's fixed ``time_step``) is only
        ever shortened. ``self.free_dt`` is that
        choice; a solver with a step ramp is told the unshortened one (``shortened_step``),
        so that landing on a time never throttles the next step.
        """
        t0 = _time.perf_counter()
        self._neighbors()
        dt_free = self.solver.time_step(self.state, self.params)
        dt, land = landing_step(self.state.time, dt_free, max_dt, until, even)
        self.free_dt = dt_free
        self.monitor.before_step(self, dt_free)
        try:
            stats = self.solver.step(self.state, self.grid, self.params, dt, self.forcing)
        except InstabilityDetected as exc:
            self.wall_time += _time.perf_counter() - t0
            # an overlap in the initial placement is never a time-step problem
            advice = (_overlap.initial_overlap(self) if self.state.step == 0 else None) or exc.advice or \
                diagnose(self.params, self.solver.sound_speed(self.params), self.dim, self.built_rest_density)
            msg = (f"unstable at t = {self.state.time:.4g} s (step {self.state.step}): {exc.reason}. "
                   f"Likely cause: {advice}. The last good state is kept.")
            raise UnstableSimulation(msg, self.state.time, self.state.step) from None
        if dt < dt_free:
            self.solver.shortened_step(dt, dt_free)
        self.state.time = float(until) if land else self.state.time + dt
        self.state.step += 1
        self.last_stats = stats
        self.monitor.after_step(self, stats)
        self.wall_time += _time.perf_counter() - t0
        return stats

    def run(self, until: float | None = None, steps: int | None = None,
            callback: Callable[["Simulation", StepStats], Any] | None = None,
            progress: bool = False) -> StepStats | None:
        """Step until simulated time ``until`` (default: the scene's end time) or for ``steps`` steps.

        With ``until`` the last step is shortened to end exactly at ``until``.
        ``callback(sim, stats)`` runs after each step; returning False stops the run.
        ``progress=True`` shows a progress bar (tqdm.auto: a widget in Jupyter) in
        simulated time, or in steps when only ``steps`` is given.
        """
        if until is None and steps is None:
            until = self.scene.end_time
        stats = self.last_stats
        bar = _progress_bar(self, until, steps) if progress else None
        n = 0
        try:
            while True:
                if steps is not None and n >= steps:
                    break
                if until is not None and not self.state.time < until:
                    break
                t_before = self.state.time
                stats = self.step(until=until)
                n += 1
                if bar is not None:
                    bar.update(1 if until is None else self.state.time - t_before)
                if callback is not None and callback(self, stats) is False:
                    break
        finally:
            if bar is not None:
                bar.close()
        return stats

    # --- push/pull (the viewer's mouse; scripts can use it too) -----------------------
    def set_interaction(self, center, sign: int) -> None:
        """Push (+1) or pull (-1) the fluid around ``center``; sign 0 switches it off."""
        c = tuple(float(v) for v in center) + (0.0,) * (3 - len(center))
        self.forcing = Forcing(center=c[:3], sign=int(np.sign(sign)))

    # --- diagnostics ------------------------------------------------------------------
    def suggested_time_step(self, safety: float = 1.0) -> float:
        """The largest dt that the guard's time-step limits allow for the current parameters."""
        return suggest_time_step(self.params, self.solver.sound_speed(self.params), self.dim, safety)

    def diagnostics(self) -> dict[str, float]:
        s = self.state
        st = self.last_stats
        speed = np.sqrt(np.einsum("ij,ij->i", s.v, s.v)) if s.n else np.zeros(1)
        return {
            "time": s.time,
            "step": s.step,
            "particles": s.n,
            "kinetic_energy": s.kinetic_energy(),
            "max_speed": float(speed.max()),
            "mass": float(s.mass.sum()),
            "density_error_max": st.density_error_max if st else 0.0,
            "density_error_avg": st.density_error_avg if st else 0.0,
            "mean_density": float(s.rho.mean()),
            "solver_iterations": st.iterations if st else 0,
        }

    # --- probes and gauges (sphfluid/probes.py) ---------------------------------------
    def probe(self, points, quantity: str) -> np.ndarray:
        """``quantity`` ("pressure" Pa, "velocity" m/s, "speed" m/s, "density" kg/m^3) at ``points``
        ((n, dim) m): (n,) scalars or (n, dim) vectors, Shepard-interpolated; NaN outside the fluid."""
        return _probes.probe(self, points, quantity)

    def water_level(self, lines) -> np.ndarray:
        """Water level (m) along each segment of ``lines`` ((n, 2, dim): start, end), from its start."""
        return _probes.water_level(self, lines)

def make_periodic(sim: Simulation, axes) -> None:
    """Make axes of a Simulation periodic: its solver (no walls there) and its neighbour grid
    (physics/periodic_neighbors.py ghosts).

    The solver must support it (``Solver.supports_periodic``: the boundary-particle solvers);
    the state's densities are recomputed with the new neighbours.
    """
    if not sim.solver.supports_periodic:
        raise ValueError(f"solver {sim.solver_name!r} has no periodic boundaries")
    sim.solver.set_periodic(axes)
    sim.solver.prepare(sim.state, sim.params)
    sim.grid = PeriodicNeighborGrid(sim.geometry.lower, sim.geometry.upper, sim.params.support_radius, axes)
    sim.grid.update(sim.state.x)
    sim.solver.compute_density(sim.state, sim.grid, sim.params)


def shift_particles(sim: Simulation, dt: float | None = None, *, iterations: int = 1, refresh_neighbors: bool = True,
                    **options) -> ShiftStats:
    """Particle shifting (physics/shifting.py) on a Simulation after a step, ``iterations``
    passes; ``options`` go to :func:`~sphfluid.physics.shifting.shift_pass`.

    ``dt``: the step just taken (default: the last step's, ``sim.last_stats.dt``). The neighbour
    table is rebuilt for the new positions before each pass (the step built it for the positions
    before its advection; ``refresh_neighbors=False`` reuses it for the first pass). The solver
    must be a boundary-particle solver (wcsph, pcisph, dfsph, deltasph): its kernel, periodic
    axes and wall sums are used. The next step recomputes densities, so ``state.rho`` is left as
    the step wrote it.
    """
    solver, state, params = sim.solver, sim.state, sim.params
    kern = solver.interpolation_kernel(params)
    if kern is None:
        raise ValueError(f"solver {sim.solver_name!r}: shifting needs a boundary-particle solver (wcsph, pcisph, dfsph, deltasph)")
    if dt is None:
        if sim.last_stats is None:
            raise ValueError("shift_particles: no step taken yet; pass dt")
        dt = sim.last_stats.dt
    period = np.zeros(3)
    for d in solver.periodic_axes:
        period[d] = float(sim.geometry.upper[d] - sim.geometry.lower[d])
    gb = solver.boundary_gradient(state)
    if gb is not None and (gb.shape[0] != state.n or not np.any(gb)):
        gb = None
    total = ShiftStats(0.0, 0.0, 0, 0.0)
    for it in range(max(1, int(iterations))):
        if refresh_neighbors or it > 0:
            sim.grid.update(state.x)
        st = shift_pass(state.x, state.v, state.mass, sim.grid.nbr, sim.grid.nbr_count, period,
                        sim.geometry.lower, kern, params.rest_density, params.particle_spacing, dt,
                        boundary_gradient=gb, **options)
        total.max_shift = max(total.max_shift, st.max_shift)
        total.mean_shift += st.mean_shift
        total.capped += st.capped
        if it == 0:
            total.max_gradient = st.max_gradient
    return total


def landing_step(time: float, dt: float, max_dt: float | None = None, until: float | None = None,
                 even: bool = True) -> tuple[float, bool]:
    """(the step to take, whether it lands on ``until``) for a solver's step ``dt`` at ``time``.

    The step is at most ``max_dt``. Towards ``until``: a step that reaches it (to within
    one part in 1e9 of a step, round-off) lands on it; with ``even``, one that would leave
    less than a full step takes half of what remains, so the smallest step is half a full
    one, never a sliver (a pressure solver asked to remove a density error within a sliver
    of a step would kick the fluid). Without ``even`` the steps are full until the last
    one, which takes what remains: a run to the time a run of N full steps reached takes
    the same N steps (the run loop's end time, io/run.py).
    """
    if max_dt is not None and max_dt < dt:
        dt = float(max_dt)
    if until is None:
        return dt, False
    remaining = float(until) - time
    if remaining <= 0.0:  # already there (or past): an ordinary step
        return dt, False
    if remaining <= dt * (1.0 + 1e-9):
        return remaining, True
    if even and remaining < 2.0 * dt:
        return 0.5 * remaining, False
    return dt, False


def _progress_bar(sim: Simulation, until: float | None, steps: int | None):
    """A tqdm.auto bar over simulated seconds (or steps): a widget in notebooks, text elsewhere."""
    from tqdm.auto import tqdm  # noqa: PLC0415 - only runs with progress=True need it

    if until is not None:
        return tqdm(total=max(float(until) - sim.time, 0.0), desc=f"{sim.scene.name} {sim.dim}D", unit="s",
                    bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s simulated [{elapsed}<{remaining}]")
    return tqdm(total=steps, desc=f"{sim.scene.name} {sim.dim}D", unit="step")
