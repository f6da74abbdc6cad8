"""`read_time_series`: the reader a recording needs, told by its first bytes (not its name)."""

from __future__ import annotations

import io
import os
import stat
from pathlib import Path

from highrate.errors import UserError
from highrate.io.readers.byte_stream import Replay, open_bytes
from highrate.io.readers.csv_text import csv_pass
from highrate.io.readers.dropbear import DROPBEAR_RATE, dropbear_pass
from highrate.io.readers.hdf5 import Hdf5Recording
from highrate.io.readers.raw import (
    HDF5_MAGIC,
    head_bytes,
    read_full,
    read_head_bytes,
    read_stream_bytes,
)
from highrate.io.readers.series import TimeSeries
from highrate.io.readers.source import RecordingSource
from highrate.io.readers.text_source import TextPass, TextReader


def _looks_binary(head: bytes) -> bool:
    """More than 5 % control bytes (other than tab, CR, LF, form feed).

    Bytes that are not UTF-8 do not count: DROPBEAR files begin with a Windows path that LabVIEW
    may write in Windows-1252 (and the decoding of text replaces such bytes).
    """
    if not head:
        return False
    control = sum(1 for b in head if b < 32 and b not in (9, 10, 12, 13))
    return control > 0.05 * len(head)


def _is_hdf5(path: Path) -> bool:
    with open(path, "rb") as handle:
        return handle.read(8) == HDF5_MAGIC


def detect_format(path: str | Path) -> str:
    """``"hdf5"``, ``"dropbear"`` or ``"csv"``, from the file's first bytes (not its name)."""
    path = Path(path)
    if _is_hdf5(path):
        return "hdf5"
    return _text_format(read_head_bytes(path), path)


def _text_format(raw: bytes, path: str | Path) -> str:
    """``"dropbear"`` or ``"csv"`` from the first (decoded) bytes of a file that is not HDF5."""
    if b"\x00" in raw or _looks_binary(raw):
        raise UserError(
            f"{path}: not a recording highrate reads (a DROPBEAR text file, a CSV file with a "
            "header row, or an HDF5 time-series file): it is binary"
        )
    text = raw.decode("utf-8-sig", errors="replace").splitlines()
    if len(text) >= 4 and DROPBEAR_RATE.match(text[3]):
        return "dropbear"
    # A DROPBEAR file whose rate line is damaged still has tab-separated names on line 6 and
    # "Voltage (unscaled)"/"Sec" units on line 7: read it as such, so the error names line 4.
    if len(text) >= 7 and "\t" in text[5] and ("Voltage" in text[6] or "Sec" in text[6]):
        return "dropbear"
    # The rate line elsewhere near the top: a DROPBEAR header with lines added or removed above
    # it. Read as CSV it would fail on the path in line 1; say what the format needs instead.
    for number, line in enumerate(text[:12], start=1):
        if DROPBEAR_RATE.match(line):
            raise UserError(
                f"{path}: a DROPBEAR header has 'Sampling Frequency - <Hz>' on line 4, this file "
                f"has it on line {number}: the header must be 9 lines (rate on 4, column names "
                "on 6, units on 7)"
            )
    return "csv"


def read_time_series(path: str | Path, fs_hz: float | None = None) -> TimeSeries:
    """Read a DROPBEAR text file, a CSV file or an HDF5 time-series file (format detected), all
    of it: every channel's blocks (`open_time_series`) joined.

    Parameters
    ----------
    path
        The file; DROPBEAR and CSV files may be gzip-compressed. It may be a pipe
        (``/dev/stdin``, ``<(cat f.txt)``).
    fs_hz
        Sample rate. Needed for a CSV file without a time column; for other files, when given,
        it must agree with the file (a mismatch is an error, never silently overridden).

    Returns
    -------
    TimeSeries
        Its channels are held whole: a recording whose channels would take more than half of
        this machine's memory is refused (`RecordingSource.read`).
    """
    with open_time_series(path, fs_hz) as source:
        return source.read()


def open_time_series(path: str | Path, fs_hz: float | None = None) -> RecordingSource:
    """Open a DROPBEAR text file, a CSV file or an HDF5 time-series file (format detected) to
    read it in blocks.

    Only the head is read: the header, and the first rows of a text file (its start time; for a
    CSV file with a time column, its first `csv_text.RATE_ROWS` rows, the rate's). The file's
    other bytes are read block by block by `RecordingSource.blocks`, with the checks and
    messages of `read_time_series`, so memory stays flat however long the file is.

    Parameters
    ----------
    path
        The file; DROPBEAR and CSV files may be gzip-compressed. It may be a pipe (``/dev/stdin``,
        ``<(cat f.txt)``), which can be read once; an HDF5 file on a pipe is read into memory
        (HDF5 needs to seek).
    fs_hz
        Sample rate, as for `read_time_series`.

    Returns
    -------
    RecordingSource
        Close it (or use it in a ``with`` block) when done: it holds the file open.
    """
    return open_as(path, None, fs_hz)


