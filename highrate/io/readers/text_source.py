"""Passes over a text recording (DROPBEAR or CSV). A pass (`TextPass`) reads the header, the first
rows (for the rate and the start time), then every row, in arrays checked piece by piece;
`TextReader` gives a new pass for each read of a file, and refuses a second read of a pipe.

The time columns are checked on every piece against the column's first value and the global
sample index, so a time column that leaves the grid is named at its line wherever that falls.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import BinaryIO

import numpy as np

from highrate.errors import UserError
from highrate.io.readers.checks import check_time_column, check_time_finite
from highrate.io.readers.line_stream import LineStream
from highrate.io.readers.text_body import body_rows
from highrate.io.readers.text_parse import TIME_NAMES


@dataclass(frozen=True)
class TextLayout:
    """What the header of a text recording says: its columns and where its data start.

    Parameters
    ----------
    where
        The file, for messages.
    names, units
        Every column's name and unit as the header gives them, in the file's order (time
        columns included).
    first_line
        The file's line number of the first data line.
    sep
        The separator of the fields (None: white space).
    missing_as_nan
        Whether an empty cell or ``nan`` is a missing sample (CSV) or an error (DROPBEAR).
    headers
        Every column's header text as written (``time_s``, ``acceleration [m/s^2]``), for
        messages; empty when the file has none of its own.
    """

    where: str
    names: list[str]
    units: list[str]
    first_line: int
    sep: str | None
    missing_as_nan: bool
    headers: tuple[str, ...] = ()


def unit_name(unit: str) -> str:
    """DROPBEAR writes ``Voltage (unscaled)`` and ``Sec``; normalise to ``V`` and ``s``."""
    low = unit.lower()
    if low.startswith("voltage") or low == "v":
        return "V"
    if low in ("sec", "s", "seconds"):
        return "s"
    return unit


class TextPass:
    """One pass over the rows of a text recording, from its first data line.

    `take` reads the first rows (as many as the format needs to know its rate); `begin` then
    checks them with the rate and names the channels; `arrays` gives every row once, in arrays
    of all columns (the first rows first), each checked as the whole-file reader checks the
    whole column. `close` closes the file.
    """

    def __init__(self, handle: BinaryIO, stream: LineStream, layout: TextLayout) -> None:
        self._handle = handle
        self.layout = layout
        self._rows = body_rows(stream, layout.first_line, len(layout.names), layout.where,
                               layout.sep, layout.missing_as_nan)
        self._head: list[np.ndarray] = []
        self.time_columns = [j for j, n in enumerate(layout.names) if n.lower() in TIME_NAMES]
        self.columns = {n: j for j, n in enumerate(layout.names) if j not in self.time_columns}
        self.units = {n: unit_name(layout.units[j]) for n, j in self.columns.items()}
        self.fs_hz = 0.0
        self.t0_s = 0.0
        self.rows = 0  # rows checked so far
        self._scale: tuple[int, float] | None = None
        self._t0: dict[int, float] = {}
        self._last: dict[int, float] = {}  # each time column's value on the last row checked

    def take(self, rows: int) -> list[np.ndarray]:
        """The first arrays of rows, at least ``rows`` of them unless the file has fewer."""
        while sum(len(a) for a in self._head) < rows:
            block = next(self._rows, None)
            if block is None:
                break
            self._head.append(block)
        return self._head

    def begin(self, fs_hz: float, scale: tuple[int, float] | None = None) -> None:
        """Check the first rows at the rate ``fs_hz``; ``scale`` = (column, factor) converts a
        time column to seconds in every row (the first rows are already converted)."""
        self.fs_hz = fs_hz
        self._scale = scale
        for block in self._head:
            self._check(block)
        if not self.columns:
            raise UserError(f"{self.layout.where}: no signal columns besides time")
        last = self.time_columns[-1] if self.time_columns else None
        self.t0_s = self._t0[last] if last is not None else 0.0

    def _check(self, block: np.ndarray) -> None:
        where = self.layout.where
        names = self.layout.headers or self.layout.names  # as the header writes them
        line = self.layout.first_line + self.rows
        for j in self.time_columns:
            time = np.ascontiguousarray(block[:, j])
            check_time_finite(time, where, line, names[j])
            t0 = self._t0.setdefault(j, float(time[0]))
            check_time_column(time, self.fs_hz, where, line, names[j], t0=t0,
                              offset=self.rows, before=self._last.get(j))
            if time.size:
                self._last[j] = float(time[-1])
        self.rows += len(block)

    def arrays(self) -> Iterator[np.ndarray]:
        """Every row once, in arrays of all columns, checked (the first rows first)."""
        try:
            while self._head:
                yield self._head.pop(0)
            for block in self._rows:
                if self._scale is not None:
                    block[:, self._scale[0]] *= self._scale[1]
                self._check(block)
                yield block
        finally:
            self.close()

    def close(self) -> None:
        """Close the file (a pass read to its end closes it by itself)."""
        self._head = []
        self._rows.close()
        self._handle.close()


class TextReader:
    """The passes over a text recording: the one its opening made, then (for a file, not a pipe)
    a new pass for each further read, which must find the file as the first pass found it."""

    def __init__(self, first: TextPass, reopen: Callable[[], TextPass] | None) -> None:
        self._first: TextPass | None = first
        self._reopen = reopen
        self._seen = _summary(first)
        self._open: list[TextPass] = [first]  # passes that hold the file open

    def chunks(self, names: list[str], size: int) -> Iterator[dict[str, np.ndarray]]:
        """Channel name -> samples, one piece of the file at a time."""
        del size  # a piece is what the text gives; `RecordingSource.blocks` cuts it to size
        rows = self._first or self._next_pass()
        self._first = None
        columns = {name: rows.columns[name] for name in names}
        try:
            for block in rows.arrays():
                yield {name: np.ascontiguousarray(block[:, j]) for name, j in columns.items()}
        finally:
            if rows in self._open:  # not yet closed by `close`
                self._open.remove(rows)

    def _next_pass(self) -> TextPass:
        where = self._seen[0]
        if self._reopen is None:
            raise UserError(f"{where}: a pipe can be read once, and this one has been read")
        rows = self._reopen()
        if _summary(rows) != self._seen:
            rows.close()
            raise UserError(f"{where}: the file has changed since it was opened (its header "
                            "or first rows differ)")
        self._open.append(rows)
        return rows

    def close(self) -> None:
        """Close the file of every pass still open (blocks being read end there)."""
        for rows in self._open:
            rows.close()
        self._open = []
        self._first = None


def _summary(rows: TextPass) -> tuple:
    return (rows.layout.where, rows.fs_hz, rows.t0_s, tuple(rows.columns),
            tuple(rows.units.items()))
