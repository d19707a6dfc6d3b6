"""The square-droplet case of ``sphfluid validate``: surface tension without gravity.

A 2D square of fluid (side a = 0.16 m, rho0 = 1000 kg/m^3) in a box whose walls are 2.4 a
away, no gravity, surface tension sigma = 1 N/m. It rounds into a disc of the same area,
radius R = a / sqrt(pi) = 0.0903 m, and at rest the pressure inside exceeds the ambient
(0: the solvers have no atmosphere and clamp the free surface's pressure at 0) by the
Young-Laplace jump

    p_in - p_out = sigma / R     (2D, one principal curvature).

Checks: the jump (mean pressure of the particles within R/2 of the centre, averaged over
the last 0.5 s of 2 s) against sigma / R, tolerance 15 % (the acceptance target); the roundness, the
spread (max - min) of the outer radius over 48 angular sectors divided by R (the square
starts at 0.37: corners at a / sqrt(2), sides at a / 2).

Surface tension is the continuum surface force (``csf_surface_tension = true``,
physics/csf.py), whose pressure jump is sigma kappa by construction; the default model of
the boundary-particle solvers (Akinci et al. 2013) gives the interior a mean-field
cohesion pressure of 30-80 sigma / R (measured at a / dx = 16 and 32), so the jump cannot
be read off its pressure (docs/solvers.md). Pass ``csf_surface_tension=False`` to see it.
DFSPH's pressure is that of its constant-density solve (as in the other cases); its
divergence solve adds ~2 % of sigma / R inside the drop (measured), which is not counted.

The viscosity (mu = 10 Pa s, Ohnesorge number mu / sqrt(rho0 sigma R) = 1.05) makes the
rounding a damped creep: the capillary-inertial time sqrt(rho0 R^3 / sigma) = 0.86 s, the
visco-capillary time mu R / sigma = 0.9 s. The rest state does not depend on mu, but with
less of it the drop overshoots and oscillates, and where the flow decelerates the fluid is
in tension, which the free-surface solvers (pressure >= 0) cannot carry. At mu = 1 Pa s
the inner pressure fell to 0.1-0.3 sigma / R after the first overshoot (t ~ 0.4 s) and the
drop tore apart, also at dt = 0.06 ms. At mu = 3 Pa s it settles (jump -3.4 %) if dt <= 0.25 ms; the
adaptive step (viscous limit 1 ms there) is too long for the CSF force (physics/csf.py,
"Not included"). At mu = 10 Pa s the viscous limit (0.31 ms at a / dx = 32) is short enough.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from ..params import reads
from .helpers import CaseResult, Check, make_scene, make_simulation, pyplot, save_plot

SIDE = 0.16  # m
SIGMA = 1.0  # N/m
VISCOSITY = 10.0  # Pa s
REST_DENSITY = 1000.0
T_END = 2.0  # s
T_AVERAGE = 0.5  # s, the averaging window at the end
SECTORS = 48


def outer_radius_spread(x: np.ndarray, centre: np.ndarray, dx: float, sectors: int = SECTORS) -> np.ndarray:
    """The outer radius in each of ``sectors`` equal angular sectors about ``centre``: the
    farthest particle's distance + dx/2 (its share of the surface). Empty sectors give 0."""
    d = x - centre
    r = np.hypot(d[:, 0], d[:, 1])
    k = ((np.arctan2(d[:, 1], d[:, 0]) + math.pi) / (2 * math.pi) * sectors).astype(int) % sectors
    out = np.zeros(sectors)
    np.maximum.at(out, k, r + 0.5 * dx)
    return out


