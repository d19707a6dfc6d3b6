"""Colour maps and the per-particle scalars they colour, shared by the viewer and the headless
video renderer (pure NumPy: no GL, no ImGui, so importable without the viewer extra and
testable headless).

A colour map is a (256, 3) float32 table in [0, 1]. The viewer uploads it as a 256 x 1
texture and its colour bar samples the same table, and io/render.py's videos sample it too,
so a video is coloured as the viewer colours and the bar never disagrees with the points.
:data:`QUANTITIES` lists what the viewer colours by, :func:`scalar` computes it per particle
and :class:`AutoRange` follows its range over time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LUT_SIZE = 256


def _from_stops(stops: list[tuple[float, str]]) -> np.ndarray:
    pos = np.array([s[0] for s in stops])
    rgb = np.array([[int(h[i:i + 2], 16) / 255.0 for i in (1, 3, 5)] for _, h in stops])
    t = np.linspace(0.0, 1.0, LUT_SIZE)
    return np.column_stack([np.interp(t, pos, rgb[:, c]) for c in range(3)]).astype(np.float32)


def _turbo() -> np.ndarray:
    # Polynomial fit of Google's Turbo map (A. Mikhailov, 2019), max error ~1 %.
    t = np.linspace(0.0, 1.0, LUT_SIZE)
    r = 0.13572138 + t * (4.61539260 + t * (-42.66032258 + t * (132.13108234 + t * (-152.94239396 + t * 59.28637943))))
    g = 0.09140261 + t * (2.19418839 + t * (4.84296658 + t * (-14.18503333 + t * (4.27729857 + t * 2.82956604))))
    b = 0.10667330 + t * (12.64194608 + t * (-60.58204836 + t * (110.36276771 + t * (-89.90310912 + t * 27.34824973))))
    return np.clip(np.column_stack([r, g, b]), 0.0, 1.0).astype(np.float32)


#: name -> (256, 3) table. "water" (deep blue -> cyan -> foam white) is the default for speed.
COLORMAPS: dict[str, np.ndarray] = {
    "water": _from_stops([(0.0, "#0b2e6f"), (0.35, "#1565c0"), (0.65, "#29b6f6"), (0.85, "#b3e5fc"), (1.0, "#ffffff")]),
    "viridis": _from_stops([(i / 10, h) for i, h in enumerate(
        ["#440154", "#482475", "#414487", "#355f8d", "#2a788e", "#21918c", "#22a884", "#44bf70", "#7ad151",
         "#bddf26", "#fde725"])]),
    "turbo": _turbo(),
    "coolwarm": _from_stops([(0.0, "#3b4cc0"), (0.25, "#7b9ff9"), (0.5, "#dddddd"), (0.75, "#f49a7b"),
                             (1.0, "#b40426")]),
}


def names() -> list[str]:
    return list(COLORMAPS)


def lut(name: str) -> np.ndarray:
    try:
        return COLORMAPS[name]
    except KeyError:
        raise KeyError(f"unknown colour map {name!r}; choose one of {', '.join(COLORMAPS)}") from None


def sample(name: str, t: np.ndarray | float) -> np.ndarray:
    """RGB in [0, 1] at positions t in [0, 1] (nearest table entry, as the shader's texture lookup)."""
    table = lut(name)
    idx = np.clip(np.rint(np.asarray(t, dtype=np.float64) * (LUT_SIZE - 1)), 0, LUT_SIZE - 1).astype(np.int64)
    return table[idx]


@dataclass(frozen=True)
class Quantity:
    """Something to colour by: its label, unit and default colour map."""

    name: str
    label: str
    unit: str
    colormap: str


QUANTITIES: dict[str, Quantity] = {
    "speed": Quantity("speed", "speed |v|", "m/s", "water"),
    "density": Quantity("density", "density rho", "kg/m^3", "viridis"),
    "pressure": Quantity("pressure", "pressure p", "Pa", "coolwarm"),
}


def scalar(state, quantity: str, out: np.ndarray | None = None) -> np.ndarray:
    """The per-particle value of ``quantity`` as float32 (n,), written into ``out`` if given."""
    n = state.n
    if out is None or out.shape != (n,):
        out = np.empty(n, dtype=np.float32)
    if quantity == "speed":
        v = state.v
        np.sqrt(np.einsum("ij,ij->i", v, v), out=out, casting="same_kind")
    elif quantity == "density":
        out[:] = state.rho
    elif quantity == "pressure":
        out[:] = state.p
    else:
        raise KeyError(f"unknown quantity {quantity!r}; choose one of {', '.join(QUANTITIES)}")
    return out


class AutoRange:
    """A colour range that follows the data: it widens at once and narrows slowly.

    Narrowing slowly keeps the colours from flickering when one fast particle comes and goes;
    widening at once means no particle is ever clipped for long.
    """

    def __init__(self, relax: float = 0.05):
        self.relax = relax
        self.low: float | None = None
        self.high: float | None = None

    def reset(self) -> None:
        self.low = self.high = None

    def update(self, values: np.ndarray, quantity: str) -> tuple[float, float]:
        if values.size == 0:
            return (0.0, 1.0) if self.low is None else (self.low, self.high)
        lo, hi = float(values.min()), float(values.max())
        if quantity == "speed":
            lo = 0.0  # speeds start at rest; a fixed zero makes the colours comparable over time
        if not (np.isfinite(lo) and np.isfinite(hi)):
            return (0.0, 1.0) if self.low is None else (self.low, self.high)
        if self.low is None:
            self.low, self.high = lo, hi
        else:
            self.low = lo if lo < self.low else self.low + self.relax * (lo - self.low)
            self.high = hi if hi > self.high else self.high + self.relax * (hi - self.high)
        low, high = self.low, self.high
        if high - low < 1e-9 * max(1.0, abs(high)):
            pad = max(1e-6, 0.01 * abs(high))
            low, high = low - pad, high + pad
        return low, high
