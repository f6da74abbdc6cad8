"""Readers for recorded time series: DROPBEAR text files, CSV files and HDF5 (SEP005 keys).

Every reader returns a :class:`TimeSeries`: uniformly sampled channels, one sample rate, a unit
per channel and the path it came from. Bad input raises :class:`highrate.errors.UserError` with one
line that names the file and, where it helps, the line or the column.

Missing samples: a CSV cell that is empty or reads ``nan`` and a NaN in an HDF5 channel come
through as NaN (the conditioner and the estimator skip non-finite samples, count them and
recover); a time value must never be missing, and DROPBEAR text files must be all finite.

The volts -> SI helpers at the end take plain floats (the rig's ``[instrumentation]`` numbers),
not a rig object, so that this module does not depend on how rigs are parsed.
"""

from __future__ import annotations

import csv
import gzip
import io
import math
import os
import re
import stat
import warnings
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from highrate.errors import UserError
from highrate.units import si_factor

__all__ = [
    "TimeSeries",
    "read_time_series",
    "read_dropbear",
    "read_csv",
    "read_hdf5",
    "detect_format",
    "acceleration_from_volts",
    "position_from_volts",
    "STANDARD_GRAVITY_M_S2",
    "MAX_SAMPLE_RATE_HZ",
]

STANDARD_GRAVITY_M_S2 = 9.80665

#: Highest sample rate a recording may have. Accelerometer acquisitions for shock go to about
#: 1 MHz; beyond 10 MHz the per-rate buffers of the chain (the dwell averager's ring buffer holds
#: rate x 0.5 s) would need gigabytes, and the run would end in a MemoryError rather than an
#: answer. A rate above this is a typo (``--fs 1e12``) or a damaged file, refused as such.
MAX_SAMPLE_RATE_HZ = 1e7

_STREAM_CHUNK = 1 << 24

_GZIP_MAGIC = b"\x1f\x8b"
_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
#: Byte-order marks of UTF-16 text (a CSV saved as UTF-16 by Excel or other Windows tools).
_UTF16_BOMS = (b"\xff\xfe", b"\xfe\xff")
_DROPBEAR_HEADER_LINES = 9
_DROPBEAR_RATE = re.compile(r"^\s*Sampling Frequency\s*-\s*(\S+)\s*$")
# Column names that mean "time in seconds" in a CSV header (compared in lower case).
_TIME_NAMES = ("time", "time_s", "t", "t_s", "time (s)", "time [s]", "sec", "seconds")


@dataclass(frozen=True)
class TimeSeries:
    """Uniformly sampled channels read from one file.

    Parameters
    ----------
    channels
        Channel name -> 1-D float array; all channels have the same length.
    fs_hz
        Sample rate in Hz.
    units
        Channel name -> unit string as found in the file (``"V"``, ``"m/s^2"``, ...).
    source
        The file the data came from (used in error messages).
    t0_s
        Time of the first sample (0 when the file has no time column).
    """

    channels: dict[str, np.ndarray]
    fs_hz: float
    units: dict[str, str] = field(default_factory=dict)
    source: str = ""
    t0_s: float = 0.0

    @property
    def samples(self) -> int:
        """Number of samples per channel."""
        return len(next(iter(self.channels.values()))) if self.channels else 0

    @property
    def time_s(self) -> np.ndarray:
        """Sample times in seconds, ``t0_s + n / fs_hz``."""
        return self.t0_s + np.arange(self.samples) / self.fs_hz

    def channel(self, name: str) -> np.ndarray:
        """The samples of channel ``name``; a missing channel is a :class:`UserError`."""
        try:
            return self.channels[name]
        except KeyError:
            raise UserError(
                f"{self.source}: no channel '{name}'; its channels: "
                + ", ".join(f"'{c}'" for c in self.channels)
            ) from None

    def unit(self, name: str) -> str:
        """Unit string of channel ``name`` (empty when the file gives none)."""
        self.channel(name)
        return self.units.get(name, "")


# --------------------------------------------------------------------------------------------
# format detection and the single entry point


def memory_limit_bytes() -> int:
    """The most memory a recording's bytes (or one HDF5 channel) may take: half of this machine's.

    highrate holds a recording in memory: its bytes while they are parsed, then about 124 bytes
    per sample through the chain (docs/pipeline.md, "Memory"). A recording beyond this cannot be
    estimated here, and reading it would end with the operating system killing the process, not
    with an answer; a pipe that never ends (``/dev/zero``) or a gzip file that inflates without
    bound is stopped here too.
    """
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):  # no sysconf (Windows): assume 32 GB
        total = 32 << 30
    return total // 2


def _amount(size: int) -> str:
    return f"{size / 2**30:.1f} GiB" if size >= 2**30 else f"{size} bytes"


def _too_large(where: str | Path, what: str, limit: int) -> UserError:
    return UserError(
        f"{where}: {what} more than {_amount(limit)}, half of this machine's memory; "
        "highrate estimates a recording in memory: split it into shorter files (a live "
        "acquisition is for highrate.online.OnlineChain, which holds no recording)"
    )


