"""The small vocabularies that a lower layer validates and a higher one implements.

A scene file names output formats and probe quantities; scenes/ checks those names when the
file loads, while the writers (io/formats.py) and the interpolation (probes.py) live in
layers above it. Both sides import the names from here, the bottom layer, so scene
validation needs neither io nor probes (docs/architecture.md, "Layers").
"""

from __future__ import annotations

#: probe quantity -> unit; "velocity" is a vector (dim components), the rest are scalars
PROBE_UNITS = {"pressure": "Pa", "velocity": "m/s", "speed": "m/s", "density": "kg/m^3"}
PROBE_QUANTITIES = tuple(PROBE_UNITS)
VECTOR_QUANTITIES = ("velocity",)

#: the frame formats io/formats.py ships, in the order `sphfluid run --format` lists them
_FORMATS: list[str] = ["npz", "vtk", "ply", "hdf5", "mp4", "gif", "surface"]


def output_formats() -> tuple[str, ...]:
    """Every format name a scene's ``[output] formats`` may use: the built-in ones and those
    registered since (io.formats.register)."""
    return tuple(_FORMATS)


def declare_output_format(name: str) -> None:
    """Make ``name`` a format a scene may name (io.formats.register calls this)."""
    if name not in _FORMATS:
        _FORMATS.append(name)
