"""The pre-flight estimate: counts without building, memory against a real build, refusals, --dry-run."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from sphfluid import Simulation, preflight, scenes
from sphfluid.cli import main
from sphfluid.scenes.sampling import count_fluid, sample_fluid

BASE = """
dimension = {dim}
end_time = 0.5
[domain]
lower = {lo}
upper = {hi}
{blocks}
[parameters]
particle_spacing = {dx}
"""


def scene(blocks: str, dim=2, dx=0.02, lo=None, hi=None):
    lo = lo or [0.0] * dim
    hi = hi or [1.0] * dim
    return scenes.loads(BASE.format(dim=dim, lo=lo, hi=hi, blocks=blocks, dx=dx), source="t.toml")


CASES = {
    "box": '[[fluid]]\nshape = "box"\nlower = [0.0, 0.0]\nupper = [0.4, 0.6]',
    "crossing": '[[fluid]]\nshape = "box"\nlower = [0.8, -0.2]\nupper = [1.5, 0.3]',
    "offset": '[[fluid]]\nshape = "box"\nlower = [0.013, 0.0]\nupper = [0.5, 0.31]',
    "circle": '[[fluid]]\nshape = "circle"\ncenter = [0.95, 0.5]\nradius = 0.2',
    "two": '[[fluid]]\nshape = "box"\nlower = [0.0, 0.0]\nupper = [0.4, 0.4]\n'
           '[[fluid]]\nshape = "box"\nlower = [0.31, 0.0]\nupper = [0.7, 0.2]',
    "obstacle": '[[fluid]]\nshape = "box"\nlower = [0.0, 0.0]\nupper = [0.6, 0.6]\n'
                '[[obstacle]]\nshape = "circle"\ncenter = [0.3, 0.3]\nradius = 0.11',
}


@pytest.mark.parametrize("case", CASES)
def test_count_without_allocating_matches_the_sampler(case):
    sc = scene(CASES[case])
    n, _ = count_fluid(sc, 0.02)
    assert n == sample_fluid(sc, 0.02)[0].shape[0]


def test_the_walls_only_count_needs_no_lattice(monkeypatch):
    # 3D at dx = 1 mm: 6.4e7 sites; the per-axis count never builds them
    from sphfluid.scenes import sampling

    monkeypatch.setattr(sampling, "_chunks", lambda *a: pytest.fail("the lattice was built"))
    sc = scene('[[fluid]]\nshape = "box"\nlower = [0.0, 0.0, 0.0]\nupper = [0.4, 0.4, 0.4]', dim=3)
    n, _ = count_fluid(sc, 0.001)
    assert n == 400 ** 3


def test_steps_and_disk_follow_the_run():
    sc = scene(CASES["box"])
    from sphfluid.params import Params

    est = preflight.estimate(sc, formats=["npz"], end_time=0.5, available=None)
    # dfsph's CFL step is at most time_step, so end_time / time_step is the fewest steps
    assert est.steps == math.ceil(0.5 / Params(2, sc.parameters, "dfsph").time_step) and est.steps_are_minimum
    assert est.frames == 16  # t = 0, 1/30, ... 15/30 <= 0.5
    assert est.particles == 20 * 30


def test_npz_frame_estimate_against_a_written_frame(tmp_path):
    sc = scene(CASES["box"])
    run = tmp_path / "run"
    f = tmp_path / "s.toml"
    f.write_text(sc.to_toml())
    assert main(["run", str(f), "--steps", "1", "--out", str(run), "--quiet"]) == 0
    written = sorted((run / "frames").glob("*.npz"))[0].stat().st_size
    est = preflight.estimate(sc, formats=["npz"], steps=1, available=None).frame_bytes["npz"]
    # npz stores every field uncompressed: the model's field count is exact up to the header (~10 %)
    assert 0.8 < est / written < 1.25, (est, written)


RSS = r"""
import gc, json, sys
from pathlib import Path
from sphfluid import Simulation

def status(key):
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) * 1024

