"""The HDF5 time-series layout: ``/channels/NAME/data`` with attributes ``fs`` and ``unit_str``."""

from __future__ import annotations

import io
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from highrate.errors import UserError
from highrate.io.readers.checks import check_caller_rate, positive_rate
from highrate_common.hdf5_safe import Missing, Unreachable, open_path, shown, storage_problem

#: What h5py raises when it cannot do what is asked of a file (a dangling soft link, an external
#: link to a missing file, a filter it does not have, a type it cannot convert, a damaged
#: block): each becomes one line naming the file and the object, never a traceback.
_H5_ERRORS = (KeyError, OSError, TypeError, ValueError, RuntimeError)


def _h5_message(exc: BaseException) -> str:
    """The first line of an h5py error (a KeyError's text without the quotes around it)."""
    text = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
    lines = str(text).strip().splitlines()
    return lines[0].strip() if lines else type(exc).__name__


class Hdf5Recording:
    """An HDF5 recording opened for reading: its channels' rate, length and units, checked, and
    their samples read in slices (`chunks`), as often as asked. No sample is read on opening.
    """

    def __init__(self, source: Path | io.BytesIO, where: str, fs_hz: float | None) -> None:
        import h5py  # imported here: only this reader needs it

        try:
            self._file = h5py.File(source, "r")
        except _H5_ERRORS as exc:
            raise UserError(f"{where}: not a readable HDF5 file ({_h5_message(exc)})") from None
        self.where = where
        try:
            self._datasets, self.units, self.fs_hz = _hdf5_layout(self._file, where, fs_hz)
        except UserError:
            self.close()
            raise
        except _H5_ERRORS as exc:  # what the checks of each object did not foresee
            self.close()
            raise UserError(f"{where}: cannot read the HDF5 file ({_h5_message(exc)})") from None
        self.samples = len(next(iter(self._datasets.values())))

    def chunks(self, names: list[str], size: int) -> Iterator[dict[str, np.ndarray]]:
        """The samples of channels ``names`` as float arrays of ``size`` samples (the last one
        shorter); an infinite value is an error naming its sample."""
        for lo in range(0, self.samples, size):
            yield {name: self._slice(name, lo, lo + size) for name in names}

    def _slice(self, name: str, lo: int, hi: int) -> np.ndarray:
        key = f"/channels/{name}/data"
        try:
            values = np.asarray(self._datasets[name][lo:hi], dtype=float)
        except _H5_ERRORS as exc:
            raise UserError(f"{self.where}: {key} cannot be read ({_h5_message(exc)})") from None
        bad = np.flatnonzero(np.isinf(values))
        if bad.size:
            raise UserError(f"{self.where}: {key} holds an infinite value (sample "
                            f"{lo + int(bad[0])}); mark a missing sample with NaN")
        return values

    def close(self) -> None:
        """Close the file."""
        self._file.close()


def _hdf5_layout(handle, where: str, fs_hz: float | None):
    """Channel name -> dataset, channel name -> unit, and the rate, all checked."""
    datasets, units, rates, from_caller = _hdf5_channels(handle, where, fs_hz)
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
        if len(datasets[name]) != len(datasets[first]):
            raise UserError(
                f"{where}: channels of different lengths: {first} has {len(datasets[first])}, "
                f"{name} has {len(datasets[name])}"
            )
    check_caller_rate(rates[first], fs_hz, where)
    return datasets, units, rates[first]


def _found_instead(handle, shown_at_most: int = 5) -> str:
    """What the file's root holds, by the links' names (no object is opened)."""
    names = list(handle.keys())
    if not names:
        return " (the file is empty)"
    more = f", ... ({len(names)} in all)" if len(names) > shown_at_most else ""
    return f" (its root holds {', '.join(shown(n) for n in names[:shown_at_most])}{more})"


