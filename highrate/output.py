"""Printing results for people (a short summary) or for scripts (one JSON object)."""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Mapping
from typing import Any, TextIO

import numpy as np


def _jsonable(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return [_jsonable(v) for v in value.tolist()]
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def print_json(obj: Mapping[str, Any], stream: TextIO | None = None) -> None:
    """Print one JSON object on a single line; non-finite floats become null."""
    stream = stream or sys.stdout
    stream.write(json.dumps(_jsonable(obj), allow_nan=False) + "\n")


def print_table(headers: list[str], rows: list[list[str]], stream: TextIO | None = None) -> None:
    """Print a plain left-aligned text table."""
    stream = stream or sys.stdout
    widths = [
        max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(headers)
    ]
    stream.write("  ".join(h.rjust(w) for h, w in zip(headers, widths, strict=True)) + "\n")
    for row in rows:
        stream.write("  ".join(c.rjust(w) for c, w in zip(row, widths, strict=True)) + "\n")


def progress(stream: TextIO | None = None):
    """A progress callback ``(done, total, label)`` that draws a bar on a terminal, else nothing."""
    stream = stream or sys.stderr
    if not stream.isatty():
        return None

    def report(done: int, total: int, label: str = "") -> None:
        width = 30
        filled = int(width * done / max(total, 1))
        stream.write(f"\r{label} [{'#' * filled}{'.' * (width - filled)}] {done}/{total}")
        if done >= total:
            stream.write("\n")
        stream.flush()

    return report


#: Plot formats matplotlib writes (checked before any work, so a typo costs nothing).
PLOT_EXTENSIONS = ("png", "pdf", "svg", "svgz", "jpg", "jpeg", "tif", "tiff", "webp", "eps", "ps")


def check_outputs(
    outputs: Mapping[str, str | None],
    inputs: Mapping[str, str | None] | None = None,
    plots: tuple[str, ...] = ("--plot",),
) -> None:
    """Refuse, before any work, outputs that cannot be written or would destroy another file.

    Parameters
    ----------
    outputs
        Option name -> path (None: not asked for), e.g. ``{"--out": "r.h5", "--plot": "r.png"}``.
    inputs
        Option name -> path of the files the command reads; no output may be one of them.
    plots
        Which of the outputs are figures: their extension must be a format matplotlib writes.

    Raises
    ------
    UserError
        Naming the option and the path.
    """
    from pathlib import Path

    from highrate.errors import UserError
    from maps import check_output_path

    def same(a: Path, b: Path) -> bool:
        try:
            return a.resolve() == b.resolve() or (a.exists() and b.exists() and a.samefile(b))
        except OSError:
            return False

    given = {k: Path(v) for k, v in outputs.items() if v}
    for option, path in given.items():
        check_output_path(path)
        if option in plots:
            ext = path.suffix.lower().lstrip(".")
            if ext not in PLOT_EXTENSIONS:
                raise UserError(
                    f"{option} {path}: a plot needs one of the extensions "
                    f"{', '.join('.' + e for e in PLOT_EXTENSIONS[:4])}, ... (got "
                    f"{'.' + ext if ext else 'none'})"
                )
    names = list(given)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            if same(given[a], given[b]):
                raise UserError(f"{a} and {b} are the same file ({given[a]}): give two names")
    for option, path in given.items():
        for source, value in (inputs or {}).items():
            if value and same(path, Path(value)):
                raise UserError(
                    f"{option} {path} is the input {source}: writing it would destroy the input"
                )
