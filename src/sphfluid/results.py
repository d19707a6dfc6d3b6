"""Read a run folder back into Python: :func:`load_run`.

    run = sphfluid.load_run("runs/dam-break-2d-20250101-120000")
    run.scene                  # the Scene the run was made from (its scene.toml)
    run.summary["status"]      # summary.json as a dict
    len(run.frames)            # frames are read lazily, one file at a time
    f = run.frames[-1]         # the last frame
    f.time, f.dim, f.step      # simulated seconds, 2 or 3, the step count
    f.positions, f.velocity    # (n, dim) arrays; also f.density, f.pressure, f.mass, f.id
    f.fields["dfsph_alpha"]    # every field the format holds, by the state's names
    f.units["mass"]            # 'kg/m (per metre of depth)' in 2D
    for f in run.frames: ...
    run.probes["time_s"], run.gauges   # probes.csv / gauges.csv as arrays by column (None if absent)

Every frame format that holds particles is read, each with the library that writes it:
npz (numpy), vtk (the ``.vtu`` files listed in ``vtk/particles.pvd``, meshio), ply
(plyfile), hdf5 (``particles.h5``, h5py). Where a run wrote several, npz is read (it keeps
every field at full precision), then hdf5, vtk, ply; ``load_run(path, format="ply")``
chooses. Rows are in particle-id order in every format. Frames written before the frames
carried their dimension and units are read too: the dimension is the positions' width (or,
for VTK and PLY, whose points are always 3D, the scene's), the units those of
:mod:`sphfluid.units`.

What each format keeps differs: PLY stores float32 and no acceleration beyond what the
state held, VTK and PLY add the derived ``speed``; VTK frames have no step number
(``step`` is None).
"""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from . import scenes as _scenes
from .units import units_for

FORMATS = ("npz", "hdf5", "vtk", "ply")  # the order of preference
PROBES_FILE = "probes.csv"
GAUGES_FILE = "gauges.csv"
#: Frame attributes for the core fields, by the state's names
ALIASES = {"positions": "x", "velocity": "v", "acceleration": "a", "density": "rho", "pressure": "p",
           "mass": "mass", "id": "id"}
_NPZ_META = ("time", "step", "dim", "units")


class RunReadError(OSError):
    """A run folder (or one of its files) cannot be read: which path, and why."""

    def __init__(self, path, reason: str):
        super().__init__(f"{path}: {reason}")
        self.path = Path(path)
        self.reason = reason


@dataclass
class Frame:
    """One output frame: time, dimension, every field the format holds, and their units."""

    index: int
    time: float
    step: int | None
    dim: int
    fields: dict[str, np.ndarray]
    units: dict[str, str]
    path: Path
    format: str

    def __getitem__(self, name: str) -> np.ndarray:
        return self.fields[ALIASES.get(name, name)]

    def __getattr__(self, name: str) -> np.ndarray:
        if name in ALIASES:
            try:
                return self.__dict__["fields"][ALIASES[name]]
            except KeyError:
                raise AttributeError(f"this {self.__dict__['format']} frame holds no {name!r} "
                                     f"({ALIASES[name]!r})") from None
        raise AttributeError(name)

    @property
    def n(self) -> int:
        return int(self.fields["x"].shape[0])


def _units(names, dim: int, stored: dict[str, str] | None = None) -> dict[str, str]:
    """The known units of the core fields (sphfluid.units: correct for frames written before the
    2D labels said 'per metre of depth'), then whatever else the file stored."""
    out = dict(stored or {})
    out.update(units_for(names, dim))
    return {n: out[n] for n in names if n in out}


# --- one reader per format: index the frames (cheap), read one on demand ---------------------------

class _FilePerFrame:
    """A format that writes one file per frame, ``run_dir / subdir / frame_NNNNN.suffix``."""

    subdir = suffix = ""

    def __init__(self, run_dir: Path, dim_hint: int | None):
        self.files = sorted((run_dir / self.subdir).glob(f"frame_*.{self.suffix}"))
        self.dim_hint = dim_hint

    def __len__(self) -> int:
        return len(self.files)


class _NpzFrames(_FilePerFrame):
    format = suffix = "npz"
    subdir = "frames"

    def read(self, k: int) -> Frame:
        path = self.files[k]
        try:
            with np.load(path, allow_pickle=False) as z:
                fields = {name: z[name] for name in z.files if name not in _NPZ_META}
                time = float(z["time"])
                step = int(z["step"]) if "step" in z.files else None
                dim = int(z["dim"]) if "dim" in z.files else int(fields["x"].shape[1])
                stored = json.loads(str(z["units"][()])) if "units" in z.files else None
        except (OSError, ValueError, KeyError, EOFError) as exc:
            raise RunReadError(path, f"cannot be read as a frame ({type(exc).__name__}: {exc})") from None
        return Frame(int(path.stem[6:]), time, step, dim, fields, _units(fields, dim, stored), path, self.format)


