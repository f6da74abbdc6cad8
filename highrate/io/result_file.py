"""The result file of `highrate estimate` (schema 2): write it block by block, read it back.

Layout (docs/reference/files.md):

* datasets, one value per sample (each with a ``unit`` attribute): ``time_s`` (float64),
  ``frequency_hz``, ``frequency_std_hz``, ``frequency_raw_hz``, ``pin_position_m``,
  ``pin_position_std_m``, ``svmin``, ``true_pin_position_m`` (when the recording has one;
  float32: 7 significant digits, far below the estimate's own uncertainty), ``theta`` (N x P,
  float32), and the flags ``converged``, ``usable``, ``move_flag``, ``position_in_range``
  (uint8);
* root attributes: ``schema_version``, ``software_version``, ``created_utc``, the recording
  (``data_source``, ``channel``, ``fs_hz``, ``t0_s``, ``samples``, ``skipped_samples``), the run
  (``method``, ``parameters``, ``model_source``, ``us_per_sample``), the map's provenance
  (``map_created_utc``, ``map_software_version``, ``map_rig_toml``) and ``notes``;
* groups of attributes, numbers stored as numbers: ``settings`` (the knobs), ``run_parameters``
  (every number the chain ran with), ``nominal_model``, ``accuracy`` and ``tracking`` (the
  scores, when the recording has a true position).

Datasets are chunked and grow as blocks are appended (`ResultWriter`), so a long recording is
written as it is estimated; the file appears under its name only when complete
(`highrate_common.files`). Schema 1 files (float64, gzip, settings as JSON text) are read too.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from highrate.errors import UserError


class OutputBlock(Protocol):
    """A block of the chain's per-sample outputs (`highrate.runtime.tracker.TrackerBlock` is
    one): theta and the fields `SAMPLE_DATASETS` names."""

    frequency_hz: np.ndarray
    theta: np.ndarray


class StoredRun(Protocol):
    """What a result file stores of a run (`highrate.runtime.result.EstimateResult` is one)."""

    source: str
    channel: str
    fs_hz: float
    t0_s: float
    samples: int
    skipped: int
    method: str
    parameters: tuple[str, ...]
    model: str
    notes: tuple[str, ...]
    provenance: dict[str, Any]
    settings: Any
    run_parameters: dict[str, Any]
    nominal: Any
    dwell_accuracy: Any
    tracking_accuracy: Any
    oracles: dict[str, Any]
    outputs: OutputBlock | None
    file: Path | None
    true_position_m: np.ndarray | None
    acceleration_m_s2: np.ndarray | None

    @property
    def us_per_sample(self) -> float: ...

RESULT_SCHEMA_VERSION = 2
#: The groups of attributes a result file has (each empty when the run had none).
GROUPS = ("settings", "run_parameters", "nominal_model", "accuracy", "tracking", "oracles")
#: Samples per HDF5 chunk.
CHUNK = 1 << 16
#: Chunk cache of each dataset while it is written: the widest chunk (time_s, 512 KiB) fits.
#: The blocks arrive whole chunks at a time and are written once, so a larger cache only holds
#: memory (HDF5 2.0's default is 8 MiB per open dataset: 100 MB for a result file's datasets).
WRITE_CHUNK_CACHE_BYTES = 1 << 20
#: Per-sample datasets: name -> (unit, dtype, the TrackerBlock field it holds).
SAMPLE_DATASETS: dict[str, tuple[str, str, str]] = {
    "frequency_hz": ("Hz", "float32", "frequency_hz"),
    "frequency_std_hz": ("Hz", "float32", "frequency_std_hz"),
    "frequency_raw_hz": ("Hz", "float32", "frequency_raw_hz"),
    "pin_position_m": ("m", "float32", "position_m"),
    "pin_position_std_m": ("m", "float32", "position_std_m"),
    "svmin": ("1", "float32", "svmin"),
    "converged": ("1", "uint8", "converged"),
    "usable": ("1", "uint8", "usable"),
    "move_flag": ("1", "uint8", "motion"),
    "position_in_range": ("1", "uint8", "in_range"),
}


def _flat(prefix: str, value: Any, out: dict[str, Any]) -> None:
    """Nested mappings as dotted keys; lists of numbers as arrays; None left out."""
    if isinstance(value, Mapping):
        for k, v in value.items():
            _flat(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif value is None:
        return
    elif isinstance(value, bool | np.bool_):
        out[prefix] = bool(value)
    elif isinstance(value, int | float | np.integer | np.floating):
        out[prefix] = value
    elif isinstance(value, str):
        out[prefix] = value
    elif isinstance(value, list | tuple | np.ndarray):
        items = list(value)
        if items and all(isinstance(v, str) for v in items):
            out[prefix] = json.dumps(items)
        else:
            out[prefix] = np.asarray([math.nan if v is None else v for v in items], dtype=float)
    else:
        out[prefix] = str(value)


def _write_group(h5: Any, name: str, values: Mapping[str, Any]) -> None:
    group = h5.require_group(name)
    flat: dict[str, Any] = {}
    _flat("", values, flat)
    for key, value in flat.items():
        group.attrs[key] = value


class ResultWriter:
    """Appends the tracker's blocks to a result file's chunked datasets.

    Parameters
    ----------
    h5
        An open, writable h5py File (a staged temporary file, see `write_result`).
    fs_hz
        Sample rate (``time_s`` = n / fs).
    n_parameters
        Columns of ``theta``.
    with_truth
        Whether the blocks carry a true position: then the file holds it
        (``true_pin_position_m``) and the acceleration (``acceleration_m_s2``), so that the run
        can be scored, and re-scored later, from the file alone.
    """

    def __init__(self, h5: Any, fs_hz: float, n_parameters: int, with_truth: bool) -> None:
        self.h5 = h5
        self.fs_hz = float(fs_hz)
        self.samples = 0
        self.with_truth = with_truth
        self._datasets: dict[str, Any] = {}

        def create(name: str, unit: str, dtype: str, width: int | None = None) -> None:
            shape = (0,) if width is None else (0, width)
            maxshape = (None,) if width is None else (None, width)
            chunks = (CHUNK,) if width is None else (CHUNK, width)
            ds = h5.create_dataset(name, shape=shape, maxshape=maxshape, dtype=dtype,
                                   chunks=chunks, rdcc_nbytes=WRITE_CHUNK_CACHE_BYTES,
                                   compression="lzf" if dtype == "uint8" else None)
            ds.attrs["unit"] = unit
            self._datasets[name] = ds

        create("time_s", "s", "float64")
        create("theta", "1", "float32", n_parameters)
        for name, (unit, dtype, _) in SAMPLE_DATASETS.items():
            create(name, unit, dtype)
        if with_truth:
            create("true_pin_position_m", "m", "float32")
            create("acceleration_m_s2", "m/s^2", "float32")

    def columns(self) -> H5Columns:
        """The samples written so far, as `highrate.evaluation.columns.Columns`."""
        return H5Columns(self.h5, self.fs_hz, self.samples)

    def add(self, start: int, signal: Any, out: OutputBlock) -> None:
        """Append one block (a `highrate.runtime.pipeline.BlockSink`).

        Each dataset grows by the block and takes it in one low-level write (h5py's slicing
        costs more than the write itself at these sizes). Values of another dtype than the
        dataset's are converted: the per-sample estimates by numpy, theta, the true position and
        the acceleration by HDF5 on the way in.
        """
        n = out.frequency_hz.size
        if n == 0:
            return
        stop = self.samples + n
        put = self._put
        put("time_s", np.arange(self.samples, stop) / self.fs_hz)
        put("theta", out.theta)
        for name, (_, dtype, field_name) in SAMPLE_DATASETS.items():
            values = np.asarray(getattr(out, field_name))
            if values.dtype == np.bool_ and dtype == "uint8":
                values = values.view(np.uint8)  # the same bytes: 0 and 1
            put(name, values.astype(dtype, copy=False))
        if self.with_truth:
            truth = signal.true_position_m if signal is not None else None
            put("true_pin_position_m",
                truth if truth is not None else np.full(n, math.nan, dtype=np.float32))
            acceleration = signal.acceleration_m_s2 if signal is not None else None
            put("acceleration_m_s2", acceleration if acceleration is not None and
                acceleration.size == n else np.full(n, math.nan, dtype=np.float32))
        self.samples = stop

    def _put(self, name: str, values: np.ndarray) -> None:
        """Append `values` (n or n x width) to dataset `name` after its `samples` rows."""
        from h5py import h5s

        ds = self._datasets[name]
        values = np.ascontiguousarray(values)
        n = values.shape[0]
        ds.resize(self.samples + n, axis=0)
        file_space = ds.id.get_space()
        file_space.select_hyperslab((self.samples, *(0,) * (values.ndim - 1)), values.shape)
        ds.id.write(h5s.create_simple(values.shape), file_space, values)


class H5Columns:
    """`highrate.evaluation.columns.Columns` over the datasets of an open result file."""

    def __init__(self, h5: Any, fs_hz: float, samples: int) -> None:
        self._h5 = h5
        self.fs_hz = float(fs_hz)
        self.samples = int(samples)

    def has(self, name: str) -> bool:
        """Whether the file has a dataset `name`."""
        return name in self._h5

    def read(self, name: str, start: int = 0, stop: int | None = None) -> np.ndarray:
        """Samples ``start <= n < stop`` of dataset `name`."""
        from highrate.evaluation.columns import as_stored

        stop = self.samples if stop is None else min(stop, self.samples)
        return as_stored(name, self._h5[name][start:max(start, stop)])


def output_columns(out: OutputBlock, fs_hz: float, acceleration: np.ndarray | None = None,
                   true_position: np.ndarray | None = None) -> Any:
    """In-memory outputs as `Columns` with the result file's names (and its precision)."""
    from highrate.evaluation.columns import ArrayColumns

    arrays = {name: getattr(out, field_name)
              for name, (_, _, field_name) in SAMPLE_DATASETS.items()}
    if true_position is not None:
        arrays["true_pin_position_m"] = true_position
        arrays["acceleration_m_s2"] = acceleration
    return ArrayColumns(arrays, fs_hz)


