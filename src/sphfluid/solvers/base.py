"""The one interface every solver implements, and what a step reports.

    solver = SolverClass(geometry, dim)
    stats = solver.step(state, neighbors, params, dt, forcing)

``step`` advances ``state`` in place by dt and returns :class:`StepStats`. If the new
state would be non-finite, or a particle would travel more than ``guard_cfl * h`` in the
step, it raises :class:`InstabilityDetected` *before* writing anything, so the state is
still the last good one; the simulation turns that into a message for the user.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class StepStats:
    """What one step measured. Density errors are relative to the rest density."""

    dt: float
    max_speed: float
    density_error_max: float = 0.0
    density_error_avg: float = 0.0
    iterations: int = 0
    non_finite: int = 0
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        d = {k: getattr(self, k) for k in ("dt", "max_speed", "density_error_max", "density_error_avg",
                                           "iterations", "non_finite")}
        d.update(self.extra)
        return d


class InstabilityDetected(RuntimeError):
    """Raised by a solver's step when the stability guard rejects its result."""

    def __init__(self, stats: StepStats, reason: str, advice: str | None = None):
        super().__init__(reason)
        self.stats = stats
        self.reason = reason
        self.advice = advice  # the fix, where the solver knows it better than guard.diagnose


@dataclass
class Forcing:
    """External accelerations that are not parameters: the viewer's push/pull tool.

    ``center`` in metres, ``sign`` +1 pushes away from the centre, -1 pulls, 0 is off.
    Radius and strength come from the parameters interaction_radius/strength.
    """

    center: tuple = (0.0, 0.0, 0.0)
    sign: int = 0

    def packed(self, radius: float, strength: float) -> np.ndarray:
        c = list(self.center) + [0.0] * (3 - len(self.center))
        return np.array([c[0], c[1], c[2], radius, self.sign * strength], dtype=np.float64)


def gravity3(params) -> np.ndarray:
    g = list(params.gravity) + [0.0] * (3 - len(params.gravity))
    return np.array(g[:3], dtype=np.float64)


def density_errors(rho: np.ndarray, rest_density: float) -> tuple[float, float]:
    """(max, mean) of the compression (rho - rho0)/rho0, counting only compression.

    Expansion is excluded because particles near the free surface have too few
    neighbours by construction; their deficit is not a compressibility error.
    """
    if rho.shape[0] == 0:
        return 0.0, 0.0
    err = np.maximum(rho / rest_density - 1.0, 0.0)
    return float(err.max()), float(err.mean())


def guard_check(stats: StepStats, dt: float, h: float, guard_cfl: float) -> None:
    """Raise InstabilityDetected if the step's result is not acceptable."""
    if stats.non_finite:
        raise InstabilityDetected(stats, f"{stats.non_finite} particles got non-finite positions or velocities")
    if not math.isfinite(stats.max_speed) or stats.max_speed * dt > guard_cfl * h:
        raise InstabilityDetected(
            stats, f"max speed {stats.max_speed:.3g} m/s moves a particle {stats.max_speed * dt / h:.3g} h "
                   f"in one step (guard_cfl = {guard_cfl:g})")