class _Hdf5Frames:
    format = "hdf5"

    def __init__(self, run_dir: Path, dim_hint: int | None):
        from .io.hdf5 import FILE_NAME  # noqa: PLC0415 - io.hdf5 imports h5py, an optional extra

        final, partial = run_dir / FILE_NAME, run_dir / f".{FILE_NAME}.partial"
        self.path = final if final.is_file() else partial  # a run still going (or killed): the partial file
        import h5py  # noqa: PLC0415 - h5py: the hdf5 extra

        self._h5 = h5py
        with self._open() as f:
            self.count = int(f["time"].shape[0])

    def _open(self):
        try:
            return self._h5.File(self.path, "r")
        except OSError as exc:
            raise RunReadError(self.path, f"cannot be opened ({exc})") from None

    def __len__(self) -> int:
        return self.count

    def read(self, k: int) -> Frame:
        with self._open() as f:
            fields = {name: ds[k] for name, ds in f["fields"].items()}
            stored = {name: str(ds.attrs["unit"]) for name, ds in f["fields"].items() if "unit" in ds.attrs}
            dim = int(f.attrs.get("dim", fields["x"].shape[1]))
            order = [str(n) for n in f.attrs.get("fields", list(fields))]
            fields = {n: fields[n] for n in order if n in fields} | fields
            return Frame(int(f["frame"][k]), float(f["time"][k]), int(f["step"][k]), dim, fields,
                         _units(fields, dim, stored), self.path, self.format)


def _strip(arr: np.ndarray, dim: int) -> np.ndarray:
    """2D vectors are stored with a zero z (VTK, PLY): back to (n, 2)."""
    if arr.ndim == 2 and arr.shape[1] == 3 and dim == 2:
        return np.ascontiguousarray(arr[:, :2])
    return arr


class _VtkFrames:
    format = "vtk"

    def __init__(self, run_dir: Path, dim_hint: int | None):
        from .io.vtk import PVD_NAME, read_pvd  # noqa: PLC0415 - io.vtk imports meshio, an optional extra

        self.dir = run_dir / "vtk"
        pvd = self.dir / PVD_NAME
        try:
            self.entries = read_pvd(pvd)
        except Exception as exc:  # noqa: BLE001 - ParseError, OSError: the file is what is wrong
            raise RunReadError(pvd, f"cannot be read ({type(exc).__name__}: {exc})") from None
        self.dim_hint = dim_hint

    def __len__(self) -> int:
        return len(self.entries)

    def read(self, k: int) -> Frame:
        import meshio  # noqa: PLC0415 - meshio: the vtk extra

        time, name = self.entries[k]
        path = self.dir / name
        try:
            mesh = meshio.read(path)
        except Exception as exc:  # noqa: BLE001 - meshio raises several kinds
            raise RunReadError(path, f"cannot be read ({type(exc).__name__}: {exc})") from None
        pts = np.asarray(mesh.points, dtype=np.float64)
        dim = self.dim_hint or (2 if not np.any(pts[:, 2]) else 3)
        fields = {"x": _strip(pts, dim)}
        for key, arr in mesh.point_data.items():
            fields[key] = _strip(np.asarray(arr), dim)
        stem = Path(name).stem
        index = int(stem[6:]) if stem[6:].isdigit() else k
        return Frame(index, float(time), None, dim, fields, _units(fields, dim), path, self.format)


class _PlyFrames(_FilePerFrame):
    format = suffix = subdir = "ply"
    _COLOUR = ("red", "green", "blue")

    def read(self, k: int) -> Frame:
        from plyfile import PlyData  # noqa: PLC0415 - plyfile: the ply extra

        path = self.files[k]
        try:
            ply = PlyData.read(str(path))
            vert = ply["vertex"].data
        except Exception as exc:  # noqa: BLE001 - plyfile raises several kinds
            raise RunReadError(path, f"cannot be read as a PLY frame ({type(exc).__name__}: {exc})") from None
        meta: dict[str, str] = {}
        stored: dict[str, str] = {}
        for c in ply.comments:
            key, _, rest = c.partition(" ")
            if key == "unit":
                name, _, unit = rest.partition(" ")
                stored[name] = unit
            else:
                meta[key] = rest
        names = [n for n in vert.dtype.names if n not in self._COLOUR]
        dim = int(meta["dim"]) if meta.get("dim", "").isdigit() else (self.dim_hint or 3)
        axes = "xyz"[:dim]
        fields: dict[str, np.ndarray] = {"x": np.column_stack([vert[a].astype(np.float64) for a in axes])}
        used = set("xyz")
        for n in names:
            if n in used:
                continue
            base = n[:-1]
            if n.endswith("x") and base and base + "y" in names:  # a vector split per axis (vx vy vz)
                fields[base] = np.column_stack([vert[base + a] for a in axes])
                used.update(base + a for a in "xyz")
            elif n.rsplit("_", 1)[-1].isdigit() and n.rsplit("_", 1)[0] + "_0" in names:
                base = n.rsplit("_", 1)[0]
                cols = [c for c in names if c.rsplit("_", 1)[0] == base and c.rsplit("_", 1)[-1].isdigit()]
                fields[base] = np.column_stack([vert[c] for c in cols])
                used.update(cols)
            elif n not in fields:
                fields[n] = np.asarray(vert[n])
        step = int(meta["step"]) if meta.get("step", "").lstrip("-").isdigit() else None
        time = float(meta["time"]) if "time" in meta else float("nan")
        return Frame(int(path.stem[6:]), time, step, dim, fields, _units(fields, dim, stored), path, self.format)


