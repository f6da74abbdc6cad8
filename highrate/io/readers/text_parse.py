"""Numbers from the lines of a text recording (DROPBEAR or CSV), and its header lines.

A block of data lines is parsed in C (`numpy.fromstring`, piece by piece, straight from the
file's bytes); only when it does not parse whole are its lines walked one by one, to name the
first bad line. `text_body` applies this to a file's data, block after block.
"""

from __future__ import annotations

import math
import re
import warnings

import numpy as np

from highrate.errors import UserError

# Column names that mean "time in seconds" in a CSV header (compared in lower case).
TIME_NAMES = ("time", "time_s", "t", "t_s", "time (s)", "time [s]", "sec", "seconds")

#: Bytes of a data block checked and parsed at a time (bounds the memory of both beyond the
#: block's own bytes and its output array: a few bytes per character).
_CHECK_CHUNK = 1 << 18


def head_lines(raw: bytes, count: int) -> tuple[bytes, list[str], int]:
    """The first ``count`` lines of a text file (decoded, line ends removed), and where the rest
    starts, as a byte offset into the (possibly rewritten) bytes returned first.

    Only the header is decoded: the data stay bytes, which `numpy.fromstring` parses as they
    are (no second copy of a long file as text). A UTF-8 byte-order mark is skipped; a file
    with CR-only line ends (classic Mac OS) is rewritten with LF.
    """
    pos = 3 if raw.startswith(b"\xef\xbb\xbf") else 0
    if header_has_bare_cr(raw, count):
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
    so they run only on the blocks that need them): with the spaces, tabs and CRs taken out, a
    blank field is two delimiters in a row, or one at either end. A few bytes per character.
    """
    chars = np.frombuffer(piece, dtype=np.uint8)
    kept = chars[(chars != 32) & (chars != 9) & (chars != 13)]
    if kept.size == 0:
        return True  # one field, blank
    delimiter = (kept == separator[0]) | (kept == 10)
    return bool(delimiter[0] or delimiter[-1] or np.any(delimiter[1:] & delimiter[:-1]))


def header_has_bare_cr(raw: bytes, count: int) -> bool:
    """Whether one of the first ``count`` lines ends with a CR not followed by LF (then every
    line end of the file reads as LF, see `head_lines`)."""
    pos = 3 if raw.startswith(b"\xef\xbb\xbf") else 0
    for _ in range(count):
        lf, cr = raw.find(b"\n", pos), raw.find(b"\r", pos)
        if cr != -1 and (lf == -1 or cr < lf) and raw[cr + 1 : cr + 2] != b"\n":
            return True
        if lf == -1:
            return False
        pos = lf + 1
    return False


def text_end(body: bytes, start: int, end: int) -> int:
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


def with_trailing_empty_cells(body: bytes, end: int, sep: str | None,
                              missing_as_nan: bool) -> int:
    """`end` moved past the tabs right after it where a tab separates the columns and a
    field may be empty: the last row's empty cells at the end of a tab-separated file (which
    `text_end` takes for white space) are cells, read as missing."""
    if sep == "\t" and missing_as_nan:
        while body[end:end + 1] == b"\t":
            end += 1
    return end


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
    # marks per line, from where each line's first mark falls among all marks (8 bytes per
    # mark and per line, where a sum per line would first widen every character to 8 bytes)
    at = np.flatnonzero(marks)
    counts = np.diff(np.r_[np.searchsorted(at, line_starts), at.size])
    return not np.any(counts != expected)


def _pieces(body: bytes, start: int, end: int):
    """(first, stop) byte ranges of about `_CHECK_CHUNK` bytes, cut after whole lines."""
    while start <= end:
        stop = body.find(b"\n", min(start + _CHECK_CHUNK, end), end)
        stop = end if stop == -1 else stop
        yield start, stop
        start = stop + 1


def parse_fast(body: str | bytes, ncol: int, sep: str | None, start: int = 0,
                end: int | None = None) -> np.ndarray | None:
    """All numbers of ``body[start:end]`` in C (`numpy.fromstring`, block by block).

    None when the block does not parse whole, does not hold ``ncol`` fields on every line, or
    holds a form numpy reads but the line walk refuses (``nan(...)``): then the line-by-line
    walk finds and names the problem. The numbers go straight into the output array, so the
    peak is the file's bytes, the array and one block (a route through ``str.split`` would
    build a Python string per value, about 0.5 kB per row).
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
        # the CR of a CR LF that ends the piece (the LF is the cut) is a line end, not a CR
        crlf = piece.count(b"\r\n") + (piece.endswith(b"\r") and body[b : b + 1] == b"\n")
        if separator is not None and (
                piece.find(b"\x0b") != -1 or piece.find(b"\x0c") != -1
                or piece.count(b"\r") != crlf):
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


