"""DROPBEAR text files: 9 header lines (rate on line 4, names on 6, units on 7), tab-separated."""

from __future__ import annotations

import math
import re
from typing import BinaryIO

from highrate.errors import UserError
from highrate.io.readers.byte_stream import decoded_chunks
from highrate.io.readers.checks import check_caller_rate, positive_rate
from highrate.io.readers.line_stream import LineStream, LineTooLong
from highrate.io.readers.text_body import line_too_long
from highrate.io.readers.text_parse import head_lines, header_has_bare_cr
from highrate.io.readers.text_source import TextLayout, TextPass

DROPBEAR_HEADER_LINES = 9
DROPBEAR_RATE = re.compile(r"^\s*Sampling Frequency\s*-\s*(\S+)\s*$")


def dropbear_pass(handle: BinaryIO, where: str, fs_hz: float | None) -> TextPass:
    """A pass over a DROPBEAR file's rows, its header read and its first rows checked (see
    `read_dropbear`); ``handle`` is the file's bytes from its start, messages name ``where``."""
    stream = LineStream(decoded_chunks(handle, where))
    try:
        layout, fs_file = _dropbear_header(stream, where, fs_hz)
    except LineTooLong as exc:
        handle.close()
        raise line_too_long(where, exc.lines_before + 1) from None
    except BaseException:
        handle.close()
        raise
    rows = TextPass(handle, stream, layout)
    try:
        rows.take(1)
        rows.begin(fs_file)
    except BaseException:
        rows.close()
        raise
    return rows


def _dropbear_header(stream: LineStream, where: str,
                     fs_hz: float | None) -> tuple[TextLayout, float]:
    """The header's columns, units and rate; ``stream`` is left at the first data line."""
    # the head holds the 9 header lines, the first data row and one line more
    raw = stream.fill_lines(DROPBEAR_HEADER_LINES + 2)
    if header_has_bare_cr(raw, DROPBEAR_HEADER_LINES):
        stream.normalize_line_ends()  # CR line ends in the header: every line end is read as LF
        raw = stream.head
    raw, lines, body_start = head_lines(raw, DROPBEAR_HEADER_LINES)
    if len(lines) < DROPBEAR_HEADER_LINES:
        raise UserError(f"{where}: only {len(lines)} lines, a DROPBEAR header has 9 (truncated?)")
    match = DROPBEAR_RATE.match(lines[3])
    if not match:
        raise UserError(
            f"{where}: line 4 should read 'Sampling Frequency - <Hz>', got {lines[3]!r}"
        )
    try:
        fs_file = float(match.group(1))
    except ValueError:
        raise UserError(
            f"{where}: line 4: sample rate {match.group(1)!r} is not a number"
        ) from None
    fs_file = positive_rate(fs_file, f"{where}: line 4")
    check_caller_rate(fs_file, fs_hz, where)
    names = [n.strip() for n in lines[5].split("\t") if n.strip()]
    if not names:
        raise UserError(f"{where}: line 6 should name the columns (tab-separated); it is empty")
    if len(set(names)) != len(names):
        raise UserError(f"{where}: line 6 names a column twice: {names}")
    unit_fields = [u.strip() for u in lines[6].split("\t")]
    units_raw = (unit_fields + [""] * len(names))[: len(names)]
    _, with_first_row, _ = head_lines(raw, DROPBEAR_HEADER_LINES + 1)
    header = _header_length(with_first_row, len(names))
    if header < DROPBEAR_HEADER_LINES:
        # lines 8-9 are junk by the format; a full row of numbers there is data of a file
        # written with a shorter header, and skipping it would lose samples without a word
        raw, _, body_start = head_lines(raw, header)
    stream.drop(body_start)
    layout = TextLayout(where=where, names=names, units=units_raw, first_line=header + 1,
                        sep=None, missing_as_nan=False)
    return layout, fs_file


def _is_data_row(line: str, columns: int) -> bool:
    """A tab-separated row of ``columns`` finite numbers (trailing tabs and blanks allowed, as
    the data parser allows them); no header line of the format is one."""
    fields = line.rstrip("\t \r").split("\t")
    if len(fields) != columns:
        return False
    try:
        values = [float(f) for f in fields]
    except ValueError:
        return False
    return all(math.isfinite(v) for v in values)


def _header_length(lines: list[str], columns: int) -> int:
    """7, 8 or 9: the lines before the first data row. The format's 9, unless line 8 or 9 and
    the line after it are both data rows (a junk line of numbers alone is still junk)."""
    for index in (7, 8):
        if index + 1 < len(lines) and all(_is_data_row(lines[i], columns)
                                          for i in (index, index + 1)):
            return index
    return DROPBEAR_HEADER_LINES
