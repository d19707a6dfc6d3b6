"""``sphfluid bench``: throughput, linear cost, JIT compile times, all-pairs vs grid search.

Every figure measures the muller2003 solver on the built-in dam break with h = 2 dx
(smoothing_ratio 2), float64 state, and a stable time step for each resolution
(``time_step = sim.suggested_time_step(safety=1.0)``, the guard's CFL/viscous/force
limits). The particle count is set through ``particle_spacing``: the count scales like
dx^-dim from the scene's default, and the spacing is refined until the lattice gives
the asked count within 5 %.

1. Throughput: particle-steps/s = particles * steps / wall, after 3 warm-up steps (JIT
   compilation and the first reorder excluded), timing whole ``sim.step()`` calls for at
   least 1 s of wall time (0.2 s with --quick).
2. Linear cost: step time at the largest size / at the smallest, per dimension; an O(n)
   step gives the size ratio, the target allows 20 % more (12 for 100k vs 10k).
3. Compile time: ``import sphfluid;
   Simulation.from_scene('dam-break', dim=2, solver='muller2003'); sim.step()`` in a fresh
   interpreter, timed with perf_counter inside it (interpreter start-up excluded), once
   with an empty Numba cache (``NUMBA_CACHE_DIR`` = a new temporary folder) and again
   with that cache warm.
4. Solvers side by side (no target): particle-steps/s of every solver on the same dam break
   (the throughput table's smallest size per dimension, each solver with its own defaults:
   kernel, support, adaptive step; muller2003 as in 1.), one window each, and the ratio to
   muller2003. A step of the adaptive solvers covers a different dt, so the table also gives
   particle-simulated-seconds per wall second.
5. Neighbour search scaling (2D): one ``update(x)`` of the thesis' all-pairs search
   (:class:`~sphfluid.neighbors.BruteForceNeighbors`, serial) against the uniform grid
   (:class:`~sphfluid.neighbors.NeighborGrid`, parallel), fastest of several repeats.

The targets live here and on the manual's benchmarks page (docs/developer/benchmarks.md)
only, never in unit tests: they are properties of a machine, not of the code.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable

import numpy as np

from .._version import __version__
from .. import scenes as _scenes
from ..guard import UnstableSimulation
from ..neighbors import BruteForceNeighbors, NeighborGrid
from ..params import Params
from ..scenes.sampling import sample_fluid
from ..simulation import Simulation

SCENE = "dam-break"
SOLVER = "muller2003"
SMOOTHING_RATIO = 2.0
COUNT_TOLERANCE = 0.05

#: particle-steps/s targets by dimension, at the full sizes
THROUGHPUT_TARGET = {2: 6e6, 3: 2e6}
FULL_SIZES = {2: (10_000, 100_000), 3: (50_000, 200_000)}
QUICK_SIZES = {2: (2_000, 20_000), 3: (4_000, 16_000)}
#: the step-time ratio may exceed the particle-count ratio by this factor (100k/10k: <= 12)
LINEAR_SLACK = 1.2
COLD_START_TARGET = 5.0  # s, first run with an empty Numba cache
WARM_START_TARGET = 1.0  # s, later start with the cache warm
SCALING_COUNTS = (800, 1600, 3200, 8000, 16000)
QUICK_SCALING_COUNTS = (800, 1600, 3200)
WARMUP_STEPS = 3
THROUGHPUT_REPEATS = 3  # timed windows per throughput row; the verdict uses the median one
#: the solvers of the side-by-side table (4.), muller2003 first: the others' ratios are to it
COMPARE_SOLVERS = ("muller2003", "wcsph", "pcisph", "dfsph", "deltasph")

Report = Callable[[str], None]


# --- resolution ------------------------------------------------------------------------

def _base_params(scene, spacing: float | None = None) -> Params:
    params = Params(scene.dim, scene.parameters, SOLVER)
    params.set("smoothing_ratio", SMOOTHING_RATIO)
    if spacing is not None:
        params.set("particle_spacing", spacing)
    return params


def spacing_for(scene, target: int, tol: float = COUNT_TOLERANCE) -> tuple[float, int]:
    """The particle_spacing whose lattice holds ``target`` particles (within tol), and the count.

    The count goes like dx^-dim, so dx = dx0 (n0 / target)^(1/dim); a few corrections
    absorb the lattice's rounding at the block edges.
    """
    dx = _base_params(scene).particle_spacing
    n = sample_fluid(scene, dx)[0].shape[0]
    best = (math.inf, dx, n)
    for _ in range(12):
        dx *= (n / target) ** (1.0 / scene.dim)
        n = sample_fluid(scene, dx)[0].shape[0]
        err = abs(n / target - 1.0)
        if err < best[0]:
            best = (err, dx, n)
        if err <= tol:
            return dx, n
    raise RuntimeError(f"no particle_spacing gives {target} particles within {tol:.0%} "
                       f"(closest: {best[2]} at dx = {best[1]:.4g} m)")


def build(dim: int, target: int) -> Simulation:
    """The dam break at ``target`` particles with h = 2 dx and a stable time step."""
    scene = _scenes.load(SCENE, dim)
    dx, n = spacing_for(scene, target)
    params = _base_params(scene, dx)
    sim = Simulation(scene, params, SOLVER)
    if abs(sim.state.n / target - 1.0) > COUNT_TOLERANCE:  # the Simulation samples the same lattice
        raise RuntimeError(f"asked for {target} particles, the simulation has {sim.state.n}")
    dt = min(max(sim.suggested_time_step(safety=1.0), 1e-7), 1e-2)  # within the parameter's range
    sim.params.set("time_step", dt)
    return sim


# --- 1. throughput ---------------------------------------------------------------------

def _time_window(sim: Simulation, min_wall: float, min_steps: int):
    """Warm-up steps of a fresh simulation, then whole steps timed for at least ``min_wall`` s and
    ``min_steps`` steps. Returns (steps, wall, per-step times)."""
    for _ in range(WARMUP_STEPS):
        sim.step()
    steps, t0, per_step = 0, time.perf_counter(), []
    while True:
        t_step = time.perf_counter()
        sim.step()
        now = time.perf_counter()
        per_step.append(now - t_step)
        steps += 1
        wall = now - t0
        if wall >= min_wall and steps >= min_steps:
            return steps, wall, per_step


def measure_throughput(dim: int, target: int, min_wall: float, min_steps: int = 5, repeats: int = 1) -> dict:
    """Particle-steps/s of ``repeats`` timed windows, each on a fresh simulation (the same start of
    the dam break); the row reports the median window, and every window's figure in ``windows``."""
    sim = build(dim, target)
    row = {"dim": dim, "target_particles": target, "particles": sim.state.n,
           "particle_spacing": sim.params.particle_spacing, "support_radius": sim.params.support_radius,
           "time_step": sim.params.time_step, "target": THROUGHPUT_TARGET[dim]}
    windows = []
    try:
        for k in range(max(1, repeats)):
            if k:
                sim = build(dim, target)
            steps, wall, per_step = _time_window(sim, min_wall, min_steps)
            windows.append((sim.state.n * steps / wall, steps, wall, statistics.median(per_step)))
    except UnstableSimulation as exc:
        row.update(error=f"unstable: {exc.message}", passed=False)
        return row
    # the verdict uses the median window (its mean over the window): on a shared machine one
    # window can fall in another tenant's busy second, either way; the median of one window's
    # single steps is less sensitive still and is reported alongside
    rate, steps, wall, median = sorted(windows)[(len(windows) - 1) // 2]
    row.update(steps=steps, wall=wall, step_time=wall / steps, median_step_time=median,
               particle_steps_per_second=rate, median_particle_steps_per_second=sim.state.n / median,
               windows=[w[0] for w in windows], passed=rate >= THROUGHPUT_TARGET[dim])
    return row


def build_for(dim: int, target: int, solver: str) -> Simulation:
    """The dam break of :func:`build` (the same particles) for ``solver`` with its own defaults."""
    if solver == SOLVER:
        return build(dim, target)
    scene = _scenes.load(SCENE, dim)
    dx, _ = spacing_for(scene, target)
    params = Params(scene.dim, scene.parameters, solver)
    params.set("particle_spacing", dx)
    return Simulation(scene, params, solver)


def measure_solvers(dim: int, target: int, min_wall: float, solvers=COMPARE_SOLVERS) -> list[dict]:
    """Particle-steps/s and particle-simulated-seconds per wall second of each solver, one window each
    (after the warm-up steps), on the same scene and particles; ``ratio``: to the first solver's."""
    rows = []
    for name in solvers:
        sim = build_for(dim, target, name)
        row = {"dim": dim, "solver": name, "particles": sim.state.n}
        try:
            for _ in range(WARMUP_STEPS):
                sim.step()
            t_start = sim.time
            steps, t0 = 0, time.perf_counter()
            while True:
                sim.step()
                steps += 1
                wall = time.perf_counter() - t0
                if wall >= min_wall and steps >= 5:
                    break
        except UnstableSimulation as exc:
            row["error"] = f"unstable: {exc.message}"
            rows.append(row)
            continue
        simulated = sim.time - t_start
        row.update(steps=steps, wall=wall, particle_steps_per_second=sim.state.n * steps / wall,
                   mean_dt=simulated / steps, particle_seconds_per_second=sim.state.n * simulated / wall)
        rows.append(row)
    base = rows[0].get("particle_steps_per_second") if rows else None
    for row in rows:
        if base and "particle_steps_per_second" in row:
            row["ratio"] = row["particle_steps_per_second"] / base
    return rows


def linear_cost(rows: list[dict]) -> list[dict]:
    out = []
    for dim in (2, 3):
        ok = sorted((r for r in rows if r["dim"] == dim and "step_time" in r), key=lambda r: r["particles"])
        if len(ok) < 2:
            continue
        small, large = ok[0], ok[-1]
        ratio = large["step_time"] / small["step_time"]
        count_ratio = large["particles"] / small["particles"]
        target = LINEAR_SLACK * count_ratio
        out.append({"dim": dim, "small": small["particles"], "large": large["particles"],
                    "particle_ratio": count_ratio, "step_time_ratio": ratio, "target": target,
                    "passed": ratio <= target})
    return out


# --- 3. compile time -------------------------------------------------------------------

_START_PROBE = """
import json, time
t0 = time.perf_counter()
import sphfluid
sim = sphfluid.Simulation.from_scene("dam-break", dim=2, solver="muller2003")
sim.step()
print(json.dumps({"seconds": time.perf_counter() - t0}))
"""


def _start_seconds(cache_dir: str | None) -> tuple[float, float]:
    """(import + build + first step, whole subprocess wall) in a fresh interpreter."""
    env = dict(os.environ)
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = cache_dir
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", _START_PROBE], env=env, capture_output=True, text=True,
                          timeout=600)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"the start-up probe failed (exit {proc.returncode}): {proc.stderr.strip()[-2000:]}")
    return float(json.loads(proc.stdout.strip().splitlines()[-1])["seconds"]), wall


