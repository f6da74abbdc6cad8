"""Estimate over a recording given block by block: the tracker, the scores, the notes, one result.

`estimate_blocks` is the one runner: the blocks go through the tracker into an output store (in
memory, `highrate.runtime.pipeline.Collector`, or a result file,
`highrate.io.result_file.ResultWriter`) and into watchers that gather, in constant memory, what
the notes and the figure need. The run is then scored from the store's columns
(`highrate.evaluation`) when the recording has a true position. `estimate_signals` runs a
recording held in memory.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any, Protocol

import numpy as np

from highrate.evaluation.columns import Columns
from highrate.io.recording import MeasuredSignals, RecordingInfo, SignalBlock
from highrate.runtime import notes as N
from highrate.runtime.pipeline import BlockSink, Collector, blocks_of, run_tracker
from highrate.runtime.result import EstimateResult
from highrate.runtime.settings import RunSettings
from highrate.runtime.setup import ModelSetup
from highrate.runtime.traces import PlotTraces
from highrate.runtime.tracker import Tracker, TrackerBlock
from highrate.runtime.watch import InputWatch, OutputWatch, UncertaintyWatch


class OutputStore(BlockSink, Protocol):
    """Where a run's per-sample outputs go: a sink whose samples can be read back."""

    def columns(self) -> Columns:
        """The samples stored so far."""
        ...


def warm_up(setup: ModelSetup, settings: RunSettings, fs_hz: float, measured: bool) -> None:
    """Load (or compile) the kernels on a throw-away tracker, so that a run's timing is the
    chain's own work, not numba's cache or scipy's set-up."""
    tracker = Tracker(setup, settings, fs_hz, measured_states=measured)
    zeros = np.zeros(2)
    if measured:
        tracker.process_measured(zeros, zeros, zeros)
    else:
        tracker.process(zeros)


def estimate_blocks(blocks: Iterable[SignalBlock], info: RecordingInfo, setup: ModelSetup,
                    settings: RunSettings, store: OutputStore,
                    sinks: Iterable[BlockSink] = (),
                    progress: Callable[[int], None] | None = None) -> EstimateResult:
    """Run the tracker over a recording's blocks, score it, note what matters.

    Parameters
    ----------
    blocks
        The recording in SI units, block after block (any blocking gives the same result).
    info
        The recording's source, channel, rate and notes (`highrate.io.recording`).
    setup, settings
        The rig as the run knows it and the settings.
    store
        Where the per-sample outputs go (a `Collector` or a `ResultWriter`); the scores are
        read back from it.
    sinks
        More consumers of the blocks.
    progress
        Called with the number of samples done after each block.
    """
    fs = info.fs_hz
    warm_up(setup, settings, fs, info.measured_states)
    tracker = Tracker(setup, settings, fs, measured_states=info.measured_states)
    params = tracker.conditioner.parameters if tracker.conditioner is not None else None
    inputs = InputWatch.for_tracker(tracker)
    outputs = OutputWatch.for_tracker(tracker, N.SILENCE_NOTE_S)
    traces = PlotTraces(fs)
    uncertainties = UncertaintyWatch(setup.position_map is not None)
    timing = run_tracker(tracker, blocks, [store, inputs, outputs, traces, uncertainties, *sinks],
                         progress)
    inputs.close()
    outputs.close()
    has_map = setup.position_map is not None
    map_range = setup.position_map.frequency_range_hz if has_map else None
    columns = store.columns()
    scores = None
    if info.has_truth and timing.samples:
        scores = _scores(columns, map_range, has_map)
    found = list(info.notes)
    if params is not None:
        found += N.present(N.beyond_limit_note(inputs),
                           N.band_note((params.highpass_hz, params.lowpass_hz), map_range))
    found += N.present(N.constant_signal_note(inputs), N.clipped_channel_note(inputs),
                       N.silence_note(outputs), N.outside_map_note(outputs),
                       N.calibration_note(bool(setup.calibration.position_std_m), has_map))
    if has_map:
        found += N.present(N.sensor_node_note(setup.position_map.pin_position_m,
                                              setup.position_map.m_kg))
    found += N.course_notes(outputs)
    if scores is not None:
        found += _truth_notes(columns, scores, params is not None and params.motion, has_map)
    oracles = {}
    if scores is not None and has_map:
        from highrate.evaluation.oracles import oracle_tracking

        oracles = oracle_tracking(columns, setup.position_map, scores.still)
    figures: dict[str, Any] = outputs.finals(has_map)
    figures.update(uncertainties.medians(columns))
    memory = store if isinstance(store, Collector) else None
    return EstimateResult(
        fs_hz=fs, method=settings.method, parameters=tuple(settings.estimator.unknown),
        settings=settings, run_parameters=tracker.parameters, nominal=setup.nominal,
        model=setup.description, samples=timing.samples, skipped=tracker.estimator.skipped,
        wall_s=timing.wall_s, has_position=has_map, frequency_range_hz=map_range,
        dwell_accuracy=scores.dwell_accuracy if scores else None,
        tracking_accuracy=scores.tracking_accuracy if scores else None,
        dwells=scores.dwells if scores else (),
        references_hz=scores.references_hz if scores else None,
        split_references=scores.split if scores else (),
        notes=tuple(found), source=info.source, channel=info.channel, t0_s=info.t0_s,
        provenance=dict(setup.position_map.provenance) if has_map else {},
        outputs=memory.outputs() if memory is not None and timing.samples else None,
        acceleration_m_s2=memory.acceleration() if memory is not None else None,
        true_position_m=memory.true_position() if memory is not None else None,
        traces=traces, figures=figures, oracles=oracles)


