"""``sphfluid validate``: the reference data, the comparison helpers, and quick versions of the cases.

The helpers are checked against inputs with known answers (a shifted copy of the
experiment, the series solution's limits); the cases run at low resolution with the
same code as the full validation, and must pass looser, stated tolerances.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sphfluid import validation as V
from sphfluid.cli import main as cli_main
from sphfluid.validation.dam_break import FRONT_TOLERANCE, dam_break_fit, shift_window
from sphfluid.validation.hydrostatic import hydrostatic_profile
from sphfluid.validation.poiseuille import poiseuille_series


def test_reference_data_loads():
    front = V.read_reference("dam_break_martin_moyce_n2_2_front_table.csv")
    height = V.read_reference("dam_break_martin_moyce_n2_2_height_table.csv")
    assert front["T"][0] == 0.0 and front["Z"][0] == 1.0
    assert np.all(np.diff(front["T"]) > 0) and np.all(np.diff(front["Z"]) > 0)
    assert height["H"][0] == 1.0 and np.all(np.diff(height["H"]) < 0)


def test_dam_break_fit_recovers_a_release_delay():
    front = V.read_reference("dam_break_martin_moyce_n2_2_front_table.csv")
    T = np.linspace(0, 4, 400)
    # a "simulation" that is the experiment 0.15 earlier: the fitted shift is 0.15 and the error ~0
    Z = np.interp(T + 0.15, front["T"], front["Z"])
    shift, err, _ = dam_break_fit(T, Z, front["T"], front["Z"])
    assert shift == pytest.approx(0.15, abs=0.003)
    assert err < 0.01
    # a front 10 % too far everywhere cannot be shifted into tolerance
    _, err, _ = dam_break_fit(T, 1.1 * Z, front["T"], front["Z"])
    assert err > 0.05


def test_poiseuille_series_limits():
    L, F, nu = 0.1, 8e-3, 1e-2
    y = np.linspace(0, L, 11)
    np.testing.assert_allclose(poiseuille_series(y, 0.0, L, F, nu), 0.0, atol=1e-4 * F * L * L / (8 * nu))
    steady = F / (2 * nu) * y * (L - y)
    np.testing.assert_allclose(poiseuille_series(y, 50.0, L, F, nu), steady, rtol=1e-9, atol=1e-15)
    # the slowest mode decays at pi^2 nu / L^2
    t = 0.3
    mid = poiseuille_series(np.array([L / 2]), t, L, F, nu)[0]
    approx = F * L * L / (8 * nu) - 4 * F * L * L / (nu * math.pi ** 3) * math.exp(-math.pi ** 2 * nu * t / L ** 2)
    assert mid == pytest.approx(approx, rel=1e-3)


def test_shift_window_brackets_the_fit():
    front = V.read_reference("dam_break_martin_moyce_n2_2_front_table.csv")
    T = np.linspace(0, 4, 400)
    # the experiment 0.15 earlier and 3 % ahead: every point admits shifts around 0.15, and
    # the best fit lies inside the common window
    Z = 1.03 * np.interp(T + 0.15, front["T"], front["Z"])
    tw, lo, hi = shift_window(T, Z, front["T"], front["Z"])
    assert len(tw) == 13 and np.all(lo <= 0.15) and np.all(hi >= 0.15)
    shift, err, _ = dam_break_fit(T, Z, front["T"], front["Z"])
    assert lo.max() - 0.003 <= shift <= hi.min() + 0.003 and err <= 0.05
    # the experiment at T = 0.41 but 0.35 earlier from T = 1.2 on (the pattern of the
    # simulations, exaggerated): the first point admits no shift above ~0.21, later points
    # need more, and no single shift passes all
    lead = 0.35 * np.clip((T - 0.4) / 0.8, 0.0, 1.0)
    Z = np.interp(T + lead, front["T"], front["Z"])
    tw, lo, hi = shift_window(T, Z, front["T"], front["Z"])
    assert lo[0] < 0.0 < hi[0] < 0.22 and lo.max() > 0.25
    assert lo.max() > hi.min()
    assert dam_break_fit(T, Z, front["T"], front["Z"])[1] > 0.05


def test_hydrostatic_profile_on_exact_data():
    # 40 layers of 10 particles, each layer's pressure the weight of the fluid above its centre
    dx, W, m, g = 0.01, 0.1, 0.1, V.G
    n_layers, per_layer = 40, 10
    y = np.repeat((np.arange(n_layers)[::-1] + 0.5) * dx, per_layer)
    depth_in_layers = np.repeat(np.arange(n_layers) + 0.5, per_layer)
    p = g * m * per_layer * depth_in_layers / W
    yc, pm, ref, keep, p_bottom = hydrostatic_profile(y, p, m, W, per_layer)
    np.testing.assert_allclose(pm, ref)
    assert keep.sum() == 36 and not keep[:2].any() and not keep[-2:].any()
    assert p_bottom == pytest.approx(g * m * y.size / W)  # the weight on the floor, M g / W
    # the reference follows the mass above, not the geometry: pack the top three layers closer
    # (as the particles at a free surface do) and the layers and their references stay the same
    y2 = y.copy()
    top = y2 > y2.max() - 2.5 * dx
    y2[top] = y2.max() - 0.87 * (y2.max() - y2[top])
    yc2, pm2, ref2, keep2, _ = hydrostatic_profile(y2, p, m, W, per_layer)
    np.testing.assert_allclose(ref2, ref)
    np.testing.assert_allclose(pm2, pm)
    assert yc2[1] > yc[1] and np.array_equal(keep2, keep)


def test_hydrostatic_case(tmp_path):
    # the full case (H/dx = 40, 2 s; ~7 s): the tolerances
    res = V.run_case("hydrostatic", "dfsph", tmp_path)
    assert res.passed, V.format_table([res])
    assert (tmp_path / "validation-hydrostatic.png").stat().st_size > 1000


def test_poiseuille_case_quick(tmp_path):
    res = V.run_case("poiseuille", "dfsph", tmp_path, resolution=20)
    # 20 particles across: the first-order wall error doubles (the full case uses 40 and 2 %)
    assert all(c.error < 0.04 for c in res.checks), V.format_table([res])
    assert (tmp_path / "validation-poiseuille.png").stat().st_size > 1000


def test_dam_break_case_quick(tmp_path):
    res = V.run_case("dam-break", "dfsph", tmp_path, resolution=20)
    front = res.checks[0]
    assert front.error < FRONT_TOLERANCE, V.format_table([res])  # coarse, yet within the full case's 10 %
    assert res.checks[1].error <= 0.2
    assert (tmp_path / "validation-dam-break.png").exists()


def test_main_rejects_unknown_case(capsys):
    assert cli_main(["validate", "no-such-case"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sphfluid: error: ") and "unknown validation case" in err and "dam-break" in err


def test_lobovsky_case_quick(tmp_path):
    # H/dx = 20 (the full case: 60): every check is computed and the records are written; the draining
    # column's level at H1 is within the case's own 0.03 already (measured 0.014)
    res = V.run_case("lobovsky", None, tmp_path, resolution=20)
    assert len(res.checks) == 11 and all(np.isfinite(c.error) for c in res.checks), V.format_table([res])
    h1 = next(c for c in res.checks if c.quantity.startswith("water level H1"))
    assert h1.passed, V.format_table([res])
    rec = np.load(tmp_path / "validation-lobovsky.npz")
    assert rec["pressure"].shape == (rec["T"].shape[0], 4) and rec["level"].shape == (rec["T"].shape[0], 4)
    assert (tmp_path / "validation-lobovsky.png").stat().st_size > 1000


def test_registry_names_each_case_its_own_default_solver():
    # the registry's solver is what `sphfluid validate` runs without --solver; a case called directly
    # falls back on its signature's default, which must say the same
    import inspect

    for case in V.CASES.values():
        assert inspect.signature(case.function()).parameters["solver"].default == case.solver, case.name
    assert V.CASES["lobovsky"].solver == "deltasph" and V.CASES["hydrostatic"].solver == "dfsph"


def test_cases_ask_the_parameter_declarations_what_a_solver_reads():
    from sphfluid.params import ParameterError, reads

    assert reads("wcsph", "expected_max_speed") and reads("deltasph", "expected_max_speed")
    assert not reads("dfsph", "expected_max_speed") and not reads("muller2003", "expected_max_speed")
    assert reads("dfsph", "dfsph_free_surface") and not reads("pcisph", "dfsph_free_surface")
    assert all(reads(s, "viscosity") for s in ("muller2003", "wcsph", "pcisph", "dfsph", "deltasph"))
    with pytest.raises(ParameterError):
        reads("dfsph", "no_such_parameter")


def test_reference_tables_are_read_from_the_package_data(monkeypatch):
    # the copy shipped in the wheel (pyproject package-data: sphfluid/data/reference), not a source tree's
    import sphfluid

    monkeypatch.delenv("SPHFLUID_REFERENCE", raising=False)
    shipped = Path(sphfluid.__file__).resolve().parent / "data" / "reference"
    assert V.reference_dir() == shipped
    assert len(V.read_reference("dam_break_lobovsky2014_H300_water_level.csv")["T"]) > 10