def write_attributes(h5: Any, result: StoredRun) -> None:
    """The result's description: root attributes and the groups of the module notes."""
    from highrate import __version__

    a = h5.attrs
    a["schema_version"] = RESULT_SCHEMA_VERSION
    a["software_version"] = __version__
    a["created_utc"] = datetime.now(UTC).isoformat(timespec="seconds")
    a["data_source"] = result.source
    a["channel"] = result.channel
    a["fs_hz"] = result.fs_hz
    a["t0_s"] = result.t0_s
    a["samples"] = result.samples
    a["skipped_samples"] = result.skipped
    a["method"] = result.method
    a["parameters"] = json.dumps(list(result.parameters))
    a["model_source"] = result.model
    a["us_per_sample"] = result.us_per_sample
    a["notes"] = json.dumps(list(result.notes))
    for key in ("created_utc", "software_version", "rig_toml"):
        if key in result.provenance:
            a[f"map_{key}"] = str(result.provenance[key])
    _write_group(h5, "settings", result.settings.to_dict())
    _write_group(h5, "run_parameters", result.run_parameters)
    _write_group(h5, "nominal_model", result.nominal.to_dict())
    if result.dwell_accuracy is not None:
        _write_group(h5, "accuracy", result.dwell_accuracy.as_dict())
    if result.tracking_accuracy is not None:
        _write_group(h5, "tracking", result.tracking_accuracy.as_dict())
    if result.oracles:
        _write_group(h5, "oracles", {name: o.as_dict() for name, o in result.oracles.items()})


