"""The ``lobovsky`` case of ``sphfluid validate``: wall pressure and water levels of a dam break.

Lobovsky, Botia-Vera, Castellana, Mas-Soler & Souto-Iglesias (2014), Experimental investigation
of dynamic pressure loads during dam break, J. Fluids Struct. 48:407-434, the H = 300 mm case,
in its usual 2D model: a tank 1.61 m long and 0.6 m high, a water column 0.6 m long and
H = 0.3 m high against the upstream wall x = 0, released at t = 0. Pressure sensors on the
downstream wall x = 1.61 m at y = 3, 15, 30, 80 mm (sensors 1-4); water-level gauges at
x = 0.3, 0.865, 1.114, 1.3625 m (H1-H4). Scaled time T = t sqrt(g/H), pressure
p* = p / (rho0 g H), levels h / H. The reference data (data/reference/README.md): one
unfiltered realisation of the wall pressure at 20 kHz, and the gauges' water levels.

The probes are sampled after every step, raw (Simulation.probe: Shepard-normalised kernel sums
over the fluid and, for pressure, the solver's boundary particles; Simulation.water_level: where
the interpolated fluid fraction along a vertical line crosses 0.5). Checks:

* impact: the first T at which sensor 1 rises above p* = 0.1, within 0.1 of the experiment's
  2.444 (published 2D codes start at 2.36-2.45);
* plateau: the mean p* over 3.5 <= T <= 5.5 at sensors 1-4 within 30 % of the experiment's
  (2D SPH codes report 0.85-0.93 at sensor 1 against the experiment's 0.65: the experiment is
  3D and its tank vented);
* smoothness: the raw signal's RMS fluctuation about its moving mean 0.1 wide in T, over
  3.5 <= T <= 5.5 (:func:`fluctuation`), at most 10 % of the mean at sensors 1 and 3 (the
  experiment's raw record: 0.7 % and 2.9 %; an engineering solver's wall pressure must be a
  signal, not noise);
* water levels: the RMS error of h / H at H1-H4 over T <= 5.5 at most 0.03 (:func:`level_rms`: the
  time average over the simulation's steps, the experiment interpolated).

The sensor-1 peak is reported, never checked: Lobovsky et al.'s point is that impact peaks
scatter widely between repeats of the experiment. With ``compare_dfsph`` the same case is run
with dfsph as well and its smoothness figures are reported beside (a metric, not a check).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..guard import UnstableSimulation
from ..params import reads
from .helpers import G, CaseResult, Check, make_scene, make_simulation, pyplot, read_reference, save_plot

H = 0.3  # m, the column height
TANK = (1.61, 0.6)  # m
COLUMN = (0.6, 0.3)  # m
SENSOR_Y = (0.003, 0.015, 0.030, 0.080)  # m, on the wall x = TANK[0]
GAUGE_X = (0.3, 0.865, 1.114, 1.3625)  # m
#: the experiment's figures of data/reference/README.md, from the files
IMPACT_T = 2.444
PLATEAU = (0.671, 0.662, 0.589, 0.520)
PLATEAU_WINDOW = (3.5, 5.5)
MOVING_WIDTH = 0.1  # in T
LEVEL_T_MAX = 5.5
#: m/s, the premise of the weakly compressible solvers' sound speed: the largest speed of the flow. The
#: surge runs at about Ritter's 2 sqrt(g H) = 3.43 m/s (c0 = 20 sqrt(g H), as DualSPHysics and
#: TrixiParticles take it, would follow), but its tip and the jet up the far wall reach 3.65 m/s
#: (H/dx = 60), 3.82 m/s (120), and 4.09 m/s with c0 = 40 m/s, measured; the speed monitor asks for
#: 1.5 times the largest speed, so 5.5 m/s, and deltasph's c0 = 55 m/s = 32 sqrt(g H)
EXPECTED_MAX_SPEED = 5.5


def moving_mean(T: np.ndarray, p: np.ndarray, width: float = MOVING_WIDTH) -> np.ndarray:
    """The mean of the samples within width/2 of each sample's T (centred; T increasing)."""
    c = np.concatenate([[0.0], np.cumsum(p)])
    lo = np.searchsorted(T, T - 0.5 * width, side="left")
    hi = np.searchsorted(T, T + 0.5 * width, side="right")
    return (c[hi] - c[lo]) / (hi - lo)


def fluctuation(T: np.ndarray, p: np.ndarray, window=PLATEAU_WINDOW, width: float = MOVING_WIDTH) -> float:
    """RMS of p minus its moving mean (``width`` in T) over ``window``, divided by the mean of p there.
    NaN samples (a dry probe) are left out. Applied to the experiment's raw record it gives
    0.7 %, 2.9 %, 1.1 % at sensors 1, 3, 4 (the reference README; tests/test_deltasph.py)."""
    ok = np.isfinite(p)
    T, p = T[ok], p[ok]
    m = moving_mean(T, p, width)
    sel = (T >= window[0]) & (T <= window[1])
    if not sel.any():
        return math.nan
    return float(np.sqrt(np.mean((p[sel] - m[sel]) ** 2)) / np.mean(p[sel]))


