"""TOML documents read from files of a size a rig or settings file has, with one failure type.

A rig or settings file is a few kilobytes. Read whole, a file of any size (``/dev/zero``, a
recording given by mistake) would exhaust memory before the parser says a word, and some
documents that parse make the parser itself fail in ways its own error type does not cover:
an integer of more than 4300 digits (`ValueError`), a dotted key of tens of thousands of parts
(quadratic in time and memory), arrays nested thousands deep (`RecursionError`).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

#: Largest rig or settings file read (bytes): a hundred times what a commented one takes.
MAX_TOML_BYTES = 1 << 20


class TomlProblem(Exception):
    """Why a TOML file or text is not a document: the message completes ``{file}: ...``."""


def read_toml_text(path: str | Path) -> str:
    """The UTF-8 text of ``path``, at most `MAX_TOML_BYTES` of it.

    Raises
    ------
    TomlProblem
        A larger file (or an endless one).
    OSError, UnicodeDecodeError
        As opening and decoding the file raise them.
    """
    with Path(path).open("rb") as handle:
        data = handle.read(MAX_TOML_BYTES + 1)
    if len(data) > MAX_TOML_BYTES:
        raise TomlProblem(f"larger than {MAX_TOML_BYTES >> 20} MiB: not a rig or settings file "
                          "(those are a few kB of TOML text)")
    return data.decode("utf-8")


def parse_toml(text: str) -> dict[str, Any]:
    """The document of ``text``; `TomlProblem` for anything the parser fails on."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise TomlProblem(f"not valid TOML: {exc}") from None
    except RecursionError:  # tomllib parses nested arrays and tables by recursion
        raise TomlProblem("not a rig or settings file: arrays or tables nested too deeply to "
                          "parse (those nest a few levels)") from None
    except (ValueError, MemoryError) as exc:  # an integer beyond Python's digit limit, a bomb
        reason = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        raise TomlProblem(f"not a TOML document highrate reads ({reason})") from None
