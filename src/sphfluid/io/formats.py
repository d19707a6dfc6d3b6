"""Frame writers, registered by format name.

A writer is made once per run, ``factory(run_dir: Path, sim) -> writer``, then gets
``write(index, sim)`` for every output frame and ``close(sim)`` at the end. Writers
find particle fields by name through ``sim.state.fields()`` (in particle-id order,
:func:`frame_fields`), so solver-owned fields are exported without the writer knowing
the solver. Register new formats with :func:`register` in this module's table (one
line each); ``sphfluid run --format`` and scene files' ``[output] formats`` take
their choices from :func:`names`.

=========  ==============================================  ================================
format     files under the run folder                      needs (imported lazily)
=========  ==============================================  ================================
npz        frames/frame_00042.npz                          numpy
vtk        vtk/frame_00042.vtu + vtk/particles.pvd         meshio
ply        ply/frame_00042.ply (binary)                    plyfile
hdf5       particles.h5 (one file, extendable datasets)    h5py
mp4        movie.mp4 (rendered off-screen)                 imageio, imageio-ffmpeg
gif        movie.gif (rendered off-screen)                 imageio, pillow
surface    surface/frame_00042.ply (3D only)               pysplashsurf, plyfile
=========  ==============================================  ================================

Every per-frame file is written atomically (to a temporary sibling, then renamed), so
a killed run never leaves a half-written frame behind and earlier frames stay intact.
Files that grow over the whole run (``particles.h5``, the videos) live under a
temporary name until :meth:`close` renames them (see docs/outputs.md).

A folder that cannot be written, a full disk or any other ``OSError`` while writing
becomes :class:`OutputError` (``path``, ``reason``); a format whose package is not
installed raises its subclass :class:`FormatUnavailable` when the writer is made.
Heavy imports happen inside the writer modules, so ``import sphfluid`` stays fast
and works without h5py, meshio and the others installed.
"""

from __future__ import annotations

import contextlib
import errno
import importlib
import importlib.util
import json
import os
from pathlib import Path
from typing import Callable, Iterator, Protocol

import numpy as np

from .. import vocabulary as _vocabulary
from ..units import units_for


class FrameWriter(Protocol):
    def write(self, index: int, sim) -> None: ...

    def close(self, sim) -> None: ...


class OutputError(RuntimeError):
    """An output file or folder could not be written: which path, and why.

    ``sphfluid run`` turns it into a one-line message and a non-zero exit. Frames
    committed before the error are intact (they were renamed into place whole).
    """

    def __init__(self, path, reason: str):
        super().__init__(f"cannot write {path}: {reason}")
        self.path = Path(path)
        self.reason = reason


class FormatUnavailable(OutputError):
    """The format needs a package that is not installed (or cannot be used here)."""

    def __init__(self, fmt: str, path, reason: str):
        super().__init__(path, reason)
        self.format = fmt


def os_reason(exc: OSError) -> str:
    """A short human reason for an OSError (``No space left on device (ENOSPC)``)."""
    name = errno.errorcode.get(exc.errno or 0, "")
    text = exc.strerror or str(exc)
    return f"{text} ({name})" if name else text


def atomic_path(path: Path) -> Path:
    """A sibling temporary path to write to before :func:`commit`.

    It keeps the real suffix last (``.frame_00042.vtu.tmp-123.vtu``), since several
    writer libraries choose the file format from the extension.
    """
    path = Path(path)
    return path.with_name(f".{path.name}.tmp-{os.getpid()}{path.suffix}")


def commit(tmp: Path, path: Path) -> None:
    """Move a finished temporary file into place (atomic on one file system)."""
    try:
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(path, os_reason(exc)) from exc


@contextlib.contextmanager
def atomic_file(path: Path) -> Iterator[Path]:
    """``with atomic_file(p) as tmp:`` write ``tmp``; it becomes ``p`` only if the block succeeds.

    Any OSError (unwritable folder, full disk) becomes :class:`OutputError`; the
    temporary file is removed and whatever ``p`` held before is untouched.
    """
    path = Path(path)
    tmp = atomic_path(path)
    try:
        yield tmp
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OutputError):
            raise
        if isinstance(exc, OSError):
            raise OutputError(path, os_reason(exc)) from exc
        raise
    commit(tmp, path)


