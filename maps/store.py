"""HDF5 store of position maps (layout: shared/design/architecture.md, "Map file").

Datasets ``pin_position_m``, ``frequency_hz``, ``k_n_m``, ``m_kg``, ``c_ns_m`` (same length); root
attributes ``schema_version``, ``software_version``, ``created_utc``, ``rig_toml``, plus any other
provenance. The file is written atomically (`highrate_common.files`).
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from highrate_common.files import write_h5_atomically
from highrate_common.hdf5_safe import Unreachable, read_dataset
from maps.errors import MapError
from maps.lookup import _COLUMNS, PositionMap

SCHEMA_VERSION = 1
"""Version of the map-file layout written and read here."""

REQUIRED_ATTRIBUTES = ("schema_version", "software_version", "created_utc", "rig_toml")
#: The unit of each dataset (its ``unit`` attribute).
UNITS = {"pin_position_m": "m", "frequency_hz": "Hz", "k_n_m": "N/m", "m_kg": "kg",
         "c_ns_m": "N s/m"}


def save_map(position_map: PositionMap, path: str | Path) -> Path:
    """Write a map to HDF5 (atomically: the file appears whole or not at all).

    Parameters
    ----------
    position_map : PositionMap
        The map: its columns and its provenance (rig, versions, time).
    path : str or Path
        The file to write (replaced when it exists).

    Returns
    -------
    Path
        The file written.
    """

    def write(h5: h5py.File) -> None:
        for name in _COLUMNS:
            h5.create_dataset(name, data=getattr(position_map, name)).attrs["unit"] = UNITS[name]
        for key, value in position_map.provenance.items():
            # numbers as numbers, the rest (versions, times, the rig's text) as text
            is_number = isinstance(value, int | float) and not isinstance(value, bool)
            h5.attrs[key] = value if is_number else str(value)
        h5.attrs["schema_version"] = int(SCHEMA_VERSION)

    return write_h5_atomically(path, write)


def load_map(path: str | Path) -> PositionMap:
    """Read and check a map file.

    Parameters
    ----------
    path : str or Path
        A file from `save_map` (``highrate map --out``).

    Returns
    -------
    PositionMap
        The map, checked as `PositionMap` checks one made in memory.

    Raises
    ------
    MapError
        Not an HDF5 file, a foreign schema version, a missing dataset or attribute, a dataset
        reached through an external link or stored in other files (refused unread), a dataset
        that is not numeric, columns of different lengths, a table that is not monotone, or
        values no beam has (`PositionMap`); the message names the file and key.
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
            if name not in h5:
                raise MapError(
                    f"{path}: not a complete highrate map file: missing dataset '{name}'"
                )
            try:
                # reached within the file, its samples stored in it: a crafted map must not
                # turn another file's bytes into a column
                dataset = read_dataset(h5, "/" + name)
            except Unreachable as exc:
                raise MapError(f"{path}: {exc}") from None
            if dataset.dtype.kind not in "fiu":
                raise MapError(f"{path}: dataset '{name}' holds {dataset.dtype} values, not "
                               "numbers")
            columns[name] = np.asarray(dataset[()], dtype=float)
        provenance = {k: _text(v) for k, v in h5.attrs.items()}
    lengths = {name: c.shape for name, c in columns.items()}
    if len(set(lengths.values())) != 1:
        raise MapError(f"{path}: datasets differ in shape: {lengths}")
    try:
        return PositionMap(**columns, provenance=provenance)
    except MapError as exc:
        raise MapError(f"{path}: {exc}") from None


def _text(value) -> str | int | float:
    """An attribute as text, or as the number it holds."""
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if np.ndim(value) == 0:
        item = np.asarray(value).item()
        return item if isinstance(item, int | float) and not isinstance(item, bool) else str(item)
    return str(value)
