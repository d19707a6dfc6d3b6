"""Parameter sweeps: the sweep file, one case's metrics, and whole sweeps on Dask.

The Dask tests share one LocalCluster of 2 worker processes (1 thread each). One test
kills a worker while it runs a case and checks that every case still completes; one
resumes a half-done sweep and checks that finished cases are not run again. Cases are
a coarse 2D dam-break (dx 0.05: 128 particles), each about a second long.
"""

from __future__ import annotations

import json
import os
import signal
import textwrap
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed")
pytest.importorskip("pandas")
pytest.importorskip("scipy")

from sphfluid import sweep as S  # noqa: E402
from sphfluid.cli import main as cli_main  # noqa: E402


def sweep_file(tmp_path: Path, body: str, name: str = "s.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(body))
    return p


BASE = """
name = "t"
scene = "dam-break"
solver = "muller2003"
dim = 2
steps = {steps}
surge_time = 0.1
metrics = ["surge_front", "max_density_error", "mean_spacing", "kinetic_energy", "stable", "wall_time"]

[parameters]
particle_spacing = 0.05
time_step = 0.0002

[grid]
pressure_constant = {k}
"""


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                     env={"SPHFLUID_THREADS": "1"})
    yield c
    c.close()


# --- the sweep file -----------------------------------------------------------------------

def test_grid_is_a_cartesian_product_plus_explicit_cases(tmp_path):
    p = sweep_file(tmp_path, """
        scene = "dam-break"
        solver = "muller2003"
        steps = 10
        live = ["rest_density"]
        [parameters]
        particle_spacing = 0.05
        [grid]
        pressure_constant = [10.0, 20.0, 40.0]
        rest_density = [900.0, 1100.0]
        [[case]]
        pressure_constant = 80.0
        [[case]]
        pressure_constant = 10.0
        rest_density = 900.0
    """)
    sw = S.load(p)
    assert sw.swept == ["pressure_constant", "rest_density"]
    # 3 x 2 grid + one explicit case (the second explicit case repeats a grid case)
    assert len(sw.cases) == 7
    assert {(c["pressure_constant"], c["rest_density"]) for c in sw.cases[:6]} == \
        {(k, r) for k in (10.0, 20.0, 40.0) for r in (900.0, 1100.0)}
    assert sw.cases[6] == {"pressure_constant": 80.0, "rest_density": 1000.0}  # unswept: the default
    specs = sw.specs()
    assert len({s["id"] for s in specs}) == 7
    assert specs[0]["live"] == {"rest_density": 900.0}
    assert specs[0]["build"] == {"particle_spacing": 0.05, "pressure_constant": 10.0}
    # ids depend on the case's content, not on its position in the file
    assert S.load(p).specs()[3]["id"] == specs[3]["id"]
    p2 = sweep_file(tmp_path, p.read_text().replace("steps = 10", "steps = 11"), "s2.toml")
    assert not {s["id"] for s in S.load(p2).specs()} & {s["id"] for s in specs}


@pytest.mark.parametrize("body,key", [
    ('scene = "dam-break"\nbogus = 1\n[grid]\npressure_constant = [1.0]', "bogus"),
    ('scene = "dam-break"\n[grid]\nviscosityy = [1.0]', "grid.viscosityy"),
    ('scene = "dam-break"\n[grid]\npressure_constant = [-1.0]', "grid.pressure_constant"),
    ('scene = "dam-break"\n[grid]\npressure_constant = []', "grid.pressure_constant"),
    ('scene = "dam-break"\nmetrics = ["speed_of_light"]\n[grid]\npressure_constant = [1.0]', "metrics"),
    ('scene = "dam-break"\nsteps = 0\n[grid]\npressure_constant = [1.0]', "steps"),
    ('scene = "no-such-scene"\n[grid]\npressure_constant = [1.0]', "scene"),
    ('scene = "dam-break"', "grid"),
])
def test_bad_sweep_files_name_the_key(tmp_path, body, key):
    with pytest.raises(S.SweepError) as exc:
        S.load(sweep_file(tmp_path, body))
    assert exc.value.key == key


# --- one case, no Dask ---------------------------------------------------------------------

def test_run_case_metrics():
    sw = S.from_dict({"scene": "dam-break", "solver": "muller2003", "steps": 600, "surge_time": 0.06,
                      "parameters": {"particle_spacing": 0.05}, "grid": {"pressure_constant": [1000.0]}})
    r = S.run_case(sw.specs()[0])
    assert r["stable"] is True and r["steps"] == 600 and r["time"] == pytest.approx(0.12)
    assert r["particles"] == 128
    # the column starts at x <= 0.4 and surges right
    assert 0.4 < r["surge_front"] <= 1.6
    assert 0.0 < r["mean_spacing"] < 0.1
    assert r["max_density_error"] >= 0.0 and r["kinetic_energy"] > 0.0 and r["wall_time"] > 0.0
    json.dumps(r)  # plain values only


