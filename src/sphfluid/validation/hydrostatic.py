"""The ``hydrostatic`` case of ``sphfluid validate``: a 2D tank at rest.

A tank 0.4 m wide with 0.4 m of fluid, at rest for 2 s: the layer pressures against the weight
of the fluid above them (:func:`hydrostatic_profile`), the bottom pressure against M g / W and
the residual speed.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..params import reads
from .helpers import G, CaseResult, Check, make_scene, make_simulation, pyplot, save_plot


def hydrostatic_profile(y, p, mass, width, per_layer, g=G, skip_top=2, skip_bottom=2):
    """Particle layers of a fluid at rest against hydrostatics: (layer centres, mean pressures,
    reference pressures, mask of the layers in the profile check, fitted bottom pressure).

    Layers are counted in depth from the free surface: the particles sorted by height, the
    top ``per_layer`` of them are layer 0, the next ``per_layer`` layer 1, and so on (a tank
    filled with a lattice of ``per_layer`` columns keeps one particle per column and layer).
    The reference pressure of a layer is the weight of the fluid above its centre per unit
    width, g (m_above + m_layer / 2) / width: hydrostatic force balance on the overlying fluid
    (dp/dy = -rho g integrated from the free surface, p = g int rho dy). For a fluid of uniform
    density rho0 that is rho0 g (H - y) with H = M / (rho0 width). The geometric depth H - y is
    not used: measured in the 2D tank (H/dx = 40), the top particle layers pack 13 % closer
    than dx (the free-surface kernel deficit) and the whole column sits 0.1 to 0.3 dx lower
    than H, so H - y overstates the mass above the third layer by ~3 % and would mix that
    (a density error, checked elsewhere) into the pressure check.

    ``skip_top`` layers at the free surface (whose pressure the solvers set by a truncated
    kernel sum, p ~ 0 instead of rho g dx / 2) and ``skip_bottom`` layers next to the floor
    (within the support h = 2 dx of the wall's boundary particles, which carry pressure of
    their own) are left out of the profile. The bottom pressure is the straight-line fit of the
    remaining layer means against y, extrapolated to the floor y = 0.
    """
    y = np.asarray(y, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    mass = np.broadcast_to(np.asarray(mass, dtype=np.float64), y.shape)
    order = np.argsort(-y, kind="stable")
    n_layers = len(y) // per_layer
    groups = [order[k * per_layer:(k + 1) * per_layer] for k in range(n_layers)]
    yc = np.array([y[s].mean() for s in groups])
    pm = np.array([p[s].mean() for s in groups])
    m_layer = np.array([mass[s].sum() for s in groups])
    above = np.concatenate(([0.0], np.cumsum(m_layer)[:-1]))
    ref = g * (above + 0.5 * m_layer) / width
    layer = np.arange(n_layers)
    keep = (layer >= skip_top) & (layer < n_layers - skip_bottom)
    fit = np.polyfit(yc[keep], pm[keep], 1)
    return yc, pm, ref, keep, float(np.polyval(fit, 0.0))


def case_hydrostatic(solver="dfsph", out=Path("."), resolution=40, **kw) -> CaseResult:
    """2D tank 0.4 m wide, 0.4 m of fluid, at rest for 2 s; H / dx = resolution.

    The free-surface height is the mass-conserving H = M / (rho0 W): by force balance the
    floor carries the weight M g / W = rho0 g H per unit width, whatever the particles'
    arrangement (y.max() + dx/2, used before, is the top particle's position, 0.15 to 0.3 dx
    below H once the lattice has settled). The profile compares the layer means with the
    weight of the fluid above them (:func:`hydrostatic_profile`).

    The fluid is viscous (mu = 6 Pa s): the rest state does not depend on viscosity, and it
    damps the rearrangement of the initial square lattice into the hexagonal packing that
    particles take under pressure (water's viscosity would leave that noise, ~0.1 m/s,
    undamped for seconds). The rearrangement is chaotic: round-off changes decide whether a
    slip of the lattice happens in the last 0.2 s. Sampled over six time steps 0.00197 to
    0.00202 s (DFSPH): with mu = 2 Pa s the max speed was 0.005 to 0.016 sqrt(g H)
    (two of four failing) and mu = 4 Pa s failed the profile once (0.052); with mu = 6 Pa s
    every sample passed: bottom 0.005-0.010, profile 0.021-0.045, max speed 0.005-0.007.
    """
    res = CaseResult("hydrostatic")
    W = Hf = 0.4
    dx = Hf / resolution
    rho0 = 1000.0
    params = {"particle_spacing": dx, "viscosity": 6.0, "surface_tension": 0.0, "time_step": 0.002}
    if reads(solver, "density_variation"):
        # WCSPH's sound speed c_s = v_max / sqrt(eta): 20 m/s. deltasph (c0 = sound_speed_ratio * v_max) keeps
        # its default v_max: at 2 m/s its bottom pressure is 2.9 % off (measured at H/dx = 40; 1.6 % at 5 m/s)
        params.update(expected_max_speed=2.0)
    params.update(kw)
    sim = make_simulation(make_scene(2, (0, 0), (W, 1.5 * Hf), [{"shape": "box", "lower": [0, 0], "upper": [W, Hf]}], solver,
                      **params))
    sim.run(until=1.8)
    # average pressure and positions over the last 0.2 s (particle pressures are noisy, and
    # explicit WCSPH rings acoustically)
    ps, ys, vmax = [], [], 0.0
    t_stop = 2.0
    while sim.time < t_stop:
        st = sim.step()
        s = sim.state.by_id()
        ps.append(s.p)
        ys.append(s.x[:, 1])
        vmax = max(vmax, st.max_speed)
    p = np.mean(ps, axis=0)
    y = np.mean(ys, axis=0)
    mass = sim.state.mass
    H = float(mass.sum() / (rho0 * W))  # mass-conserving free-surface height
    per_layer = round(W / dx)  # the lattice's columns: one particle per column and layer
    yc, pm, ref, keep, p_bottom = hydrostatic_profile(y, p, mass, W, per_layer)
    p_ref_bottom = rho0 * G * H  # = M g / W
    rel = pm / ref - 1.0
    res.checks.append(Check("bottom pressure (layer fit, y = 0) vs M g / W = rho0 g H",
                            abs(p_bottom / p_ref_bottom - 1.0), 0.02, "acceptance target"))
    res.checks.append(Check("pressure profile: layer means vs weight above, not the top/bottom 2 layers",
                            float(np.max(np.abs(rel[keep]))), 0.05, "acceptance target"))
    res.checks.append(Check("max speed over the last 0.2 s / sqrt(g H)", vmax / math.sqrt(G * H), 0.01,
                            "acceptance target"))
    geometric = pm / (rho0 * G * (H - yc)) - 1.0
    worst = int(np.flatnonzero(keep)[np.argmax(np.abs(rel[keep]))])
    res.notes.append(f"{sim.state.n} particles (H/dx = {resolution}); H = M/(rho0 W) = {H:.4f} m, top particle "
                     f"+ dx/2 = {y.max() + 0.5 * dx:.4f} m; largest profile error in layer {worst} from the surface")
    res.notes.append("layers from the surface, mean / weight above - 1: "
                     + ", ".join(f"{k}:{e * 100:+.1f}%" for k, e in enumerate(rel[:5]))
                     + "; from the floor: " + ", ".join(f"{k}:{e * 100:+.1f}%" for k, e in enumerate(rel[::-1][:3]))
                     + " (the top and bottom 2 are outside the check)")
    res.notes.append(f"against the geometric depth instead, rho0 g (H - y): largest error over the same layers "
                     f"{np.max(np.abs(geometric[keep])) * 100:.1f} % (not a check; see hydrostatic_profile)")
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(10, 4.2))
    ax[0].plot(p, y, ".", ms=2, alpha=0.4, label="particles")
    ax[0].plot(pm, yc, "o-", ms=3, label="layer means")
    ax[0].plot(ref, yc, "k--", label="weight above / W")
    ax[0].set(xlabel="p (Pa)", ylabel="y (m)", title=f"hydrostatic tank, t = 2 s ({solver})")
    ax[0].legend(fontsize=8)
    ax[1].plot(yc[keep], rel[keep], "o-", ms=3, label="checked layers")
    ax[1].plot(yc[~keep], rel[~keep], "x", color="grey", label="top / bottom 2 layers")
    ax[1].axhline(0.05, color="r", lw=0.8)
    ax[1].axhline(-0.05, color="r", lw=0.8)
    ax[1].set(xlabel="y (m)", ylabel="layer mean / weight above - 1", ylim=(-0.2, 0.2), title="relative error")
    ax[1].legend(fontsize=8)
    return save_plot(fig, res, out)
