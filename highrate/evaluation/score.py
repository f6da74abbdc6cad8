"""Scoring an estimate against a recording's true position: dwell references and tracking.

:func:`score_columns` reads the run through `highrate.evaluation.columns.Columns` a slice at a
time: each dwell's reference reads its own slice of the acceleration (at most 2^18 samples),
and every figure is a running sum, a count or an exact streaming percentile over slices, in
memory that does not grow with the recording. The dwell detector is the exception: it runs on
the true position thinned to about 1 kS/s, held whole (8 bytes per millisecond of recording,
about 67 at the detector's peak; `references.detect_dwells_columns`).
:func:`score_estimate` is the same over arrays in memory, read at the precision a result file
stores, so that a run scores the same in memory and from its file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from highrate.evaluation.columns import (
    ACCELERATION,
    FREQUENCY,
    POSITION,
    POSITION_STD,
    SLICE,
    TRUE_POSITION,
    ArrayColumns,
    Columns,
)
from highrate.evaluation.references import (
    MAX_SEARCH_ABOVE_MAP,
    MIN_SEARCH_HZ,
    REFERENCE_MAX_SAMPLES,
    AccuracySummary,
    Dwell,
    accuracy_columns,
    detect_dwells_columns,
    reference_frequencies_columns,
    reference_is_split,
)
from highrate.evaluation.tracking import TrackingAccuracy, tracking_columns


@dataclass(frozen=True)
class Scores:
    """The accuracy figures of one estimate (None where they cannot be computed)."""

    dwell_accuracy: AccuracySummary | None
    tracking_accuracy: TrackingAccuracy | None
    dwells: tuple[Dwell, ...]
    references_hz: np.ndarray | None
    still: tuple[Dwell, ...] = ()  # every stop, the first one too (the tracking's dwells)
    split: tuple[bool, ...] = ()  # per scored dwell: its reference spectrum has two peaks


def score_columns(columns: Columns, map_range_hz: tuple[float, float] | None,
                  has_position: bool, *, slice_size: int = SLICE) -> Scores:
    """Dwell accuracy (against each dwell's FFT reference) and tracking accuracy of a run.

    Parameters
    ----------
    columns
        The run: ``acceleration_m_s2`` and ``true_pin_position_m`` (the recording),
        ``frequency_hz`` and, with `has_position`, ``pin_position_m`` and (optional)
        ``pin_position_std_m`` (the estimate).
    map_range_hz
        The map's frequency range: the reference's peak search starts at half its low end, so
        that slow components (kick harmonics, rocking) of a new rig are not taken for mode 1,
        and ends at `MAX_SEARCH_ABOVE_MAP` times its top, so that mode 2 is not either. Without
        a map it starts at `MIN_SEARCH_HZ` (a map below that, a beam of a few hertz, sets the
        floor itself).
    has_position
        Whether the estimate has a position (a map): the position error and the tracking
        figures need it.
    slice_size
        Samples read at once; no figure depends on it.

    Returns
    -------
    Scores
        Dwells without a usable reference (no spectral peak, e.g. an accelerometer that reads
        zero) are left out of the dwell figures.
    """
    min_search, max_search = MIN_SEARCH_HZ, math.inf
    if map_range_hz is not None:
        min_search = 0.5 * map_range_hz[0]
        max_search = MAX_SEARCH_ABOVE_MAP * map_range_hz[1]
    found = detect_dwells_columns(columns, slice_size=slice_size)
    references = reference_frequencies_columns(columns, found.scored, min_search_hz=min_search,
                                               max_search_hz=max_search)
    usable = np.isfinite(references)
    dwells = [d for d, ok in zip(found.scored, usable, strict=True) if ok]
    references = references[usable]
    summary = None
    if dwells:
        summary = accuracy_columns(columns, dwells, references, with_position=has_position,
                                   slice_size=slice_size)
    tracking = None
    if has_position:
        tracking = tracking_columns(columns, found.still, slice_size=slice_size)
    split = tuple(
        reference_is_split(columns.read(ACCELERATION, d.start,
                                        min(d.stop, d.start + REFERENCE_MAX_SAMPLES)),
                           d.fs_hz, float(ref))
        for d, ref in zip(dwells, references, strict=True))
    return Scores(summary, tracking, tuple(dwells), references if dwells else None,
                  tuple(found.still), split)


def score_estimate(acceleration_m_s2: np.ndarray, true_position_m: np.ndarray, fs_hz: float,
                   frequency_hz: np.ndarray, position_m: np.ndarray | None,
                   position_std_m: np.ndarray | None,
                   map_range_hz: tuple[float, float] | None) -> Scores:
    """`score_columns` over a run in memory, read at the precision a result file stores.

    Parameters
    ----------
    acceleration_m_s2, true_position_m
        The recording: its acceleration (for the references) and the true position.
    fs_hz
        Sample rate.
    frequency_hz, position_m, position_std_m
        The estimate (position and its uncertainty None without a map).
    map_range_hz
        The map's frequency range (see `score_columns`).
    """
    columns = ArrayColumns({ACCELERATION: acceleration_m_s2, TRUE_POSITION: true_position_m,
                            FREQUENCY: frequency_hz, POSITION: position_m,
                            POSITION_STD: position_std_m}, fs_hz)
    return score_columns(columns, map_range_hz, position_m is not None)