def _scores(columns: Columns, map_range: tuple[float, float] | None, has_map: bool) -> Any:
    from highrate.evaluation.score import score_columns

    return score_columns(columns, map_range, has_map)


def _truth_notes(columns: Columns, scores: Any, motion_on: bool, has_map: bool) -> list[str]:
    found = N.present(
        N.unflagged_moves_note_columns(columns, scores.dwells, motion_on),
        N.initial_stop_note_columns(columns),
        N.position_offset_note_columns(columns, scores.dwells) if has_map else None)
    if any(scores.split):
        first = next(d for d, split in zip(scores.dwells, scores.split, strict=True) if split)
        found.append(f"{sum(scores.split)} of the {len(scores.dwells)} dwell references have a "
                     f"second spectral peak near the first (the first at {first.start_s:.2f} s; "
                     "marked in the plot): two components, so those dwells' figures are "
                     "uncertain")
    if scores.dwell_accuracy is None:
        found.append("no dwell with a reference (the roller standing still for 0.3 s after "
                     "a move, with a spectral peak): no dwell accuracy figures")
    return found


def estimate_signals(signals: MeasuredSignals, setup: ModelSetup, settings: RunSettings,
                     sinks: Iterable[BlockSink] = (),
                     progress: Callable[[int], None] | None = None) -> EstimateResult:
    """Run the tracker over a recording held in memory (`estimate_blocks`, outputs kept).

    Parameters
    ----------
    signals
        The recording in SI units (`highrate.io.recording`).
    setup, settings
        The rig as the run knows it and the settings.
    sinks
        More consumers of the blocks (a result-file writer) besides the in-memory collector.
    progress
        Called with the number of samples done after each block.
    """
    blocks = blocks_of(signals.acceleration_m_s2, velocity=signals.velocity_m_s,
                       displacement=signals.displacement_m,
                       true_position=signals.true_position_m)
    return estimate_blocks(blocks, signals.info, setup, settings, Collector(signals.fs_hz),
                           sinks, progress)


__all__ = ["OutputStore", "TrackerBlock", "estimate_blocks", "estimate_signals", "warm_up"]
