"""What the run notes need to know, gathered block by block in constant memory.

`InputWatch` looks at the acceleration as it goes in (samples beyond the input limit, a
constant channel, runs at the channel's extreme values), `OutputWatch` at the tracker's outputs
(stretches without a usable signal, whether the estimator was ever informed or converged),
`UncertaintyWatch` at their uncertainties outside flagged moves (the first pass of their
medians). All are pipeline sinks (`highrate.runtime.pipeline.BlockSink`); `highrate.runtime.notes`
turns what they found into one-line notes. Any blocking gives the same findings.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from highrate.evaluation.columns import MOVE_FLAG, Columns, as_stored, slices
from highrate.evaluation.streaming import Float32Median
from highrate.io.recording import SignalBlock
from highrate.runtime.tracker import Tracker, TrackerBlock


def _edges(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and stops (exclusive) of the runs of True in a block."""
    change = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.flatnonzero(change == 1), np.flatnonzero(change == -1)


@dataclass
class RunFinder:
    """Runs of True over a signal given block by block, with sample indices of the whole.

    A run still open at a block's end carries over into the next block; `add` returns the runs
    that ended inside the block, `close` the one open at the end of the signal.
    """

    start: int | None = None  # start of the run open at the end of the last block

    def add(self, offset: int, mask: np.ndarray) -> list[tuple[int, int]]:
        """The runs that ended in this block (``offset`` is the block's first sample)."""
        if mask.size == 0:
            return []
        if not mask.any():  # no run here (the common case): only an open one can end
            ended, self.start = self.start, None
            return [] if ended is None else [(ended, offset)]
        done: list[tuple[int, int]] = []
        carried = self.start
        self.start = None
        if carried is not None and not mask[0]:
            done.append((carried, offset))  # it ended at the block boundary
            carried = None
        starts, stops = _edges(mask)
        for s, e in zip(starts.tolist(), stops.tolist(), strict=True):
            begin = carried if s == 0 and carried is not None else s + offset
            if e == mask.size:  # open: it may go on in the next block
                self.start = begin
            else:
                done.append((begin, e + offset))
        return done

    def close(self, samples: int) -> list[tuple[int, int]]:
        """The run open at the end of the signal (``samples`` long), if any."""
        if self.start is None:
            return []
        run = [(self.start, samples)]
        self.start = None
        return run


@dataclass
class ExtremeRuns:
    """Runs of the signal at its running extreme value (largest or smallest so far).

    When a new extreme appears the runs found so far no longer count: they were not at the
    whole signal's extreme.
    """

    sign: float  # +1: the largest value, -1: the smallest
    value: float = -math.inf
    shortest: int = 3
    count: int = 0
    longest: tuple[int, int] = (0, -1)  # (length, start) of the longest run, the later on ties
    finder: RunFinder = field(default_factory=RunFinder)

    def add(self, offset: int, block: np.ndarray) -> None:
        """Look at one block (NaN is never at an extreme)."""
        if block.size:
            # fmax / fmin skip NaN (NaN only when every sample is); an infinite value is no
            # sample (a missing one) and is left out as NaN is
            top = self.sign * float(np.fmax.reduce(block) if self.sign > 0
                                    else np.fmin.reduce(block))
            if math.isinf(top):
                finite = block[np.isfinite(block)]
                top = float(np.max(self.sign * finite)) if finite.size else math.nan
            if top > self.value:
                self.value, self.count, self.longest = top, 0, (0, -1)
                self.finder = RunFinder()
        if math.isfinite(self.value):
            self._take(self.finder.add(offset, block == self.sign * self.value))

    def close(self, samples: int) -> None:
        """The signal has ended after `samples` samples."""
        self._take(self.finder.close(samples))

    def _take(self, runs: list[tuple[int, int]]) -> None:
        for s, e in runs:
            if e - s >= self.shortest:
                self.count += 1
                self.longest = max(self.longest, (e - s, s))

    @property
    def extreme(self) -> float:
        """The extreme value itself (NaN before any finite sample)."""
        return self.sign * self.value if math.isfinite(self.value) else math.nan