def ensure_dir(path: Path) -> Path:
    """Create an output folder (and parents) or raise :class:`OutputError`."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(path, os_reason(exc)) from exc
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputError(path, "the folder is not writable")
    return path


def frame_fields(sim) -> dict[str, np.ndarray]:
    """The state's fields in particle-id order (stable across reordering)."""
    order = np.argsort(sim.state.id, kind="stable")
    return {name: arr[order] for name, arr in sim.state.fields().items()}


def speed(fields: dict[str, np.ndarray]) -> np.ndarray:
    """|v| per particle, the colour of the rendered formats and a derived export field."""
    v = fields["v"]
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def scene_toml(sim) -> str:
    """The resolved scene (current parameter values included) as TOML text."""
    return sim.scene.to_toml(sim.params.as_dict())


def frame_units(sim, names) -> str:
    """The units of a frame's fields as JSON text (``{"x": "m", "mass": "kg/m (per metre of depth)", ...}``)."""
    return json.dumps(units_for(names, sim.dim))


class NpzWriter:
    """frames/frame_00042.npz: every particle field by name, plus time, step, dim and
    ``units`` (JSON text: each field's unit; 2D extensive ones are per metre of depth)."""

    extension = "npz"

    def __init__(self, run_dir: Path, sim):
        self.dir = ensure_dir(Path(run_dir) / "frames")

    def write(self, index: int, sim) -> None:
        path = self.dir / f"frame_{index:05d}.npz"
        with atomic_file(path) as tmp, open(tmp, "wb") as fh:
            fields = frame_fields(sim)
            np.savez(fh, time=sim.state.time, step=sim.state.step, dim=np.int64(sim.dim),
                     units=np.array(frame_units(sim, fields)), **fields)

    def close(self, sim) -> None:
        pass


def _lazy(module: str, attr: str, fmt: str, requires: tuple[str, ...]) -> Callable[[Path, object], FrameWriter]:
    """A factory that imports ``sphfluid.io.<module>`` only when a writer is made."""

    def factory(run_dir: Path, sim) -> FrameWriter:
        absent = [m for m in requires if importlib.util.find_spec(m) is None]
        if absent:
            raise FormatUnavailable(fmt, run_dir, f"the {fmt!r} format needs {', '.join(absent)} "
                                                  f"(pip install 'sphfluid[outputs]')")
        mod = importlib.import_module(f"{__package__}.{module}")
        return getattr(mod, attr)(run_dir, sim)

    factory.__name__ = f"make_{fmt}_writer"
    factory.requires = requires  # type: ignore[attr-defined]
    return factory


_REGISTRY: dict[str, Callable[[Path, object], FrameWriter]] = {
    "npz": NpzWriter,
    "vtk": _lazy("vtk", "VtkWriter", "vtk", ("meshio",)),
    "ply": _lazy("ply", "PlyWriter", "ply", ("plyfile",)),
    "hdf5": _lazy("hdf5", "Hdf5Writer", "hdf5", ("h5py",)),
    "mp4": _lazy("video", "Mp4Writer", "mp4", ("imageio", "imageio_ffmpeg")),
    "gif": _lazy("video", "GifWriter", "gif", ("imageio", "PIL")),
    "surface": _lazy("surface", "SurfaceWriter", "surface", ("pysplashsurf", "plyfile")),
}


def names() -> list[str]:
    return list(_REGISTRY)


def register(name: str, factory: Callable[[Path, object], FrameWriter]) -> None:
    """Add a frame format; scene files may name it from now on (sphfluid/vocabulary.py)."""
    _REGISTRY[name] = factory
    _vocabulary.declare_output_format(name)



def requirements(name: str) -> tuple[str, ...]:
    """Import names of the packages a format needs beyond the core (empty for npz)."""
    return tuple(getattr(_REGISTRY[name], "requires", ()))


def available(name: str) -> bool:
    """Whether the format's packages are installed (without importing them)."""
    return all(importlib.util.find_spec(m) is not None for m in requirements(name))


def make(name: str, run_dir: Path, sim) -> FrameWriter:
    try:
        factory = _REGISTRY[name]
    except KeyError:
        raise KeyError(f"unknown output format {name!r}; choose from {', '.join(names())}") from None
    return factory(run_dir, sim)
