"""What every ``sphfluid validate`` case shares: checks, results, reference data, scenes, plots.

A case (one module of this package, listed in :mod:`sphfluid.validation.registry`) runs a
scene with :func:`make_scene` and :func:`make_simulation`, compares it with a reference
(:func:`read_reference` reads the tables of ``sphfluid/data/reference``), writes its figure
with :func:`save_plot` and returns a :class:`CaseResult` of :class:`Check` rows, which
:func:`format_table` prints. matplotlib is imported only when a case draws (:func:`pyplot`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

G = 9.81  # m/s^2, the cases' gravity


@dataclass
class Check:
    """One row of the table: a quantity's error against its tolerance, and where the tolerance comes from."""

    quantity: str
    error: float
    tolerance: float
    source: str
    unit: str = ""

    @property
    def passed(self) -> bool:
        return bool(np.isfinite(self.error) and self.error <= self.tolerance)


@dataclass
class CaseResult:
    """What a case returns: its checks, notes and metrics (reported, not checked), the plot's path."""

    name: str
    checks: list[Check] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    metrics: dict[str, float] = field(default_factory=dict)  # figures reported but not checked
    plot: str | None = None
    wall: float = 0.0

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)


# --- reference data ----------------------------------------------------------------------------

def reference_dir() -> Path:
    """The reference tables: SPHFLUID_REFERENCE if set, else the copy shipped in the package
    (sphfluid/data/reference), else shared/reference above the source tree."""
    import os  # noqa: PLC0415

    env = os.environ.get("SPHFLUID_REFERENCE")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    shipped = here.parent.parent / "data" / "reference"  # sphfluid/data/reference
    if (shipped / "dam_break_martin_moyce_n2_2_front_table.csv").is_file():
        return shipped
    for up in here.parents:
        for cand in (up / "shared" / "reference", up.parent / "shared" / "reference"):
            if cand.is_dir():
                return cand
    return Path("shared/reference")


def read_reference(name: str) -> dict[str, np.ndarray]:
    """A CSV of the reference tables (:func:`reference_dir`): '#' comment lines, then a header row, then numbers."""
    path = reference_dir() / name
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    header = [h.strip() for h in lines[0].split(",")]
    rows = np.array([[float(c) for c in ln.split(",")] for ln in lines[1:]])
    return {h: rows[:, k] for k, h in enumerate(header)}


# --- helpers -------------------------------------------------------------------------------------

def make_scene(dim, lower, upper, fluids, solver, **parameters):
    """A Scene of fluid boxes in a walled domain, with these parameters (for the cases)."""
    from ..scenes import from_dict  # noqa: PLC0415

    return from_dict({"dimension": dim, "solver": solver, "domain": {"lower": list(lower), "upper": list(upper)},
                      "fluid": fluids, "parameters": parameters}, source="validate")


def pyplot():
    """matplotlib.pyplot on the headless Agg backend."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    return plt


def make_simulation(scene):
    """A Simulation of the scene."""
    from ..simulation import Simulation  # noqa: PLC0415

    return Simulation(scene)


def save_plot(fig, res: CaseResult, out: Path) -> CaseResult:
    """Write the case's figure to out/validation-NAME.png and note it in the result."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"validation-{res.name}.png"
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt  # noqa: PLC0415

    plt.close(fig)
    res.plot = str(path)
    return res


# --- the table -----------------------------------------------------------------------------------------

def format_table(results: list[CaseResult]) -> str:
    """The table ``sphfluid validate`` prints: one row per check, then the case's notes and plot."""
    lines = [f"{'case':18s} {'quantity':66s} {'error':>9s} {'tol':>7s}  {'':4s} source"]
    for r in results:
        for c in r.checks:
            lines.append(f"{r.name:18s} {c.quantity[:66]:66s} {c.error:9.4f} {c.tolerance:7.3f}  "
                         f"{'pass' if c.passed else 'FAIL'} {c.source}")
        for note in r.notes:
            lines.append(f"{'':18s}   note: {note}")
        lines.append(f"{'':18s}   plot: {r.plot}   ({r.wall:.0f} s)")
    return "\n".join(lines)
