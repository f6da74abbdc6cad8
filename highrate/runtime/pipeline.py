"""The tracker over a recorded signal, block by block, into per-sample outputs.

Online part (causal, sample n uses samples 0..n): `highrate.runtime.tracker.Tracker`. The
recording goes through it in blocks (`PIPELINE_CHUNK` samples), so the conditioner's
intermediate signals exist for one block only; any blocking gives the same numbers. Blocks go
to sinks (`BlockSink`): `Collector` keeps them in memory (the Python API), a result-file writer
writes them as they come (`highrate.io.result_file`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, fields
from typing import Protocol

import numpy as np

from highrate.evaluation.columns import ArrayColumns, Columns
from highrate.io.recording import SignalBlock
from highrate.runtime.tracker import Tracker, TrackerBlock
from highrate_common.interrupts import checkpoint

#: Samples per call of the chain on a recording (bounds the intermediate signals' memory).
PIPELINE_CHUNK = 1 << 16


class BlockSink(Protocol):
    """Takes the tracker's outputs block by block (with the block's input)."""

    def add(self, start: int, signal: SignalBlock, out: TrackerBlock) -> None:
        """Take the block of samples start .. start + len - 1."""
        ...


def blocks_of(acceleration: np.ndarray, *, velocity: np.ndarray | None = None,
              displacement: np.ndarray | None = None, true_position: np.ndarray | None = None,
              size: int = PIPELINE_CHUNK) -> Iterator[SignalBlock]:
    """Whole signals cut into `SignalBlock`s of `size` samples (views, no copies)."""
    n = acceleration.size
    for i in range(0, n, size):
        cut = slice(i, i + size)
        yield SignalBlock(acceleration[cut],
                          None if velocity is None else velocity[cut],
                          None if displacement is None else displacement[cut],
                          None if true_position is None else true_position[cut])


@dataclass
class RunTiming:
    """Samples run and the wall time the chain took (the readers' and writers' excluded)."""

    samples: int = 0
    wall_s: float = 0.0

    @property
    def us_per_sample(self) -> float:
        """Wall time of the chain per sample, in microseconds."""
        return 1e6 * self.wall_s / max(self.samples, 1)


def run_tracker(tracker: Tracker, blocks: Iterable[SignalBlock], sinks: Iterable[BlockSink],
                progress: Callable[[int], None] | None = None) -> RunTiming:
    """Feed blocks through the tracker into the sinks; return the samples and the chain's time.

    Three threads, a block apart: the conditioner (`Tracker.condition`) on one worker, the
    estimator and the output stage (`Tracker.estimate`) on another (both compiled loops release
    the GIL), while this thread reads the next block and gives the finished block's outputs to
    the sinks. On two cores the chain then costs about what its estimator costs, and the
    reading and writing little on top. Every stage takes the blocks in order, so the numbers
    are those of a run on one thread. With measured states (no conditioner) the estimator's
    worker runs alone, and so does the whole chain where the band's low-pass corner follows the
    estimate (`Tracker.conditions_ahead` is False).

    With measured velocity and displacement in the blocks the tracker must have been built with
    ``measured_states`` (no conditioner). ``progress(samples so far)`` is called after each
    block.
    """
    sinks = list(sinks)
    timing = RunTiming()

    def timed(work: Callable[[], np.ndarray | TrackerBlock]
              ) -> tuple[np.ndarray | TrackerBlock, float]:
        started = time.perf_counter()
        return work(), time.perf_counter() - started

    def estimate(block: SignalBlock, conditioned: Future | None) -> tuple[TrackerBlock, float]:
        if conditioned is None:
            return timed(lambda: tracker.process_measured(  # type: ignore[return-value]
                block.acceleration_m_s2, block.velocity_m_s, block.displacement_m))
        ready, seconds = conditioned.result()
        out, more = timed(lambda: tracker.estimate(ready))
        return out, seconds + more  # type: ignore[return-value]

    def finish(block: SignalBlock, future: Future) -> None:
        out, seconds = future.result()
        timing.wall_s += seconds
        for sink in sinks:
            sink.add(timing.samples, block, out)
        timing.samples += block.samples
        if progress is not None:
            progress(timing.samples)
        checkpoint()  # between blocks: an interrupted command stops here

    pending: tuple[SignalBlock, Future] | None = None
    with ThreadPoolExecutor(max_workers=1, thread_name_prefix="highrate-condition") as first, \
            ThreadPoolExecutor(max_workers=1, thread_name_prefix="highrate-estimate") as second:
        try:
            for block in blocks:
                conditioned = None
                if tracker.measured_states:
                    if block.velocity_m_s is None or block.displacement_m is None:
                        raise ValueError("the tracker takes measured states: give velocity "
                                         "and displacement with every block")
                elif tracker.conditions_ahead:
                    acceleration = block.acceleration_m_s2
                    conditioned = first.submit(timed, lambda a=acceleration: tracker.condition(a))
                if tracker.measured_states or conditioned is not None:
                    future = second.submit(estimate, block, conditioned)
                else:  # the band follows the estimate: the whole chain, sample by sample
                    future = second.submit(timed, lambda a=block.acceleration_m_s2:
                                           tracker.process(a))
                if pending is not None:
                    finish(*pending)
                pending = (block, future)
            if pending is not None:
                finish(*pending)
                pending = None
        finally:
            if pending is not None:
                pending[1].cancel()
    return timing


class Collector:
    """An output store that keeps every output, the acceleration and the true position in
    memory (the Python API)."""

    def __init__(self, fs_hz: float) -> None:
        self.fs_hz = float(fs_hz)
        self._parts: list[TrackerBlock] = []
        self._truth: list[np.ndarray] = []
        self._acceleration: list[np.ndarray] = []

    def add(self, start: int, signal: SignalBlock, out: TrackerBlock) -> None:
        """Keep the block."""
        self._parts.append(out)
        self._acceleration.append(np.asarray(signal.acceleration_m_s2))
        if signal.true_position_m is not None:
            self._truth.append(np.asarray(signal.true_position_m))

    def outputs(self) -> TrackerBlock:
        """All blocks joined into one."""
        if not self._parts:
            raise ValueError("no samples were run")
        if len(self._parts) > 1:
            self._parts = [TrackerBlock(**{
                f.name: np.concatenate([getattr(b, f.name) for b in self._parts])
                for f in fields(TrackerBlock)})]
        return self._parts[0]

    def true_position(self) -> np.ndarray | None:
        """The true position of all blocks (None when the blocks had none)."""
        if len(self._truth) > 1:
            self._truth = [np.concatenate(self._truth)]
        return self._truth[0] if self._truth else None

    def acceleration(self) -> np.ndarray:
        """The input acceleration of all blocks."""
        if len(self._acceleration) != 1:
            self._acceleration = [np.concatenate([np.zeros(0), *self._acceleration])]
        return self._acceleration[0]

    def columns(self) -> Columns:
        """The outputs, and the recording's acceleration and truth, as `Columns`."""
        from highrate.io.result_file import output_columns

        if not self._parts:
            return ArrayColumns({}, self.fs_hz)
        return output_columns(self.outputs(), self.fs_hz, self.acceleration(),
                              self.true_position())
