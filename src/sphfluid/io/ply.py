"""PLY point clouds for Blender and Houdini: ``ply/frame_00042.ply``, binary little-endian.

One ``vertex`` element per file with the particles in id order. Properties: ``x y z``
(float; z = 0 in 2D), then every other per-particle field of ``sim.state.fields()`` by
name: scalars as one property (``rho``, ``p``, ``mass``), vectors split per axis
(``vx vy vz``, ``ax ay az``; wider solver fields ``name_0 name_1 ...``), ``speed``, and
``red green blue`` (uchar, the conventional PLY vertex-colour properties that
Blender and Houdini import as a colour attribute) with the speed colour map. PLY has no 64-bit types, so floats
are stored as float32 and ``id`` as int32 (exact below 2^31 particles). The frame's time
is a header comment ``time 0.0333333``, followed by ``step 42``, ``dim 2`` and one
``unit NAME UNIT`` comment per core field (``unit mass kg/m (per metre of depth)`` in 2D). The files are numbered by output frame (five
digits), the form that sequence importers take (Houdini: a File SOP on
``frame_`padzero(5, $F - 1)`.ply``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from plyfile import PlyData, PlyElement

from ..units import units_for
from .formats import atomic_file, ensure_dir, frame_fields, speed
from .render import colormap, speed_scale

AXES = "xyz"


def vertex_array(fields: dict[str, np.ndarray], color_scale: float) -> np.ndarray:
    """The structured array of the vertex element: positions, fields, speed, colour."""
    x = fields["x"]
    n, dim = x.shape
    cols: list[tuple[str, np.ndarray]] = [(AXES[d], x[:, d] if d < dim else np.zeros(n)) for d in range(3)]
    for name, arr in fields.items():
        if name == "x":
            continue
        if arr.ndim == 1:
            cols.append((name, arr))
        elif arr.shape[1] <= 3 and arr.shape[1] == dim:
            cols.extend((name + AXES[d], arr[:, d] if d < dim else np.zeros(n)) for d in range(3))
        else:
            cols.extend((f"{name}_{k}", arr[:, k]) for k in range(arr.shape[1]))
    s = speed(fields)
    cols.append(("speed", s))
    rgb = (colormap(s / color_scale) * 255 + 0.5).astype(np.uint8)
    cols.extend((c, rgb[:, k]) for k, c in enumerate(("red", "green", "blue")))

    def ply_type(a: np.ndarray) -> str:
        if a.dtype == np.uint8:
            return "u1"
        if np.issubdtype(a.dtype, np.integer) or a.dtype == np.bool_:
            return "i4"
        return "f4"

    out = np.empty(n, dtype=[(name, ply_type(a)) for name, a in cols])
    for name, a in cols:
        out[name] = a
    return out


class PlyWriter:
    extension = "ply"

    def __init__(self, run_dir: Path, sim):
        self.dir = ensure_dir(Path(run_dir) / "ply")
        self.color_scale = speed_scale(sim)

    def write(self, index: int, sim) -> None:
        verts = vertex_array(frame_fields(sim), self.color_scale)
        units = units_for(["x", "v", "a", "rho", "p", "mass", "speed"], sim.dim)
        ply = PlyData([PlyElement.describe(verts, "vertex")], text=False, byte_order="<",
                      comments=["sphfluid particles", f"time {sim.state.time!r}", f"step {sim.state.step}",
                                f"dim {sim.dim}"] + [f"unit {k} {u}" for k, u in units.items()])
        with atomic_file(self.dir / f"frame_{index:05d}.ply") as tmp:
            ply.write(str(tmp))

    def close(self, sim) -> None:
        pass
