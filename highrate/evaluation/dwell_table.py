"""Measured first-mode frequency per dwell of a recording: the table `highrate calibrate` fits.

For each recording: dwells from the position transducer (`detect_dwells_reference`), the mean
transducer reading over each dwell, and the first-mode frequency from the Hann-window FFT peak
of the acceleration over the dwell (`dwell_reference_frequency_hz`; offline, a measurement).
Volts stay volts (``pinloc_v``; the calibration fits m per V); metres stay metres
(``position_m``).
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from highrate.errors import UserError
from highrate.evaluation import (
    MIN_SEARCH_HZ,
    detect_dwells_reference,
    reference_frequencies_hz,
)
from highrate.io.readers import TimeSeries
from highrate.io.recording import (
    ACCELERATION_CHANNELS,
    POSITION_CHANNELS,
    pick_channel,
    transducer_reading,
)


@dataclass(frozen=True)
class DwellRow:
    """One dwell of one recording."""

    trial: str
    dwell_index: int
    start_s: float
    stop_s: float
    reading: float  # mean transducer reading over the dwell (V or m: `transducer_reading`)
    frequency_hz: float


def measure_dwells(
    series: TimeSeries,
    trial: str,
    acceleration_channel: str | None = None,
    position_channel: str | None = None,
    min_search_hz: float = MIN_SEARCH_HZ,
) -> tuple[str, list[DwellRow], int]:
    """The dwells of one recording: (reading column name, rows, dwells the position shows).

    A dwell whose acceleration has no spectral peak (a channel that reads zeros) has no
    frequency and no row; the count says how many the position channel showed.
    """
    acc = pick_channel(series, acceleration_channel, ACCELERATION_CHANNELS, "acceleration",
                       "--channel")
    pos = pick_channel(series, position_channel, POSITION_CHANNELS, "position",
                       "--position-channel")
    column, factor = transducer_reading(series, pos)
    position = series.channel(pos) * factor
    dwells = detect_dwells_reference(position, series.fs_hz)
    freqs = reference_frequencies_hz(series.channel(acc), dwells, min_search_hz=min_search_hz)
    rows = [
        DwellRow(trial, d.index, d.start_s, d.stop_s, float(d.level), float(f))
        for d, f in zip(dwells, freqs, strict=True)
        if np.isfinite(f)  # a dwell whose acceleration has no spectral peak has no f1
    ]
    return column, rows, len(dwells)


def dwell_table_csv(column: str, rows: list[DwellRow]) -> str:
    """The CSV text: trial, dwell_index, start_s, stop_s, <column>, frequency_hz."""
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")  # quotes a trial name with a comma
    writer.writerow(["trial", "dwell_index", "start_s", "stop_s", column, "frequency_hz"])
    for r in rows:
        writer.writerow([r.trial, r.dwell_index, f"{r.start_s:.4f}", f"{r.stop_s:.4f}",
                         f"{r.reading:.6g}", f"{r.frequency_hz:.4f}"])
    return text.getvalue()


def trial_name(path: str | Path) -> str:
    """A recording's name for the table: its file name without .txt/.csv/.h5 (and .gz)."""
    name = Path(path).name
    for suffix in (".gz", ".txt", ".csv", ".h5", ".hdf5"):
        name = name.removesuffix(suffix)
    return name


def trial_names(paths: list[str]) -> list[str]:
    """One distinct name per recording: `trial_name`, else the file name, else the path.

    ``sim.csv`` and ``sim.h5`` would both be trial ``sim``, and `highrate calibrate --trials`
    could not tell them apart. The same file given twice is refused: its dwells would count
    twice in a calibration, as independent points.
    """
    seen = {}
    for path in paths:
        key = Path(path).resolve()
        if key in seen:
            raise UserError(f"{path}: given twice (as {seen[key]!r} too): its dwells would "
                            "count twice")
        seen[key] = path
    levels = (trial_name, lambda p: Path(p).name, str)
    names = []
    for path in paths:
        for level in levels:
            name = level(path)
            if [level(other) for other in paths].count(name) == 1:
                break
        names.append(name)
    return names