def _read_bytes(path: Path) -> bytes:
    """Whole file as bytes, decompressed when it is gzip, and UTF-16 text as UTF-8."""
    limit = memory_limit_bytes()
    try:
        size = path.stat().st_size
        if size > limit:
            raise _too_large(path, f"the file has {_amount(size)},", limit)
        raw = path.read_bytes()
    except IsADirectoryError:
        raise UserError(f"{path}: is a directory, not a time-series file") from None
    return _decode_bytes(raw, path)


def _decode_bytes(raw: bytes, path: str | Path) -> bytes:
    """A file's bytes decompressed when they are gzip, and UTF-16 text as UTF-8."""
    if raw[:2] == _GZIP_MAGIC:
        limit = memory_limit_bytes()
        try:
            with gzip.GzipFile(fileobj=io.BytesIO(raw)) as unzipped:
                raw = unzipped.read(limit + 1)
        except (OSError, EOFError, zlib.error) as exc:
            raise UserError(f"{path}: damaged gzip file ({exc})") from None
        if len(raw) > limit:
            raise _too_large(path, "the gzip file inflates to", limit)
    if raw[:2] in _UTF16_BOMS:
        # UTF-16 text has a zero byte in every ASCII character: without this it would read as
        # binary. The byte-order mark says which of the two byte orders it is.
        try:
            return raw.decode("utf-16").encode("utf-8")
        except UnicodeDecodeError as exc:
            raise UserError(f"{path}: UTF-16 text (by its byte-order mark) that does not "
                            f"decode at byte {exc.start}: a truncated or damaged file") from None
    return raw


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
        return handle.read(8) == _HDF5_MAGIC


def detect_format(path: str | Path) -> str:
    """``"hdf5"``, ``"dropbear"`` or ``"csv"``, from the file's first bytes (not its name)."""
    path = Path(path)
    if _is_hdf5(path):
        return "hdf5"
    return _text_format(_read_bytes(path)[:4096], path)


def _text_series(text: bytes, where: str, fs_hz: float | None) -> TimeSeries:
    """A DROPBEAR or CSV recording from its (decoded) bytes, the format told by its first ones."""
    if _text_format(text[:4096], where) == "dropbear":
        return _dropbear_from_bytes(text, where, fs_hz)
    return _csv_from_bytes(text, where, fs_hz)


def _text_format(raw: bytes, path: str | Path) -> str:
    """``"dropbear"`` or ``"csv"`` from the first (decoded) bytes of a file that is not HDF5."""
    if b"\x00" in raw or _looks_binary(raw):
        raise UserError(
            f"{path}: not a recording highrate reads (a DROPBEAR text file, a CSV file with a "
            "header row, or an HDF5 time-series file): it is binary"
        )
    text = raw.decode("utf-8-sig", errors="replace").splitlines()
    if len(text) >= 4 and _DROPBEAR_RATE.match(text[3]):
        return "dropbear"
    # A DROPBEAR file whose rate line is damaged still has tab-separated names on line 6 and
    # "Voltage (unscaled)"/"Sec" units on line 7: read it as such, so the error names line 4.
    if len(text) >= 7 and "\t" in text[5] and ("Voltage" in text[6] or "Sec" in text[6]):
        return "dropbear"
    return "csv"


def read_time_series(path: str | Path, fs_hz: float | None = None) -> TimeSeries:
    """Read a DROPBEAR text file, a CSV file or an HDF5 time-series file (format detected).

    Parameters
    ----------
    path
        The file; DROPBEAR and CSV files may be gzip-compressed. It may be a pipe
        (``/dev/stdin``, ``<(cat f.txt)``): then its bytes are read once, into memory.
    fs_hz
        Sample rate. Needed for a CSV file without a time column; for other files, when given,
        it must agree with the file (a mismatch is an error, never silently overridden).

    Returns
    -------
    TimeSeries
    """
    path = Path(path)
    if not path.exists():
        raise UserError(f"{path}: no such file")
    mode = os.stat(path).st_mode
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        # a text file is read (and decompressed) once, for the detection and the reader alike
        if _is_hdf5(path):
            series = read_hdf5(path, fs_hz=fs_hz)
        else:
            series = _text_series(_read_bytes(path), str(path), fs_hz)
    else:
        series = _read_stream(path, fs_hz)
    if series.samples == 0:
        raise UserError(f"{path}: the recording has no samples")
    return series


def _read_stream(path: Path, fs_hz: float | None) -> TimeSeries:
    """A recording on a pipe or a character device (``/dev/stdin``, ``<(cat f.txt)``).

    Such a file can be read once only: its bytes are read here, and both the detection of the
    format and the reader use them (reading it again would find it empty). Messages still name
    ``path``.
    """
    limit = memory_limit_bytes()
    chunks, total = [], 0
    try:
        with open(path, "rb") as handle:
            while chunk := handle.read(_STREAM_CHUNK):
                total += len(chunk)
                if total > limit:
                    raise _too_large(path, "the pipe delivered", limit)
                chunks.append(chunk)
    except OSError as exc:
        raise UserError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    raw = b"".join(chunks)
    del chunks
    if raw[:8] == _HDF5_MAGIC:
        return _hdf5_from(io.BytesIO(raw), str(path), fs_hz)
    text = _decode_bytes(raw, path)
    del raw
    return _text_series(text, str(path), fs_hz)