def write_result(path: str | Path, result: StoredRun, atomic: bool = True) -> Path:
    """Write an in-memory result as a result file.

    ``atomic`` (default): staged under a temporary name and renamed into place; False: `path`
    is itself a staged temporary file of the caller's (`highrate_common.files.StagedOutputs`).
    """
    from highrate.io.recording import SignalBlock
    from highrate_common.files import h5_file_for_writing

    if result.outputs is None:
        if result.file is None:
            raise UserError("this result kept no per-sample outputs to write (a run over a file "
                            "without out): give estimate_file an out, or use estimate")
        import shutil

        def write(target: str | Path) -> None:
            shutil.copyfile(result.file, target)
    else:
        def write(target: str | Path) -> None:
            with h5_file_for_writing(target) as h5:
                truth = result.true_position_m
                writer = ResultWriter(h5, result.fs_hz, len(result.parameters),
                                      truth is not None)
                acceleration = result.acceleration_m_s2
                writer.add(0, SignalBlock(np.zeros(0) if acceleration is None else acceleration,
                                          true_position_m=truth), result.outputs)
                write_attributes(h5, result)

    if not atomic:
        write(path)
        return Path(path)
    from highrate_common.files import write_atomically

    return write_atomically(path, write)


def _attribute(value: Any) -> Any:
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def _read_group(h5: Any, name: str) -> dict[str, Any]:
    from highrate_common.hdf5_safe import open_path

    if name not in h5:
        return {}
    return {k: _attribute(v) for k, v in open_path(h5, "/" + name).attrs.items()}