class Solver:
    """Base class; subclasses set ``name``, ``citation`` and implement :meth:`step`.

    A step writes every field it changes into scratch arrays (:meth:`scratch`) and, once
    the guard has passed, swaps them into the state (:meth:`commit`), so a rejected step
    changes nothing: the state stays the last good one, every field of it.
    """

    name = "base"
    citation = ""
    adaptive_step = False  # True: time_step only bounds the step the solver picks (messages say dt <= ...)
    parameter_defaults: dict = {}  # the solver's own defaults where the declared ones do not suit it (params.py)

    # --- capabilities: declared here with their defaults, overridden where a solver has them;
    # callers (simulation, monitor, probes, preflight, io) call them without probing for them
    supports_periodic = False  # set_periodic works (the boundary-particle solvers)
    premise_parameter = "expected_max_speed"  # the parameter the premise warnings tell the user to raise

    def __init__(self, geometry, dim: int):
        self.geometry = geometry
        self.dim = dim
        self._buffers: dict[str, np.ndarray] = {}

    def scratch(self, name: str, like: np.ndarray) -> np.ndarray:
        """A reusable array shaped like ``like`` for the new value of state field ``name``."""
        buf = self._buffers.get(name)
        if buf is None or buf.shape != like.shape or buf.dtype != like.dtype:
            buf = np.empty_like(like)
            self._buffers[name] = buf
        return buf

    def commit(self, state, **new: np.ndarray) -> None:
        """Swap new field values into the state; the old arrays become scratch space."""
        for name, arr in new.items():
            if name in state.extra:
                old = state.extra[name]
                state.extra[name] = arr
            else:
                old = getattr(state, name)
                setattr(state, name, arr)
            self._buffers[name] = old

    def prepare(self, state, params) -> None:
        """Create the solver's own per-particle fields (``state.add_field``)."""

    def carried_state(self) -> dict[str, np.ndarray]:
        """What this solver carries from one step to the next *outside* ``state``, by name,
        for checkpoints (io/checkpoint.py): a resumed run must continue bitwise. Per-particle
        values belong in ``state.extra`` (reordering permutes them); this is for the rest,
        e.g. values per boundary particle. Caches rebuilt from the parameters do not count.
        Default: nothing."""
        return {}

    def restore_carried_state(self, saved: dict[str, np.ndarray]) -> None:
        """Take back what :meth:`carried_state` returned; called after :meth:`prepare`."""

    def boundary_pressure(self):
        """The wall pressure a probe on a wall reads (sphfluid/probes.py), or None.

        A solver that extrapolates a pressure to its boundary particles (e.g. Adami et al. 2012)
        returns ``(x_b, V_b, p_b)``: positions (nb, dim) m, volumes (nb,) m^dim and pressures
        (nb,) Pa of the state's last step; probes then add these particles to the pressure's
        Shepard sum (validity still comes from the fluid alone). None (the default): probes
        read the pressure of the fluid next to the wall. Return the same x_b and V_b array
        objects while the boundary does not move: probes bin x_b once per array object."""
        return None

    def set_periodic(self, axes) -> None:
        """Make the given axes periodic (see :attr:`supports_periodic`); this solver has walls only."""
        raise ValueError(f"solver {self.name!r} has no periodic boundaries")

    @property
    def periodic_axes(self) -> tuple[int, ...]:
        """The axes made periodic by :meth:`set_periodic`; () for none."""
        return ()

    def interpolation_kernel(self, params):
        """The solver's own SplineKernel (physics/kernels_cubic.py) for probes and shifting, or None:
        probes then use poly6 on the support radius (muller2003's density kernel), and shifting
        refuses the solver."""
        return None

    def boundary_gradient(self, state) -> np.ndarray | None:
        """(n, 3) sum_b V_b grad W_ib of the last density pass (particle shifting's wall term),
        or None for a solver without boundary particles."""
        return None

    def premise_speed(self, params) -> float | None:
        """The largest flow speed the solver's sound speed is chosen for (m/s), or None for no
        such premise; sphfluid/monitor.py warns once when the flow passes it."""
        return None

    def premise_density_variation(self, params) -> float | None:
        """The relative compression the solver plans for, or None; monitor.py warns at 3 times it."""
        return None

    def shortened_step(self, dt: float, dt_free: float) -> None:
        """The step just taken was shortened from ``dt_free`` to ``dt`` (Simulation.step lands on a
        frame or the end time); a solver whose step ramps up takes note. Default: nothing."""

    @property
    def boundary_count(self) -> int:
        """How many boundary particles the solver holds (0 without them)."""
        return 0

    def compute_density(self, state, neighbors, params) -> None:
        """Fill ``state.rho`` (and what depends on it) from the current neighbour lists; a solver
        whose step starts from a density sum overrides it. Default: nothing."""

    def step(self, state, neighbors, params, dt: float, forcing: Forcing) -> StepStats:  # pragma: no cover
        raise NotImplementedError

    def update_neighbors(self, grid, state, params) -> None:
        """Step 1: rebuild the neighbour lists (a solver may fuse its first pass in here)."""
        grid.update(state.x)

    def initialize_fields(self, state, grid, params) -> None:
        """Fill the state's derived fields (density, pressure, ...) for the initial particles."""
        self.compute_density(state, grid, params)

    def particle_mass(self, params) -> float:
        """Mass of one particle: rest density times the lattice cell volume dx^dim."""
        return params.rest_density * params.particle_spacing ** self.dim

    def time_step(self, state, params) -> float:
        """The dt of the next step (muller2003: the fixed parameter time_step)."""
        return params.time_step

    def sound_speed(self, params) -> float:
        """Numerical speed of sound, for the CFL advice of the stability guard."""
        return 0.0
