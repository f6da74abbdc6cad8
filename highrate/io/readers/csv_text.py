"""CSV files: one header row of names (units as ``name [unit]``), comma- or tab-separated
numbers."""

from __future__ import annotations

import csv
import io
import re
from typing import BinaryIO

import numpy as np

from highrate.errors import UserError
from highrate.io.readers import line_stream
from highrate.io.readers.byte_stream import decoded_chunks
from highrate.io.readers.checks import check_time_finite, positive_rate
from highrate.io.readers.line_stream import LineStream, LineTooLong
from highrate.io.readers.text_body import line_too_long
from highrate.io.readers.text_parse import TIME_NAMES, head_lines, header_has_bare_cr
from highrate.io.readers.text_source import TextLayout, TextPass
from highrate.io.units import si_factor

_UNIT_IN_NAME = re.compile(r"^(.*?)\s*[\[(]([^\])]*)[\])]\s*$")

#: Rows of a CSV file's time column its rate is taken from: the first 65536 (enough for a slope
#: to about 1e-9 of the step; held while the rate is not yet known, 2 MB for four columns).
RATE_ROWS = 1 << 16


def csv_pass(handle: BinaryIO, where: str, fs_hz: float | None) -> TextPass:
    """A pass over a CSV file's rows, its header read, its rate known and its first rows
    checked (see `read_csv`); ``handle`` is the file's bytes from its start, messages name
    ``where``."""
    stream = LineStream(decoded_chunks(handle, where))
    try:
        layout = _csv_header(stream, where)
    except LineTooLong as exc:
        handle.close()
        raise line_too_long(where, exc.lines_before + 1) from None
    except BaseException:
        handle.close()
        raise
    rows = TextPass(handle, stream, layout)
    try:
        _begin(rows, where, fs_hz)
    except BaseException:
        rows.close()
        raise
    return rows


def _begin(rows: TextPass, where: str, fs_hz: float | None) -> None:
    """Read the first rows, take the rate from them (or from ``fs_hz``) and check them."""
    names, units = rows.layout.names, rows.layout.units
    time_cols = [j for j, n in enumerate(names) if n.lower() in TIME_NAMES]
    head = rows.take(RATE_ROWS if time_cols else 1)
    if not time_cols:
        if fs_hz is None:
            raise UserError(
                f"{where}: no time column ({', '.join(TIME_NAMES[:3])}); give the sample rate "
                "(--fs HZ; fs_hz from Python)"
            )
        rows.begin(positive_rate(fs_hz, where))
        return
    col = time_cols[0]
    shown = rows.layout.headers[col] if rows.layout.headers else names[col]  # as written
    factor = si_factor(units[col], "time", f"{where}: column {shown!r}")
    for block in head:
        block[:, col] *= factor
    time = np.concatenate([block[:, col] for block in head])
    check_time_finite(time, where, 2, shown)
    rows.begin(_csv_rate(time[:RATE_ROWS], shown, where, fs_hz), (col, factor))


def _csv_rate(time: np.ndarray, name: str, where: str, fs_hz: float | None) -> float:
    """The rate of a time column (its first rows, in seconds), or the caller's that agrees."""
    if time.size < 2:
        if fs_hz is not None:
            return positive_rate(fs_hz, where)  # one row: nothing in the time to check it by
        raise UserError(f"{where}: one row only: cannot tell the sample rate from the time")
    # The least-squares slope of t against n over the longest run of rows whose steps lie
    # within a quarter of a step of the median: timestamps that jitter about the grid, or are
    # printed with few decimals, do not bias it, where the median step would (an error that
    # then adds up along the file: 78.125 us printed to 1 us is a step of 78 or 79, the median
    # 78); a gap or a repeated row ends a run, so the rate is right and the uniformity check
    # names the line of the gap.
    steps = np.diff(time)
    step_median = float(np.median(steps))
    if not step_median > 0:
        if time[-1] > time[0]:
            raise UserError(f"{where}: column {name!r} is printed with too few decimals to tell "
                            "one sample's time from the next: leave it out and give the rate "
                            "(--fs; fs_hz from Python)")
        raise UserError(f"{where}: column {name!r} does not increase")
    start, stop = _longest_run(np.abs(steps - step_median) <= 0.25 * step_median)
    run = time[start:stop + 1]  # the times of the run's steps start..stop-1
    centred = np.arange(run.size, dtype=float) - 0.5 * (run.size - 1)
    step = float(centred @ (run - run.mean()) / (centred @ centred))
    # Round a rate computed from a short decimal step (2e-4 -> 4999.99999999 -> 5000).
    fs_file = positive_rate(float(np.round(1.0 / step, 6)), f"{where}: column {name!r}")
    if fs_hz is not None:
        positive_rate(fs_hz, where)
        # The time column is printed with finite precision: agree to 1e-4, then trust fs_hz.
        if abs(fs_hz - fs_file) > 1e-4 * fs_file:
            raise UserError(
                f"{where}: sample rate given as {fs_hz:g} Hz but column {name!r} says "
                f"{fs_file:g} Hz"
            )
        fs_file = float(fs_hz)
    return fs_file