def _hdf5_channels(handle, where: str, fs_hz: float | None):
    """Channel name -> dataset, unit, rate, and the channels whose rate is the caller's.

    Every object is reached by `highrate_common.hdf5_safe.open_path` (never through a link
    to another file).
    """
    import h5py

    datasets: dict[str, h5py.Dataset] = {}
    units: dict[str, str] = {}
    rates: dict[str, float] = {}
    from_caller: set[str] = set()  # channels without an fs attribute, at the caller's rate
    try:
        group = open_path(handle, "/channels")
    except Missing:
        group = None
    except Unreachable as exc:
        raise UserError(f"{where}: {exc}") from None
    if not isinstance(group, h5py.Group) or not len(group):
        raise UserError(f"{where}: no group /channels with channel groups in it"
                        f"{_found_instead(handle)}: not a highrate time series, whose "
                        "channels are /channels/NAME/data with attributes fs (Hz) and "
                        "unit_str (docs/reference/files.md); write one with "
                        "highrate.io.timeseries.write_time_series, or give the arrays to "
                        "highrate.estimate")
    for name in group.keys():
        key = f"/channels/{name}"
        try:
            item = open_path(handle, key)
        except Unreachable as exc:
            raise UserError(f"{where}: {exc}") from None
        if not isinstance(item, h5py.Group) or not item.id.links.exists(b"data"):
            raise UserError(f"{where}: {shown(key)} has no dataset 'data'")
        if "fs" not in item.attrs:
            if fs_hz is None:
                raise UserError(f"{where}: {shown(key)} has no attribute 'fs' (sample "
                                f"rate){_misplaced_rate(handle, name)}: add it, or give the "
                                "rate (--fs; fs_hz from Python)")
            # the caller's rate fills the gap
            rates[name] = positive_rate(fs_hz, f"{where}: --fs")
            from_caller.add(name)
        else:
            rates[name] = _hdf5_rate(item.attrs["fs"], f"{where}: {shown(key)}")
        datasets[name] = _hdf5_dataset(handle, f"{key}/data", where)
        units[name] = _hdf5_unit(item.attrs.get("unit_str", ""), f"{where}: {shown(key)}")
    return datasets, units, rates, from_caller


def _misplaced_rate(handle, name: str) -> str:
    """A hint when the rate sits on the dataset rather than on its group."""
    import h5py

    try:
        data = open_path(handle, f"/channels/{name}/data")
    except Unreachable:
        return ""
    if isinstance(data, h5py.Dataset) and "fs" in data.attrs:
        return (f" (/channels/{shown(name)}/data has one: the layout keeps 'fs' and 'unit_str' "
                f"on the group /channels/{shown(name)})")
    return ""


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
    return positive_rate(float(values.reshape(())), where)


def _hdf5_unit(value, where: str) -> str:
    """A ``unit_str`` attribute as text: a string, or an array of one string.

    Some writers store every attribute as an array (MATLAB's ``h5writeatt`` of a cell, h5py of
    a list): one string in it is the unit. A number or several strings are refused, naming the
    channel; read as text they would have become a unit such as ``"[b'g']"``, refused later
    without saying where it came from.
    """
    values = np.asarray(value)
    if values.size == 1 and values.dtype.kind in "OSU":
        first = values.reshape(-1)[0]
        if isinstance(first, bytes):
            return first.decode(errors="replace").strip()
        if isinstance(first, str):
            return first.strip()
    if values.dtype.kind in "OSU":
        raise UserError(f"{where}: attribute 'unit_str' holds {values.size} strings, not one "
                        "unit")
    raise UserError(f"{where}: attribute 'unit_str' is {values.tolist()!r}, not a unit string "
                    "(such as 'm/s^2' or 'g')")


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


def _hdf5_dataset(handle, key: str, where: str):
    """The dataset at ``key``, checked to be a 1-D array of integers or floats stored in the
    file; anything else is one line naming ``key``. No sample is read."""
    import h5py

    try:
        data = open_path(handle, key)
    except Unreachable as exc:
        raise UserError(f"{where}: {exc}") from None
    if not isinstance(data, h5py.Dataset):
        what = "a group" if isinstance(data, h5py.Group) else f"a {type(data).__name__}"
        raise UserError(f"{where}: {shown(key)} is {what}, not a dataset of samples")
    key = shown(key)
    # before its shape: the extent of a virtual dataset with unlimited mappings is found by
    # opening its source files
    problem = storage_problem(data, key)
    if problem:
        raise UserError(f"{where}: {problem}")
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
    return data
