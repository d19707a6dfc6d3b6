"""The ``incompressibility`` case of ``sphfluid validate``: DFSPH's density error in a 3D dam break.

The benchmark's 3D dam break (:func:`sphfluid.bench.solvers.dam_break_scene`) at a coarser
spacing for 1 s: the average and the largest particle density error over every step.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .helpers import CaseResult, Check, make_simulation, pyplot, save_plot


def case_incompressibility(solver="dfsph", out=Path("."), spacing=0.05, **kw) -> CaseResult:
    """The bench scene (bench/solvers.py) at a coarser spacing for 1 s: DFSPH's density error.

    The error is measured on the summed density at the start of every step (the result of
    the previous step), not on the solver's own prediction, so it includes what the
    linear prediction misses (particles move). With the average criterion alone (BK17) the
    average stays below 0.1 % but single particles reach a few per cent where the
    spreading water hits the side walls; the case therefore also bounds the largest
    predicted compression (dfsph_max_density_tolerance = 0.3 %) and uses CFL 0.07.

    The largest error is one particle's spike in one step, and round-off decides where it
    falls: sampled over four CFL numbers within 1 % of each value, CFL 0.1 gave
    0.0048-0.0134 (one of four above 1 %; a tighter bound on the predicted compression, 0.2
    or 0.1 %, did not remove the spikes: 0.0051-0.0105), CFL 0.07 gave 0.0031-0.0045.
    """
    from ..bench.solvers import dam_break_scene  # noqa: PLC0415

    res = CaseResult("incompressibility")
    params = dict(dfsph_max_density_tolerance=0.3, cfl_number=0.07)
    params.update(kw)
    sim = make_simulation(dam_break_scene(solver, spacing, **params))
    rec = []
    while sim.time < 1.0:
        st = sim.step()
        rec.append((sim.time, st.density_error_avg, st.density_error_max, st.iterations))
    rec = np.array(rec)
    res.checks.append(Check("average density error, max over all steps", float(rec[:, 1].max()), 0.001, "acceptance target"))
    res.checks.append(Check("largest particle density error, max over all steps", float(rec[:, 2].max()), 0.01,
                            "acceptance target"))
    res.notes.append(f"{sim.state.n} particles (dx = {spacing} m), {len(rec)} steps, mean iterations "
                     f"{rec[:, 3].mean():.1f}; settings {params}")
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.semilogy(rec[:, 0], np.maximum(rec[:, 1], 1e-7) * 100, label="average")
    ax.semilogy(rec[:, 0], np.maximum(rec[:, 2], 1e-7) * 100, label="largest particle")
    ax.axhline(0.1, color="C0", ls="--", lw=0.8)
    ax.axhline(1.0, color="C1", ls="--", lw=0.8)
    ax.set(xlabel="t (s)", ylabel="compression (rho - rho0) / rho0 (%)", title="DFSPH density error, 3D dam break")
    ax.legend()
    return save_plot(fig, res, out)
