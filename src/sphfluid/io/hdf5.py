"""One HDF5 file for the whole run: ``particles.h5``, written with h5py.

Layout (particle counts are constant over a run, so each field is one extendable
dataset with time as the first axis; rows are in particle-id order)::

    /                      attrs: format = "sphfluid-particles", version = 1, dim, n_particles,
                                  solver, scene_name, scene (the resolved scene as TOML text,
                                  current parameter values included), fields (names, in order)
    /parameters            attrs: every parameter's value by name (SI units, `sphfluid params`)
    /time         (T,)            float64, s
    /step         (T,)            int64
    /frame        (T,)            int64, the output frame index
    /fields/x     (T, n, dim)     float64, attrs unit, ...   every field of sim.state.fields(),
                                  (2D mass: unit "kg/m (per metre of depth)")
    /fields/v     (T, n, dim)                                 the solver's own ones included
    /fields/rho   (T, n)
    ...
    /probes/NAME, /gauges/NAME   a run's probe and gauge series, where its scene has any
                                 (time, step, one dataset per quantity with its unit; io/sensors.py)

Each dataset is chunked one frame per chunk and gzip-compressed (level 1), readable
by any HDF5 tool. Read a frame with ``f["fields/x"][k]`` and its time with ``f["time"][k]``.

Atomicity: the file grows over the run, so it cannot be renamed into place per frame.
It is written as ``.particles.h5.partial`` (flushed after every frame, so the frames
written so far survive a killed run) and renamed to ``particles.h5`` by :meth:`close`.
A resumed run reopens the partial (or finished) file and continues it: frames from the
resume index on are dropped and rewritten. A file of another scene (other particle
count or fields) is replaced.
"""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np

from ..units import units_for
from .formats import OutputError, commit, ensure_dir, frame_fields, os_reason, scene_toml

FILE_NAME = "particles.h5"


class Hdf5Writer:
    extension = "h5"

    def __init__(self, run_dir: Path, sim):
        self.dir = ensure_dir(Path(run_dir))
        self.path = self.dir / FILE_NAME
        self.partial = self.dir / f".{FILE_NAME}.partial"
        self.file: h5py.File | None = None
        self._fresh = True

    # --- opening ------------------------------------------------------------------------
    def _compatible(self, f: h5py.File, fields: dict[str, np.ndarray]) -> bool:
        if f.attrs.get("format") != "sphfluid-particles" or "fields" not in f:
            return False
        if set(f["fields"]) != set(fields):
            return False
        return all(f["fields"][k].shape[1:] == a.shape and f["fields"][k].dtype == a.dtype for k, a in fields.items())

    def _open(self, sim, fields: dict[str, np.ndarray]) -> h5py.File:
        try:
            if not self.partial.exists() and self.path.exists():
                os.replace(self.path, self.partial)  # continue a finished file
            if self.partial.exists():
                try:
                    f = h5py.File(self.partial, "a")
                except OSError:  # unreadable leftovers of a crash: start again
                    self.partial.unlink()
                else:
                    if self._compatible(f, fields):
                        return f
                    f.close()
                    self.partial.unlink()
            f = h5py.File(self.partial, "w")
        except OSError as exc:
            raise OutputError(self.partial, os_reason(exc)) from exc
        f.attrs["format"] = "sphfluid-particles"
        f.attrs["version"] = 1
        f.attrs["dim"] = sim.dim
        f.attrs["n_particles"] = sim.state.n
        f.attrs["solver"] = sim.solver_name
        f.attrs["scene_name"] = sim.scene.name
        f.attrs["fields"] = list(fields)
        for name, dtype in (("time", "f8"), ("step", "i8"), ("frame", "i8")):
            f.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(1024,))
        f["time"].attrs["unit"] = "s"
        f.create_group("fields")
        for name, arr in fields.items():
            self._add_field(f, name, arr, 0, sim.dim)
        return f

    @staticmethod
    def _add_field(f: h5py.File, name: str, arr: np.ndarray, length: int, dim: int) -> None:
        fill = np.nan if np.issubdtype(arr.dtype, np.floating) else 0
        ds = f["fields"].create_dataset(name, shape=(length, *arr.shape), maxshape=(None, *arr.shape),
                                        dtype=arr.dtype, chunks=(1, *arr.shape), compression="gzip",
                                        compression_opts=1, shuffle=True, fillvalue=fill)
        unit = units_for([name], dim).get(name)
        if unit:  # 2D extensive fields (mass) are per metre of depth (sphfluid/units.py)
            ds.attrs["unit"] = unit

    # --- writing ------------------------------------------------------------------------
    def write(self, index: int, sim) -> None:
        fields = frame_fields(sim)
        try:
            if self.file is None:
                self.file = self._open(sim, fields)
            f = self.file
            if self._fresh:
                self._describe(f, sim)
                # a resumed run rewrites frames from `index` on
                keep = int(np.searchsorted(f["frame"][:], index)) if f["frame"].shape[0] else 0
                if keep < f["frame"].shape[0]:
                    self._resize(f, keep)
                self._fresh = False
            k = f["frame"].shape[0]
            self._resize(f, k + 1)
            f["time"][k] = sim.state.time
            f["step"][k] = sim.state.step
            f["frame"][k] = index
            for name, arr in fields.items():
                if name not in f["fields"]:  # a solver field that appeared mid-run: NaN (or 0) before
                    self._add_field(f, name, arr, k + 1, sim.dim)
                    f.attrs["fields"] = list(f["fields"])
                f["fields"][name][k] = arr
            f.flush()
        except OSError as exc:
            raise OutputError(self.partial, os_reason(exc)) from exc

    @staticmethod
    def _describe(f: h5py.File, sim) -> None:
        """The resolved scene as TOML text, and each parameter as an attribute of /parameters."""
        f.attrs["scene"] = scene_toml(sim)
        g = f.require_group("parameters")
        for name, value in sim.params.as_dict().items():
            g.attrs[name] = np.asarray(value) if isinstance(value, list) else value

    @staticmethod
    def _resize(f: h5py.File, length: int) -> None:
        for name in ("time", "step", "frame"):
            f[name].resize((length,))
        for ds in f["fields"].values():
            ds.resize((length, *ds.shape[1:]))

    def add_series(self, write) -> None:
        """``write(h5file)`` adds the probe and gauge groups (io/sensors.py) before the file is closed."""
        if self.file is None:
            return
        try:
            write(self.file)
            self.file.flush()
        except OSError as exc:
            raise OutputError(self.partial, os_reason(exc)) from exc

    def close(self, sim) -> None:
        if self.file is None:
            return
        try:
            self._describe(self.file, sim)  # parameters may have changed during the run
            self.file.close()
        except OSError as exc:
            raise OutputError(self.partial, os_reason(exc)) from exc
        finally:
            self.file = None
        commit(self.partial, self.path)
