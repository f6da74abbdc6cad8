"""`EstimateResult`: what `highrate.estimate` returns and `highrate estimate` writes.

Per-sample outputs of the tracker, what produced them (method, settings, every derived number,
the nominal model), how long the chain took, and, when the recording has a true position, how
well the estimate did (`highrate.evaluation`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from highrate.errors import UserError
from highrate.runtime.settings import RunSettings
from reduction.model import ReducedModel

if TYPE_CHECKING:  # annotations only: the evaluation is imported where it is computed
    from highrate.evaluation import AccuracySummary, Dwell
    from highrate.evaluation.tracking import TrackingAccuracy
    from highrate.runtime.traces import PlotTraces
    from highrate.runtime.tracker import TrackerBlock


#: The per-sample outputs: attribute of `EstimateResult` -> result-file dataset.
OUTPUT_DATASETS = {
    "frequency_hz": "frequency_hz", "frequency_raw_hz": "frequency_raw_hz",
    "frequency_std_hz": "frequency_std_hz", "position_m": "pin_position_m",
    "position_std_m": "pin_position_std_m", "in_range": "position_in_range",
    "converged": "converged", "usable": "usable", "motion": "move_flag", "theta": "theta",
    "svmin": "svmin",
}


@dataclass(frozen=True)
class EstimateResult:
    """An estimate over a recording: its per-sample outputs, what produced them, how well.

    The per-sample outputs (arrays of N samples; theta N x P) are attributes too:
    ``frequency_hz``, ``frequency_std_hz`` (1 sigma, held over a silent beam),
    ``frequency_raw_hz`` (the estimator's own), ``position_m``, ``position_std_m`` (NaN without
    a map), ``in_range``, ``converged`` (known to 1 %), ``usable`` (a signal the single-DOF model
    explains), ``motion`` (a move flagged), ``theta`` and ``svmin``. They come from memory when
    the run kept them (`outputs`), else from the result file it wrote (`file`).

    Attributes
    ----------
    fs_hz, samples, skipped, wall_s
        Sample rate; samples; samples without a finite input (skipped by the estimator); the
        chain's wall time.
    method, parameters, settings, run_parameters, nominal, model
        What produced it: the method, the names of theta's entries, the settings (the user's
        knobs), every number the chain ran with, the nominal model and where it came from.
    has_position, frequency_range_hz
        Whether a map gives positions, and its frequency range.
    dwell_accuracy, tracking_accuracy, dwells, references_hz, split_references
        The accuracy figures against the dwell references and the true position (None
        without ground truth), the dwells and references they were scored on, and per dwell
        whether its reference spectrum has two peaks (an uncertain reference).
    notes
        What a user should know about the run, one line each.
    source, channel, t0_s, provenance
        The recording, its acceleration channel, its own time of the first sample; the map's
        provenance.
    outputs
        The per-sample outputs in memory (None when the run streamed them to `file`).
    acceleration_m_s2, true_position_m
        The recording's acceleration and true position in memory (None when not kept).
    file
        The result file the run wrote (None without one).
    traces
        The reduced traces its figure draws (`highrate.runtime.traces.PlotTraces`).
    figures
        The run's own figures: the estimate at the end (``final_*``), the share of converged
        samples, the median 1-sigma uncertainties.
    oracles
        The tracking figures of the offline short-window FFT trackers on the same recording
        (``"trailing"``, ``"centred"``; `highrate.evaluation.oracles`), with a true position.
    """

    fs_hz: float
    method: str
    parameters: tuple[str, ...]
    settings: RunSettings
    run_parameters: dict[str, Any]
    nominal: ReducedModel
    model: str
    samples: int
    skipped: int
    wall_s: float
    has_position: bool = True
    frequency_range_hz: tuple[float, float] | None = None
    dwell_accuracy: AccuracySummary | None = None
    tracking_accuracy: TrackingAccuracy | None = None
    dwells: tuple[Dwell, ...] = ()
    references_hz: np.ndarray | None = None
    split_references: tuple[bool, ...] = ()
    notes: tuple[str, ...] = ()
    source: str = ""
    channel: str = ""
    t0_s: float = 0.0
    provenance: dict[str, Any] = field(default_factory=dict)
    outputs: TrackerBlock | None = None
    acceleration_m_s2: np.ndarray | None = None
    true_position_m: np.ndarray | None = None
    file: Path | None = None
    traces: PlotTraces | None = None
    figures: dict[str, Any] = field(default_factory=dict)
    oracles: dict[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        where = f", file {str(self.file)!r}" if self.file is not None else ""
        scores = []
        if self.dwell_accuracy is not None:
            scores.append(f"dwell median {100 * self.dwell_accuracy.median_error:.3f} %")
        if self.tracking_accuracy is not None:
            scores.append(f"position RMSE {1e3 * self.tracking_accuracy.rmse_m:.2f} mm")
        shown = "".join(f", {text}" for text in scores)
        return (f"EstimateResult({self.samples} samples at {self.fs_hz:g} Hz, method "
                f"{self.method!r}{shown}, {_count(len(self.notes), 'note')}{where}; .summary() for "
                "all the figures)")

    def __getattr__(self, name: str) -> np.ndarray:
        # the per-sample outputs: from memory, else from the result file
        if name not in OUTPUT_DATASETS:
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
        outputs = self.__dict__.get("outputs")
        if outputs is not None:
            return getattr(outputs, name)
        path = self.__dict__.get("file")
        if path is None:
            raise AttributeError(f"{name}: this run kept no per-sample outputs (give it a "
                                 "result file to write, out=...)")
        import h5py

        with h5py.File(path, "r") as h5:
            values = np.asarray(h5[OUTPUT_DATASETS[name]][()])
        return values.astype(bool) if values.dtype == np.uint8 else values

    @property
    def time_s(self) -> np.ndarray:
        """Sample times from the first sample (s)."""
        return np.arange(self.samples) / self.fs_hz

    @property
    def us_per_sample(self) -> float:
        """The chain's wall time per sample (microseconds)."""
        return 1e6 * self.wall_s / max(self.samples, 1)

    def save(self, path: str | Path) -> Path:
        """Write the result file (layout: docs/reference/files.md), atomically.

        Raises
        ------
        HighrateError
            A path that is not a str or os.PathLike, one with a figure's or a text extension,
            or a run that kept no per-sample outputs (`UserError`).

        Examples
        --------
        >>> import highrate, tempfile, pathlib                                # doctest: +SKIP
        >>> res.save(pathlib.Path(tempfile.mkdtemp()) / "r.h5")               # doctest: +SKIP
        """
        from highrate.io.paths import check_outputs
        from highrate.io.result_file import write_result

        check_outputs({"path": _output_path(path)}, plots=(), hdf5=("path",))
        return write_result(path, self)

    def plot(self, path: str | Path) -> Path:
        """Draw the estimate against the references and the true position (PNG, PDF, SVG).

        A `UserError` names a path whose extension is no figure's (``highrate.io.paths``).
        """
        from highrate.io.paths import check_outputs
        from highrate.plots import plot_estimate

        check_outputs({"path": _output_path(path)}, plots=("path",))
        return plot_estimate(path, self)

    def summary(self) -> dict[str, Any]:
        """The figures of the run as one JSON-ready mapping (``highrate estimate --json``):
        numbers, strings, lists and mappings, a figure that is not finite as None."""
        from highrate.io.json_values import jsonable

        values: dict[str, Any] = {
            "source": self.source, "channel": self.channel, "fs_hz": self.fs_hz,
            "samples": self.samples, "method": self.method, "model": self.model,
            "nominal": self.nominal.to_dict(), "wall_s": self.wall_s,
            "us_per_sample": self.us_per_sample, "skipped": self.skipped,
            "parameters": list(self.parameters), **self.figures,
            "settings": self.settings.to_dict(), "run_parameters": self.run_parameters,
            "notes": list(self.notes),
        }
        if self.dwell_accuracy is not None:
            values["accuracy"] = self.dwell_accuracy.as_dict()
        if self.tracking_accuracy is not None:
            values["tracking"] = self.tracking_accuracy.as_dict()
        if self.oracles:
            values["oracles"] = {name: o.as_dict() for name, o in self.oracles.items()}
        if self.file is not None:
            values["file"] = str(self.file)
        return jsonable(values)


def _output_path(path: Any) -> str:
    """An output's path as text, or a `UserError`: a str or an os.PathLike."""
    if not isinstance(path, str | os.PathLike):
        raise UserError(f"path: expected a file's path (str or pathlib.Path), got "
                        f"{type(path).__name__} {path!r}")
    return os.fspath(path)


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}" + ("" if n == 1 else "s")
