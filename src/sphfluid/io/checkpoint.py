"""Checkpoints: everything a simulation needs to continue bitwise as if it had never stopped.

A checkpoint is one ``.npz`` file (``checkpoint.npz`` in a run folder), written to a
temporary sibling, flushed to disk (fsync) and renamed into place, so a process killed
at any moment leaves either the previous checkpoint or the new one, never half of one:

==================  ==============  =========================================================
entry               dtype           meaning
==================  ==============  =========================================================
``fields/<name>``   as in memory    every array of ``state.fields()`` (core + solver-owned
                                    ``state.extra``) in *memory* order, not id order: the
                                    reordering by grid cell is part of the state
``time``            float64 ()      ``state.time``, bit for bit (it is a running float sum)
``step``            int64 ()        ``state.step`` (the reorder phase follows from it)
``scene``           str ()          the resolved scene TOML, final parameter values included
``meta``            str ()          JSON: format/version, solver, dim, particle count, field
                                    names, ``built_rest_density``, the parameters (checked on
                                    restore), forcing, the last step's stats, RNG states, the
                                    thread count, and ``run`` (the runner's own record: frame
                                    schedule, target, accounting; opaque to this module)
``solver/<name>``   as returned     what the solver carries across steps outside the state
                                    (``Solver.carried_state()``, e.g. DFSPH's boundary warm start)
``rng/legacy_keys``  uint32 (624,)   numpy's global (legacy) MT19937 state, with its position
                                    and Gaussian cache in ``meta``
==================  ==============  =========================================================

    ck = checkpoint.capture(sim, run={...})
    checkpoint.write(ck, folder / "checkpoint.npz")
    ck = checkpoint.read(folder / "checkpoint.npz")
    sim = checkpoint.restore(ck)      # a Simulation at exactly the captured state

What :func:`restore` relies on (docs/checkpoints.md): a solver keeps everything that
carries from one step to the next in ``state.extra`` (per particle: warm starts, ...) or
returns it from ``Solver.carried_state()`` (anything else); its other attributes are
caches or scratch rebuilt from the parameters and the state. A
``numpy.random.Generator`` found as ``sim.rng`` or ``sim.solver.rng`` is saved and
restored too.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import parallel
from .. import scenes as _scenes
from .._version import __version__
from ..params import ParameterError, Params
from ..simulation import Simulation
from ..solvers import names as solver_names
from ..solvers.base import Forcing, StepStats
from ..state import CORE_FIELDS, State
from . import formats as _formats

CHECKPOINT_FILE = "checkpoint.npz"
FORMAT = "sphfluid-checkpoint"
VERSION = 1
_FIELD_PREFIX = "fields/"
_SOLVER_PREFIX = "solver/"


class CheckpointError(RuntimeError):
    """A checkpoint cannot be read or does not fit this sphfluid: which file, and why."""

    def __init__(self, path, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path = Path(path)
        self.reason = reason


@dataclass
class Checkpoint:
    """One captured simulation state (see the module docstring for what each part is)."""

    time: float
    step: int
    fields: dict[str, np.ndarray]
    scene_toml: str
    meta: dict[str, Any]
    legacy_rng_keys: np.ndarray | None = None
    solver_state: dict[str, np.ndarray] = field(default_factory=dict)
    path: Path | None = field(default=None, compare=False)

    @property
    def run(self) -> dict[str, Any]:
        """The runner's record (io/run.py: frame schedule, target, accounting)."""
        return self.meta.get("run", {})

    @property
    def solver(self) -> str:
        return self.meta["solver"]

    @property
    def dim(self) -> int:
        return int(self.meta["dim"])


# --- capture --------------------------------------------------------------------------

def _generators(sim) -> dict[str, np.random.Generator]:
    found = {}
    for where, obj in (("sim", sim), ("solver", getattr(sim, "solver", None))):
        rng = getattr(obj, "rng", None)
        if isinstance(rng, np.random.Generator):
            found[where] = rng
    return found