def measure_start(cold: bool, warm_repeats: int) -> dict:
    """Cold (empty cache) and warm start-up times; without ``cold`` only the warm one,
    on the cache this process uses (warmed first by one untimed probe)."""
    out: dict = {"interpreter_start_excluded": True,
                 "cold_target": COLD_START_TARGET, "warm_target": WARM_START_TARGET}
    with tempfile.TemporaryDirectory(prefix="sphfluid-numba-cache-") as tmp:
        cache = tmp if cold else os.environ.get("NUMBA_CACHE_DIR")
        first, first_wall = _start_seconds(cache)
        if cold:
            out.update(cold_seconds=first, cold_process_wall=first_wall, cold_passed=first <= COLD_START_TARGET)
        warm = [_start_seconds(cache) for _ in range(warm_repeats)]
    out["warm_seconds"] = statistics.median(w[0] for w in warm)
    out["warm_process_wall"] = statistics.median(w[1] for w in warm)
    out["warm_passed"] = out["warm_seconds"] <= WARM_START_TARGET
    if cold:
        out["compile_seconds"] = out["cold_seconds"] - out["warm_seconds"]
    return out


# --- 4. neighbour search scaling -------------------------------------------------------

def _best_time(fn, min_wall: float, min_repeats: int) -> float:
    fn()  # JIT warm-up / first allocation
    best, total, k = math.inf, 0.0, 0
    while k < min_repeats or total < min_wall:
        t0 = time.perf_counter()
        fn()
        dt = time.perf_counter() - t0
        best, total, k = min(best, dt), total + dt, k + 1
    return best