def open_as(path: str | Path, kind: str | None, fs_hz: float | None) -> RecordingSource:
    """`open_time_series` of a file read as ``kind`` (``"hdf5"``, ``"dropbear"``, ``"csv"``),
    or as its first bytes say when ``kind`` is None."""
    path = Path(path)
    where = str(path)
    if not path.exists():
        raise UserError(f"{path}: no such file")
    mode = os.stat(path).st_mode
    if stat.S_ISDIR(mode):
        raise UserError(f"{path}: is a directory, not a time-series file")
    if stat.S_ISREG(mode):
        kind = kind or detect_format(path)  # from the head only: the reader reads it again
        if kind == "hdf5":
            return _hdf5_source(Hdf5Recording(path, where, fs_hz), where)

        def reopen() -> TextPass:
            return _TEXT_PASSES[kind](open_bytes(path), where, fs_hz)

        return _text_source(reopen(), reopen)
    # a pipe or a character device: read once, its head kept to tell the format
    stream = Replay(open_bytes(path))
    try:
        if kind is None:
            magic = read_full(stream.read, len(HDF5_MAGIC))  # a pipe gives what has come
            stream.rewind()
            kind = "hdf5" if magic == HDF5_MAGIC else _text_format(head_bytes(stream, path),
                                                                   path)
        stream.finish()
        if kind == "hdf5":
            content = read_stream_bytes(stream, path)
            stream.close()
            return _hdf5_source(Hdf5Recording(io.BytesIO(content), where, fs_hz), where)
        return _text_source(_TEXT_PASSES[kind](stream, where, fs_hz), None)  # type: ignore[arg-type]
    except BaseException:
        stream.close()
        raise


_TEXT_PASSES = {"dropbear": dropbear_pass, "csv": csv_pass}


def _text_source(rows: TextPass, reopen) -> RecordingSource:
    try:
        return RecordingSource(rows.layout.where, rows.fs_hz, tuple(rows.columns), rows.units,
                               rows.t0_s, None, TextReader(rows, reopen))
    except BaseException:
        rows.close()
        raise


def _hdf5_source(recording: Hdf5Recording, where: str) -> RecordingSource:
    if recording.samples == 0:
        recording.close()
        raise UserError(f"{where}: the recording has no samples")
    return RecordingSource(where, recording.fs_hz, tuple(recording.units), recording.units, 0.0,
                           recording.samples, recording)


def read_dropbear(path: str | Path, fs_hz: float | None = None) -> TimeSeries:
    """Read a DROPBEAR text file (tab-separated, 9 header lines), plain or gzip-compressed.

    Header line 4 gives the rate (``Sampling Frequency - 5000``), line 6 the column names
    (tab-separated), line 7 the units; lines 1-3, 5, 8 and 9 carry nothing reliable and are
    ignored. A ``Time`` column, when present, is checked against the rate and then dropped
    from the channels (it is implied by ``fs_hz``; its first value becomes ``t0_s``).
    """
    with open_as(path, "dropbear", fs_hz) as source:
        return source.read()


def read_csv(path: str | Path, fs_hz: float | None = None) -> TimeSeries:
    """Read a CSV file with one header row, plain or gzip-compressed.

    A column named ``time``/``time_s``/``t`` (any case, optionally ``time [s]``) gives the
    sample times; it must be uniform, and the rate is taken from it (from its first
    `RATE_ROWS` rows). Without a time column ``fs_hz`` is required. A unit may follow a column
    name in brackets: ``acceleration [m/s^2]``.

    A missing sample, an empty cell or ``nan``, reads as NaN (the conditioner and the estimator
    skip it); other text that is not a number, an infinite value, and a missing or non-finite
    time are errors naming the line.
    """
    with open_as(path, "csv", fs_hz) as source:
        return source.read()


def read_hdf5(path: str | Path, fs_hz: float | None = None) -> TimeSeries:
    """Read the HDF5 time-series layout: ``/channels/NAME/data``, attributes ``fs``, ``unit_str``.

    All channels must share one rate and one length; ``fs_hz`` stands in for a missing ``fs``
    attribute and must agree with those present. NaN in a channel is a missing sample and is
    kept (the conditioner and the estimator skip it); an infinite value is an error. A channel's
    data must be a 1-D dataset of integers or floats, stored in the file itself (see
    `highrate_common.hdf5_safe`); ``fs`` a number (or a one-element array).
    """
    with open_as(path, "hdf5", fs_hz) as source:
        return source.read()