# --------------------------------------------------------------------------------------------
# shared checks


def _positive_rate(value: float, where: str) -> float:
    """A sample rate that is a finite positive number of Hz, at most `MAX_SAMPLE_RATE_HZ`."""
    if not np.isfinite(value) or value <= 0:
        raise UserError(f"{where}: sample rate must be a positive number of Hz, got {value!r}")
    if value > MAX_SAMPLE_RATE_HZ:
        raise UserError(
            f"{where}: sample rate {value:g} Hz is implausible for a vibration recording "
            f"(above {MAX_SAMPLE_RATE_HZ / 1e6:g} MHz)"
        )
    return float(value)


def _check_caller_rate(fs_file: float, fs_hz: float | None, where: str) -> None:
    """A caller's rate must agree with the file's own (to 1e-6 relative)."""
    if fs_hz is None:
        return
    _positive_rate(fs_hz, where)
    if abs(fs_hz - fs_file) > 1e-6 * fs_file:
        raise UserError(
            f"{where}: sample rate given as {fs_hz:g} Hz but the file says {fs_file:g} Hz"
        )


def _check_time_column(
    time: np.ndarray, fs_hz: float, where: str, first_line: int, column: str
) -> None:
    """The time column must be t0 + n / fs to within its printed precision.

    Files print time with 6 significant digits (``%.5E``): at t = 14 s the rounding step is
    1e-4 s, half a sample at 5 kS/s, so the tolerance grows with |t| (5e-6 relative) on top of a
    tenth of a sample.
    """
    block = 1 << 20  # samples at a time: the temporaries stay small on a long recording
    for lo in range(0, time.size, block):
        part = time[lo : lo + block]
        expected = time[0] + np.arange(lo, lo + part.size) / fs_hz
        tolerance = 0.1 / fs_hz + 6e-6 * np.abs(part)
        bad = np.flatnonzero(np.abs(part - expected) > tolerance)
        if bad.size:
            i = int(bad[0])
            raise UserError(
                f"{where}: column {column!r} is not uniformly sampled at {fs_hz:g} Hz: line "
                f"{first_line + lo + i} has t = {part[i]:.6g} s, expected {expected[i]:.6g} s"
            )


#: Bytes of a data block checked and parsed at a time (bounds the memory of both beyond the
#: file's own bytes and the output array).
_CHECK_CHUNK = 1 << 20


def _head_lines(raw: bytes, count: int) -> tuple[bytes, list[str], int]:
    """The first ``count`` lines of a text file (decoded, line ends removed), and where the rest
    starts, as a byte offset into the (possibly rewritten) bytes returned first.

    Only the header is decoded: the data stay bytes, which `numpy.fromstring` parses as they
    are (no second copy of a long file as text). A UTF-8 byte-order mark is skipped; a file
    with CR-only line ends (classic Mac OS) is rewritten with LF.
    """
    pos = 3 if raw.startswith(b"\xef\xbb\xbf") else 0
    if _header_has_bare_cr(raw, pos, count):
        # CR line ends in the header (a CR-only file, or a CR header over LF data): every line
        # end becomes LF, as a text reader in universal-newline mode would read the file
        raw = raw.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    lines = []
    for _ in range(count):
        if pos >= len(raw):
            break
        end = raw.find(b"\n", pos)
        end = len(raw) if end == -1 else end
        lines.append(raw[pos:end].decode("utf-8", errors="replace").rstrip("\r"))
        pos = end + 1
    return raw, lines, min(pos, len(raw))


#: A separated field that is empty or white space only (bounded by commas or line ends), and a
#: line that is white space only.
_BLANK_FIELD = re.compile(rb"(?<![^,\n])[ \t\r]*(?![^,\n])")
_BLANK_LINE = re.compile(rb"(?:^|\n)[ \t\r]*(?:\n|$)")


def _has_blank_field(piece: bytes, separator: bytes) -> bool:
    """Whether a field between separators or line ends is empty or white space only.

    Vectorised (the regular expressions that rewrite such fields are 5x slower than the parse,
    so they run only on the blocks that need them).
    """
    chars = np.frombuffer(piece, dtype=np.uint8)
    delimiter = (chars == separator[0]) | (chars == 10)
    visible = ~delimiter & (chars != 32) & (chars != 9) & (chars != 13)
    seen = np.concatenate([[0], np.cumsum(visible, dtype=np.int64)])
    cuts = np.flatnonzero(delimiter)
    starts = np.concatenate([[0], cuts + 1])
    stops = np.concatenate([cuts, [chars.size]])
    return bool(np.any(seen[stops] == seen[starts]))


def _header_has_bare_cr(raw: bytes, pos: int, count: int) -> bool:
    """Whether one of the first ``count`` lines from ``pos`` ends with a CR not followed by LF."""
    for _ in range(count):
        lf, cr = raw.find(b"\n", pos), raw.find(b"\r", pos)
        if cr != -1 and (lf == -1 or cr < lf) and raw[cr + 1 : cr + 2] != b"\n":
            return True
        if lf == -1:
            return False
        pos = lf + 1
    return False