_READERS = {"npz": _NpzFrames, "hdf5": _Hdf5Frames, "vtk": _VtkFrames, "ply": _PlyFrames}


def _present(run_dir: Path) -> list[str]:
    """The particle formats this folder holds frames of, in the order of preference."""
    from .io.hdf5 import FILE_NAME  # noqa: PLC0415 - io.hdf5 imports h5py, an optional extra
    from .io.vtk import PVD_NAME  # noqa: PLC0415 - io.vtk imports meshio, an optional extra

    found = []
    if any((run_dir / "frames").glob("frame_*.npz")):
        found.append("npz")
    if (run_dir / FILE_NAME).is_file() or (run_dir / f".{FILE_NAME}.partial").is_file():
        found.append("hdf5")
    if (run_dir / "vtk" / PVD_NAME).is_file():
        found.append("vtk")
    if any((run_dir / "ply").glob("frame_*.ply")):
        found.append("ply")
    return found


class FrameSequence(Sequence):
    """A run's frames, read one file at a time when indexed or iterated (none is kept)."""

    def __init__(self, reader):
        self._reader = reader
        self.format: str = reader.format

    def __len__(self) -> int:
        return len(self._reader)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        n = len(self)
        i = int(k)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError(f"frame {k} of {n}")
        return self._reader.read(i)

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self._reader.read(i)

    def __repr__(self) -> str:
        return f"<{len(self)} {self.format} frames>"


def read_table(path: str | Path) -> dict[str, np.ndarray]:
    """A CSV table (header row, then numbers; ``#`` lines are comments) as arrays by column:
    ``step`` as integers, the rest as floats (empty cells are NaN)."""
    path = Path(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            rows = [r for r in csv.reader(line for line in fh if not line.startswith("#")) if r]
    except OSError as exc:
        raise RunReadError(path, f"cannot be read ({exc.strerror or exc})") from None
    if not rows:
        return {}
    header = [h.strip() for h in rows[0]]
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        try:
            col = np.array([float(r[j]) if j < len(r) and r[j].strip() else np.nan for r in rows[1:]])
        except ValueError as exc:
            raise RunReadError(path, f"column {name!r}: {exc}") from None
        out[name] = col.astype(np.int64) if name == "step" and np.all(np.isfinite(col)) else col
    return out


@dataclass
class Run:
    """A run folder read back (:func:`load_run`)."""

    path: Path
    scene: Any
    summary: dict | None
    frames: FrameSequence
    probes: dict[str, np.ndarray] | None = None
    gauges: dict[str, np.ndarray] | None = None
    formats: list[str] = field(default_factory=list)

    @property
    def dim(self) -> int:
        return int(self.scene.dim)

    @property
    def times(self) -> np.ndarray:
        """Every frame's time (reads each frame's small header only for npz; all of hdf5's /time)."""
        return np.array([f.time for f in self.frames])

    def __repr__(self) -> str:
        status = (self.summary or {}).get("status", "?")
        return f"<Run {self.path} ({self.scene.name}, {self.dim}D, {status}): {self.frames!r}>"


def load_run(path: str | Path, format: str | None = None) -> Run:  # noqa: A002 - the user's word
    """Read the run folder ``path`` (what ``sphfluid run`` wrote); frames come lazily.

    ``format`` picks the frame format to read (npz, hdf5, vtk, ply); by default the first of
    those the folder holds, in that order. RunReadError if the folder is no run folder or the
    format asked for is not there.
    """
    run_dir = Path(path)
    scene_file = run_dir / "scene.toml"
    if not run_dir.is_dir():
        raise RunReadError(run_dir, "no such run folder")
    if not scene_file.is_file():
        raise RunReadError(run_dir, "not a run folder (no scene.toml)")
    try:
        scene = _scenes.load(scene_file)
    except _scenes.SceneError as exc:
        raise RunReadError(scene_file, str(exc)) from None
    summary = None
    if (run_dir / "summary.json").is_file():
        try:
            summary = json.loads((run_dir / "summary.json").read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise RunReadError(run_dir / "summary.json", f"cannot be read ({exc})") from None
    present = _present(run_dir)
    if format is not None:
        if format not in _READERS:
            raise RunReadError(run_dir, f"unknown frame format {format!r}; choose from {', '.join(FORMATS)}")
        if format not in present:
            raise RunReadError(run_dir, f"holds no {format} frames (it has: {', '.join(present) or 'none'})")
        chosen = format
    else:
        chosen = present[0] if present else "npz"
    reader = _READERS[chosen](run_dir, int(scene.dim))
    tables = {name: read_table(run_dir / name) if (run_dir / name).is_file() else None
              for name in (PROBES_FILE, GAUGES_FILE)}
    return Run(path=run_dir, scene=scene, summary=summary, frames=FrameSequence(reader),
               probes=tables[PROBES_FILE], gauges=tables[GAUGES_FILE], formats=present)
