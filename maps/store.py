"""HDF5 store of position maps (layout: shared/design/architecture.md, "Map file").

Datasets ``pin_position_m``, ``frequency_hz``, ``k_n_m``, ``m_kg``, ``c_ns_m`` (same length); root
attributes ``schema_version``, ``software_version``, ``created_utc``, ``rig_toml``, plus any other
provenance. Writes go to a temporary file in the same folder that is renamed into place.
"""

from __future__ import annotations

import io
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import h5py
import numpy as np

from maps.errors import MapError
from maps.lookup import _COLUMNS, PositionMap

SCHEMA_VERSION = 1
"""Version of the map-file layout written and read here."""

REQUIRED_ATTRIBUTES = ("schema_version", "software_version", "created_utc", "rig_toml")


def check_output_path(path: str | Path) -> Path:
    """An output path whose folder exists and takes a new file, and which is not a folder.

    The folder is probed by creating and removing an empty file in it (permission bits alone
    do not tell: root ignores them, an immutable or read-only mounted folder refuses anyway),
    so that a run is refused before its work, not after it has replaced its other outputs.

    Raises
    ------
    MapError
        Naming the path and the reason.
    """
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise MapError(f"{path}: cannot write: folder {folder} does not exist")
    if path.is_dir():
        raise MapError(f"{path}: cannot write: it is a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".probe", dir=folder)
    except OSError as exc:
        raise MapError(f"{path}: cannot write in folder {folder}: {exc.strerror or exc}") from None
    os.close(fd)
    os.unlink(probe)
    return path


def write_atomically(path: str | Path, write: Callable[[str], None]) -> Path:
    """Call ``write(temporary_path)``, then rename the temporary file to `path`.

    The temporary sits beside `path`, so the rename is atomic: an interrupted or failing write
    leaves no partial file at `path` (and removes the temporary). The file gets the usual
    permissions (0666 less the umask), not mkstemp's private 0600.
    """
    path = check_output_path(path)
    if path.is_symlink():  # write the file the link points to; the link stays a link
        path = Path(os.path.realpath(path))
    if path.exists() and not path.is_file():
        raise MapError(f"{path}: cannot write: it is not a regular file (a device or a pipe)")
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:  # name the file asked for, not the temporary one
        raise MapError(f"{path}: cannot write: {exc.strerror or exc}") from None
    os.close(fd)
    try:
        write(tmp_name)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp_name, 0o666 & ~umask)
        os.replace(tmp_name, path)
    except OSError as exc:
        Path(tmp_name).unlink(missing_ok=True)
        raise MapError(f"{path}: cannot write: {exc.strerror or exc}") from None
    except BaseException:
        Path(tmp_name).unlink(missing_ok=True)
        raise
    return path


def write_h5_atomically(path: str | Path, write: Callable[[h5py.File], None]) -> Path:
    """Call ``write(h5file)`` on a new HDF5 file that appears at `path` only when complete."""

    def write_file(tmp_name: str) -> None:
        # HDF5 writes into memory and Python writes the image: a full disk or a size limit is
        # then one OSError from Python's write. Writing to disk itself, HDF5 failed over and
        # over as its objects were freed after the error, and the process died (SIGSEGV) at
        # exit. The cost is the file's size in memory while it is written (31 bytes per
        # sample for a result file).
        image = io.BytesIO()
        with h5py.File(image, "w") as h5:
            write(h5)
        with open(tmp_name, "wb") as stream:
            stream.write(image.getbuffer())

    return write_atomically(path, write_file)


def write_text_atomically(path: str | Path, text: str) -> Path:
    """Write a UTF-8 text file that appears at `path` only when complete."""
    return write_atomically(path, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))


def save_map(position_map: PositionMap, path: str | Path) -> Path:
    """Write a map to HDF5 (atomically)."""

    def write(h5: h5py.File) -> None:
        for name in _COLUMNS:
            h5.create_dataset(name, data=getattr(position_map, name))
        for key, value in position_map.provenance.items():
            h5.attrs[key] = str(value)
        h5.attrs["schema_version"] = int(SCHEMA_VERSION)

    return write_h5_atomically(path, write)


def load_map(path: str | Path) -> PositionMap:
    """Read and check a map file.

    Raises
    ------
    MapError
        Not an HDF5 file, a foreign schema version, a missing dataset or attribute, columns of
        different lengths, or a table that is not monotone; the message names the file and key.
    """
    path = Path(path)
    if not path.is_file():
        raise MapError(f"{path}: no such map file")
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise MapError(f"{path}: not a readable HDF5 file ({exc})") from None
    with h5:
        if "time_s" in h5 or "channels" in h5:
            kind = "an estimate result file" if "time_s" in h5 else "a time-series recording"
            raise MapError(f"{path}: this is {kind}, not a map file (build one with highrate map)")
        if "schema_version" not in h5.attrs:
            raise MapError(f"{path}: not a highrate map file (no 'schema_version' attribute)")
        version = int(np.asarray(h5.attrs["schema_version"]).item())
        if version != SCHEMA_VERSION:
            raise MapError(
                f"{path}: map schema version {version}, this software reads {SCHEMA_VERSION}"
            )
        for key in REQUIRED_ATTRIBUTES:
            if key not in h5.attrs:
                raise MapError(
                    f"{path}: not a complete highrate map file: missing root attribute '{key}'"
                )
        columns = {}
        for name in _COLUMNS:
            if name not in h5 or not isinstance(h5[name], h5py.Dataset):
                raise MapError(
                    f"{path}: not a complete highrate map file: missing dataset '{name}'"
                )
            columns[name] = np.asarray(h5[name][()], dtype=float)
        provenance = {k: _text(v) for k, v in h5.attrs.items()}
    lengths = {name: c.shape for name, c in columns.items()}
    if len(set(lengths.values())) != 1:
        raise MapError(f"{path}: datasets differ in shape: {lengths}")
    try:
        return PositionMap(**columns, provenance=provenance)
    except MapError as exc:
        raise MapError(f"{path}: {exc}") from None


def _text(value) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    return str(np.asarray(value).item()) if np.ndim(value) == 0 else str(value)