def _text_end(body: bytes, start: int, end: int) -> int:
    """End of ``body[start:end]`` without its trailing white space, as `str.rstrip` sees it.

    Only the tail is decoded (a window that grows while it is all white space): Unicode
    spaces (U+00A0, U+0085, U+2028, ...) and the ASCII separators 0x1c-0x1f count, as they
    would in the decoded text.
    """
    window = 256
    while True:
        first = max(start, end - window)
        while first < end and first > start and body[first] & 0xC0 == 0x80:
            first += 1  # not inside a multi-byte character: a cut one would not read as space
        tail = body[first:end].decode("utf-8", errors="replace")
        kept = tail.rstrip()
        if kept or first == start:
            return end - len(tail[len(kept):].encode("utf-8"))
        window *= 16


def _as_bytes(body: str | bytes) -> bytes:
    return body.encode("utf-8") if isinstance(body, str) else body


def _piece_fields_match(piece: bytes, ncol: int, sep: str | None) -> bool:
    """Whether every line of one block holds exactly ``ncol`` fields (vectorised).

    Whitespace-separated: the starts of runs of non-space characters are counted per line;
    with a separator, its occurrences (``ncol - 1`` per line). An empty line fails.
    """
    expected = ncol if sep is None else ncol - 1
    chars = np.frombuffer(piece, dtype=np.uint8)
    if chars.size == 0:
        return False  # an empty line at the cut (or an empty body)
    newline = chars == 10
    if sep is None:
        # white space and control bytes; a control byte numpy does not skip then fails the
        # parse itself, so counting it as a separator here cannot pass a bad line
        space = chars <= 32
        marks = ~space
        marks[1:] &= space[:-1]  # a field starts where a non-space follows a space
    else:
        marks = chars == ord(sep)
    line_starts = np.r_[0, np.flatnonzero(newline) + 1]
    if line_starts[-1] == chars.size:
        return False  # the block ends with an empty line
    counts = np.add.reduceat(marks, line_starts, dtype=np.int64)
    return not np.any(counts != expected)


def _pieces(body: bytes, start: int, end: int):
    """(first, stop) byte ranges of about `_CHECK_CHUNK` bytes, cut after whole lines."""
    while start <= end:
        stop = body.find(b"\n", min(start + _CHECK_CHUNK, end), end)
        stop = end if stop == -1 else stop
        yield start, stop
        start = stop + 1


def _parse_fast(body: str | bytes, ncol: int, sep: str | None, start: int = 0,
                end: int | None = None) -> np.ndarray | None:
    """All numbers of ``body[start:end]`` in C (`numpy.fromstring`, block by block).

    None when the block does not parse whole, does not hold ``ncol`` fields on every line, or
    holds a form numpy reads but the line walk refuses (``nan(...)``): then the line-by-line
    walk finds and names the problem. The numbers go straight into the output array, so the
    peak is the file's bytes, the array and one block (the old route through ``str.split``
    built a Python string per value, about 0.5 kB per row).
    """
    body = _as_bytes(body)
    end = len(body) if end is None else end
    # "(" only in C's "nan(...)", which Python's float() refuses: let the walk name it
    if body.find(b"(", start, end) != -1:
        return None
    rows = body.count(b"\n", start, end) + 1
    out = np.empty((rows, ncol))
    done = 0
    separator = None if sep is None else sep.encode()
    for a, b in _pieces(body, start, end):
        piece = body[a:b]
        if not _piece_fields_match(piece, ncol, sep):
            return None
        if separator is not None and (
                piece.find(b"\x0b") != -1 or piece.find(b"\x0c") != -1
                or piece.count(b"\r") != piece.count(b"\r\n")):
            return None  # VT, FF or a CR inside a line: line breaks to the walk, not to numpy
        if separator is not None and _has_blank_field(piece, separator):
            if _BLANK_LINE.search(piece):
                return None  # a line of white space only: the walk names it as empty
            # numpy reads a field of white space only (" ", or the CR of a CRLF line that
            # ends in an empty cell) as -1 without a word: an empty cell is a missing sample
            piece = _BLANK_FIELD.sub(b"nan", piece)
        count = piece.count(b"\n") + 1
        text = piece if separator is None else piece.replace(b"\n", separator)
        try:
            with warnings.catch_warnings():
                # numpy warns (and will raise) when the text does not parse to its end
                warnings.simplefilter("error")
                flat = np.fromstring(text, dtype=float, sep=" " if sep is None else sep)
        except (ValueError, DeprecationWarning):
            return None
        if flat.size != count * ncol or done + count > rows:
            return None
        out[done : done + count] = flat.reshape(count, ncol)
        done += count
    return out if done == rows else None


