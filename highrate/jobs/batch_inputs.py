"""Which recordings a batch runs: DATA arguments (files, folders, globs) -> recordings and stems.

A file named on the command line is always a recording: if it is not one, its row says why.
A file found in a folder or by a glob is probed by its content first (`probe_recording`):
licences, READMEs, settings CSVs, result and map files are skipped, each with a note.
"""

from __future__ import annotations

import csv
import glob
import os
import stat
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from highrate.errors import UserError

#: Extensions of compressed files that the readers inflate; the stem drops them first.
COMPRESSION_EXTENSIONS = (".gz",)
#: Characters that make a DATA argument a glob pattern (when no such path exists).
GLOB_CHARACTERS = frozenset("*?[")


@dataclass(frozen=True)
class Recording:
    """One recording of a batch.

    Attributes
    ----------
    path
        The file as the user named it or as it was found under a named folder.
    stem
        The name of its result, ``OUT/STEM.h5`` (`result_stem`).
    """

    path: str
    stem: str


@dataclass(frozen=True)
class Skipped:
    """A file found in a folder or by a glob that is not a recording, and why."""

    path: str
    reason: str


@dataclass(frozen=True)
class FoundRecordings:
    """What the DATA arguments name: the recordings, in order, and the files skipped."""

    recordings: tuple[Recording, ...]
    skipped: tuple[Skipped, ...]


def result_stem(name: str) -> str:
    """The stem of a recording's result file: its name without compression and format extension.

    Examples
    --------
    >>> result_stem("a.txt.gz"), result_stem("trial.h5"), result_stem("run.2024-05-01.csv")
    ('a', 'trial', 'run.2024-05-01')
    >>> result_stem("NOTES")
    'NOTES'
    """
    base = Path(name).name
    for extension in COMPRESSION_EXTENSIONS:
        if base.lower().endswith(extension) and len(base) > len(extension):
            base = base[: -len(extension)]
            break
    stem = Path(base).stem
    return stem or base


def check_unique_stems(recordings: Sequence[Recording]) -> None:
    """Refuse two recordings that would write the same result file, naming both.

    Raises
    ------
    UserError
        ``two recordings would write STEM.h5: A and B``.
    """
    seen: dict[str, Recording] = {}
    for recording in recordings:
        # case-insensitive: on macOS and Windows file systems A.h5 and a.h5 are one file
        key = recording.stem.casefold()
        if key in seen:
            raise UserError(
                f"two recordings would write {recording.stem}.h5: {seen[key].path} and "
                f"{recording.path}; rename one, or run them in two batches"
            )
        seen[key] = recording


def find_recordings(data: Sequence[str], exclude: str | Path | None = None,
                    name: str = "DATA") -> FoundRecordings:
    """The recordings the DATA arguments name, each once, in the order they are named.

    Parameters
    ----------
    data
        Files, folders and glob patterns. A folder gives the recordings in it and in its
        sub-folders (sorted by name), except hidden files and folders (names starting with a
        dot). A pattern is expanded here too (``**`` included), for shells that do not.
    exclude
        A folder never searched (the batch's output folder: its results are no input).
    name
        How the messages name the arguments (``DATA``, or ``data`` for a call from Python).

    Raises
    ------
    UserError
        A DATA argument that names nothing (no such file or folder, a pattern without a match),
        or no recording at all.
    """
    excluded = _real(exclude) if exclude is not None else None
    recordings: list[Recording] = []
    skipped: list[Skipped] = []
    seen: set[str] = set()

    def add(path: str, explicit: bool) -> None:
        real = _real(path)
        if real in seen:
            return
        if not explicit:
            reason = _not_regular(path) or probe_recording(path)
            if reason is not None:
                skipped.append(Skipped(path, reason))
                return
        seen.add(real)
        recordings.append(Recording(path, result_stem(path)))

    for argument in data:
        if os.path.isdir(argument):
            for path in _walk(argument, excluded, skipped):
                add(path, explicit=False)
        elif os.path.lexists(argument):
            add(argument, explicit=True)
        elif GLOB_CHARACTERS & set(argument):
            matches = _shortest_spellings(glob.glob(argument, recursive=True))
            if not matches:
                raise UserError(f"{name} {argument}: the pattern matches no file")
            for match in matches:
                if os.path.isdir(match):
                    for path in _walk(match, excluded, skipped):
                        add(path, explicit=False)
                else:
                    add(match, explicit=False)
        else:
            raise UserError(f"{name} {argument}: no such file or folder")
    if not data:
        raise UserError("no recording named: give at least one file, folder or pattern")
    if not recordings:
        outputs = [d for d in data if excluded is not None and os.path.isdir(d)
                   and _real(d) == excluded]
        if outputs:
            raise UserError(f"{name} {outputs[0]}: is the output folder, which is never searched "
                            "for recordings: give the recordings' folder and another output "
                            "folder")
        shown = ", ".join(data[:3]) + (", ..." if len(data) > 3 else "")
        raise UserError(f"no recording in {shown}"
                        + (f" ({len(skipped)} files skipped: not recordings)" if skipped else ""))
    return FoundRecordings(tuple(recordings), tuple(skipped))