def first_rise(T: np.ndarray, p: np.ndarray, level: float = 0.1) -> float:
    """T of the first sample above ``level`` (inf if none; NaN samples, a dry probe, count as below)."""
    above = np.flatnonzero(np.nan_to_num(p, nan=0.0) > level)
    return float(T[above[0]]) if above.shape[0] else math.inf


def window_mean(T: np.ndarray, p: np.ndarray, window=PLATEAU_WINDOW) -> float:
    sel = (T >= window[0]) & (T <= window[1]) & np.isfinite(p)
    return float(np.mean(p[sel])) if sel.any() else math.nan


def level_rms(T: np.ndarray, h: np.ndarray, T_exp: np.ndarray, h_exp: np.ndarray, t_max: float = LEVEL_T_MAX) -> float:
    """RMS over time of h - h_exp for T <= t_max: the time integral of the squared error over the
    simulation's samples (each weighted by its step, so a one-step spike of spray over a gauge weighs
    one step), the experiment's record (every ~0.01 in T) interpolated linearly between its samples."""
    sel = T <= t_max
    T, h = T[sel], h[sel]
    if T.shape[0] < 2:
        return math.nan
    w = np.gradient(T)
    e = h - np.interp(T, T_exp, h_exp)
    return float(np.sqrt(np.sum(w * e * e) / np.sum(w)))


def run_lobovsky(solver: str, resolution: int, t_end_T: float = LEVEL_T_MAX + 0.1, **kw):
    """Run the case; returns (T, p* (steps, 4), h/H (steps, 4), the Simulation)."""
    dx = H / resolution
    params = {"particle_spacing": dx, "viscosity": 1e-3, "surface_tension": 0.0}
    if reads(solver, "expected_max_speed"):
        params["expected_max_speed"] = EXPECTED_MAX_SPEED
    params.update(kw)
    sim = make_simulation(make_scene(2, (0.0, 0.0), TANK, [{"shape": "box", "lower": [0.0, 0.0],
                                                          "upper": list(COLUMN)}], solver, **params))
    sensors = np.array([[TANK[0], y] for y in SENSOR_Y])
    lines = [((x, 0.0), (x, TANK[1])) for x in GAUGE_X]
    t_end = t_end_T / math.sqrt(G / H)
    scale = 1.0 / (params.get("rest_density", sim.params.rest_density) * G * H)
    rec_t, rec_p, rec_h = [], [], []
    sim.unstable = None
    while sim.time < t_end:
        try:
            sim.step()
        except UnstableSimulation as exc:  # the checks then see the record up to the last good state
            sim.unstable = exc
            break
        rec_t.append(sim.time)
        rec_p.append(np.asarray(sim.probe(sensors, "pressure"), dtype=np.float64) * scale)
        rec_h.append(np.asarray(sim.water_level(lines), dtype=np.float64) / H)
    T = np.array(rec_t) * math.sqrt(G / H)
    return T, np.array(rec_p).reshape(-1, 4), np.array(rec_h).reshape(-1, 4), sim