def measure_scaling(counts, min_wall: float) -> list[dict]:
    scene = _scenes.load(SCENE, 2)
    geom = scene.geometry()
    rows = []
    for target in counts:
        dx, n = spacing_for(scene, target)
        x = sample_fluid(scene, dx)[0]
        h = SMOOTHING_RATIO * dx
        brute = BruteForceNeighbors(h)
        grid = NeighborGrid(geom.lower, geom.upper, h)
        t_brute = _best_time(lambda: brute.update(x), min_wall, 2)
        t_grid = _best_time(lambda: grid.update(x), min_wall, 3)
        # both are indexed by particle; a difference is a correctness bug, reported, not hidden
        mismatched = int(np.count_nonzero(brute.nbr_count != grid.nbr_count))
        rows.append({"target_particles": target, "particles": int(x.shape[0]), "all_pairs_seconds": t_brute,
                     "grid_seconds": t_grid, "speedup": t_brute / t_grid, "mismatched_particles": mismatched})
    return rows


# --- driver ----------------------------------------------------------------------------

def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux), so a JSON file says which machine it measured."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict:
    import numba  # noqa: PLC0415

    return {"sphfluid": __version__, "python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "numba_threads": numba.get_num_threads(), "cpus": os.cpu_count(),
            "cpu_model": cpu_model(),
            "platform": platform.platform(), "processor": platform.processor() or platform.machine(),
            "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
            "date": _dt.datetime.now().astimezone().isoformat(timespec="seconds")}