def _shortest_spellings(paths: Iterable[str]) -> list[str]:
    """`paths` sorted, each file or folder once, by its shortest spelling (a ``**`` pattern
    through a folder link that loops spells one file many ways)."""
    shortest: dict[str, str] = {}
    for path in paths:
        real = _real(path)
        known = shortest.get(real)
        if known is None or (len(path), path) < (len(known), known):
            shortest[real] = path
    return sorted(shortest.values())


def _not_regular(path: str) -> str | None:
    """Why a file found by a folder or a pattern is not read: it is no regular file (reading a
    named pipe can wait for ever, a device never end). None for a regular file, or one that
    cannot be looked at (it then fails in the batch, naming why)."""
    try:
        regular = stat.S_ISREG(os.stat(path).st_mode)
    except OSError:
        return None
    return None if regular else ("not a regular file (a named pipe, a socket or a device): "
                                 "name it to read it")


def _real(path: str | Path) -> str:
    return os.path.realpath(path)


def _walk(folder: str, excluded: str | None, skipped: list[Skipped]) -> Iterable[str]:
    """Files under `folder`, sorted, outside hidden folders and the excluded one; a folder that
    cannot be read and a link to a folder (not followed: it may loop) go to `skipped`."""
    def unreadable(error: OSError) -> None:
        skipped.append(Skipped(str(error.filename),
                               f"a folder that cannot be read ({error.strerror or error})"))

    for root, folders, files in os.walk(folder, onerror=unreadable):
        kept = []
        for name in sorted(folders):
            path = os.path.join(root, name)
            if name.startswith(".") or _real(path) == excluded:
                continue
            if os.path.islink(path):
                skipped.append(Skipped(path, "a link to a folder, not followed (name it to "
                                       "include its recordings)"))
                continue
            kept.append(name)
        folders[:] = kept
        if excluded is not None and _real(root) == excluded:
            continue
        for name in sorted(files):
            if not name.startswith("."):
                yield os.path.join(root, name)


def probe_recording(path: str | Path) -> str | None:
    """Why a file found in a folder is not a recording (None when it looks like one).

    Looks at the first bytes only: a DROPBEAR text file; an HDF5 file with ``/channels`` (a
    result or map file has none); a CSV file whose first row after the header holds a number (a
    README or a licence does not). A temporary output of a running job is no recording either.
    A file that cannot be read, or an HDF5 file that does not open (cut short, damaged), may be
    a recording: it is kept, and fails in the batch with its reason, not skipped unseen.
    """
    from highrate.io.readers import detect_format
    from highrate.io.readers.raw import read_head_bytes
    from highrate_common.files import PARTIAL_MARK

    path = Path(path)
    if PARTIAL_MARK in path.name:
        return "a temporary output file of a highrate job"
    try:
        kind = detect_format(path)
        if kind == "hdf5":
            return _hdf5_reason(path)
        if kind == "csv":
            return _csv_reason(read_head_bytes(path))
    except UserError as exc:
        return str(exc).removeprefix(f"{path}: ")
    except OSError:
        return None  # a recording that cannot be read fails in the batch, naming why
    return None


def _hdf5_reason(path: Path) -> str | None:
    import h5py

    try:
        with h5py.File(path, "r") as handle:
            if "channels" in handle:
                return None
            kind = "a result file" if "frequency_hz" in handle else "not a time-series file"
            return f"HDF5 without /channels: {kind}"
    except (OSError, KeyError, ValueError, RuntimeError):
        return None  # an HDF5 file that does not open (cut short, damaged) fails in the batch


def _csv_reason(head: bytes) -> str | None:
    """A text that is not a CSV recording: no header row, or a first row after it that is not
    one number (or an empty cell) per column of the header."""
    lines = head.decode("utf-8-sig", errors="replace").splitlines()
    if not lines:
        return "empty"
    if not lines[0].strip():
        return "text, not a recording (its first line is blank: no header row)"
    from highrate.io.readers.csv_text import csv_separator

    sep = csv_separator(lines[0], next((line for line in lines[1:] if line.strip()), ""))
    try:
        columns = len(next(csv.reader([lines[0]], delimiter=sep)))
    except csv.Error:  # a field beyond the csv module's limit (128 kB): no header of names
        return "text, not a recording (its first line is no header row of column names)"
    for line in lines[1:]:
        if line.strip():
            cells = line.split(sep)
            if len(cells) == columns and all(c.strip() == "" or _is_number(c) for c in cells):
                return None
            return ("text, not a recording (the row after the header is not one number per "
                    "column)")
    return None if len(head) >= 4096 else "a header row without data"


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True