def case_lobovsky(solver="deltasph", out=Path("."), resolution=60, compare_dfsph=False, **kw) -> CaseResult:
    """The 2D Lobovsky et al. 2014 dam break, H = 300 mm, H / dx = ``resolution`` (module doc)."""
    res = CaseResult("lobovsky")
    T, P, L, sim = run_lobovsky(solver, resolution, **kw)
    exp_p = read_reference("dam_break_lobovsky2014_H300_pressure.csv")
    exp_h = read_reference("dam_break_lobovsky2014_H300_water_level.csv")
    pcols = ("p1_y3mm", "p2_y15mm", "p3_y30mm", "p4_y80mm")
    hcols = ("H1_x300mm", "H2_x865mm", "H3_x1114mm", "H4_x1362.5mm")
    if sim.unstable is not None:
        res.checks.append(Check(f"ran to T = {LEVEL_T_MAX + 0.1:g} (stopped at T = {T[-1] if T.size else 0.0:.3f}: "
                                f"{sim.unstable})", 1.0, 0.0, "the case needs the whole run"))
    t_imp = first_rise(T, P[:, 0])
    res.checks.append(Check(f"impact at sensor 1: first p* > 0.1 at T = {t_imp:.3f} vs {IMPACT_T}",
                            abs(t_imp - IMPACT_T), 0.1,
                            "experiment (reference README); other 2D codes start at T = 2.36-2.45"))
    for k in range(4):
        m = window_mean(T, P[:, k])
        res.checks.append(Check(f"plateau sensor {k + 1}: mean p* over 3.5 <= T <= 5.5 = {m:.3f} vs {PLATEAU[k]}",
                                abs(m / PLATEAU[k] - 1.0), 0.30,
                                "2D SPH codes: 0.85-0.93 at sensor 1 vs 0.65 (3D, vented experiment)"))
    for k in (0, 2):
        f = fluctuation(T, P[:, k])
        res.checks.append(Check(f"smoothness sensor {k + 1}: RMS about the 0.1-wide moving mean / mean",
                                f, 0.10, "experiment's raw record: 0.7 % (sensor 1), 2.9 % (sensor 3)"))
    for k in range(4):
        rms = level_rms(T, L[:, k], exp_h["T"], exp_h[hcols[k]])
        res.checks.append(Check(f"water level H{k + 1} (x = {GAUGE_X[k]} m): RMS error of h/H, T <= 5.5", rms, 0.03,
                                "acceptance target (gauge scatter between repeats is of this order)"))
    valid = np.flatnonzero(np.isfinite(P[:, 0]))
    if valid.shape[0]:
        res.notes.append(f"sensor 1 reads the fluid from T = {T[valid[0]]:.3f} on (before: NaN, the probe's fluid "
                         f"fraction below its validity limit; the arriving film is a few particles thick)")
    if valid.shape[0]:
        i_peak = int(np.nanargmax(P[:, 0]))
        res.metrics["sensor1_peak"] = float(P[i_peak, 0])
        res.metrics["sensor1_peak_T"] = float(T[i_peak])
        res.notes.append(f"sensor-1 peak p* = {P[i_peak, 0]:.2f} at T = {T[i_peak]:.3f} (experiment, this "
                         f"realisation: 3.04 at T = 2.455; reported, not checked: peaks scatter between repeats)")
    for k in range(4):
        res.metrics[f"fluctuation_sensor{k + 1}"] = fluctuation(T, P[:, k])
    res.notes.append("fluctuation by sensor (1-4): " + ", ".join(
        f"{100 * res.metrics[f'fluctuation_sensor{k + 1}']:.1f} %" for k in range(4))
        + "; experiment 0.7, -, 2.9, 1.1 %")
    res.notes.append(f"{sim.state.n} fluid particles (H/dx = {resolution}), {sim.step_count} steps, solver {solver}")
    dfsph = None
    if compare_dfsph and solver != "dfsph":
        Td, Pd, Ld, simd = run_lobovsky("dfsph", resolution)
        dfsph = (Td, Pd, Ld)
        for k in range(4):
            res.metrics[f"dfsph_fluctuation_sensor{k + 1}"] = fluctuation(Td, Pd[:, k])
            res.metrics[f"dfsph_plateau_sensor{k + 1}"] = window_mean(Td, Pd[:, k])
        res.notes.append("dfsph on the same case: fluctuation by sensor (1-4): " + ", ".join(
            f"{100 * res.metrics[f'dfsph_fluctuation_sensor{k + 1}']:.1f} %" for k in range(4))
            + "; plateau " + ", ".join(f"{res.metrics[f'dfsph_plateau_sensor{k + 1}']:.3f}" for k in range(4))
            + f"; impact T = {first_rise(Td, Pd[:, 0]):.3f} ({simd.step_count} steps)")
    # the raw records beside the plot: T, p* at sensors 1-4, h/H at H1-H4 (every step)
    out.mkdir(parents=True, exist_ok=True)
    arrays = {"T": T, "pressure": P, "level": L}
    if dfsph is not None:
        arrays.update(dfsph_T=dfsph[0], dfsph_pressure=dfsph[1], dfsph_level=dfsph[2])
    np.savez_compressed(out / "validation-lobovsky.npz", **arrays)
    plt = pyplot()
    fig, ax = plt.subplots(2, 4, figsize=(16, 7))
    for k in range(4):
        a = ax[0, k]
        a.plot(exp_p["T"], exp_p[pcols[k]], color="k", lw=0.5, label="experiment (raw)")
        if dfsph is not None:
            a.plot(dfsph[0], dfsph[1][:, k], color="C1", lw=0.4, alpha=0.7, label="dfsph (raw)")
        a.plot(T, P[:, k], color="C0", lw=0.6, label=f"{solver} (raw)")
        a.set(xlim=(2, 6.5), ylim=(-0.2, 3.5 if k == 0 else 2.0), xlabel="T = t sqrt(g/H)", ylabel="p / (rho g H)",
              title=f"sensor {k + 1}, y = {SENSOR_Y[k] * 1000:.0f} mm")
        a.axhline(PLATEAU[k], color="grey", lw=0.5, ls=":")
        a.legend(fontsize=7)
        b = ax[1, k]
        b.plot(exp_h["T"], exp_h[hcols[k]], "k.", ms=2, label="experiment")
        if dfsph is not None:
            b.plot(dfsph[0], dfsph[2][:, k], color="C1", lw=0.6, label="dfsph")
        b.plot(T, L[:, k], color="C0", lw=0.8, label=solver)
        b.set(xlim=(0, 6), xlabel="T", ylabel="h / H", title=f"H{k + 1}, x = {GAUGE_X[k]} m")
        b.legend(fontsize=7)
    fig.suptitle(f"Lobovsky et al. 2014, H = 300 mm, 2D, H/dx = {resolution}")
    return save_plot(fig, res, out)