def _parse_numbers(
    body: str | bytes,
    first_line: int,
    ncol: int,
    where: str,
    sep: str | None,
    missing_as_nan: bool = False,
    start: int = 0,
) -> np.ndarray:
    """Parse the data lines, ``body[start:]`` (``first_line`` = the file's line number of its
    first line).

    The fast path parses the block in C; only when that fails are the lines walked one by one,
    to report the first bad line (truncated last row, junk, wrong width).

    With ``missing_as_nan`` (CSV), an empty cell and the text ``nan`` (any case) are a missing
    sample and read as NaN; anything else that is not a number is still an error, and so is
    an infinite value. Without it (DROPBEAR files), every value must be finite.
    """
    body = _as_bytes(body)
    # Strip trailing empty lines (and the last line's trailing white space, which no field
    # keeps) only, without copying: an empty line inside the data is malformed.
    end = _text_end(body, start, len(body))
    if end <= start:
        raise UserError(f"{where}: no data rows after the header (file truncated?)")
    if body.find(b"\n", start, end) == -1 and body.find(b"\r", start, end) != -1:
        body, start, end = body[start:end].replace(b"\r", b"\n"), 0, end - start  # CR only
    data = _parse_fast(body, ncol, sep, start, end)
    if data is not None:
        bad = np.isinf(data) if missing_as_nan else ~np.isfinite(data)
        if not bad.any():
            return data
    lines = body[start:end].decode("utf-8", errors="replace").splitlines()
    data = np.empty((len(lines), ncol))
    for i, line in enumerate(lines):
        number = first_line + i
        if not line.strip():
            hint = " (write nan for a missing value)" if missing_as_nan else ""
            raise UserError(f"{where}: line {number} is empty{hint}")
        fields = line.split() if sep is None else line.split(sep)
        if len(fields) != ncol:
            raise UserError(
                f"{where}: line {number} has {len(fields)} values, expected {ncol} "
                "(truncated or malformed file)"
            )
        for j, raw in enumerate(fields):
            item = raw.strip()
            if missing_as_nan and (not item or item.lower() == "nan"):
                data[i, j] = np.nan
                continue
            try:
                value = float(item)
            except ValueError:
                raise UserError(
                    f"{where}: line {number} is not numeric: {line.strip()[:60]!r}"
                ) from None
            if math.isinf(value) or (math.isnan(value) and not missing_as_nan):
                raise UserError(f"{where}: line {number} holds a non-finite value ({item})")
            data[i, j] = value
    return data


def _check_time_finite(time: np.ndarray, where: str, first_line: int, column: str) -> None:
    """A time column must have a finite value on every line (a missing time is an error)."""
    bad = np.flatnonzero(~np.isfinite(time))
    if bad.size:
        raise UserError(
            f"{where}: column {column!r} has no finite time on line {first_line + int(bad[0])} "
            "(missing samples may be NaN, their times may not)"
        )


# --------------------------------------------------------------------------------------------
# DROPBEAR text files


def read_dropbear(path: str | Path, fs_hz: float | None = None) -> TimeSeries:
    """Read a DROPBEAR text file (tab-separated, 9 header lines), plain or gzip-compressed.

    Header line 4 gives the rate (``Sampling Frequency - 5000``), line 6 the column names
    (tab-separated), line 7 the units; lines 1-3, 5, 8 and 9 carry nothing reliable and are
    ignored. A ``Time`` column, when present, is checked against the rate and then dropped
    from the channels (it is implied by ``fs_hz``; its first value becomes ``t0_s``).
    """
    path = Path(path)
    return _dropbear_from_bytes(_read_bytes(path), str(path), fs_hz)


def _dropbear_from_bytes(raw: bytes, where: str, fs_hz: float | None) -> TimeSeries:
    """`read_dropbear` of a file's (decoded) bytes; messages name ``where``."""
    # The header's lines as text, the data as the file's bytes (no copy of a long file)
    raw, lines, body_start = _head_lines(raw, _DROPBEAR_HEADER_LINES)
    if len(lines) < _DROPBEAR_HEADER_LINES:
        raise UserError(f"{where}: only {len(lines)} lines, a DROPBEAR header has 9 (truncated?)")
    match = _DROPBEAR_RATE.match(lines[3])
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
    fs_file = _positive_rate(fs_file, f"{where}: line 4")
    _check_caller_rate(fs_file, fs_hz, where)
    names = [n.strip() for n in lines[5].split("\t") if n.strip()]
    if not names:
        raise UserError(f"{where}: line 6 should name the columns (tab-separated); it is empty")
    if len(set(names)) != len(names):
        raise UserError(f"{where}: line 6 names a column twice: {names}")
    unit_fields = [u.strip() for u in lines[6].split("\t")]
    units_raw = (unit_fields + [""] * len(names))[: len(names)]
    first = _DROPBEAR_HEADER_LINES + 1
    data = _parse_numbers(raw, first, len(names), where, None, start=body_start)
    del raw  # the channels are copied out of the array next: the text need not wait for it
    return _assemble(data, names, units_raw, fs_file, where, _DROPBEAR_HEADER_LINES + 1)


def _dropbear_unit(unit: str) -> str:
    """DROPBEAR writes ``Voltage (unscaled)`` and ``Sec``; normalise to ``V`` and ``s``."""
    low = unit.lower()
    if low.startswith("voltage") or low == "v":
        return "V"
    if low in ("sec", "s", "seconds"):
        return "s"
    return unit