def test_run_case_unstable_is_a_result_not_an_error():
    sw = S.from_dict({"scene": "dam-break", "solver": "muller2003", "steps": 400,
                      "parameters": {"particle_spacing": 0.05, "time_step": 0.005},
                      "grid": {"pressure_constant": [1e6]}})
    r = S.run_case(sw.specs()[0])
    assert r["stable"] is False and "unstable" in r["message"]
    assert r["steps"] < 400


def test_mean_spacing_of_a_lattice():
    g = np.stack(np.meshgrid(np.arange(10) * 0.03, np.arange(7) * 0.03), -1).reshape(-1, 2)
    assert S.mean_spacing(g) == pytest.approx(0.03)


# --- sweeps on Dask ------------------------------------------------------------------------

def _kill_a_busy_worker(address: str, killed: dict, stop: threading.Event) -> None:
    """Kill (SIGKILL) the first worker seen running a sphfluid case, once."""
    from distributed import Client

    with Client(address, timeout=30) as c:
        pids = c.run(os.getpid)
        while not stop.is_set():
            busy = [w for w, keys in c.processing().items() if any("sphfluid-case" in str(k) for k in keys)]
            if busy:
                # kill it inside the case: a case here takes 0.6-0.9 s (20000 steps of 2D muller2003 at
                # dx = 5 cm; 0.18 s per 6000 measured on an idle machine), so the worker cannot finish it
                # first (a 0.5 s wait with 2000-step cases let it, and the assertion below then failed)
                time.sleep(0.05)
                w = busy[0]
                os.kill(pids[w], signal.SIGKILL)
                killed["pid"] = pids[w]
                return
            time.sleep(0.05)


def test_sweep_survives_a_killed_worker(tmp_path, cluster):
    p = sweep_file(tmp_path, BASE.format(steps=20000, k="[300.0, 600.0, 1000.0, 2000.0]"))
    killed, stop = {}, threading.Event()
    t = threading.Thread(target=_kill_a_busy_worker, args=(cluster.scheduler_address, killed, stop), daemon=True)
    t.start()
    try:
        res = S.run_sweep(p, scheduler=cluster.scheduler_address, out=tmp_path / "out", quiet=True)
    finally:
        stop.set()
        t.join(30)
    assert "pid" in killed, "no worker was killed: the test did not test anything"
    assert res.failed == {} and res.ran == 4
    table = res.table
    assert len(table) == 4 and table["stable"].all()
    assert sorted(table["pressure_constant"]) == [300.0, 600.0, 1000.0, 2000.0]
    # the case the dead worker had was finished by another (or a restarted) worker process
    assert not any(w.endswith(f":{killed['pid']}") for w in table["worker"])
    assert len(list((tmp_path / "out" / "cases").glob("case-*.json"))) == 4
    import pandas as pd

    back = pd.read_parquet(tmp_path / "out" / "results.parquet")
    np.testing.assert_allclose(back["mean_spacing"], table["mean_spacing"])
    csv = pd.read_csv(tmp_path / "out" / "results.csv")
    assert list(csv["id"]) == list(table["id"])


def test_resume_skips_finished_cases(tmp_path, cluster, monkeypatch):
    p = sweep_file(tmp_path, BASE.format(steps=300, k="[400.0, 800.0, 1600.0]"))
    out = tmp_path / "out"
    first = S.run_sweep(p, scheduler=None, workers=2, out=out, quiet=True)  # the default LocalCluster
    assert first.ran == 3 and first.skipped == 0
    assert first.plot is not None and first.plot.stat().st_size > 10_000
    # all finished: nothing runs, not even a cluster
    monkeypatch.setattr(S, "_connect", lambda *a: pytest.fail("a finished sweep started a cluster"))
    again = S.run_sweep(p, out=out, quiet=True)
    assert again.ran == 0 and again.skipped == 3
    assert list(again.table["mean_spacing"]) == list(first.table["mean_spacing"])
    monkeypatch.undo()
    # half done: one case file lost (never finished) -> only that one runs
    lost = first.table["id"][1]
    (out / "cases" / f"{lost}.json").unlink()
    third = S.run_sweep(p, scheduler=cluster, out=out, quiet=True)
    assert third.ran == 1 and third.skipped == 2 and not third.failed
    assert (out / "cases" / f"{lost}.json").exists()
    np.testing.assert_allclose(third.table["mean_spacing"], first.table["mean_spacing"])  # deterministic physics


def test_cli_main(tmp_path, cluster, capsys):
    p = sweep_file(tmp_path, BASE.format(steps=50, k="[500.0, 1000.0]"))
    assert cli_main(["sweep", str(p), "--scheduler", cluster.scheduler_address, "--out", str(tmp_path / "o"),
                     "--quiet"]) == 0
    assert "2 cases run" in capsys.readouterr().out
    assert (tmp_path / "o" / "metrics.png").exists()
    # bad input and an unwritable results folder: exit 2 with the reason
    bad = sweep_file(tmp_path, 'scene = "dam-break"\n[grid]\nnot_a_parameter = [1.0]', "bad.toml")
    assert cli_main(["sweep", str(bad), "--quiet"]) == 2
    assert "not_a_parameter" in capsys.readouterr().err
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    assert cli_main(["sweep", str(p), "--out", str(blocker / "out"), "--quiet"]) == 2
    assert "Not a directory" in capsys.readouterr().err


