"""Measured or synthetic records: CSV files of time and displacement, units in the column names.

A record has a time column ``t_s`` and one displacement column whose name carries the unit as
its last token (``_m``, ``_mm``, ``_um``, ``_nm``) and, optionally, the lateral axis as a token
(``tip_x_um``, ``position_um``, ``tip_y_m``); a step record also has ``voltage_V``. Inside phrod
everything is SI; the units exist only in the files.
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from .io import atomic_write_text

__all__ = ["MIN_SAMPLES", "Record", "read_record", "trim_record", "write_record"]

MIN_SAMPLES = 10
_UNIT_SCALE = {"m": 1.0, "mm": 1e-3, "um": 1e-6, "nm": 1e-9}
_DISPLACEMENT = re.compile(r"^(?P<stem>[A-Za-z0-9_]*?)_?(?P<unit>m|mm|um|nm)$")


@dataclass
class Record:
    """One record, SI units.

    Attributes:
        time: s, shape (T,), strictly increasing.
        displacement: m, shape (T,).
        axis: ``"x"`` or ``"y"``: the lateral axis named by the column (``"x"`` when unnamed).
        column: the displacement column's name in the file.
        voltage: V, shape (T,), or None when the file has no ``voltage_V`` column.
        source: where it came from (file name), for messages and reports.
    """

    time: np.ndarray
    displacement: np.ndarray
    axis: str = "x"
    column: str = "position_m"
    voltage: Optional[np.ndarray] = None
    source: str = "<memory>"

    def __post_init__(self) -> None:
        self.time = np.asarray(self.time, dtype=float)
        self.displacement = np.asarray(self.displacement, dtype=float)
        if self.voltage is not None:
            self.voltage = np.asarray(self.voltage, dtype=float)
        check_record(self)

    @property
    def sample_rate_hz(self) -> float:
        return (len(self.time) - 1) / float(self.time[-1] - self.time[0])


def check_record(record: Record) -> None:
    """Raise ValueError naming the file and the first bad sample."""
    where = record.source
    if record.time.ndim != 1 or record.time.shape != record.displacement.shape:
        raise ValueError(f"{where}: time and displacement must be 1-D of the same length, got "
                         f"{record.time.shape} and {record.displacement.shape}")
    if len(record.time) < MIN_SAMPLES:
        raise ValueError(f"{where}: {len(record.time)} samples is too few: need at least "
                         f"{MIN_SAMPLES}")
    for name, values in (("time", record.time), ("displacement", record.displacement),
                         ("voltage", record.voltage)):
        if values is None:
            continue
        if values.shape != record.time.shape:
            raise ValueError(f"{where}: {name} has shape {values.shape}, expected "
                             f"{record.time.shape}")
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            raise ValueError(f"{where}: {name} sample {bad[0]} is {values[bad[0]]}: every "
                             "value must be finite")
    steps = np.diff(record.time)
    bad = np.flatnonzero(steps <= 0)
    if bad.size:
        k = bad[0] + 1
        raise ValueError(f"{where}: time must increase strictly, but t[{k}] = "
                         f"{record.time[k]:g} s follows t[{k - 1}] = {record.time[k - 1]:g} s")
    if record.axis not in ("x", "y"):
        raise ValueError(f"{where}: axis = {record.axis!r} is invalid: must be 'x' or 'y'")


def _parse_displacement_column(name: str, source: str):
    match = _DISPLACEMENT.match(name)
    if not match:
        raise ValueError(f"{source}: column {name!r} names no unit: a displacement column must "
                         "end in _m, _mm, _um or _nm (for example tip_x_um)")
    tokens = match.group("stem").split("_")
    axes = [token for token in tokens if token in ("x", "y")]
    return _UNIT_SCALE[match.group("unit")], (axes[-1] if axes else "x")


def read_record(path) -> Record:
    """Read a record CSV (see the module's docstring). Raises ValueError with the file name."""
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise ValueError(f"{source}: cannot be read: {error.strerror}") from error
    rows = [row for row in csv.reader(io.StringIO(text)) if row and not row[0].startswith("#")]
    if not rows:
        raise ValueError(f"{source}: the file is empty")
    header = [name.strip() for name in rows[0]]
    if "t_s" not in header:
        raise ValueError(f"{source}: no time column 't_s' (columns: {', '.join(header)})")
    candidates = [name for name in header if name not in ("t_s", "voltage_V")]
    if len(candidates) != 1:
        raise ValueError(f"{source}: expected exactly one displacement column besides t_s and "
                         f"voltage_V, found {candidates}")
    scale, axis = _parse_displacement_column(candidates[0], source)
    try:
        data = np.array([[float(value) for value in row] for row in rows[1:]], dtype=float)
    except ValueError as error:
        raise ValueError(f"{source}: a value is not a number ({error})") from error
    if data.ndim != 2 or data.shape[0] == 0 or data.shape[1] != len(header):
        raise ValueError(f"{source}: every row must have {len(header)} values")
    column = {name: data[:, index] for index, name in enumerate(header)}
    return Record(time=column["t_s"], displacement=column[candidates[0]] * scale, axis=axis,
                  column=candidates[0], voltage=column.get("voltage_V"), source=source)


def write_record(path, record: Record, *, unit: str = "um", name: str = "tip") -> Path:
    """Write ``record`` as CSV (atomically) with the displacement in ``unit``."""
    if unit not in _UNIT_SCALE:
        raise ValueError(f"unit = {unit!r} is invalid: use one of {sorted(_UNIT_SCALE)}")
    column = f"{name}_{record.axis}_{unit}"
    header = ["t_s", column] + (["voltage_V"] if record.voltage is not None else [])
    lines = [",".join(header)]
    values = record.displacement / _UNIT_SCALE[unit]
    for k in range(len(record.time)):
        row = [repr(float(record.time[k])), repr(float(values[k]))]
        if record.voltage is not None:
            row.append(repr(float(record.voltage[k])))
        lines.append(",".join(row))
    return atomic_write_text(path, "\n".join(lines) + "\n")


def trim_record(record: Record, start: float) -> Record:
    """The part of ``record`` from time ``start`` (s) on, e.g. from the release instant.

    Raises ValueError when ``start`` lies outside the record or leaves too few samples."""
    if not math.isfinite(start) or not (record.time[0] <= start <= record.time[-1]):
        raise ValueError(f"{record.source}: release time {start!r} s is invalid: must lie in "
                         f"[{record.time[0]:g}, {record.time[-1]:g}] s, the record's span")
    keep = record.time >= start
    return Record(time=record.time[keep], displacement=record.displacement[keep],
                  axis=record.axis, column=record.column,
                  voltage=None if record.voltage is None else record.voltage[keep],
                  source=record.source)


def nrmse(measured: np.ndarray, simulated: np.ndarray) -> float:
    """Root-mean-square error normalised by the measured signal's range."""
    span = float(np.max(measured) - np.min(measured))
    if span == 0.0 or not math.isfinite(span):
        raise ValueError("the measured signal is constant: NRMSE is undefined")
    return float(np.sqrt(np.mean((measured - simulated) ** 2)) / span)