def _stats_dict(stats) -> dict | None:
    if stats is None:
        return None
    d = {k: getattr(stats, k) for k in ("dt", "max_speed", "density_error_max", "density_error_avg",
                                        "iterations", "non_finite")}
    d["extra"] = dict(stats.extra)
    return _plain(d)


def _plain(obj: Any) -> Any:
    """numpy scalars to Python; floats stay exact (JSON writes repr, which round-trips)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def capture(sim, run: dict[str, Any] | None = None) -> Checkpoint:
    """The simulation's complete stepping state now (arrays are referenced, not copied:
    write the checkpoint before the next step)."""


    state = sim.state
    fields = dict(state.fields())
    solver_state = {k: np.asarray(v) for k, v in sim.solver.carried_state().items() if v is not None}
    legacy = np.random.get_state()
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "sphfluid_version": __version__,
        "created_at": _dt.datetime.now().astimezone().isoformat(timespec="seconds"),
        "scene_name": sim.scene.name,
        "scene_source": sim.scene.source,
        "solver": sim.solver_name,
        "dim": sim.dim,
        "particles": state.n,
        "fields": list(fields),
        "extra_fields": list(state.extra),
        "solver_state": list(solver_state),
        "time": float(state.time),  # for people reading the JSON; the npz entry is authoritative
        "step": int(state.step),
        "built_rest_density": float(sim.built_rest_density),
        "parameters": _plain(sim.params.as_dict()),
        "forcing": {"center": _plain(list(sim.forcing.center)), "sign": int(sim.forcing.sign)},
        "last_stats": _stats_dict(sim.last_stats),
        "wall_time": float(sim.wall_time),
        "threads": parallel.threads(),
        "rng": {
            "legacy": {"algorithm": legacy[0], "pos": int(legacy[2]), "has_gauss": int(legacy[3]),
                       "cached_gaussian": float(legacy[4])},
            "generators": {k: _plain(g.bit_generator.state) for k, g in _generators(sim).items()},
        },
        "run": _plain(run or {}),
    }
    return Checkpoint(time=state.time, step=int(state.step), fields=fields, scene_toml=_formats.scene_toml(sim),
                      meta=meta, legacy_rng_keys=np.asarray(legacy[1], dtype=np.uint32), solver_state=solver_state)


# --- files ----------------------------------------------------------------------------

def write(ck: Checkpoint, path: str | Path) -> Path:
    """Write atomically (temporary sibling, fsync, rename); OSError becomes OutputError and
    leaves any previous checkpoint at ``path`` untouched."""
    path = Path(path)
    arrays: dict[str, Any] = {
        "time": np.float64(ck.time),
        "step": np.int64(ck.step),
        "scene": np.array(ck.scene_toml),
        "meta": np.array(json.dumps(ck.meta, allow_nan=True)),
    }
    if ck.legacy_rng_keys is not None:
        arrays["rng/legacy_keys"] = ck.legacy_rng_keys
    for name, arr in ck.fields.items():
        arrays[_FIELD_PREFIX + name] = arr
    for name, arr in ck.solver_state.items():
        arrays[_SOLVER_PREFIX + name] = arr
    with _formats.atomic_file(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **arrays)
        fh.flush()
        os.fsync(fh.fileno())
    with contextlib.suppress(OSError):  # make the rename itself durable (POSIX)
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    ck.path = path
    return path


#: meta entries every reader relies on (written by :func:`capture` since version 1)
_META_KEYS = ("format", "version", "solver", "dim", "particles", "fields", "parameters", "built_rest_density")


def read(path: str | Path) -> Checkpoint:
    """Load a checkpoint; CheckpointError (one line: what is wrong) if it is missing, not an
    .npz archive, truncated or damaged, of another format or version, or lacks an entry."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(path, "no checkpoint here")
    try:
        size = path.stat().st_size
        with open(path, "rb") as fh:
            magic = fh.read(4)
    except OSError as exc:
        raise CheckpointError(path, f"cannot be read: {exc.strerror or exc}") from None
    if magic != b"PK\x03\x04":  # every .npz is a zip archive, which starts with a local file header
        what = "an empty file" if size == 0 else f"{size} bytes that are not an .npz archive"
        raise CheckpointError(path, f"not a sphfluid checkpoint ({what})")
    try:
        z = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as exc:
        raise CheckpointError(path, f"truncated or damaged: the .npz archive is incomplete ({size} bytes; "
                                    f"{_one_line(exc)})") from None
    with z:
        def entry(name: str) -> np.ndarray:
            if name not in z.files:
                raise CheckpointError(path, f"missing entry {name!r} (not a complete sphfluid checkpoint)")
            try:
                return z[name]
            except (zipfile.BadZipFile, zlib.error, ValueError, OSError, EOFError) as exc:
                raise CheckpointError(path, f"entry {name!r} is damaged ({_one_line(exc)})") from None

        try:
            meta = json.loads(str(entry("meta")[()]))
        except (json.JSONDecodeError, TypeError, IndexError) as exc:
            raise CheckpointError(path, f"entry 'meta' is not the JSON record of a checkpoint ({_one_line(exc)})") \
                from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            found = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
            raise CheckpointError(path, f"not a sphfluid checkpoint (format {found!r})")
        version = meta.get("version")
        if isinstance(version, bool) or not isinstance(version, int):
            raise CheckpointError(path, f"checkpoint version {version!r} is not a whole number")
        if version > VERSION:
            raise CheckpointError(path, f"checkpoint version {version} is newer than this sphfluid reads "
                                        f"({VERSION}); update sphfluid")
        if version < 1:
            raise CheckpointError(path, f"checkpoint version {version} is not one this sphfluid reads ({VERSION})")
        missing = [k for k in _META_KEYS if k not in meta]
        if missing:
            raise CheckpointError(path, f"the checkpoint's record lacks {', '.join(missing)}")
        names = meta["fields"]
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise CheckpointError(path, f"the checkpoint's field list is not a list of names ({names!r})")
        fields = {name: entry(_FIELD_PREFIX + name) for name in names}
        keys = entry("rng/legacy_keys") if "rng/legacy_keys" in z.files else None
        solver_state = {name: entry(_SOLVER_PREFIX + name) for name in meta.get("solver_state", [])}
        try:
            ck = Checkpoint(time=float(entry("time")[()]), step=int(entry("step")[()]), fields=fields,
                            scene_toml=str(entry("scene")[()]), meta=meta, legacy_rng_keys=keys,
                            solver_state=solver_state, path=path)
        except (TypeError, ValueError, IndexError) as exc:
            raise CheckpointError(path, f"time, step or scene has the wrong type ({_one_line(exc)})") from None
    try:
        n, dim = int(meta["particles"]), int(meta["dim"])
    except (TypeError, ValueError):
        raise CheckpointError(path, "the particle count or dimension in the record is not a number") from None
    for name, arr in ck.fields.items():
        if arr.shape[:1] != (n,):
            raise CheckpointError(path, f"field {name!r} has shape {arr.shape}, expected {n} rows")
    for name in ("x", "v"):
        if name in ck.fields and (ck.fields[name].shape[1:] != (dim,) or ck.fields[name].dtype.kind != "f"):
            raise CheckpointError(path, f"field {name!r} has shape {ck.fields[name].shape} and dtype "
                                        f"{ck.fields[name].dtype}, expected ({n}, {dim}) floats")
    return ck


