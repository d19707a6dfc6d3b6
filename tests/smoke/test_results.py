"""sphfluid.load_run: a run folder read back in every particle format, lazily, with time, dim and
units per frame; frames of older runs (no dim, no units) still read; probes/gauges tables.

The reference is the simulation itself (its state in id order at the end of the run, and the
frame times k / frame_rate the schedule promises), not the writers' code.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import sphfluid
from sphfluid.io.formats import available
from sphfluid.io.run import run_headless
from sphfluid.results import RunReadError, read_table

FORMATS = [f for f in ("npz", "hdf5", "vtk", "ply") if available(f)]  # the extra `io` has the others
RATE = 40.0
END = 0.1


@pytest.fixture(scope="module", params=[2, 3])
def finished(request, tmp_path_factory):
    dim = request.param
    sim = sphfluid.Simulation.from_scene("dam-break", dim=dim, particle_spacing=0.05 if dim == 2 else 0.1)
    out = tmp_path_factory.mktemp(f"run{dim}") / "run"
    result = run_headless(sim, out, end_time=END, frame_rate=RATE, formats=FORMATS)
    assert result.status == "completed"
    return {"dim": dim, "sim": sim, "out": out, "final": sim.state.by_id()}


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_format_reads_back(finished, fmt):
    run = sphfluid.load_run(finished["out"], format=fmt)
    dim, final = finished["dim"], finished["final"]
    assert run.frames.format == fmt and run.scene.dim == dim and run.scene.name == "dam-break"
    assert run.summary["status"] == "completed"
    assert len(run.frames) == run.summary["frames"] == round(END * RATE) + 1
    frames = list(run.frames)
    assert len(frames) == len(run.frames)
    assert [f.index for f in frames] == list(range(len(frames)))
    # the frames land on k / frame_rate (to round-off) and the last on the end time
    np.testing.assert_allclose([f.time for f in frames], np.arange(len(frames)) / RATE, rtol=0, atol=1e-12)
    last = run.frames[-1]
    assert last.time == END and last.dim == dim
    assert run.frames[-1].path == run.frames[len(run.frames) - 1].path
    rtol = 1e-6 if fmt == "ply" else 0  # PLY stores float32
    np.testing.assert_allclose(last.positions, final.x, rtol=rtol, atol=1e-7 if fmt == "ply" else 0)
    np.testing.assert_allclose(last.velocity, final.v, rtol=rtol, atol=1e-6 if fmt == "ply" else 0)
    np.testing.assert_allclose(last.density, final.rho, rtol=rtol)
    np.testing.assert_allclose(last.pressure, final.p, rtol=rtol, atol=1e-3 if fmt == "ply" else 0)
    np.testing.assert_allclose(last.mass, final.mass, rtol=rtol)
    np.testing.assert_array_equal(last.id, final.id)
    assert last.positions.shape == (final.n, dim)
    assert last.step == (None if fmt == "vtk" else finished["sim"].step_count)
    assert last.units["x"] == "m" and last.units["p"] == "Pa"
    assert last.units["mass"] == ("kg/m (per metre of depth)" if dim == 2 else "kg")
    with pytest.raises(IndexError):
        run.frames[len(run.frames)]


def test_npz_is_preferred_and_frames_carry_dim_and_units(finished):
    run = sphfluid.load_run(finished["out"])
    assert run.frames.format == "npz" and run.formats == FORMATS
    with np.load(finished["out"] / "frames" / "frame_00000.npz") as z:
        assert int(z["dim"]) == finished["dim"]
        units = json.loads(str(z["units"][()]))
    assert units["mass"] == ("kg/m (per metre of depth)" if finished["dim"] == 2 else "kg")
    summary = json.loads((finished["out"] / "summary.json").read_text())
    per_depth = finished["dim"] == 2
    assert summary["units"]["kinetic_energy"] == ("J/m (per metre of depth)" if per_depth else "J")
    assert summary["units"]["mass"] == ("kg/m (per metre of depth)" if per_depth else "kg")
    assert run.probes is None and run.gauges is None


def test_old_frames_without_dim_or_units_still_read(tmp_path):
    """A run folder written before frames carried dim and units: dim from the positions."""
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.05)
    out = tmp_path / "run"
    run_headless(sim, out, steps=2, frame_rate=1000.0)
    for p in (out / "frames").glob("*.npz"):
        with np.load(p) as z:
            keep = {k: z[k] for k in z.files if k not in ("dim", "units")}
        np.savez(p, **keep)
    f = sphfluid.load_run(out).frames[0]
    assert f.dim == 2 and f.positions.shape[1] == 2
    assert f.units["mass"] == "kg/m (per metre of depth)"


def test_probe_and_gauge_tables_are_read_by_column(tmp_path, finished):
    out = tmp_path / "copy"
    out.mkdir()
    (out / "scene.toml").write_text((finished["out"] / "scene.toml").read_text())
    (out / "probes.csv").write_text("time_s,step,p1_pressure_Pa,p2_pressure_Pa\n0.0,0,10.5,\n0.025,7,11.25,3\n")
    (out / "gauges.csv").write_text("# water heights\ntime_s,step,g1_height_m\n0.0,0,0.8\n")
    run = sphfluid.load_run(out)
    assert sorted(run.probes) == ["p1_pressure_Pa", "p2_pressure_Pa", "step", "time_s"]
    np.testing.assert_array_equal(run.probes["time_s"], [0.0, 0.025])
    assert run.probes["step"].dtype.kind == "i" and list(run.probes["step"]) == [0, 7]
    np.testing.assert_array_equal(run.probes["p1_pressure_Pa"], [10.5, 11.25])
    assert np.isnan(run.probes["p2_pressure_Pa"][0]) and run.probes["p2_pressure_Pa"][1] == 3.0
    assert list(run.gauges["g1_height_m"]) == [0.8]
    assert len(run.frames) == 0 and run.summary is None  # no frames copied, no summary: still a run
    assert read_table(out / "gauges.csv")["time_s"].tolist() == [0.0]


def test_what_is_not_a_run_is_a_clear_error(tmp_path, finished):
    with pytest.raises(RunReadError, match="no such run folder"):
        sphfluid.load_run(tmp_path / "nothing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(RunReadError, match="no scene.toml"):
        sphfluid.load_run(tmp_path / "empty")
    with pytest.raises(RunReadError, match="unknown frame format 'csv'"):
        sphfluid.load_run(finished["out"], format="csv")
    only_npz = tmp_path / "npz-only"
    sim = sphfluid.Simulation.from_scene("dam-break", dim=2, particle_spacing=0.05)
    run_headless(sim, only_npz, steps=1)
    with pytest.raises(RunReadError, match="holds no ply frames"):
        sphfluid.load_run(only_npz, format="ply")