def _verdict(passed: bool) -> str:
    return "PASS" if passed else "FAIL"


def run_all(quick: bool = False, dims=(2, 3), sizes=None, report: Report = print, repeats: int | None = None) -> dict:
    """Run every benchmark, printing tables through ``report``; returns every figure.

    ``repeats``: timed windows per throughput row (default 3, 1 with ``quick``); the verdict
    uses the median window."""
    repeats = (1 if quick else THROUGHPUT_REPEATS) if repeats is None else max(1, int(repeats))
    results: dict = {"quick": quick, "machine": machine(), "scene": SCENE, "solver": SOLVER,
                     "smoothing_ratio": SMOOTHING_RATIO, "dtype": "float64"}
    m = results["machine"]
    load = f", load average {m['load_average'][0]:.1f}" if m["load_average"] else ""
    report(f"sphfluid {m['sphfluid']} bench{' --quick' if quick else ''}: {SCENE}, {SOLVER}, h = 2 dx, float64, "
           f"dt = suggested_time_step(safety=1); {m['numba_threads']} Numba threads on {m['cpus']} CPUs{load}")
    min_wall = 0.2 if quick else 1.0

    # 1. throughput
    report("")
    windows = f"the median of {repeats} windows, each on a fresh run" if repeats > 1 else "one window"
    report("Throughput (particle-steps/s = particles x steps / wall; "
           f"{windows}: {WARMUP_STEPS} warm-up steps, then >= {min_wall:g} s timed)")
    if quick and sizes is None:
        report("  --quick sizes: the targets are set for 10k/100k (2D) and 50k/200k (3D); these verdicts are indicative")
    header = f"  {'dim':>3}  {'particles':>9}  {'dx [m]':>8}  {'dt [s]':>8}  {'steps':>5}  {'step [ms]':>9}  " \
             f"{'particle-steps/s':>16}  {'(median step)':>13}  {'target':>8}  result" + \
             ("  windows" if repeats > 1 else "")
    report(header)
    rows = []
    for dim in dims:
        for target in (sizes or (QUICK_SIZES if quick else FULL_SIZES)[dim]):
            try:
                row = measure_throughput(dim, target, min_wall, repeats=repeats)
            except RuntimeError as exc:  # no spacing gives that count
                row = {"dim": dim, "target_particles": target, "error": str(exc), "passed": False,
                       "target": THROUGHPUT_TARGET[dim]}
            rows.append(row)
            if "error" in row:
                report(f"  {dim:>2}D  {target:>9}  error: {row['error']}")
                continue
            report(f"  {dim:>2}D  {row['particles']:>9}  {row['particle_spacing']:>8.4g}  {row['time_step']:>8.2e}  "
                   f"{row['steps']:>5}  {1e3 * row['step_time']:>9.2f}  {row['particle_steps_per_second']:>16.3e}  "
                   f"{row['median_particle_steps_per_second']:>13.3e}  "
                   f">={row['target']:>6.0e}  {_verdict(row['passed'])}"
                   + (("  " + " ".join(f"{w:.3g}" for w in row["windows"])) if repeats > 1 else ""))
    results["throughput"] = rows

    # 2. linear cost
    results["linear_cost"] = linear_cost(rows)
    report("")
    report("Linear cost (step time at the largest size / at the smallest; target: 1.2 x the particle ratio)")
    for lc in results["linear_cost"]:
        report(f"  {lc['dim']}D  {lc['large']} / {lc['small']} particles ({lc['particle_ratio']:.1f}x):  "
               f"step time ratio {lc['step_time_ratio']:.2f}  target <= {lc['target']:.1f}  {_verdict(lc['passed'])}")
    if not results["linear_cost"]:
        report("  (needs two sizes of one dimension)")

    # 3. compile time
    report("")
    report("Start-up: import sphfluid + Simulation.from_scene('dam-break', dim=2, solver='muller2003') + first step, "
           "in a fresh interpreter (timed inside it; interpreter start excluded)")
    start = measure_start(cold=not quick, warm_repeats=1 if quick else 3)
    results["compile"] = start
    if "cold_seconds" in start:
        report(f"  first run (cold cache)   {start['cold_seconds']:6.2f} s   target <= {COLD_START_TARGET:g} s  "
               f"{_verdict(start['cold_passed'])}   (of which JIT compilation ~{start['compile_seconds']:.2f} s)")
    else:
        report("  first run (cold cache)   skipped with --quick (it compiles everything afresh; run without --quick)")
    report(f"  later start (warm cache) {start['warm_seconds']:6.2f} s   target <= {WARM_START_TARGET:g} s  "
           f"{_verdict(start['warm_passed'])}   (whole process incl. interpreter: {start['warm_process_wall']:.2f} s)")

    # 4. solvers side by side
    report("")
    report("Solvers side by side (no target): the same dam break and particles, each solver's own defaults, "
           f"one window of >= {min_wall:g} s")
    report(f"  {'dim':>3}  {'solver':>10}  {'particles':>9}  {'steps':>5}  {'mean dt [s]':>11}  "
           f"{'particle-steps/s':>16}  {'vs muller2003':>13}  {'particle-s/s':>12}")
    compare = []
    for dim in dims:
        target = (sizes or (QUICK_SIZES if quick else FULL_SIZES)[dim])[0]
        for r in measure_solvers(dim, target, min_wall):
            compare.append(r)
            if "error" in r:
                report(f"  {dim:>2}D  {r['solver']:>10}  {r['particles']:>9}  {r['error']}")
                continue
            report(f"  {dim:>2}D  {r['solver']:>10}  {r['particles']:>9}  {r['steps']:>5}  {r['mean_dt']:>11.2e}  "
                   f"{r['particle_steps_per_second']:>16.3e}  {r.get('ratio', float('nan')):>13.2f}  "
                   f"{r['particle_seconds_per_second']:>12.0f}")
    results["solvers"] = compare

    # 5. neighbour search scaling
    report("")
    report("Neighbour search, 2D dam break, h = 2 dx: one update(x), fastest of repeats "
           "(all-pairs serial, grid parallel)")
    report(f"  {'particles':>9}  {'all-pairs [ms]':>14}  {'grid [ms]':>9}  {'speed-up':>8}")
    scaling = measure_scaling(QUICK_SCALING_COUNTS if quick else SCALING_COUNTS, 0.05 if quick else 0.2)
    for r in scaling:
        warn = (f"  WARNING: {r['mismatched_particles']} particles have other neighbour counts than all-pairs"
                if r["mismatched_particles"] else "")
        report(f"  {r['particles']:>9}  {1e3 * r['all_pairs_seconds']:>14.2f}  {1e3 * r['grid_seconds']:>9.3f}  "
               f"{r['speedup']:>7.1f}x{warn}")
    results["scaling"] = scaling

    verdicts = ([r["passed"] for r in rows] + [lc["passed"] for lc in results["linear_cost"]]
                + [start["warm_passed"]] + ([start["cold_passed"]] if "cold_passed" in start else []))
    results["passed"] = sum(verdicts)
    results["failed"] = len(verdicts) - sum(verdicts)
    report("")
    report(f"{results['passed']} of {len(verdicts)} targets met (figures are this machine's, under its current load)")
    return results


def write_json(results: dict, path: str | Path) -> None:
    Path(path).write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
