"""Probe and gauge series of a run folder: ``probes.csv``, ``gauges.csv`` (and the HDF5 file's groups).

Each file has one header line, then one row per sampled step::

    time_s,step,wall_p1_pressure_Pa,wall_p1_velocity_x_m/s,wall_p1_velocity_y_m/s,...
    0.0,0,1962.25,0.0,0.0
    0.0102,21,1958.7,,                     <- an empty cell: that sensor was not due at this step

Columns are ``NAME_QUANTITY[_AXIS]_UNIT`` (gauges: ``NAME_level_m``); values are the raw samples
(sphfluid/probes.py: Shepard interpolation, NaN written as ``nan`` where the point is not in the fluid),
floats written with Python's shortest round-trip repr. Every row is flushed when it is written, so a
killed run keeps every row up to its last step. A resumed run first drops the rows after its
checkpoint's step (they are sampled again), so the series has each step once.

When the run writes HDF5 (``particles.h5``), the series also go in there, under ``/probes/NAME`` and
``/gauges/NAME``: ``time`` (s), ``step`` and one dataset per quantity (``pressure`` (T,), ``velocity``
(T, dim), ``level`` (T,)), each with a ``unit`` attribute, and the sensor's ``point`` (or ``start``
and ``end``) as attributes; only the steps at which that sensor was due are in its group.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ..probes import SensorSet
from .formats import OutputError, atomic_file, os_reason

PROBES_FILE = "probes.csv"
GAUGES_FILE = "gauges.csv"


def _cell(v) -> str:
    if v is None:
        return ""
    v = float(v)
    return "nan" if math.isnan(v) else repr(v)


class SeriesFile:
    """One CSV series, appended a row at a time and flushed."""

    def __init__(self, path: Path, columns: list[str]):
        self.path = Path(path)
        self.header = ["time_s", "step", *columns]
        self._fh = None

    def open(self, keep_until_step: int | None = None) -> None:
        """A new file (``keep_until_step`` None), or the existing one with the rows of steps
        <= ``keep_until_step`` kept (a resumed run; a file with another header starts again)."""
        rows: list[list[str]] = []
        if keep_until_step is not None and self.path.is_file():
            try:
                with open(self.path, newline="", encoding="utf-8") as fh:
                    reader = csv.reader(fh)
                    if next(reader, None) == self.header:
                        for row in reader:
                            # a row cut short by a kill mid-write is dropped; so are rows past the checkpoint
                            if len(row) == len(self.header) and int(row[1]) <= keep_until_step:
                                rows.append(row)
            except (OSError, ValueError):
                rows = []
        with atomic_file(self.path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(self.header)
            w.writerows(rows)
        try:
            self._fh = open(self.path, "a", newline="", encoding="utf-8")
        except OSError as exc:
            raise OutputError(self.path, os_reason(exc)) from exc
        self._writer = csv.writer(self._fh)

    def append(self, time: float, step: int, values: list) -> None:
        try:
            self._writer.writerow([repr(float(time)), str(int(step)), *(_cell(v) for v in values)])
            self._fh.flush()
        except OSError as exc:
            raise OutputError(self.path, os_reason(exc)) from exc

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def read_series(path: str | Path) -> tuple[list[str], np.ndarray]:
    """(header, values) of a series file: an (rows, columns) float array, NaN for empty cells too."""
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = [[float(c) if c else math.nan for c in row] for row in reader]
    return header, np.array(rows, dtype=np.float64).reshape(-1, len(header))


class RunSensors:
    """A run's sensors and their files: sample after every step, write the due rows."""

    def __init__(self, sensors: SensorSet, folder: Path):
        self.sensors = sensors
        self.folder = Path(folder)
        self.probes = (SeriesFile(self.folder / PROBES_FILE, [c.header for c in sensors.probe_columns])
                       if sensors.probes else None)
        self.gauges = (SeriesFile(self.folder / GAUGES_FILE, [c.header for c in sensors.gauge_columns])
                       if sensors.gauges else None)

    @classmethod
    def for_run(cls, sim, folder: Path, resume_step: int | None = None) -> "RunSensors | None":
        """The scene's sensors with their files opened (None if it has none); ``resume_step``: the
        checkpoint's step, whose later rows are dropped."""
        sensors = SensorSet.from_scene(sim.scene)
        if sensors is None:
            return None
        rs = cls(sensors, folder)
        for f in (rs.probes, rs.gauges):
            if f is not None:
                f.open(resume_step)
        return rs

    def sample(self, sim, prev_time: float | None) -> None:
        prow, grow = self.sensors.sample(sim, prev_time)
        if prow is not None and self.probes is not None:
            self.probes.append(sim.state.time, sim.state.step, prow)
        if grow is not None and self.gauges is not None:
            self.gauges.append(sim.state.time, sim.state.step, grow)

    def close(self) -> None:
        for f in (self.probes, self.gauges):
            if f is not None:
                f.close()

    def write_hdf5(self, h5file) -> None:
        """Put the series (read back from the CSV files, their one record) into an open HDF5 file."""
        s = self.sensors
        for group, f, entries, columns in (("probes", self.probes, s.probes, s.probe_columns),
                                           ("gauges", self.gauges, s.gauges, s.gauge_columns)):
            if f is None:
                continue
            if group in h5file:
                del h5file[group]
            g = h5file.create_group(group)
            with open(f.path, newline="", encoding="utf-8") as fh:
                reader = csv.reader(fh)
                next(reader)
                raw = [row for row in reader]
            for entry in entries:
                name = entry["name"]
                cols = [k for k, c in enumerate(columns) if c.sensor == name]
                # a due sensor writes every one of its cells (NaN as "nan"); empty cells: not due
                due = [row for row in raw if any(row[2 + k] != "" for k in cols)]
                sg = g.create_group(name)
                for key in ("point", "start", "end"):
                    if key in entry:
                        sg.attrs[key] = np.asarray(entry[key], dtype=np.float64)
                if "rate" in entry:
                    sg.attrs["rate_Hz"] = float(entry["rate"])
                if "every" in entry:
                    sg.attrs["every_steps"] = int(entry["every"])
                sg.create_dataset("time", data=np.array([float(r[0]) for r in due], dtype=np.float64))
                sg["time"].attrs["unit"] = "s"
                sg.create_dataset("step", data=np.array([int(r[1]) for r in due], dtype=np.int64))
                for q in dict.fromkeys(columns[k].quantity for k in cols):
                    qc = [k for k in cols if columns[k].quantity == q]
                    vals = np.array([[float(r[2 + k]) for k in qc] for r in due], dtype=np.float64).reshape(-1, len(qc))
                    ds = sg.create_dataset(q, data=vals if columns[qc[0]].component >= 0 else vals[:, 0])
                    ds.attrs["unit"] = columns[qc[0]].unit