def case_droplet(solver="dfsph", out=Path("."), resolution=32, t_end=T_END, **kw) -> CaseResult:
    """Square droplet of side 0.16 m with a / dx = resolution particles along a side (module doc)."""
    res = CaseResult("droplet")
    dx = SIDE / resolution
    half = 0.5 * SIDE
    box = 2.9 * SIDE  # domain half-width: the walls are 2.4 a from the square's sides
    params = {"particle_spacing": dx, "viscosity": VISCOSITY, "surface_tension": SIGMA, "gravity": [0.0, 0.0],
              "rest_density": REST_DENSITY, "time_step": 0.002, "csf_surface_tension": True}
    if reads(solver, "density_variation"):  # WCSPH's sound speed c_s = v_max / sqrt(eta)
        params.update(expected_max_speed=0.5)  # the capillary speed sigma / mu is 0.1 m/s
    params.update(kw)
    sim = make_simulation(make_scene(2, (-box, -box), (box, box), [{"shape": "box", "lower": [-half, -half],
                                                      "upper": [half, half]}], solver, **params))
    sigma = float(sim.params.surface_tension)
    n = sim.state.n
    R = math.sqrt(n * dx * dx / math.pi)  # the disc of the square's area
    jump_ref = sigma / R
    hist = []  # (t, inner mean pressure, roundness spread, max speed)
    p_sum = np.zeros(n)
    x_sum = np.zeros((n, 2))
    samples = 0
    while sim.time < t_end - 1e-12:
        st = sim.step()
        x = sim.state.x
        c = x.mean(axis=0)
        r = np.hypot(x[:, 0] - c[0], x[:, 1] - c[1])
        inner = r < 0.5 * R
        rb = outer_radius_spread(x, c, dx)
        hist.append((sim.time, float(sim.state.p[inner].mean()), float((rb.max() - rb.min()) / R), st.max_speed))
        if sim.time > t_end - T_AVERAGE:
            s = sim.state.by_id()
            p_sum += s.p
            x_sum += s.x - c
            samples += 1
    hist = np.array(hist)
    late = hist[:, 0] > t_end - T_AVERAGE
    jump = float(hist[late, 1].mean())
    spread = float(hist[late, 2].mean())
    res.checks.append(Check(f"pressure jump (mean p, r < R/2, last {T_AVERAGE:g} s) vs sigma/R",
                            abs(jump / jump_ref - 1.0), 0.15, "acceptance target"))
    res.checks.append(Check(f"roundness: outer-radius spread over {SECTORS} sectors / R, last {T_AVERAGE:g} s",
                            spread, 0.1, "chosen here: the square starts at 0.37; a particle disc is rough by "
                            "~dx/R"))
    p_avg = p_sum / max(samples, 1)
    x_avg = x_sum / max(samples, 1)
    r_avg = np.hypot(x_avg[:, 0], x_avg[:, 1])
    vmax_late = float(hist[late, 3].max())
    model = "CSF (Brackbill et al. 1992 / Morris 2000)" if sim.params.csf_surface_tension else "Akinci et al. 2013"
    res.notes.append(f"{n} particles (a/dx = {resolution}), solver {solver}, surface tension {model}; "
                     f"R = {R:.4f} m, sigma/R = {jump_ref:.2f} Pa, measured jump {jump:.2f} Pa "
                     f"({(jump / jump_ref - 1) * 100:+.1f} %); {sim.step_count} steps to t = {sim.time:.2f} s")
    res.notes.append(f"roundness spread {spread:.3f} (start {hist[0, 2]:.3f}); largest speed over the last "
                     f"{T_AVERAGE:g} s {vmax_late:.2e} m/s (capillary speed sigma/mu = "
                     f"{sigma / max(float(sim.params.viscosity), 1e-30):.2e} m/s)")
    plt = pyplot()
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.4))
    pmax = max(2.0 * jump_ref, float(np.percentile(p_avg, 99)))
    sc = ax[0].scatter(x_avg[:, 0], x_avg[:, 1], c=p_avg, s=max(1.0, 3000.0 / n), cmap="viridis", vmin=0, vmax=pmax)
    th = np.linspace(0, 2 * math.pi, 200)
    ax[0].plot(R * np.cos(th), R * np.sin(th), "r-", lw=0.8, label="circle of equal area")
    ax[0].plot([-half, half, half, -half, -half], [-half, -half, half, half, -half], "k:", lw=0.8, label="start")
    ax[0].set(aspect="equal", xlabel="x (m)", ylabel="y (m)", title=f"pressure, mean of the last {T_AVERAGE:g} s")
    ax[0].legend(fontsize=7, loc="upper right")
    fig.colorbar(sc, ax=ax[0], label="p (Pa)")
    ax[1].plot(r_avg / R, p_avg, ".", ms=2, alpha=0.5, label="particles (time mean)")
    step = 2.5 * dx / R  # rings of 2.5 dx: the particles sit in rings ~dx apart
    edges = np.arange(0.0, 1.1 + step, step)
    mid = 0.5 * (edges[1:] + edges[:-1])
    binned = [p_avg[(r_avg / R >= a) & (r_avg / R < b)] for a, b in itertools.pairwise(edges)]
    ax[1].plot(mid, [b.mean() if b.size else np.nan for b in binned], "o-", ms=3, label="ring means")
    ax[1].plot([0, 1, 1, 1.1], [jump_ref, jump_ref, 0, 0], "k--", lw=0.9, label="sigma/R (Young-Laplace)")
    ax[1].axvline(0.5, color="grey", lw=0.6)
    ax[1].axhline(jump, xmax=0.5 / 1.15, color="r", lw=1.2, label=f"inner mean {jump:.2f} Pa")
    ax[1].set(xlabel="r / R", ylabel="p (Pa)", xlim=(0, 1.15), ylim=(0, pmax), title=f"pressure vs radius ({solver})")
    ax[1].legend(fontsize=7)
    ax[2].plot(hist[:, 0], hist[:, 1] / jump_ref, lw=0.8, label="inner mean p / (sigma/R)")
    ax[2].plot(hist[:, 0], hist[:, 2], lw=0.8, label="roundness spread")
    ax[2].axhline(1.0, color="k", lw=0.6)
    ax[2].axhspan(0.85, 1.15, color="k", alpha=0.08)
    ax[2].axvspan(t_end - T_AVERAGE, t_end, color="C1", alpha=0.08)
    ax[2].set(xlabel="t (s)", ylim=(0, 2.0), title="history")
    ax[2].legend(fontsize=7)
    return save_plot(fig, res, out)