def _longest_run(flags: np.ndarray) -> tuple[int, int]:
    """(start, stop) of the longest run of True in `flags` (the first of the longest)."""
    edges = np.flatnonzero(np.diff(np.r_[0, flags.astype(np.int8), 0]))
    starts, stops = edges[::2], edges[1::2]
    longest = int(np.argmax(stops - starts))
    return int(starts[longest]), int(stops[longest])


def _csv_header(stream: LineStream, where: str) -> TextLayout:
    """The header row's columns and units; ``stream`` is left at the first data line."""
    raw = stream.fill_lines(2)
    if header_has_bare_cr(raw, 1):
        stream.normalize_line_ends()  # a CR line end in the header: every one is read as LF
        raw = stream.head
    raw, head, body_start = head_lines(raw, 1)
    header_line = head[0] if head else ""
    if not header_line.strip():
        raise UserError(f"{where}: empty file, a CSV needs a header row")
    sep = csv_separator(header_line, _first_line_after(raw, body_start))
    try:
        header = next(csv.reader(io.StringIO(header_line), delimiter=sep))
    except csv.Error as exc:  # a name beyond the csv module's field limit (128 kB)
        raise UserError(f"{where}: line 1 is no CSV header row ({exc})") from None
    if len(header) == 1 and ";" in header_line:
        raise UserError(f"{where}: line 1: columns are separated by semicolons; a CSV file "
                        "here separates them by commas or tabs (and its decimal mark is a "
                        "point)")
    names: list[str] = []
    units: list[str] = []
    headers = tuple(h.strip() for h in header)
    for raw_name in header:
        raw_name = raw_name.strip()
        m = _UNIT_IN_NAME.match(raw_name)
        name, unit = (m.group(1).strip(), m.group(2).strip()) if m else (raw_name, "")
        if raw_name.lower() in TIME_NAMES:  # "time (s)" stays recognisable as time
            name, unit = "time", "s"
        if not name:
            raise UserError(f"{where}: line 1: column {len(names) + 1} has no name")
        names.append(name)
        units.append(unit)
    if _is_number(names[0]):
        raise UserError(f"{where}: line 1 should be a header row of column names, got numbers")
    if len(set(names)) != len(names):
        raise UserError(f"{where}: line 1 names a column twice: {names}")
    _check_first_row_has_a_number(stream, body_start, where, len(names), sep)
    stream.drop(body_start)
    return TextLayout(where=where, names=names, units=units, first_line=2, sep=sep,
                      missing_as_nan=True, headers=headers)


def csv_separator(header_line: str, first_row: str = "") -> str:
    """The columns' separator of a CSV file: a tab where the header row has tabs and either
    no comma or a first data row with tabs (a tab-separated export whose names hold commas),
    else a comma."""
    if "\t" in header_line and ("," not in header_line or "\t" in first_row):
        return "\t"
    return ","


def _first_line_after(raw: bytes, start: int) -> str:
    """The first line from byte `start` (decoded as far as the bytes read go)."""
    return raw[start:start + 4096].split(b"\n", 1)[0].decode("utf-8", errors="replace")


def _check_first_row_has_a_number(stream: LineStream, start: int, where: str,
                                  ncol: int, sep: str = ",") -> None:
    """A text that is no recording (a licence, a README) fails here, not as a damaged CSV.

    A row of words with one per column is more likely a units row, and the message says so.
    The first row is looked for past leading white space up to `line_stream.MAX_LINE_BYTES`
    (beyond, the parse names the empty line).
    """
    window = 4096  # decoded, so that Unicode spaces are skipped as str.lstrip skips them
    while True:
        raw = stream.fill_bytes(start + window)
        head = raw[start : start + window].decode("utf-8", errors="replace")
        kept = head.lstrip()
        whole = stream.at_end and start + window >= len(raw)
        if kept or whole or window > line_stream.MAX_LINE_BYTES:
            break
        window *= 16
    first = kept.partition("\n")[0]
    cells = [c.strip() for c in first.split(sep)]
    if sep == "\t" and any("," in c and _is_number(c.replace(",", ".")) for c in cells):
        line = 2 + head[: len(head) - len(kept)].count("\n")
        raise UserError(f"{where}: line {line} writes its numbers with decimal commas "
                        f"({first.strip()[:40]!r}); the reader takes a decimal point")
    if first.strip() and not any(c == "" or _is_number(c) for c in cells):  # "" is missing
        line = 2 + head[: len(head) - len(kept)].count("\n")
        if len(cells) == ncol > 1:
            raise UserError(
                f"{where}: line {line} holds no number ({first.strip()[:40]!r}): a units row? "
                "put each unit in the header row as 'name [unit]'"
            )
        raise UserError(
            f"{where}: line {line} holds no number ({first.strip()[:40]!r}): this does not look "
            "like a recording (a header row of column names, then rows of numbers)"
        )


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
