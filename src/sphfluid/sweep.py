"""Parameter studies on Dask: ``sphfluid sweep SWEEP.toml``.

A sweep file names a base scene, the parameter values to try, how long to run each
case and which metrics to collect::

    name = "pressure-density"
    scene = "settling-tank.2d.toml"   # a built-in scene name or a scene file (relative to this file)
    dim = 2                           # for built-in names (default 2)
    solver = "muller2003"             # default: the scene's; a list sweeps over solvers (below)
    end_time = 3.0                    # s of simulated time per case (or: steps = 3000, not both)
    metrics = ["mean_spacing", "max_density_error", "kinetic_energy", "stable", "wall_time"]
    surge_time = 0.5                  # s: when surge_front is measured (default: the end time)
    live = ["rest_density"]           # optional: set after the particles are made (see below)

    [parameters]                      # fixed for every case
    particle_spacing = 0.04

    [grid]                            # the cartesian product of these lists
    pressure_constant = [5.0, 10.0, 20.0]
    rest_density = [700.0, 1000.0]

    [[case]]                          # and/or explicit cases, one table each
    pressure_constant = 80.0

Sweeping solvers: ``solver = ["dfsph", "wcsph"]`` (or ``solver = [...]`` in [grid], or
``solver = "..."`` in a [[case]]) runs each case once per solver, each with that solver's
defaults for every parameter the file does not set; a swept or fixed parameter that a
solver does not read is left out of that solver's cases (so they are not run twice), and
one that none of the solvers reads is an error.

Contradictions are errors, not silent choices: ``steps`` with ``end_time``; a parameter
both fixed in [parameters] and swept in [grid] or a [[case]]; the solver set both at the
top and in [grid]; a value listed twice in one [grid] list; a ``live`` parameter that
needs new particles (particle_spacing, smoothing_ratio); ``surge_time`` after the end.

Metrics (every case computes all of them; ``metrics`` picks the table columns and plots):

==================  ======  =============================================================
name                unit    meaning
==================  ======  =============================================================
surge_front         m       largest x of any particle at ``surge_time`` (dam-break front)
max_density_error   1       max over all steps of ``stats.density_error_max`` (compression)
mean_spacing        m       mean nearest-neighbour distance of the particles at the end
kinetic_energy      J       kinetic energy at the end (J per metre of depth in 2D)
stable              bool    the run reached its end without UnstableSimulation
wall_time           s       wall-clock time of the case (build + steps) on its worker; the first
                            case on each worker also loads the compiled Numba code (~1-2 s)
==================  ======  =============================================================

``live`` parameters are applied to the built simulation, the way the viewer's sliders
change them: the particle masses keep the base scene's rest density. Sweeping
``rest_density`` live is the thesis' experiment (the fluid packs or spreads to reach
the new rest density); without ``live`` each case makes its particles for its own rest
density, and rest density then cancels out of the pressure acceleration.

Every case is one Dask task: on a LocalCluster of ``workers`` processes with one thread
each (the default), or on the scheduler at ``scheduler`` (``tcp://host:8786``) for a real
cluster, whose workers need sphfluid installed (they get the scene as text, no files).
A case whose worker dies is run again elsewhere: Dask reschedules it (up to the
scheduler's ``allowed-failures``), and past that this module submits it again, up to
``retries`` times (default 2); an exception inside a case is retried ``retries`` times
by Dask (``submit(..., retries=)``). A case that still fails is reported, not saved, so
the next run of the sweep tries it again. Each finished case is written to ``OUT/cases/<case-id>.json`` by the
client; the case id is a hash of everything that determines the result, so running the
same sweep again skips finished cases (resume) and a changed setting reruns only the
affected ones. The results go to ``OUT/results.csv`` and ``OUT/results.parquet``, and
``OUT/metrics.png`` plots every metric against every swept parameter.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import socket
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import params as P
from . import safenames, solvers
from . import scenes as _scenes
from .guard import UnstableSimulation
from .params import Params
from .scenes import loads
from .simulation import Simulation
from .io.formats import atomic_file, ensure_dir

METRICS: dict[str, tuple[str, str]] = {
    "surge_front": ("m", "surge front x at surge_time"),
    "max_density_error": ("1", "max density error over the run"),
    "mean_spacing": ("m", "mean nearest-neighbour distance at the end"),
    "kinetic_energy": ("J", "final kinetic energy"),
    "stable": ("bool", "no UnstableSimulation"),
    "wall_time": ("s", "wall time of the case (the first on each worker includes loading Numba's code)"),
}
DEFAULT_METRICS = list(METRICS)
TOP_KEYS = {"name", "description", "scene", "dim", "solver", "end_time", "steps", "metrics", "surge_time", "live",
            "parameters", "grid", "case", "retries"}
#: bumped when a change to the case runner changes results, so old case files are not reused
RUNNER_VERSION = 1


class SweepError(ValueError):
    """A sweep file that cannot be used: which file, which key, and why."""

    def __init__(self, source: str, key: str, reason: str):
        super().__init__(f"{source}: {key}: {reason}")
        self.source = source
        self.key = key
        self.reason = reason


# --- the sweep specification ----------------------------------------------------------------

@dataclass
class Sweep:
    """A validated sweep: the resolved base scene and the list of cases."""

    name: str
    source: str
    scene_toml: str  # the base scene as TOML text (what workers build from)
    dim: int
    solver: str
    end_time: float | None
    steps: int | None
    surge_time: float
    metrics: list[str]
    swept: list[str]  # parameter names that vary, in file order
    live: list[str]
    fixed: dict[str, Any]
    cases: list[dict[str, Any]]  # each: parameter name -> value (only the swept ones)
    retries: int = 2
    description: str = ""
    raw: dict = field(default_factory=dict)
    solvers: list[str] = field(default_factory=list)  # every solver the cases use (the swept ones, or [solver])

    def case_spec(self, values: dict[str, Any]) -> dict[str, Any]:
        """Everything a worker needs to run one case; its hash is the case id."""
        solver = values.get(SOLVER_KEY, self.solver)
        every = {k: v for k, v in {**self.fixed, **values}.items()
                 if k != SOLVER_KEY and P.declaration(k).applies_to(solver)}  # what this solver reads
        build = {k: v for k, v in every.items() if k not in self.live}
        live = {k: v for k, v in every.items() if k in self.live}
        spec = {"scene": self.scene_toml, "solver": solver, "build": build, "live": live,
                "end_time": self.end_time, "steps": self.steps, "surge_time": self.surge_time,
                "runner": RUNNER_VERSION}
        digest = hashlib.sha1(json.dumps(spec, sort_keys=True, default=list).encode()).hexdigest()[:12]
        spec["id"] = f"case-{digest}"
        spec["values"] = dict(values)
        return spec

    def specs(self) -> list[dict[str, Any]]:
        return [self.case_spec(c) for c in self.cases]


#: the sweep key that varies the solver (not a parameter)
SOLVER_KEY = "solver"


def load(path: str | Path) -> Sweep:
    path = Path(path)
    src = str(path)
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SweepError(src, "(file)", "no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SweepError(src, "(file)", f"cannot be read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(src, "(syntax)", f"not valid TOML: {exc}") from None
    return from_dict(table, source=src, base_dir=path.parent, default_name=path.stem)


def _fail(src, key, reason):
    raise SweepError(src, key, reason)


def from_dict(table: dict, source: str = "<sweep>", base_dir: Path | None = None, default_name: str = "sweep") -> Sweep:
    src = source
    for k in table:
        if k not in TOP_KEYS:
            _fail(src, k, f"unknown key; allowed: {', '.join(sorted(TOP_KEYS))}")
    if "name" in table:  # it names the results folder (./sweep-NAME): nothing in it may lead elsewhere
        name = table["name"]
        if not isinstance(name, str):
            _fail(src, "name", f"must be a string, got {name!r}")
        if (why := safenames.problem(name)) is not None:
            _fail(src, "name", why)
    else:
        name = safenames.slug(default_name, fallback="sweep")

    # base scene
    scene_ref = table.get("scene", _scenes.DEFAULT_SCENE)
    if not isinstance(scene_ref, str):
        _fail(src, "scene", f"must be a built-in scene name or a file path, got {scene_ref!r}")
    dim = table.get("dim")
    if dim is not None and (isinstance(dim, bool) or dim not in (2, 3)):
        _fail(src, "dim", f"must be 2 or 3, got {dim!r}")
    if scene_ref not in _scenes.names() and base_dir is not None and not Path(scene_ref).is_absolute():
        scene_ref = str(Path(base_dir) / scene_ref)
    try:
        scene = _scenes.load(scene_ref, dim)
    except _scenes.SceneError as exc:
        raise SweepError(src, "scene", str(exc)) from None
    dim = scene.dim
    def check_solver(key: str, name: Any) -> str:
        if not isinstance(name, str) or name not in solvers.names():
            _fail(src, key, f"unknown solver {name!r}; choose one of {', '.join(solvers.names())}")
        return name

    grid_table = table.get("grid", {})
    top_solver = table.get("solver", scene.solver)
    swept_solvers: list[str] = []
    if isinstance(grid_table, dict) and SOLVER_KEY in grid_table:
        if "solver" in table:
            _fail(src, "grid.solver", "the solver is also set at the top of the file; set it in one place")
        top_solver = grid_table[SOLVER_KEY]
        solver_key = "grid.solver"
    else:
        solver_key = "solver"
    if isinstance(top_solver, list):
        if not top_solver:
            _fail(src, solver_key, "must name at least one solver")
        swept_solvers = [check_solver(solver_key, n) for n in top_solver]
        if len(set(swept_solvers)) != len(swept_solvers):
            _fail(src, solver_key, f"lists a solver twice: {swept_solvers}")
        solver = swept_solvers[0]
    else:
        solver = check_solver(solver_key, top_solver)

    # duration
    end_time = table.get("end_time")
    steps = table.get("steps")
    if end_time is not None and (isinstance(end_time, bool) or not isinstance(end_time, (int, float))
                                 or not math.isfinite(end_time) or end_time <= 0):
        _fail(src, "end_time", f"must be a positive number of seconds, got {end_time!r}")
    if steps is not None and (isinstance(steps, bool) or not isinstance(steps, int) or steps < 1):
        _fail(src, "steps", f"must be a whole number >= 1, got {steps!r}")
    if end_time is not None and steps is not None:
        _fail(src, "steps", f"steps = {steps} and end_time = {end_time:g} s are both set; give one of them")
    if end_time is None and steps is None:
        end_time = scene.end_time
    end_time = float(end_time) if end_time is not None else None
    surge_time = table.get("surge_time", end_time if end_time is not None else math.inf)
    if isinstance(surge_time, bool) or not isinstance(surge_time, (int, float)) or surge_time < 0:
        _fail(src, "surge_time", f"must be a time >= 0 s, got {surge_time!r}")

    metrics = table.get("metrics", DEFAULT_METRICS)
    if not isinstance(metrics, list) or not metrics or not all(isinstance(m, str) for m in metrics):
        _fail(src, "metrics", f"must be a non-empty list of metric names, got {metrics!r}")
    for m in metrics:
        if m not in METRICS:
            _fail(src, "metrics", f"unknown metric {m!r}; choose from {', '.join(METRICS)}")

    retries = table.get("retries", 2)
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        _fail(src, "retries", f"must be a whole number >= 0, got {retries!r}")

    case_solvers = list(swept_solvers or [solver])
    for n, c in enumerate(table.get("case", []) if isinstance(table.get("case", []), list) else []):
        if isinstance(c, dict) and SOLVER_KEY in c:
            name_ = check_solver(f"case[{n}].solver", c[SOLVER_KEY])
            if name_ not in case_solvers:
                case_solvers.append(name_)

    def check_param(key_prefix: str, name: str, value: Any) -> Any:
        try:
            decl = P.declaration(name)
        except P.ParameterError as exc:
            raise SweepError(src, f"{key_prefix}{name}", exc.reason) from None
        if not any(decl.applies_to(s_) for s_ in case_solvers):
            which = case_solvers[0] if len(case_solvers) == 1 else f"none of the solvers {', '.join(case_solvers)}"
            _fail(src, f"{key_prefix}{name}", f"the {which} solver does not use this parameter"
                  if len(case_solvers) == 1 else f"{which} use this parameter")
        try:
            return decl.validate(value, dim)
        except P.ParameterError as exc:
            raise SweepError(src, f"{key_prefix}{name}", exc.reason) from None

    fixed_raw = table.get("parameters", {})
    if not isinstance(fixed_raw, dict):
        _fail(src, "parameters", "must be a table of name = value")
    fixed = {k: check_param("parameters.", k, v) for k, v in fixed_raw.items()}

    grid = table.get("grid", {})
    if not isinstance(grid, dict):
        _fail(src, "grid", "must be a table of name = [values]")
    axes: dict[str, list] = {}
    if swept_solvers:
        axes[SOLVER_KEY] = list(swept_solvers)
    for k, values in grid.items():
        if k == SOLVER_KEY:
            continue
        if not isinstance(values, list) or not values:
            _fail(src, f"grid.{k}", f"must be a non-empty list of values, got {values!r}")
        axes[k] = [check_param("grid.", k, v) for v in values]
        if k in fixed:
            _fail(src, f"grid.{k}", "is also set in [parameters]; set it in one place")
        listed = [json.dumps(v, default=list) for v in axes[k]]
        twice = sorted({v for v in listed if listed.count(v) > 1})
        if twice:
            _fail(src, f"grid.{k}", f"lists {', '.join(twice)} more than once")
    explicit = table.get("case", [])
    if isinstance(explicit, dict):
        explicit = [explicit]
    if not isinstance(explicit, list) or not all(isinstance(c, dict) for c in explicit):
        _fail(src, "case", "must be an array of tables ([[case]])")

    swept: list[str] = list(axes)
    cases: list[dict] = [dict(zip(axes, combo)) for combo in itertools.product(*axes.values())] if axes else []
    for n, c in enumerate(explicit):
        if not c:
            _fail(src, f"case[{n}]", "is empty; give at least one parameter")
        for k in c:
            if k in fixed:
                _fail(src, f"case[{n}].{k}", "is also set in [parameters]; set it in one place")
        cases.append({k: (v if k == SOLVER_KEY else check_param(f"case[{n}].", k, v)) for k, v in c.items()})
        swept += [k for k in c if k not in swept]
    if not cases:
        _fail(src, "grid", "no cases: give a [grid] of values and/or [[case]] tables")
    # every case sets every swept parameter (a case that leaves one out uses the fixed/scene value)
    base_params = P.Params(dim, {**scene.parameters, **fixed}, solver)
    for c in cases:
        if SOLVER_KEY in swept:
            c.setdefault(SOLVER_KEY, solver)
        # that case's solver's defaults (a solver sweep compares each with its own)
        own = base_params if c.get(SOLVER_KEY, solver) == solver else \
            P.Params(dim, {**scene.parameters, **fixed}, c[SOLVER_KEY])
        for k in swept:
            if k != SOLVER_KEY:
                c.setdefault(k, own[k] if not isinstance(own[k], tuple) else list(own[k]))
    # duplicates would run twice and collide on one case id
    seen, unique = set(), []
    for c in cases:
        key = json.dumps(c, sort_keys=True, default=list)
        if key not in seen:
            seen.add(key)
            unique.append(c)

    live = table.get("live", [])
    if not isinstance(live, list) or not all(isinstance(k, str) for k in live):
        _fail(src, "live", f"must be a list of parameter names, got {live!r}")
    for k in live:
        check_param("live.", k, base_params[k] if not isinstance(base_params[k], tuple) else list(base_params[k]))
        if P.declaration(k).rebuild:
            _fail(src, "live", f"{k} needs new particles, so it cannot be set live; sweep it without live")

    if steps is None and end_time is not None and surge_time > end_time and "surge_front" in metrics:
        _fail(src, "surge_time", f"{surge_time:g} s is after the end time {end_time:g} s")

    sweep = Sweep(name=name, source=src, scene_toml=scene.to_toml(), dim=dim, solver=solver, end_time=end_time,
                 steps=steps, surge_time=float(surge_time), metrics=list(metrics), swept=swept, live=list(live),
                 fixed=fixed, cases=unique, retries=retries, description=str(table.get("description", "")),
                 raw=table, solvers=case_solvers)
    # cases that differ only in a parameter their solver does not read are one run
    ids, kept = set(), []
    for c in sweep.cases:
        case_id = sweep.case_spec(c)["id"]
        if case_id not in ids:
            ids.add(case_id)
            kept.append(c)
    sweep.cases = kept
    return sweep


# --- one case (runs on a Dask worker) -----------------------------------------------------

def mean_spacing(x) -> float:
    """Mean distance from each particle to its nearest neighbour."""
    from scipy.spatial import cKDTree  # noqa: PLC0415 - scipy: heavy, only this metric

    if x.shape[0] < 2:
        return math.nan
    d, _ = cKDTree(x).query(x, k=2)
    return float(np.mean(d[:, 1]))


def run_case(spec: dict[str, Any]) -> dict[str, Any]:
    """Build and run one case; return its metrics (plain JSON-able values).

    An UnstableSimulation is a result (stable = False, metrics of the last good
    state), not an error; any other exception propagates, so Dask can retry it.
    """

    t0 = time.perf_counter()
    scene = loads(spec["scene"], source=f"<{spec['id']}>")
    params = Params(scene.dim, scene.parameters, spec["solver"])
    params.update(spec["build"])
    sim = Simulation(scene, params, spec["solver"])
    sim.params.update(spec["live"])
    surge_time = spec["surge_time"]
    found = {"surge_front": math.nan, "max_density_error": 0.0}

    def watch(s, stats):
        found["max_density_error"] = max(found["max_density_error"], float(stats.density_error_max))
        half = 0.5 * stats.dt
        if math.isnan(found["surge_front"]) and s.time >= surge_time - half:
            found["surge_front"] = float(s.state.x[:, 0].max())

    if surge_time <= 0:
        found["surge_front"] = float(sim.state.x[:, 0].max())
    stable, message = True, ""
    try:
        sim.run(until=spec["end_time"], steps=spec["steps"], callback=watch)
    except UnstableSimulation as exc:
        stable, message = False, str(exc)
    if stable and math.isnan(found["surge_front"]) and math.isinf(surge_time):
        found["surge_front"] = float(sim.state.x[:, 0].max())  # no surge_time: at the end
    result = {
        "id": spec["id"],
        **spec["values"],
        "surge_front": found["surge_front"],
        "max_density_error": found["max_density_error"],
        "mean_spacing": mean_spacing(sim.state.x),
        "kinetic_energy": sim.state.kinetic_energy(),
        "stable": stable,
        "wall_time": time.perf_counter() - t0,
        "time": float(sim.state.time),
        "steps": int(sim.state.step),
        "particles": int(sim.state.n),
        "message": message,
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }
    return {k: (v.item() if hasattr(v, "item") else v) for k, v in result.items()}


# --- running a sweep ---------------------------------------------------------------------

@dataclass
class SweepResult:
    table: Any  # pandas.DataFrame, one row per case in sweep order
    out: Path
    ran: int  # cases run now
    skipped: int  # cases found finished in OUT/cases
    failed: dict[str, str]  # case id -> error, for cases that could not be run
    plot: Path | None = None


def _case_path(out: Path, case_id: str) -> Path:
    return out / "cases" / f"{case_id}.json"


def _finished(out: Path, spec: dict) -> dict | None:
    p = _case_path(out, spec["id"])
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("id") == spec["id"] else None


def _save_case(out: Path, result: dict) -> None:
    with atomic_file(_case_path(out, result["id"])) as tmp:
        tmp.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n", encoding="utf-8")


def _connect(scheduler, workers: int):
    """(client, cluster we own or None) for an address, a Cluster, a Client, or None (LocalCluster)."""
    from distributed import Client, LocalCluster  # noqa: PLC0415 - dask: the sweep extra

    if scheduler is None:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                               env={"SPHFLUID_THREADS": "1"})
        return Client(cluster), cluster
    if isinstance(scheduler, Client):
        return scheduler, None
    address = getattr(scheduler, "scheduler_address", scheduler)
    return Client(address), None


def _log(msg: str, quiet: bool) -> None:
    if not quiet:
        print(msg, file=sys.stderr, flush=True)


def run_sweep(path, scheduler=None, workers: int = 2, out=None, quiet: bool = False, plot: bool = True) -> SweepResult:
    """Run (or resume) the sweep in file ``path``; return the results table and where it went.

    ``scheduler``: None (a LocalCluster of ``workers`` processes, 1 thread each), a
    scheduler address, or a distributed Cluster/Client. ``out``: the results folder
    (default ``./sweep-NAME``).
    """
    sweep = path if isinstance(path, Sweep) else load(path)
    if out is None:
        out = Path.cwd() / f"sweep-{safenames.slug(sweep.name, fallback='sweep')}"
        if not safenames.inside(out, Path.cwd()):
            raise SweepError(sweep.source, "name", f"{sweep.name!r} would put the results outside {Path.cwd()}")
    out = ensure_dir(Path(out))
    ensure_dir(out / "cases")
    with atomic_file(out / "sweep.json") as tmp:
        tmp.write_text(json.dumps({"name": sweep.name, "source": sweep.source, "sweep": sweep.raw,
                                   "scene": sweep.scene_toml, "cases": [s["id"] for s in sweep.specs()]},
                                  indent=1, default=_json_default) + "\n", encoding="utf-8")
    specs = sweep.specs()
    done: dict[str, dict] = {}
    for s in specs:
        r = _finished(out, s)
        if r is not None:
            done[s["id"]] = r
    todo = [s for s in specs if s["id"] not in done]
    skipped = len(done)
    _log(f"sweep {sweep.name}: {len(specs)} cases, {skipped} already finished, {len(todo)} to run -> {out}", quiet)

    failed: dict[str, str] = {}
    if todo:
        from distributed import KilledWorker, as_completed  # noqa: PLC0415 - dask: the sweep extra

        client, cluster = _connect(scheduler, workers)
        try:
            def submit(s, attempt):
                key = f"sphfluid-{s['id']}" + (f"-again{attempt}" if attempt else "")
                # retries: Dask reruns a case that raised; a dead worker's case is rescheduled by the
                # scheduler (allowed-failures) and, past that, resubmitted here (KilledWorker)
                fut = client.submit(run_case, s, key=key, pure=False, retries=sweep.retries)
                futures[fut] = (s, attempt)
                return fut

            futures: dict = {}
            queue = as_completed([submit(s, 0) for s in todo])
            n_done = skipped
            for fut in queue:
                s, attempt = futures.pop(fut)
                try:
                    result = fut.result()
                except KilledWorker as exc:
                    if attempt < sweep.retries:
                        _log(f"{s['id']}: its workers died ({exc}); submitting it again", quiet)
                        queue.add(submit(s, attempt + 1))
                        continue
                    failed[s["id"]] = f"{type(exc).__name__}: {exc}"
                except Exception as exc:  # noqa: BLE001 - the case's own error, after Dask's retries
                    failed[s["id"]] = f"{type(exc).__name__}: {exc}"
                finally:
                    fut.release()
                if s["id"] in failed:
                    _log(f"[{n_done}/{len(specs)}] {s['id']} {_describe(s['values'])}: FAILED {failed[s['id']]}",
                         quiet)
                    continue
                _save_case(out, result)
                done[s["id"]] = result
                n_done += 1
                _log(f"[{n_done}/{len(specs)}] {s['id']} {_describe(s['values'])}: "
                     + ", ".join(f"{m}={_fmt(result[m])}" for m in sweep.metrics), quiet)
        finally:
            if cluster is not None:
                client.close()
                cluster.close()
            elif not _is_client(scheduler):
                client.close()

    table = _table(sweep, specs, done, failed)
    _write_table(table, out)
    figure = None
    if plot and len(done) > 0:
        figure = plot_metrics(table, sweep, out / "metrics.png")
    return SweepResult(table=table, out=out, ran=len(done) - skipped, skipped=skipped, failed=failed, plot=figure)


def _json_default(obj):
    return list(obj) if isinstance(obj, (tuple, set)) else str(obj)


def _is_client(obj) -> bool:
    try:
        from distributed import Client  # noqa: PLC0415 - dask: the sweep extra
    except ImportError:  # pragma: no cover
        return False
    return isinstance(obj, Client)


def _describe(values: dict) -> str:
    return " ".join(f"{k}={_fmt(v)}" for k, v in values.items())


def _fmt(v) -> str:
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return ",".join(_fmt(c) for c in v)
    return str(v)


def _table(sweep: Sweep, specs, done, failed):
    import pandas as pd  # noqa: PLC0415 - pandas: optional, only the table

    rows = []
    for s in specs:
        r = done.get(s["id"])
        if r is None:
            r = {"id": s["id"], **s["values"], "stable": None, "message": failed.get(s["id"], "not run")}
        row = {"id": s["id"]}
        for k in sweep.swept:
            v = r.get(k, s["values"].get(k))
            row[k] = _fmt(v) if isinstance(v, (list, tuple)) else v
        for m in sweep.metrics:
            row[m] = r.get(m)
        for extra in ("time", "steps", "particles", "message", "worker"):
            row[extra] = r.get(extra)
        rows.append(row)
    table = pd.DataFrame(rows)
    for m in sweep.metrics:
        if m == "stable":
            table[m] = table[m].astype("boolean")
        else:
            table[m] = pd.to_numeric(table[m], errors="coerce")
    return table


def _write_table(table, out: Path) -> None:
    with atomic_file(out / "results.csv") as tmp:
        table.to_csv(tmp, index=False)
    try:
        import pyarrow  # noqa: F401,PLC0415
    except ImportError:
        print("sphfluid sweep: pyarrow is not installed; results.parquet not written", file=sys.stderr)
        return
    with atomic_file(out / "results.parquet") as tmp:
        table.to_parquet(tmp, index=False)


def plot_metrics(table, sweep: Sweep, path: Path) -> Path:
    """One figure: a row per metric, a column per swept parameter; lines join cases that
    share the other swept values; unstable cases are marked with a cross."""
    import matplotlib  # noqa: PLC0415 - matplotlib: optional, only the plot

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - matplotlib: optional
    from matplotlib import ticker  # noqa: PLC0415 - matplotlib: optional

    params = [p for p in sweep.swept if table[p].nunique() > 1] or list(sweep.swept)
    metrics = list(sweep.metrics)
    width = max(4.2 * len(params), 6.5)  # one swept axis: wide enough for the title
    fig, axes = plt.subplots(len(metrics), len(params), figsize=(width, 2.6 * len(metrics) + 0.6),
                             squeeze=False, constrained_layout=True)
    stable = table["stable"].fillna(False).astype(bool).to_numpy() if "stable" in table else \
        np.ones(len(table), bool)
    for col, p in enumerate(params):
        others = [q for q in params if q != p]
        groups = table.groupby(others, dropna=False, sort=True) if others else [((), table)]
        cmap = plt.get_cmap("viridis")
        groups = list(groups)
        for gi, (key, g) in enumerate(groups):
            key = key if isinstance(key, tuple) else (key,)
            label = ", ".join(f"{_short(q)}={_fmt(v)}" for q, v in zip(others, key)) if others else None
            color = cmap(0.1 + 0.8 * gi / max(1, len(groups) - 1)) if len(groups) > 1 else "C0"
            g = g.sort_values(p)
            ok = stable[g.index.to_numpy()]
            for row, m in enumerate(metrics):
                ax = axes[row, col]
                y = g[m].astype(float).to_numpy()
                x = g[p].to_numpy()
                # categories (solver names) are not joined by lines: there is nothing between them
                style = "-o" if np.issubdtype(x.dtype, np.number) else "o"
                ax.plot(x, y, style, color=color, ms=4 if style == "-o" else 6, label=label if row == 0 else None)
                if (~ok).any():
                    ax.plot(x[~ok], y[~ok], "x", color="crimson", ms=9, mew=2,
                            label="unstable" if (row == 0 and gi == 0) else None)
        for row, m in enumerate(metrics):
            ax = axes[row, col]
            if m == "stable":
                ax.set_ylim(-0.15, 1.15)
                ax.set_yticks([0, 1], ["false", "true"])
            if m == "mean_spacing" and "particle_spacing" not in sweep.swept:
                dx = _base_value(sweep, "particle_spacing")
                ax.axhline(dx, color="0.5", ls="--", lw=1, label="initial spacing" if col == 0 else None)
            decl = _decl(p)
            vals = table[p].to_numpy()
            numeric = np.issubdtype(vals.dtype, np.number)
            if numeric and decl is not None and decl.log and np.all(vals > 0) and vals.max() / vals.min() > 9:
                ax.set_xscale("log")
            if numeric and len(np.unique(vals)) <= 8:  # label exactly the swept values
                ax.set_xticks(np.unique(vals))
                ax.xaxis.set_major_formatter(ticker.FormatStrFormatter("%g"))
                ax.xaxis.set_minor_formatter(ticker.NullFormatter())
            unit = f" [{decl.unit}]" if decl is not None and decl.unit else ""
            ax.set_xlabel(f"{p}{unit}" if row == len(metrics) - 1 else "")
            if col == 0:
                mu = METRICS[m][0]
                ax.set_ylabel(f"{m}" + (f" [{mu}]" if mu not in ("1", "bool") else ""))
            ax.grid(True, alpha=0.3)
        if others or (~stable).any():
            axes[0, col].legend(fontsize=7, loc="best")
    fig.suptitle(f"sweep {sweep.name}: {len(table)} cases" + (f" — {sweep.description}" if sweep.description else ""),
                 fontsize=10)
    with atomic_file(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def _base_value(sweep: Sweep, name: str):
    """The value every case shares for an unswept parameter (fixed, else the scene's)."""
    if name in sweep.fixed:
        return sweep.fixed[name]
    scene = _scenes.loads(sweep.scene_toml)
    return P.Params(scene.dim, scene.parameters, sweep.solver)[name]


def _decl(name: str):
    try:
        return P.declaration(name)
    except P.ParameterError:
        return None


def _short(name: str) -> str:
    d = _decl(name)
    return d.symbol if d is not None and d.symbol else name