def _assemble(
    data: np.ndarray, names: list[str], units: list[str], fs: float, where: str, first_line: int
) -> TimeSeries:
    """Split a 2-D block into channels; check and drop a time column."""
    channels: dict[str, np.ndarray] = {}
    unit_map: dict[str, str] = {}
    t0 = 0.0
    for j, name in enumerate(names):
        if name.lower() in _TIME_NAMES:
            time = np.ascontiguousarray(data[:, j])
            _check_time_finite(time, where, first_line, name)
            _check_time_column(time, fs, where, first_line, name)
            t0 = float(time[0])
            continue
        channels[name] = np.ascontiguousarray(data[:, j], dtype=float)
        unit_map[name] = _dropbear_unit(units[j])
    if not channels:
        raise UserError(f"{where}: no signal columns besides time")
    return TimeSeries(channels=channels, fs_hz=fs, units=unit_map, source=where, t0_s=t0)


# --------------------------------------------------------------------------------------------
# CSV


_UNIT_IN_NAME = re.compile(r"^(.*?)\s*[\[(]([^\])]*)[\])]\s*$")


def read_csv(path: str | Path, fs_hz: float | None = None) -> TimeSeries:
    """Read a CSV file with one header row, plain or gzip-compressed.

    A column named ``time``/``time_s``/``t`` (any case, optionally ``time [s]``) gives the
    sample times; it must be uniform, and the rate is taken from it. Without a time column
    ``fs_hz`` is required. A unit may follow a column name in brackets: ``acceleration [m/s^2]``.

    A missing sample, an empty cell or ``nan``, reads as NaN (the conditioner and the estimator
    skip it); other text that is not a number, an infinite value, and a missing or non-finite
    time are errors naming the line.
    """
    path = Path(path)
    return _csv_from_bytes(_read_bytes(path), str(path), fs_hz)


def _csv_from_bytes(content: bytes, where: str, fs_hz: float | None) -> TimeSeries:
    """`read_csv` of a file's (decoded) bytes; messages name ``where``."""
    blob, head, body_start = _head_lines(content, 1)
    del content
    header_line = head[0] if head else ""
    if not header_line.strip():
        raise UserError(f"{where}: empty file, a CSV needs a header row")
    header = next(csv.reader(io.StringIO(header_line)))
    if len(header) == 1:
        for sep, label in ((";", "semicolons"), ("\t", "tabs")):
            if sep in header_line:
                raise UserError(f"{where}: line 1: columns are separated by {label}; a CSV file "
                                "here separates them by commas")
    names: list[str] = []
    units: list[str] = []
    for raw in header:
        raw = raw.strip()
        m = _UNIT_IN_NAME.match(raw)
        name, unit = (m.group(1).strip(), m.group(2).strip()) if m else (raw, "")
        if raw.lower() in _TIME_NAMES:  # "time (s)" stays recognisable as time
            name, unit = "time", "s"
        if not name:
            raise UserError(f"{where}: line 1: column {len(names) + 1} has no name")
        names.append(name)
        units.append(unit)
    if _is_number(names[0]):
        raise UserError(f"{where}: line 1 should be a header row of column names, got numbers")
    if len(set(names)) != len(names):
        raise UserError(f"{where}: line 1 names a column twice: {names}")
    _check_first_row_has_a_number(blob, body_start, where, len(names))
    data = _parse_numbers(blob, 2, len(names), where, ",", missing_as_nan=True, start=body_start)
    del blob
    time_cols = [j for j, n in enumerate(names) if n.lower() in _TIME_NAMES]
    if time_cols:
        col = time_cols[0]
        data[:, col] *= si_factor(units[col], "time", f"{where}: column {names[col]!r}")
        units[col] = "s"
        time = data[:, col]
        _check_time_finite(time, where, 2, names[col])
        if time.size < 2:
            raise UserError(f"{where}: one row only: cannot tell the sample rate from the time")
        # The least-squares slope of t against n: timestamps that jitter about the grid do not
        # bias it, where the median step would (an error that then adds up along the file).
        # But a gap tilts the line; then the median step holds, and the uniformity check below
        # names the line of the gap.
        step_median = float(np.median(np.diff(time)))
        centred = np.arange(time.size, dtype=float) - 0.5 * (time.size - 1)
        step = float(centred @ (time - time.mean()) / (centred @ centred))
        if not abs(step - step_median) <= 1e-3 * abs(step_median):
            step = step_median
        if not step > 0:
            raise UserError(f"{where}: column {names[time_cols[0]]!r} does not increase")
        # Round a rate computed from a short decimal step (2e-4 -> 4999.99999999 -> 5000).
        fs_file = _positive_rate(float(np.round(1.0 / step, 6)),
                                 f"{where}: column {names[col]!r}")
        if fs_hz is not None:
            _positive_rate(fs_hz, where)
            # The time column is printed with finite precision: agree to 1e-4, then trust fs_hz.
            if abs(fs_hz - fs_file) > 1e-4 * fs_file:
                raise UserError(
                    f"{where}: sample rate given as {fs_hz:g} Hz but column "
                    f"{names[time_cols[0]]!r} says {fs_file:g} Hz"
                )
            fs_file = float(fs_hz)
    else:
        if fs_hz is None:
            raise UserError(
                f"{where}: no time column ({', '.join(_TIME_NAMES[:3])}); give the sample rate "
                "with --fs HZ"
            )
        fs_file = _positive_rate(fs_hz, where)
    return _assemble(data, names, units, fs_file, where, 2)