class InputWatch:
    """Findings on the acceleration going in: the input limit, a constant or clipped channel.

    Parameters
    ----------
    fs_hz
        Sample rate.
    limit_m_s2
        Samples with a larger magnitude are treated as missing by the conditioner.
    """

    def __init__(self, fs_hz: float, limit_m_s2: float = math.inf) -> None:
        self.fs_hz = float(fs_hz)
        self.limit_m_s2 = float(limit_m_s2)
        self.samples = 0
        self.finite = 0
        self.first_finite = math.nan
        self.varies = False
        self.beyond = 0
        self.first_beyond: tuple[int, float] | None = None
        shortest = max(3, round(1e-3 * self.fs_hz))
        self.high = ExtremeRuns(+1.0, shortest=shortest)
        self.low = ExtremeRuns(-1.0, shortest=shortest)

    @classmethod
    def for_tracker(cls, tracker: Tracker) -> InputWatch:
        """A watch at the tracker's rate and its conditioner's input limit (none without a
        conditioner: measured states)."""
        params = tracker.conditioner.parameters if tracker.conditioner is not None else None
        return cls(tracker.fs_hz, params.input_limit_m_s2 if params is not None else math.inf)

    @classmethod
    def of(cls, acceleration: np.ndarray, fs_hz: float,
           limit_m_s2: float = math.inf) -> InputWatch:
        """The findings on a whole signal at once."""
        watch = cls(fs_hz, limit_m_s2)
        watch.add(0, SignalBlock(np.asarray(acceleration, dtype=float)))
        watch.close()
        return watch

    def add(self, start: int, signal: SignalBlock, out: TrackerBlock | None = None) -> None:
        """Look at one block of acceleration (a pipeline sink)."""
        a = np.asarray(signal.acceleration_m_s2, dtype=float)
        is_finite = np.isfinite(a)
        count = int(np.count_nonzero(is_finite))
        if count:
            if self.finite == 0:
                self.first_finite = float(a[np.argmax(is_finite)])
            if not self.varies:
                self.varies = bool(np.any(a[is_finite] != self.first_finite))
            self.finite += count
        beyond = np.zeros(0, dtype=np.int64)
        if a.size and not (np.fmax.reduce(a) <= self.limit_m_s2
                           and np.fmin.reduce(a) >= -self.limit_m_s2):
            with np.errstate(invalid="ignore"):
                beyond = np.flatnonzero(np.abs(a) > self.limit_m_s2)
        if beyond.size:
            if self.first_beyond is None:
                self.first_beyond = (start + int(beyond[0]), float(a[beyond[0]]))
            self.beyond += int(beyond.size)
        self.high.add(start, a)
        self.low.add(start, a)
        self.samples = start + a.size

    def close(self) -> None:
        """The recording has ended."""
        self.high.close(self.samples)
        self.low.close(self.samples)