def _one_line(exc: BaseException) -> str:
    """An exception as ``Type: message`` on one line (numpy's messages can span several)."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


# --- restore --------------------------------------------------------------------------

def restore(ck: Checkpoint):
    """A new Simulation built from the checkpoint's scene, then set to its exact state.

    Particle order, masses, the solver's own fields, time and step are the captured ones;
    the neighbour grid is rebuilt from the positions, as every step does anyway.
    """

    where = ck.path or "<checkpoint>"
    meta = ck.meta
    if ck.solver not in solver_names():
        raise CheckpointError(where, f"solver {ck.solver!r} is not available here ({', '.join(solver_names())})")
    scene = _scenes.loads(ck.scene_toml, source=str(meta.get("scene_source", where)),
                          default_name=str(meta.get("scene_name", "scene")))
    try:
        params = Params(scene.dim, scene.parameters, ck.solver)
    except ParameterError as exc:
        raise CheckpointError(where, f"parameter {exc.key}: {exc.reason}") from None
    if _plain(params.as_dict()) != meta["parameters"]:
        changed = sorted(k for k, v in _plain(params.as_dict()).items() if meta["parameters"].get(k) != v)
        raise CheckpointError(where, f"the scene's parameters do not reproduce the checkpoint's ({', '.join(changed)})")
    missing = [name for name in CORE_FIELDS if name not in ck.fields]
    if missing:
        raise CheckpointError(where, f"missing fields {', '.join(missing)}")

    sim = Simulation(scene, params, ck.solver)
    extra = {name: np.ascontiguousarray(ck.fields[name]) for name in meta.get("extra_fields", [])}
    state = State(**{name: np.ascontiguousarray(ck.fields[name]) for name in CORE_FIELDS},
                  time=ck.time, step=ck.step, extra=dict(extra))
    if state.dim != sim.dim:
        raise CheckpointError(where, f"positions are {state.dim}D but the scene is {sim.dim}D")
    sim.state = state
    # masses follow the rest density at build time; the guard's advice uses it too
    sim.built_rest_density = float(meta["built_rest_density"])
    sim.solver.prepare(state, params)  # keeps solver fields that exist with the right shape
    replaced = [name for name, arr in extra.items() if state.extra.get(name) is not arr]
    if replaced:  # prepare() made them anew: another shape than the solver expects now
        raise CheckpointError(where, f"the {ck.solver} solver does not accept the saved field(s) {', '.join(replaced)}")
    if ck.solver_state:
        sim.solver.restore_carried_state({k: np.array(v) for k, v in ck.solver_state.items()})
    sim.grid.update(state.x)  # consistent with the state for readers (each step rebuilds it)
    f = meta.get("forcing") or {}
    sim.forcing = Forcing(center=tuple(f.get("center", (0.0, 0.0, 0.0))), sign=int(f.get("sign", 0)))
    st = meta.get("last_stats")
    sim.last_stats = None if st is None else StepStats(**{k: v for k, v in st.items() if k != "extra"},
                                                       extra=dict(st.get("extra", {})))
    sim.wall_time = float(meta.get("wall_time", 0.0))
    _restore_rng(sim, ck)
    return sim


def _restore_rng(sim, ck: Checkpoint) -> None:
    rng = ck.meta.get("rng") or {}
    legacy = rng.get("legacy")
    if legacy and ck.legacy_rng_keys is not None:
        np.random.set_state((legacy["algorithm"], ck.legacy_rng_keys, legacy["pos"], legacy["has_gauss"],
                             legacy["cached_gaussian"]))
    gens = _generators(sim)
    for where, state in (rng.get("generators") or {}).items():
        if where in gens:
            gens[where].bit_generator.state = state


def same_state(a, b) -> list[str]:
    """Names of what differs bitwise between two simulations' states (empty: identical).

    Compares every field in memory order, time and step: what resuming must reproduce.
    """
    diff = []
    fa, fb = a.state.fields(), b.state.fields()
    if list(fa) != list(fb):
        diff.append(f"field names {list(fa)} vs {list(fb)}")
    for name in fa:
        if name in fb and not (fa[name].dtype == fb[name].dtype and fa[name].shape == fb[name].shape
                               and fa[name].tobytes() == fb[name].tobytes()):
            diff.append(name)
    if float(a.state.time).hex() != float(b.state.time).hex():
        diff.append("time")
    if a.state.step != b.state.step:
        diff.append("step")
    return diff