def _check_first_row_has_a_number(raw: bytes, start: int, where: str, ncol: int) -> None:
    """A text that is no recording (a licence, a README) fails here, not as a damaged CSV.

    A row of words with one per column is more likely a units row, and the message says so.
    """
    window = 4096  # decoded, so that Unicode spaces are skipped as str.lstrip skips them
    while True:
        head = raw[start : start + window].decode("utf-8", errors="replace")
        kept = head.lstrip()
        if kept or start + window >= len(raw):
            break
        window *= 16
    first = kept.partition("\n")[0]
    cells = [c.strip() for c in first.split(",")]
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


# --------------------------------------------------------------------------------------------
# HDF5 (SEP005 keys)


#: What h5py raises when it cannot do what is asked of a file (a dangling soft link, an external
#: link to a missing file, a filter it does not have, a type it cannot convert, a damaged
#: block): each becomes one line naming the file and the object, never a traceback.
_H5_ERRORS = (KeyError, OSError, TypeError, ValueError, RuntimeError)


def _h5_message(exc: BaseException) -> str:
    """The first line of an h5py error (a KeyError's text without the quotes around it)."""
    text = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
    lines = str(text).strip().splitlines()
    return lines[0].strip() if lines else type(exc).__name__


def read_hdf5(path: str | Path, fs_hz: float | None = None) -> TimeSeries:
    """Read the HDF5 time-series layout: ``/channels/NAME/data``, attributes ``fs``, ``unit_str``.

    All channels must share one rate and one length; ``fs_hz`` stands in for a missing ``fs``
    attribute and must agree with those present. NaN in a channel is a missing sample and is
    kept (the conditioner and the estimator skip it); an infinite value is an error. A channel's
    data must be a 1-D dataset of integers or floats; ``fs`` a number (or a one-element array).
    """
    path = Path(path)
    return _hdf5_from(path, str(path), fs_hz)


def _hdf5_from(source: Path | io.BytesIO, where: str, fs_hz: float | None) -> TimeSeries:
    """`read_hdf5` of a file or of a file's bytes in memory; messages name ``where``."""
    import h5py  # imported here: only this reader needs it

    try:
        handle = h5py.File(source, "r")
    except _H5_ERRORS as exc:
        raise UserError(f"{where}: not a readable HDF5 file ({_h5_message(exc)})") from None
    try:
        with handle:
            channels, units, rates, from_caller = _hdf5_channels(handle, where, fs_hz)
    except UserError:
        raise
    except _H5_ERRORS as exc:  # what the checks of each object did not foresee
        raise UserError(f"{where}: cannot read the HDF5 file ({_h5_message(exc)})") from None
    first = next(iter(rates))
    for name, fs in rates.items():
        if abs(fs - rates[first]) > 1e-9 * rates[first] and from_caller & {first, name}:
            given, stated = (first, name) if first in from_caller else (name, first)
            raise UserError(
                f"{where}: --fs {rates[given]:g} Hz (for /channels/{given}, which has no fs "
                f"attribute) disagrees with /channels/{stated} fs = {rates[stated]:g} Hz"
            )
        if abs(fs - rates[first]) > 1e-9 * rates[first]:
            raise UserError(
                f"{where}: channels sampled at different rates: {first} at {rates[first]:g} Hz, "
                f"{name} at {fs:g} Hz"
            )
        if len(channels[name]) != len(channels[first]):
            raise UserError(
                f"{where}: channels of different lengths: {first} has {len(channels[first])}, "
                f"{name} has {len(channels[name])}"
            )
    _check_caller_rate(rates[first], fs_hz, where)
    return TimeSeries(channels=channels, fs_hz=rates[first], units=units, source=where)


def _hdf5_channels(handle, where: str, fs_hz: float | None):
    """Channel name -> samples, unit, rate, and the channels whose rate is the caller's."""
    import h5py

    channels: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    rates: dict[str, float] = {}
    from_caller: set[str] = set()  # channels without an fs attribute, at the caller's rate
    group = handle.get("channels")
    if not isinstance(group, h5py.Group) or not len(group):
        raise UserError(f"{where}: no group /channels with channel groups in it")
    for name, item in group.items():
        if not isinstance(item, h5py.Group) or "data" not in item:
            raise UserError(f"{where}: /channels/{name} has no dataset 'data'")
        if "fs" not in item.attrs:
            if fs_hz is None:
                raise UserError(f"{where}: /channels/{name} has no attribute 'fs' (sample "
                                "rate): add it, or give the rate (--fs)")
            # the caller's rate fills the gap
            rates[name] = _positive_rate(fs_hz, f"{where}: --fs")
            from_caller.add(name)
        else:
            rates[name] = _hdf5_rate(item.attrs["fs"], f"{where}: /channels/{name}")
        channels[name] = _hdf5_samples(item, f"/channels/{name}/data", where)
        unit = item.attrs.get("unit_str", "")
        units[name] = unit.decode() if isinstance(unit, bytes) else str(unit)
    return channels, units, rates, from_caller