# --- sweeping solvers, contradictions -----------------------------------------------------------

def test_a_sweep_over_solvers_runs_each_with_its_own_defaults(tmp_path):
    p = sweep_file(tmp_path, """
        scene = "dam-break"
        solver = ["dfsph", "wcsph", "muller2003"]
        steps = 3
        [parameters]
        particle_spacing = 0.05
    """)
    sw = S.load(p)
    assert sw.swept == ["solver"] and sw.solvers == ["dfsph", "wcsph", "muller2003"]
    specs = sw.specs()
    assert [s["solver"] for s in specs] == ["dfsph", "wcsph", "muller2003"]
    # nothing but the spacing is fixed: time_step etc. are each solver's own defaults
    assert all(s["build"] == {"particle_spacing": 0.05} for s in specs)
    results = [S.run_case(s) for s in specs]
    assert [r["solver"] for r in results] == ["dfsph", "wcsph", "muller2003"]
    assert all(r["stable"] and r["steps"] == 3 for r in results)
    # muller2003's default step is 0.2 ms, the pressure solvers' at most 2 ms (CFL)
    assert results[2]["time"] == pytest.approx(3 * 0.0002)


def test_a_parameter_one_solver_ignores_does_not_run_that_solver_twice(tmp_path):
    p = sweep_file(tmp_path, """
        scene = "dam-break"
        steps = 2
        [parameters]
        particle_spacing = 0.05
        [grid]
        solver = ["muller2003", "dfsph"]
        pressure_constant = [10.0, 20.0]
    """)
    specs = S.load(p).specs()
    # pressure_constant is muller2003's; dfsph does not read it, so it runs once
    assert sorted((s["solver"], s["build"].get("pressure_constant")) for s in specs) == \
        [("dfsph", None), ("muller2003", 10.0), ("muller2003", 20.0)]
    assert len({s["id"] for s in specs}) == 3


def test_a_case_can_pick_its_solver(tmp_path):
    p = sweep_file(tmp_path, """
        scene = "dam-break"
        solver = "dfsph"
        steps = 2
        [[case]]
        viscosity = 0.01
        [[case]]
        solver = "wcsph"
        viscosity = 0.01
    """)
    specs = S.load(p).specs()
    assert [s["solver"] for s in specs] == ["dfsph", "wcsph"]


@pytest.mark.parametrize("body,key,words", [
    ('scene = "dam-break"\nsteps = 10\nend_time = 1.0\n[grid]\nviscosity = [1.0]', "steps", "both set"),
    ('scene = "dam-break"\nsteps = 2\n[parameters]\nviscosity = 1.0\n[[case]]\nviscosity = 2.0', "case[0].viscosity",
     "also set in [parameters]"),
    ('scene = "dam-break"\nsteps = 2\n[parameters]\nviscosity = 1.0\n[grid]\nviscosity = [2.0]', "grid.viscosity",
     "also set in [parameters]"),
    ('scene = "dam-break"\nsolver = "dfsph"\nsteps = 2\n[grid]\nsolver = ["wcsph"]', "grid.solver", "one place"),
    ('scene = "dam-break"\nsteps = 2\n[grid]\nviscosity = [1.0, 2.0, 1.0]', "grid.viscosity", "more than once"),
    ('scene = "dam-break"\nsolver = ["dfsph", "dfsph"]\nsteps = 2', "solver", "twice"),
    ('scene = "dam-break"\nsolver = ["dfsph", "sph2000"]\nsteps = 2', "solver", "unknown solver"),
    ('scene = "dam-break"\nsteps = 2\nlive = ["particle_spacing"]\n[grid]\nparticle_spacing = [0.05, 0.04]', "live",
     "new particles"),
    ('scene = "dam-break"\nsolver = ["dfsph", "wcsph"]\nsteps = 2\n[grid]\npressure_constant = [1.0]',
     "grid.pressure_constant", "none of the solvers"),
    ('scene = "dam-break"\nsteps = 2\n[[case]]\nsolver = "nope"', "case[0].solver", "unknown solver"),
])
def test_contradictory_sweep_files_are_errors(tmp_path, body, key, words):
    with pytest.raises(S.SweepError) as exc:
        S.load(sweep_file(tmp_path, body))
    assert exc.value.key == key and words in exc.value.reason, exc.value


def test_the_example_solver_sweep_loads():
    root = next(p for p in Path(__file__).resolve().parents if (p / "pyproject.toml").exists())
    sw = S.load(root / "examples" / "sweeps" / "solvers.toml")
    assert sw.solvers == ["dfsph", "wcsph", "pcisph"] and len(sw.cases) == 3
