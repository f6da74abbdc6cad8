"""Output paths checked before any work: writable, a figure format for plots, no input destroyed."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from highrate.errors import UserError

#: Plot formats matplotlib writes (checked before any work, so a typo costs nothing).
PLOT_EXTENSIONS = ("png", "pdf", "svg", "svgz", "jpg", "jpeg", "tif", "tiff", "webp", "eps", "ps")


def _same_file(a: Path, b: Path) -> bool:
    """True when writing `a` would replace the existing file `b` (links and `..` resolved)."""
    if not b.exists():  # nothing there to destroy
        return False
    try:
        return a.resolve() == b.resolve() or (a.exists() and a.samefile(b))
    except OSError:
        return False


#: Extensions of text formats: an HDF5 output named so would be taken for text.
TEXT_EXTENSIONS = ("csv", "tsv", "txt", "dat", "json", "toml")


def check_outputs(
    outputs: Mapping[str, str | None],
    inputs: Mapping[str, str | None] | None = None,
    plots: tuple[str, ...] = ("--plot",),
    hdf5: tuple[str, ...] = (),
) -> list[str]:
    """Refuse, before any work, outputs that cannot be written or would destroy another file.

    Parameters
    ----------
    outputs
        Option name -> path (None: not asked for), e.g. ``{"--out": "r.h5", "--plot": "r.png"}``.
    inputs
        Option name -> path of what the command reads (a built-in rig's name is no file and is
        never matched); no output may be one of them.
    plots
        Which of the outputs are figures: their extension must be a format matplotlib writes.
        The others are data files and must not have a figure's extension (``--out r.png`` is
        ``--out`` and ``--plot`` swapped).
    hdf5
        Which of the outputs are HDF5 files: their extension must not be a text format's
        (`TEXT_EXTENSIONS`: ``--out r.csv`` would hold HDF5 under a CSV name).

    Returns
    -------
    list of str
        The outputs that exist and will be replaced (``"--out r.h5"``), for the caller to say so.

    Raises
    ------
    UserError
        Naming the option and the path.
    """
    from highrate_common.files import OutputError, check_output_path

    for option, value in outputs.items():
        if value is not None and not str(value).strip():
            raise UserError(f"{option}: the path is empty: give a file name")
    given = {k: Path(v) for k, v in outputs.items() if v}
    for option, path in given.items():
        try:
            check_output_path(path)
        except OutputError as exc:
            raise UserError(f"{option} {exc}") from None
    names = list(given)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            if given[a].resolve() == given[b].resolve():
                raise UserError(f"{a} and {b} are the same file ({given[a]}): give two names")
    for option, path in given.items():
        for source, value in (inputs or {}).items():
            if value and _same_file(path, Path(value)):
                raise UserError(
                    f"{option} {path} is the input {source}: writing it would destroy the input"
                )
    for option, path in given.items():
        ext = path.suffix.lower().lstrip(".")
        if option in plots and ext not in PLOT_EXTENSIONS:
            raise UserError(
                f"{option} {path}: a plot needs one of the extensions "
                f"{', '.join('.' + e for e in PLOT_EXTENSIONS[:4])}, ... (got "
                f"{'.' + ext if ext else 'none'})"
            )
        if option in hdf5 and ext in TEXT_EXTENSIONS:
            raise UserError(
                f"{option} {path}: {option} writes an HDF5 file, which a .{ext} name would pass "
                "off as text: name it .h5"
            )
        if option not in plots and ext in PLOT_EXTENSIONS:
            raise UserError(
                f"{option} {path}: that is a figure's extension, but {option} writes a data "
                f"file{' (did you mean --plot?)' if '--plot' in outputs else ''}"
            )
    return [f"{option} {path}" for option, path in given.items() if path.is_file()]


def replacing_note(replaced: list[str]) -> str | None:
    """One line saying which existing files a run replaces (None when it replaces none)."""
    return f"replaced the existing {', '.join(replaced)}" if replaced else None