dim, dx = int(sys.argv[1]), float(sys.argv[2])
# compile first (Numba's code and caches are no part of the estimate), then measure the build
Simulation.from_scene("dam-break", dim=dim, particle_spacing=0.05 if dim == 2 else 0.1).run(steps=3)
gc.collect()
Path("/proc/self/clear_refs").write_text("5")  # reset VmHWM, the peak resident size
before = status("VmRSS")
sim = Simulation.from_scene("dam-break", dim=dim, particle_spacing=dx)
est = sim.estimate()
sim.run(steps=3)
print(json.dumps({"estimate": est.memory_bytes, "grew": status("VmHWM") - before, "n": sim.state.n}))
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/status")
@pytest.mark.parametrize("dim,dx", [(2, 0.003), (3, 0.016)])
def test_memory_estimate_against_the_measured_growth(dim, dx):
    proc = subprocess.run([sys.executable, "-c", RSS, str(dim), str(dx)], capture_output=True, text=True,
                          timeout=300, env={"SPHFLUID_THREADS": "1", "PYTHONPATH": ":".join(sys.path)})
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    ratio = got["estimate"] / got["grew"]
    # within 2x either way, and it errs high: measured 1.18 (2D, 80k particles) and 1.38 (3D, 109k),
    # because the neighbour table is sized at its default width (48 / 112) rather than the ~13 / ~34
    # neighbours present, and the sampling transients are counted as if all were alive at the peak
    assert 0.8 < ratio < 2.0, got