def _hdf5_rate(value, where: str) -> float:
    """An ``fs`` attribute as Hz: a number, or an array of one number.

    A boolean (``True`` would read as 1 Hz) and a string (``'5000'``) are refused: a rate
    written as text is a file made by hand or by a tool that got the type wrong, and the
    next file of that tool may hold ``'5 kHz'``.
    """
    values = np.asarray(value)
    if values.dtype.kind == "b":
        raise UserError(f"{where}: attribute 'fs' is a boolean, not a sample rate: store the "
                        "rate as a number of Hz")
    first = values.reshape(-1)[0] if values.size == 1 else None
    if isinstance(first, (str, bytes)):
        text = first.decode(errors="replace") if isinstance(first, bytes) else str(first)
        raise UserError(f"{where}: attribute 'fs' is a string ({text!r}), not a number: store "
                        "the rate as a number of Hz")
    if values.dtype.kind not in "iuf" or values.size != 1:
        raise UserError(f"{where}: attribute 'fs' is not a number")
    return _positive_rate(float(values.reshape(())), where)


def _hdf5_dtype_words(dtype: np.dtype) -> str:
    """What a dataset holds, in words, for a message (its dtype is not integers or floats)."""
    import h5py

    if dtype.kind in "SU" or h5py.check_string_dtype(dtype) is not None:
        return "strings"
    if h5py.check_vlen_dtype(dtype) is not None:
        return "variable-length sequences"
    if dtype.names:
        return f"a compound type (fields {', '.join(dtype.names)})"
    return f"values of type {dtype}"


def _hdf5_samples(item, key: str, where: str) -> np.ndarray:
    """``item["data"]`` as a 1-D float array; anything else is one line naming ``key``."""
    import h5py

    try:
        data = item["data"]
    except _H5_ERRORS as exc:
        message = _h5_message(exc)
        try:
            link = item.get("data", getlink=True)
        except _H5_ERRORS:
            link = None
        if isinstance(link, h5py.SoftLink):
            raise UserError(f"{where}: {key} is a soft link to {link.path!r}, which is not in "
                            f"the file ({message})") from None
        if isinstance(link, h5py.ExternalLink):
            raise UserError(f"{where}: {key} is an external link to {link.filename}:"
                            f"{link.path}, which cannot be opened ({message})") from None
        raise UserError(f"{where}: {key} cannot be opened ({message})") from None
    if not isinstance(data, h5py.Dataset):
        what = "a group" if isinstance(data, h5py.Group) else f"a {type(data).__name__}"
        raise UserError(f"{where}: {key} is {what}, not a dataset of samples")
    dtype = data.dtype
    if dtype.kind == "c":
        raise UserError(f"{where}: {key} holds complex numbers ({dtype}); a channel holds real "
                        "samples: store the real part (or the magnitude) as floats")
    if dtype.kind == "b":
        raise UserError(f"{where}: {key} holds booleans, not samples (integers or floats)")
    if dtype.kind not in "iuf":
        raise UserError(f"{where}: {key} holds {_hdf5_dtype_words(dtype)}, not numbers "
                        "(integers or floats)")
    if data.shape is None:
        raise UserError(f"{where}: {key} is empty (a null dataspace, h5py.Empty), not an array "
                        "of samples")
    if len(data.shape) != 1:
        raise UserError(f"{where}: {key} must be 1-D, has shape {data.shape}")
    limit = memory_limit_bytes()
    if data.shape[0] * 8 > limit:
        raise _too_large(where, f"{key} holds {data.shape[0]} samples, "
                         f"{_amount(8 * data.shape[0])} as floats,", limit)
    try:
        values = np.asarray(data[()], dtype=float)
    except _H5_ERRORS as exc:
        raise UserError(f"{where}: {key} cannot be read ({_h5_message(exc)})") from None
    if np.any(np.isinf(values)):
        i = int(np.flatnonzero(np.isinf(values))[0])
        raise UserError(
            f"{where}: {key} holds an infinite value (sample {i}); mark a missing sample with NaN"
        )
    return values


# --------------------------------------------------------------------------------------------
# volts -> SI


def acceleration_from_volts(volts: np.ndarray, accelerometer_v_per_m_s2: float) -> np.ndarray:
    """Acceleration in m/s^2 from accelerometer volts; sensitivity in V per m/s^2.

    DROPBEAR's accelerometers are conditioned to 2 V/g, i.e. ``2 / 9.80665 = 0.20394`` V per m/s^2.
    """
    if not np.isfinite(accelerometer_v_per_m_s2) or accelerometer_v_per_m_s2 == 0:
        raise UserError(
            f"accelerometer_v_per_m_s2 must be a non-zero number, got {accelerometer_v_per_m_s2!r}"
        )
    return np.asarray(volts, dtype=float) / accelerometer_v_per_m_s2


def position_from_volts(
    volts: np.ndarray, position_m_per_v: float, position_offset_m: float = 0.0
) -> np.ndarray:
    """Roller position in metres from transducer volts: ``offset + scale * volts``."""
    if not np.isfinite(position_m_per_v) or position_m_per_v == 0:
        raise UserError(f"position_m_per_v must be a non-zero number, got {position_m_per_v!r}")
    if not np.isfinite(position_offset_m):
        raise UserError(f"position_offset_m must be a number, got {position_offset_m!r}")
    return position_offset_m + position_m_per_v * np.asarray(volts, dtype=float)
