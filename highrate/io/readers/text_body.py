"""The data lines of a text recording, parsed piece by piece as `text_parse.parse_numbers` parses
them whole: the same numbers, and the same message for the same first bad line.

Three things of the whole-text parse reach across pieces, and are kept here:

* the line numbers: a piece's first line is the body's first line plus the rows before it;
* white space at the end of the text is dropped, white space inside it is an error (an empty
  line). A piece's trailing white space is therefore held back, with the last line before it,
  until the next piece shows which of the two it is;
* the whole text is read in C when all of it parses so, and walked line by line when any of it
  does not. The two differ on a VT, an FF or a CR alone inside a line of a DROPBEAR file (white
  space to C, a line break to the walk, which then refuses the line): such a piece is read in
  C, and the walk's error on it is kept, to be raised if a later piece needs the walk; after a
  piece that needed the walk, such a piece is walked (and refused) at once.

What is held back is bounded: once the held text holds a whole line of white space, any data
that follow are an error within it (the line-by-line walk stops at that line, or before), and
more white space changes nothing, so further pieces of white space are dropped.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from highrate.errors import UserError
from highrate.io.readers import line_stream
from highrate.io.readers.line_stream import LineStream, LineTooLong, line_ends
from highrate.io.readers.text_parse import (
    as_cr_lines,
    fast_block,
    text_end,
    walk_block,
    walk_splits_lines,
    with_trailing_empty_cells,
)


def body_rows(
    stream: LineStream,
    first_line: int,
    ncol: int,
    where: str,
    sep: str | None,
    missing_as_nan: bool,
) -> Iterator[np.ndarray]:
    """The rows of the data lines that follow in ``stream``: arrays of ``ncol`` columns, one per
    piece of text, in order; ``first_line`` is the file's line of the first data line.

    Raises `UserError` naming the file's line of the first bad line, and "no data rows" when
    the text holds none (white space only).
    """
    line = first_line  # the file's line of the first line not yet parsed
    rows = 0
    held: bytes | None = None  # text from `line` on, held back: its last line, white space
    held_end = b""  # the line end between the held text and the next piece
    held_blank = False  # the held text ends with a whole line of white space

    lf_seen = False  # an LF has ended a line: a CR alone is then never a line end
    deferred: UserError | None = None  # the walk's error on a block read whole in C
    walked = False  # a block needed the walk: the whole-text parse walks every line

    def parse(text: bytes, end: int) -> np.ndarray:
        nonlocal line, rows, deferred, walked
        body, a, b = text, 0, end
        if not lf_seen and text[end : end + 1] != b"\n":
            body, a, b = as_cr_lines(text, 0, end)
        block = fast_block(body, ncol, sep, missing_as_nan, a, b)
        if block is None:
            if deferred is not None:
                raise deferred  # the whole-text walk stops there first
            walked = True
            block = walk_block(body, line, ncol, where, sep, missing_as_nan, a, b, rows == 0)
        elif walk_splits_lines(body, a, b, sep):
            if walked:  # the walk reads this block too, and refuses it
                walk_block(body, line, ncol, where, sep, missing_as_nan, a, b, rows == 0)
            elif deferred is None:
                try:
                    walk_block(body, line, ncol, where, sep, missing_as_nan, a, b, rows == 0)
                except UserError as exc:
                    deferred = exc
        line += len(block)
        rows += len(block)
        return block

    final: bytes | None = None
    try:
        for piece, end in stream.pieces():
            lf_seen = lf_seen or end == b"\n" or piece.find(b"\n") != -1
            if held_blank and text_end(piece, 0, len(piece)) == 0:
                continue  # more white space after a blank line changes nothing (see above)
            text = piece if held is None else held + held_end + piece
            held, held_blank = None, False
            if not end:  # the end of the text
                final = text
                break
            last = text_end(text, 0, len(text))
            if last and last == len(text):  # no white space at its end
                yield parse(text, len(text))
                continue
            cut, empty_before = _last_line_start(text, last, end)
            if empty_before:  # an empty line before the last line: an error, named here
                yield parse(text, last)
                continue
            if cut != -1:
                yield parse(text, cut)
            held, held_end = text[cut + 1 :], end
            after = text_end(held, 0, len(held))  # a whole line of white space after it?
            held_blank = after == 0 or held.find(b"\n", after) != -1 or (
                end == b"\r" and held.find(b"\r", after) != -1)
    except LineTooLong as exc:
        lines_held = 0 if held is None else line_ends(held) + 1
        raise line_too_long(where, line + lines_held + exc.lines_before) from None
    final = held if final is None else final
    if final is not None:
        last = text_end(final, 0, len(final))
        if last:
            yield parse(final, with_trailing_empty_cells(final, last, sep, missing_as_nan))
    if rows == 0:
        raise UserError(f"{where}: no data rows after the header (file truncated?)")


def _last_line_start(text: bytes, last: int, end: bytes) -> tuple[int, bool]:
    """The line end before the last line with text (``text[last - 1]`` is its last character),
    -1 if there is none; and whether an empty line comes right before that last line.

    Lines end at LF; a CR alone is a line end only in text cut at CRs (``end`` a CR: lines
    ended by CR only), and otherwise stays inside its line, as the whole-text parse has it.
    """
    cut = text.rfind(b"\n", 0, last)
    if cut != -1:
        kept = cut - (text[cut - 1 : cut] == b"\r")  # a CR LF's CR ends no line of its own
        return cut, kept == 0 or text[kept - 1 : kept] == b"\n"
    if end == b"\r":
        cut = text.rfind(b"\r", 0, last)
        return cut, cut == 0 or (cut > 0 and text[cut - 1 : cut] == b"\r")
    return -1, False


def line_too_long(where: str, line: int) -> UserError:
    """The error for a line of the file that runs on beyond `line_stream.MAX_LINE_BYTES`."""
    limit = line_stream.MAX_LINE_BYTES
    size = f"{limit >> 20} MiB" if limit % (1 << 20) == 0 else f"{limit} bytes"
    return UserError(
        f"{where}: line {line} runs on for more than {size} without a line end: not a row of "
        "numbers (a damaged file, or not a text recording)"
    )