class OutputWatch:
    """Findings on the tracker's outputs: stretches without a usable signal, whether the
    estimator was ever informed (theta left its initial value) and ever converged, and how
    many converged estimates lay outside the map's frequency range by more than their 2-sigma.

    Parameters
    ----------
    fs_hz
        Sample rate.
    initial_theta
        The estimator's initial parameters.
    shortest_s
        Stretches without a usable signal shorter than this are not kept.
    kept
        How many such stretches are kept (the first ones); all are counted.
    map_range_hz
        The map's first-mode frequency range (None: no map).
    """

    def __init__(self, fs_hz: float, initial_theta: tuple[float, ...], shortest_s: float,
                 kept: int = 3, map_range_hz: tuple[float, float] | None = None) -> None:
        self.map_range_hz = map_range_hz
        self.outside_samples = 0
        self.outside_extremes_hz = (math.inf, -math.inf)
        self.fs_hz = float(fs_hz)
        self.initial_theta = np.asarray(initial_theta, dtype=float)
        self.shortest = shortest_s * self.fs_hz
        self.kept = kept
        self.samples = 0
        self.informed = False
        self.converged = False
        self.silent_runs: list[tuple[int, int]] = []
        self.silent_count = 0
        self.silent_samples = 0
        self._silent = RunFinder()
        self.converged_samples = 0
        self.last: dict[str, float | bool | list[float]] = {}
        self.last_finite_frequency_hz = math.nan
        self.last_finite_position_m = math.nan

    @classmethod
    def for_tracker(cls, tracker: Tracker, shortest_s: float) -> OutputWatch:
        """A watch at the tracker's rate, against its estimator's initial theta and its map."""
        position_map = tracker.setup.position_map
        return cls(tracker.fs_hz, tracker.estimator.settings.initial_theta, shortest_s,
                   map_range_hz=None if position_map is None
                   else position_map.frequency_range_hz)

    def add(self, start: int, signal: SignalBlock | None, out: TrackerBlock) -> None:
        """Look at one block of outputs (a pipeline sink)."""
        n = out.frequency_hz.size
        if n:
            self.informed = self.informed or bool(np.any(out.theta != self.initial_theta))
            count = int(np.count_nonzero(out.converged))
            self.converged = self.converged or count > 0
            self.converged_samples += count
            if count and self.map_range_hz is not None:
                self._count_outside(out)
            self.last = {"theta": out.theta[-1].tolist(),
                         "frequency_std_hz": float(out.frequency_std_hz[-1]),
                         "position_std_m": float(out.position_std_m[-1]),
                         "converged": bool(out.converged[-1]),
                         "in_range": bool(out.in_range[-1])}
            for name, values in (("frequency_hz", out.frequency_hz),
                                 ("position_m", out.position_m)):
                finite = np.flatnonzero(np.isfinite(values))
                if finite.size:
                    setattr(self, f"last_finite_{name}", float(values[finite[-1]]))
        self._take(self._silent.add(start, ~np.asarray(out.usable, dtype=bool)))
        self.samples = start + n

    def _count_outside(self, out: TrackerBlock) -> None:
        lo, hi = self.map_range_hz
        f, two_sigma = out.frequency_hz, 2.0 * out.frequency_std_hz
        outside = np.asarray(out.converged, dtype=bool) & ((f + two_sigma < lo)
                                                          | (f - two_sigma > hi))
        count = int(np.count_nonzero(outside))
        if count:
            self.outside_samples += count
            low, high = self.outside_extremes_hz
            self.outside_extremes_hz = (min(low, float(f[outside].min())),
                                        max(high, float(f[outside].max())))

    def close(self) -> None:
        """The recording has ended."""
        self._take(self._silent.close(self.samples))

    def _take(self, runs: list[tuple[int, int]]) -> None:
        for s, e in runs:
            if e - s >= self.shortest:
                self.silent_count += 1
                self.silent_samples += e - s
                if len(self.silent_runs) < self.kept:
                    self.silent_runs.append((s, e))

    def finals(self, has_position: bool) -> dict[str, object]:
        """The estimate at the end of the recording, and the share of converged samples."""
        def number(value: float) -> float | None:
            return value if math.isfinite(value) else None

        if not self.samples:
            return {"final_theta": [], "final_frequency_hz": None,
                    "final_frequency_std_hz": None, "final_position_m": None,
                    "final_position_std_m": None, "final_converged": False,
                    "final_in_range": None, "converged_fraction": 0.0}
        last = self.last
        return {
            "final_theta": last["theta"],
            "final_frequency_hz": number(self.last_finite_frequency_hz),
            "final_frequency_std_hz": number(float(last["frequency_std_hz"])),
            "final_position_m": number(self.last_finite_position_m) if has_position else None,
            "final_position_std_m": number(float(last["position_std_m"])) if has_position
            else None,
            "final_converged": bool(last["converged"]),
            "final_in_range": bool(last["in_range"]) if has_position else None,
            "converged_fraction": self.converged_samples / self.samples,
        }


#: The uncertainties whose medians a run reports: (figure, column, TrackerBlock field).
UNCERTAINTIES = (("median_frequency_std_hz", "frequency_std_hz", "frequency_std_hz"),
                 ("median_position_std_m", "pin_position_std_m", "position_std_m"))


class UncertaintyWatch:
    """The median 1-sigma uncertainties over the samples outside flagged moves that have an
    estimate (a finite frequency uncertainty: before the first usable fit there is none, and the
    position's is only the travel's spread), as stored (float32): counted block by block, then
    resolved by `medians` with one pass over the run's columns (`Float32Median`), so that the
    figures are exact in constant memory.

    Parameters
    ----------
    has_position
        Whether the run has a map (and so a position uncertainty).
    """

    def __init__(self, has_position: bool) -> None:
        self._watched = UNCERTAINTIES if has_position else UNCERTAINTIES[:1]
        self._medians = {figure: Float32Median() for figure, _, _ in self._watched}

    def add(self, start: int, signal: SignalBlock | None, out: TrackerBlock) -> None:
        """Count one block's uncertainties outside flagged moves (a pipeline sink)."""
        kept = ~out.motion & np.isfinite(as_stored("frequency_std_hz", out.frequency_std_hz))
        for figure, column, field_name in self._watched:
            values = as_stored(column, getattr(out, field_name)[kept])
            self._medians[figure].count(values[np.isfinite(values)])

    def medians(self, columns: Columns) -> dict[str, float | None]:
        """The figures, from a second pass over `columns` (the run's stored outputs)."""
        if columns.samples:
            for begin, end in slices(columns.samples):
                kept = (~columns.read(MOVE_FLAG, begin, end)
                        & np.isfinite(columns.read("frequency_std_hz", begin, end)))
                for figure, column, _ in self._watched:
                    values = columns.read(column, begin, end)[kept]
                    self._medians[figure].recount(values[np.isfinite(values)])
        found = {figure: m.value() for figure, m in self._medians.items()}
        return {figure: value if math.isfinite(value) else None
                for figure, value in found.items()}