def read_result(path: str | Path) -> dict[str, Any]:
    """A result file's datasets (as arrays) and attributes, schema 1 or 2.

    Returns
    -------
    dict
        ``{"schema_version", "datasets": {name: array}, "attributes": {...}}`` and one mapping per
        group of attributes (`GROUPS`: "settings", "run_parameters", "nominal_model",
        "accuracy", "tracking", "oracles"; oracles' figures as "trailing.rmse_m" and the
        like); schema 1's JSON attributes are decoded into the same places.

    Raises
    ------
    UserError
        Not a highrate result file, or one whose objects lie in other files (an external link,
        external storage, a virtual dataset: refused unread, as in a recording); naming the
        file.
    """
    import h5py

    from highrate_common.hdf5_safe import Unreachable, open_path, stored_here

    path = Path(path)
    if path.is_dir():
        raise UserError(f"{path}: is a folder, not a result file")
    if not path.exists():
        raise UserError(f"{path}: no such result file")
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise UserError(f"{path}: not a readable HDF5 file ({exc})") from None
    with h5:
        if "channels" in h5:
            raise UserError(f"{path}: this is a time-series recording, not a result file "
                            "(highrate.read_recording reads it)")
        if "time_s" not in h5 and "pin_position_m" in h5 and "rig_toml" in h5.attrs:
            raise UserError(f"{path}: this is a position map (highrate map), not a result file "
                            "(maps.load_map reads it)")
        if "frequency_hz" not in h5 or "schema_version" not in h5.attrs:
            raise UserError(f"{path}: not a highrate result file")
        version = int(np.asarray(h5.attrs["schema_version"]).item())
        if version not in (1, RESULT_SCHEMA_VERSION):
            raise UserError(f"{path}: result schema version {version}, this highrate reads 1 "
                            f"and {RESULT_SCHEMA_VERSION}")
        datasets = {}
        try:
            for name in h5:
                item = open_path(h5, "/" + name)
                if isinstance(item, h5py.Dataset):
                    datasets[name] = np.asarray(stored_here(item, "/" + name)[()])
            attributes = {k: _attribute(v) for k, v in h5.attrs.items()}
            groups = {name: _read_group(h5, name) for name in GROUPS}
        except Unreachable as exc:
            raise UserError(f"{path}: {exc}") from None
        out = {"schema_version": version, "datasets": datasets, "attributes": attributes,
               **groups}
    if version == 1:
        for key, target in (("estimator_settings", "settings"),
                            ("conditioning_settings", "run_parameters")):
            if key in attributes and isinstance(attributes[key], str):
                out[target].update(json.loads(attributes[key]))
    return out
