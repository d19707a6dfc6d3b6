"""Warnings about a run that is going somewhere its settings did not plan for.

:class:`StepMonitor` watches every step of a :class:`~sphfluid.Simulation` (it is cheap:
a few comparisons a step; the particle is looked up only when a warning is written) and
logs each of these once, as a WARNING of the ``sphfluid`` logger (the command line prints
it as ``sphfluid: warning: ...``; a run folder's run.log records it; a script without
logging configured sees it on stderr through Python's last-resort handler):

* **the time step cut by one particle's speed.** The adaptive solvers take
  dt <= cfl_number h / v_max, so one particle at 1e6 m/s cuts every step to 1e-8 s and the
  run crawls. The warning names the particle (its id) and its speed when the CFL limit acts
  and the speed is more than :data:`SPEED_MARGIN` times the free-fall speed over the
  domain, sqrt(2 |g| H), H the domain's extent along gravity (initial velocities are not
  counted in: a scene that starts a particle at 1e6 m/s is what the warning is for).
* **a solver's premise speed passed.** A solver whose accuracy rests on the flow staying
  below a speed (WCSPH chooses its sound speed for ``expected_max_speed``,
  c_s = v_max / sqrt(eta), Becker & Teschner 2007) says so through a method
  ``premise_speed(params) -> float | None`` (looked up with ``getattr``, so any solver may
  define it; ``premise_parameter`` names the parameter, default ``expected_max_speed``).
  The warning gives the value to use: 1.5 times the largest speed so far; if the flow later
  grows past that, the end of a run says so once more with the run's maximum.
* **the density error several times the planned one.** A solver that plans for a density
  variation (WCSPH's ``density_variation``, eta) says so through
  ``premise_density_variation(params) -> float | None``. The warning comes when the largest
  compression passes :data:`DENSITY_MARGIN` times it.
"""

from __future__ import annotations

import math

import numpy as np

from .logs import get_logger

log = get_logger("monitor")

#: the time-step warning: a particle this many times faster than a fall through the domain.
#: Measured: the 2D library dam break under wcsph (dx = 16 mm) throws single particles at the
#: wall impact to 2.1 times sqrt(2 g H); a factor 10 (100 times the specific energy a fall gives)
#: is no gravity-driven flow, but a particle gone wrong or a large initial speed.
SPEED_MARGIN = 10.0
#: the advice for a broken premise speed: this times the largest speed seen
PREMISE_ADVICE = 1.5
#: the density warning: compression beyond this times the planned variation. Within its premise
#: (2D library dam break, wcsph, dx = 16 mm, expected_max_speed = 14 m/s above the 9.5 m/s the
#: impact jet reaches) the largest compression peaks at 2.1 eta, at the wall impact, and stays
#: below 1 eta elsewhere; with the default 5 m/s it reaches 8.5 eta. Under the Tait equation the
#: compression grows as (v / c_s)^2, so 3 eta is what a flow 1.7 times faster than planned makes.
DENSITY_MARGIN = 3.0


def _fastest(sim) -> tuple[int, float]:
    """(id, speed) of the fastest particle now."""
    v = sim.state.v
    s2 = np.einsum("ij,ij->i", v, v)
    i = int(np.argmax(s2))
    return int(sim.state.id[i]), float(math.sqrt(s2[i]))


def free_fall_speed(sim) -> float:
    """sqrt(2 |g| H), H the domain's extent along gravity: the speed of a fall through the domain."""
    g = np.asarray(sim.params.gravity, dtype=float)[: sim.dim]
    gn = float(np.linalg.norm(g))
    extent = np.asarray(sim.scene.domain_upper, dtype=float) - np.asarray(sim.scene.domain_lower, dtype=float)
    height = float(np.abs(g) @ extent[: g.size]) / gn if gn > 0 else 0.0
    return math.sqrt(2.0 * gn * height)


class StepMonitor:
    """The warnings above for one simulation, each logged once (see the module docstring)."""

    def __init__(self, sim):
        self.warned: set[str] = set()
        self.max_speed = 0.0  # the largest speed after any step seen
        self.premise_advice: float | None = None  # the expected_max_speed the warning advised

    # --- before a step: the time step it is about to take ------------------------------
    def before_step(self, sim, dt: float) -> None:
        if "time_step" in self.warned or not sim.solver.adaptive_step:
            return
        params = sim.params
        if not dt < params.time_step:
            return
        st = sim.last_stats
        speed = st.max_speed if st is not None else _fastest(sim)[1]
        fall = free_fall_speed(sim)
        bound = SPEED_MARGIN * fall
        if not speed > bound or not math.isfinite(speed):
            return
        if params.cfl_number * params.support_radius / speed > params.time_step:
            return  # the speed does not set this step
        self.warned.add("time_step")
        pid, s = _fastest(sim)
        log.warning("particle id %d moves at %.3g m/s and cuts the time step to dt = %.3g s (time_step = %g s, "
                    "cfl_number = %g) at t = %.4g s, %.3g times the speed of a fall through the domain (%.3g m/s); "
                    "check the scene's initial velocities and forces", pid, s, dt, params.time_step,
                    params.cfl_number, sim.time, s / fall if fall > 0 else math.inf, fall)

    # --- after a step: the premises of the solver ------------------------------------------
    def after_step(self, sim, stats) -> None:
        speed = stats.max_speed
        if speed > self.max_speed and math.isfinite(speed):
            self.max_speed = speed
        solver = sim.solver
        if "premise_speed" not in self.warned:
            limit = solver.premise_speed(sim.params)
            if limit is not None and speed > limit:
                self.warned.add("premise_speed")
                name = solver.premise_parameter
                pid, s = _fastest(sim)
                self.premise_advice = PREMISE_ADVICE * self.max_speed
                log.warning("the flow's largest speed, %.3g m/s (particle id %d), passed %s = %g m/s at t = %.4g s: "
                            "the %s solver's sound speed is chosen for that speed, so the fluid compresses more "
                            "than planned; set %s = %.3g (%.1f times the largest speed so far)",
                            s, pid, name, limit, sim.time, solver.name, name, self.premise_advice, PREMISE_ADVICE)
        if "density" not in self.warned:
            eta = solver.premise_density_variation(sim.params)
            if eta is not None and stats.density_error_max > DENSITY_MARGIN * eta:
                self.warned.add("density")
                speed_name = solver.premise_parameter
                log.warning("a particle is compressed by %.3g %% at t = %.4g s, %.1f times density_variation = %g "
                            "that the %s solver plans for: raise %s (the sound speed) or lower the flow's speed",
                            100.0 * stats.density_error_max, sim.time, stats.density_error_max / eta, eta,
                            solver.name, speed_name)

    def report(self, sim) -> None:
        """At a run's end: if the flow outgrew the premise speed the warning advised, say so once more."""
        if self.premise_advice is not None and self.max_speed * PREMISE_ADVICE > self.premise_advice * (1 + 1e-9):
            name = sim.solver.premise_parameter
            log.warning("the flow's largest speed grew to %.3g m/s after the warning: set %s = %.3g "
                        "(%.1f times the run's largest speed)", self.max_speed, name,
                        PREMISE_ADVICE * self.max_speed, PREMISE_ADVICE)
