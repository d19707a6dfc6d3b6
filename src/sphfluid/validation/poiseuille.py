"""The ``poiseuille`` case of ``sphfluid validate``: the start-up of a plane Poiseuille flow.

A 2D channel, periodic along the flow, driven from rest by a body force: the velocity profile
at two start-up times and at steady state against the series solution that Morris, Fox & Zhu
1997 compare with (:func:`poiseuille_series`).

Morris, J.P., Fox, P.J. & Zhu, Y. (1997), Modeling low Reynolds number incompressible flows
using SPH, J. Comput. Phys. 136:214-226.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..simulation import make_periodic
from .helpers import CaseResult, Check, make_scene, make_simulation, pyplot, save_plot


def poiseuille_series(y, t, L, F, nu, terms=200):
    """u(y, t) between plates y = 0 and y = L from rest under body force F: the series solution
    that Morris, Fox & Zhu 1997 compare with (sec. 5)."""
    y = np.asarray(y, dtype=np.float64)
    u = F / (2 * nu) * y * (L - y)
    for n in range(terms):
        k = 2 * n + 1
        u = u - 4 * F * L * L / (nu * math.pi ** 3 * k ** 3) * np.sin(math.pi * y * k / L) * math.exp(
            -k * k * math.pi ** 2 * nu * t / (L * L))
    return u


def case_poiseuille(solver="dfsph", out=Path("."), resolution=40, **kw) -> CaseResult:
    """Channel of width L = 0.1 m, nu = 0.01 m^2/s, F = 8e-3 m/s^2: u_max = 1 mm/s, Re = 0.01,
    L^2 / nu = 1 s (Morris et al.'s case scaled up 100x in length; Re and the time scale kept)."""

    res = CaseResult("poiseuille")
    L = 0.1
    dx = L / resolution
    Lx = 12 * dx
    nu, F = 1e-2, 8e-3
    umax = F * L * L / (8 * nu)
    sim = make_simulation(make_scene(2, (0, 0), (Lx, L), [{"shape": "box", "lower": [0, 0], "upper": [Lx, L]}], solver,
                      particle_spacing=dx, viscosity=nu * 1000.0, surface_tension=0.0, time_step=0.01,
                      gravity=[F, 0.0], **kw))
    make_periodic(sim, [0])
    times = (0.0225, 0.1125, 1.0)  # two start-up times of [MFZ97] fig. 2, and steady state
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    yy = np.linspace(0, L, 200)
    for T in times:
        sim.run(until=T)
        y = sim.state.x[:, 1]
        u = sim.state.v[:, 0]
        err = float(np.max(np.abs(u - poiseuille_series(y, sim.time, L, F, nu))) / umax)
        label = "steady state (t = 1 s = L^2/nu)" if T == times[-1] else f"t = {T:g} s"
        res.checks.append(Check(f"max |u - u_exact| / u_max, {label}", err, 0.02, "acceptance target"))
        ax.plot(u / umax, y / L, ".", ms=3)
        ax.plot(poiseuille_series(yy, sim.time, L, F, nu) / umax, yy / L, "k-", lw=0.8)
    ax.set(xlabel="u / u_max", ylabel="y / L", title=f"Poiseuille start-up ({solver}, L/dx = {resolution}); "
           "lines: series solution")
    res.notes.append(f"{sim.state.n} fluid particles, periodic along x, no-slip walls of Akinci boundary particles "
                     f"with Morris et al.'s extrapolated velocity; {sim.step_count} steps")
    return save_plot(fig, res, out)