def test_a_run_too_large_is_refused_naming_a_spacing_that_fits(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(preflight, "available_memory", lambda: 50_000_000)
    monkeypatch.chdir(tmp_path)
    rc = main(["run", "dam-break", "--set", "particle_spacing=0.001", "--steps", "1", "--no-progress"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err
    assert lines[0].startswith("sphfluid: error: ") and ": particle_spacing: " in lines[0]
    suggested = float(lines[0].rsplit("particle_spacing >= ", 1)[1])
    assert suggested > 0.001
    sc = scenes.load("dam-break")
    from sphfluid.params import Params

    ok = preflight.estimate(sc, Params(2, {**sc.parameters, "particle_spacing": suggested}, "dfsph"))
    assert ok.fits, ok.summary()
    assert not (tmp_path / "runs").exists()


def test_the_api_refuses_before_making_particles(monkeypatch):
    monkeypatch.setattr(preflight, "available_memory", lambda: 10_000_000)
    with pytest.raises(preflight.PreflightError) as exc:
        Simulation.from_scene("dam-break", dim=3, particle_spacing=0.004)
    assert exc.value.key == "particle_spacing" and "use particle_spacing >=" in exc.value.reason


def test_dry_run_prints_the_estimate_and_exits_0(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    rc = main(["run", "dam-break", "--dim", "3", "--set", "particle_spacing=0.004", "--dry-run"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "particles: 3,000,000 fluid" in out  # 100 x 200 x 150 sites of the 0.4 x 0.8 x 0.6 m block
    for word in ("memory: about", "disk per frame: npz", "steps: at least"):
        assert word in out, out
    assert not (tmp_path / "runs").exists()


def test_estimate_is_a_small_dataclass_of_plain_values():
    est = Simulation.from_scene("dam-break", particle_spacing=0.04).estimate(formats=["npz", "vtk"], end_time=1.0)
    assert est.particles > 0 and est.memory_bytes > est.particles * 100
    assert set(est.frame_bytes) == {"npz", "vtk"} and est.disk_bytes == sum(est.frame_bytes.values()) * est.frames
    assert np.isfinite(est.bytes_per_particle)


def test_cgroup_limit_lowers_the_available_memory(tmp_path):
    none = str(tmp_path / "no-proc-file")
    (tmp_path / "memory.max").write_text("1000000\n")
    (tmp_path / "memory.current").write_text("400000\n")
    assert preflight._cgroup_room(str(tmp_path), none) == 600000
    (tmp_path / "memory.max").write_text("max\n")
    assert preflight._cgroup_room(str(tmp_path), none) is None


def test_the_process_own_cgroup_and_its_parents_count(tmp_path):
    # v2: the limit sits on a parent of the process's cgroup; v1: on the memory controller's path
    job = tmp_path / "user.slice" / "job"
    job.mkdir(parents=True)
    (tmp_path / "user.slice" / "memory.max").write_text("5000000\n")
    (tmp_path / "user.slice" / "memory.current").write_text("1000000\n")
    (job / "memory.max").write_text("max\n")
    proc = tmp_path / "cgroup"
    proc.write_text("0::/user.slice/job\n")
    assert preflight._cgroup_room(str(tmp_path), str(proc)) == 4000000
    v1 = tmp_path / "memory" / "api" / "box"
    v1.mkdir(parents=True)
    (v1 / "memory.limit_in_bytes").write_text("3000000\n")
    (v1 / "memory.usage_in_bytes").write_text("500000\n")
    (tmp_path / "memory" / "memory.limit_in_bytes").write_text("9223372036854771712\n")  # v1: no limit
    proc.write_text("4:memory:/api/box\n0::/user.slice/job\n")
    assert preflight._cgroup_room(str(tmp_path), str(proc)) == 2500000  # the tighter of the two


def _held_arrays(obj, seen=None, path="", out=None, depth=0):
    """Bytes of every NumPy array reachable from ``obj`` through sphfluid objects, by attribute path."""
    seen = set() if seen is None else seen
    out = {} if out is None else out
    if id(obj) in seen or depth > 6:
        return out
    seen.add(id(obj))
    if isinstance(obj, np.ndarray):
        base = obj
        while isinstance(base.base, np.ndarray):
            base = base.base
        if base is obj or id(base) not in seen:
            seen.add(id(base))
            out[path] = out.get(path, 0) + base.nbytes
        return out
    if isinstance(obj, dict):
        items = obj.items()
    elif isinstance(obj, (list, tuple)):
        items = enumerate(obj)
    elif hasattr(obj, "__dict__") and type(obj).__module__.startswith("sphfluid"):
        items = vars(obj).items()
    else:
        return out
    for k, v in items:
        _held_arrays(v, seen, f"{path}.{k}", out, depth + 1)
    return out


@pytest.mark.parametrize("solver", ["muller2003", "wcsph", "pcisph", "dfsph"])
@pytest.mark.parametrize("dim,dx", [(2, 0.01), (3, 0.04)])
def test_the_per_particle_table_matches_what_a_built_simulation_holds(solver, dim, dx):
    sim = Simulation.from_scene("dam-break", dim=dim, solver=solver, particle_spacing=dx)
    sim.run(steps=2)
    held = _held_arrays(sim)
    fluid = sum(v for k, v in held.items() if not k.startswith(".solver.boundary")) / sim.state.n
    est = sim.estimate()
    # the table was counted this way (two sizes per dimension, the larger figure kept); the
    # grid's per-cell arrays are in the held sum too, hence the allowance below the model
    assert 0.8 < fluid / est.bytes_per_particle < 1.1, (fluid, est.bytes_per_particle)


@pytest.mark.parametrize("dim", (2, 3))
@pytest.mark.parametrize("solver", ("dfsph", "deltasph"))
def test_boundary_count_follows_the_sampled_layers(solver, dim):
    """The boundary estimate scales with the ceil(h / dx) layers the sampler lays (2 at dfsph's h = 2 dx,
    3 at deltasph's 3 dx): within 15 % of the built boundary, the spread of the edge and corner
    particles the per-area figure averages over (BOUNDARY_LAYERS, measured on the library scenes)."""
    scene = scenes.load("dam-break", dim)
    sim = Simulation.from_scene(scene, solver=solver)
    est = preflight.estimate(scene, sim.params, available=None)
    assert est.boundary_particles == pytest.approx(sim.solver.boundary.n, rel=0.15)