def parse_numbers(
    body: str | bytes,
    first_line: int,
    ncol: int,
    where: str,
    sep: str | None,
    missing_as_nan: bool = False,
    start: int = 0,
) -> np.ndarray:
    """Parse the data lines, ``body[start:]`` (``first_line`` = the file's line number of its
    first line), all of them: trailing white space and empty lines at the end are dropped.

    The fast path parses the block in C; only when that fails are the lines walked one by one,
    to report the first bad line (truncated last row, junk, wrong width).

    With ``missing_as_nan`` (CSV), an empty cell and the text ``nan`` (any case) are a missing
    sample and read as NaN; anything else that is not a number is still an error, and so is
    an infinite value. Without it (DROPBEAR files), every value must be finite.
    """
    body = _as_bytes(body)
    # Strip trailing empty lines (and the last line's trailing white space, which no field
    # keeps) only, without copying: an empty line inside the data is malformed.
    end = text_end(body, start, len(body))
    if end <= start:
        raise UserError(f"{where}: no data rows after the header (file truncated?)")
    end = with_trailing_empty_cells(body, end, sep, missing_as_nan)
    return parse_block(body, first_line, ncol, where, sep, missing_as_nan, start, end, True)


def parse_block(
    body: bytes,
    first_line: int,
    ncol: int,
    where: str,
    sep: str | None,
    missing_as_nan: bool,
    start: int,
    end: int,
    first_of_body: bool,
    cr_lines: bool = True,
) -> np.ndarray:
    """Parse the whole lines ``body[start:end]``, one block of the data (see `parse_numbers`):
    `fast_block`, else `walk_block` (which names the first bad line)."""
    body, start, end = as_cr_lines(body, start, end) if cr_lines else (body, start, end)
    data = fast_block(body, ncol, sep, missing_as_nan, start, end)
    if data is None:
        data = walk_block(body, first_line, ncol, where, sep, missing_as_nan, start, end,
                          first_of_body)
    return data


def as_cr_lines(body: bytes, start: int, end: int) -> tuple[bytes, int, int]:
    """``body[start:end]`` with its CRs as LF when it holds no LF but CRs: lines ended by CR only
    (then the block is copied); else the same block."""
    if body.find(b"\n", start, end) == -1 and body.find(b"\r", start, end) != -1:
        return body[start:end].replace(b"\r", b"\n"), 0, end - start
    return body, start, end


def fast_block(body: bytes, ncol: int, sep: str | None, missing_as_nan: bool, start: int,
               end: int) -> np.ndarray | None:
    """The numbers of the whole lines ``body[start:end]`` parsed in C (`parse_fast`), or None
    when they do not parse whole or hold a value the walk refuses (infinite; NaN too without
    ``missing_as_nan``)."""
    data = parse_fast(body, ncol, sep, start, end)
    if data is None:
        return None
    bad = np.isinf(data) if missing_as_nan else ~np.isfinite(data)
    return None if bad.any() else data


def walk_splits_lines(body: bytes, start: int, end: int, sep: str | None) -> bool:
    """Whether the line walk would cut a line of ``body[start:end]`` that `fast_block` reads
    whole: in white-space separated text, a VT, an FF or a CR alone (a line break to
    `str.splitlines`, white space to numpy). Then `walk_block` refuses what `fast_block` read.
    """
    if sep is not None:
        return False  # fast_block leaves such CSV blocks to the walk itself
    if body.find(b"\x0b", start, end) != -1 or body.find(b"\x0c", start, end) != -1:
        return True
    if body.find(b"\r", start, end) == -1:
        return False
    crlf_end = end > start and body[end - 1 : end + 1] == b"\r\n"  # the cut's CR LF
    return body.count(b"\r", start, end) != body.count(b"\r\n", start, end) + crlf_end


def walk_block(
    body: bytes,
    first_line: int,
    ncol: int,
    where: str,
    sep: str | None,
    missing_as_nan: bool,
    start: int,
    end: int,
    first_of_body: bool,
) -> np.ndarray:
    """The numbers of the lines of ``body[start:end]``, walked one by one (`str.splitlines`),
    or a `UserError` naming the first bad line; ``first_line`` is the file's line of the first.

    ``first_of_body`` says that the block starts at the first data line (an empty line there
    is named as where the data should start).
    """
    lines = body[start:end].decode("utf-8", errors="replace").splitlines()
    data = np.empty((len(lines), ncol))
    for i, line in enumerate(lines):
        number = first_line + i
        if not line.strip():
            hint = " (write nan for a missing value)" if missing_as_nan else ""
            if i == 0 and first_of_body and not missing_as_nan:  # DROPBEAR: after its header
                hint = " (the data should start there, right after the header)"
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
