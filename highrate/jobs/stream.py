"""`highrate stream` as a job: acceleration samples in from a byte stream, CSV rows out as soon as
they are due.

`prepare_stream` does everything that comes before the first sample (the rig, the settings, the
compiled chain loaded and run once), so that the stream answers at once when samples come;
`run_stream` then reads, runs the chain on whatever has arrived and writes the rows that are
due; when the input ends (or the stream is stopped) it tells the notes `highrate estimate`
would tell on the same samples about the signal (samples beyond the input limit, a constant or
clipped channel, stretches without a usable signal, an estimate that never converged). The
tracker is built as `highrate estimate` builds it (`highrate.jobs.estimate`), so the rows hold
the numbers `highrate estimate` gives for the same samples, to the bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from highrate.errors import UserError
from highrate.io.recording import SignalBlock
from highrate.io.sample_stream import (
    HEADER,
    WHERE,
    SampleDecoder,
    due_rows,
    format_rows,
    to_m_s2,
)
from highrate.jobs.estimate import (
    EstimateRequest,
    load_settings_file,
    request_settings,
    resolve_setup,
)
from highrate.runtime.estimate import warm_up
from highrate.runtime.notes import SILENCE_NOTE_S, signal_notes
from highrate.runtime.tracker import Tracker
from highrate.runtime.watch import InputWatch, OutputWatch
from highrate_common.interrupts import signals_deferred


@dataclass(frozen=True)
class StreamRequest:
    """What `highrate stream` was asked to do (as typed)."""

    fs_hz: float
    rig: str | None = None
    map: str | None = None
    config: str | None = None
    method: str | None = None
    sample_format: str = "text"
    every: int = 1
    unit: str = "m/s^2"


@dataclass(frozen=True)
class StreamJob:
    """A stream ready to run: the request, its tracker (state at the start), the accelerometer's
    sensitivity (for V) and the notes to tell before the samples come."""

    request: StreamRequest
    tracker: Tracker
    v_per_m_s2: float | None
    notes: tuple[str, ...] = ()


def prepare_stream(request: StreamRequest) -> StreamJob:
    """The rig, the settings and the tracker of a stream, with the compiled chain loaded.

    Raises
    ------
    UserError
        Bad options, rig, map or settings file (one line each), ``--every`` below 1, or
        ``--unit V`` with a rig that has no accelerometer sensitivity.
    """
    if request.every < 1:
        raise UserError(f"--every must be a whole number of samples >= 1, got {request.every}")
    if not (math.isfinite(request.fs_hz) and request.fs_hz > 0):
        raise UserError(f"--fs must be a positive number of Hz, got {request.fs_hz!r}")
    config = load_settings_file(request.config)
    as_estimate = EstimateRequest(data=WHERE, rig=request.rig, map=request.map,
                                  config=request.config, method=request.method)
    setup = resolve_setup(as_estimate, config)
    settings = request_settings(as_estimate, setup, config)
    sensitivity = setup.instrumentation.accelerometer_v_per_m_s2
    if request.unit == "V" and sensitivity is None:
        model = request.rig or request.map or request.config
        raise UserError(f"--unit V: {model} has no [instrumentation] accelerometer_v_per_m_s2 "
                        "(the accelerometer's V per m/s^2); give the samples in m/s^2 or g, or "
                        "add the key to the rig file")
    warm_up(setup, settings, request.fs_hz, measured=False)
    tracker = Tracker(setup, settings, request.fs_hz)
    notes = []
    if config and "nominal" in config and (request.rig or request.map):
        notes.append(f"[nominal] of {request.config} ignored: the model comes from "
                     f"{'--rig' if request.rig else '--map'}")
    return StreamJob(request, tracker, sensitivity, tuple(notes))


def run_stream(job: StreamJob, read: Callable[[], bytes], write: Callable[[bytes], None],
               ready: Callable[[], None] | None = None,
               note: Callable[[str], None] | None = None) -> int:
    """Write the header, then the rows of the samples ``read`` gives, until it gives no bytes.

    Parameters
    ----------
    job
        From `prepare_stream`; its tracker runs on (a job streams once).
    read
        Returns the bytes that have arrived (waiting for some), empty at the end of the input.
    write
        Takes the bytes of whole lines: the header, then the rows of each read.
    ready
        Called once the header is written, before the first read.
    note
        Called with each note on the samples read (`highrate.runtime.notes.signal_notes`) once
        the stream ends at the input's end or by an interrupt (not at a bad sample, whose
        error is the one line to read, nor when the reader of the rows has gone away).

    Returns
    -------
    int
        The samples read.

    Raises
    ------
    UserError
        A bad text line, or a partial sample at the end (after the rows of every sample
        before it).
    """
    watches = _Watches.of(job.tracker)
    try:
        done = _stream(job, read, write, ready, watches)
    except KeyboardInterrupt:  # SIGINT or SIGTERM, the usual end of a live stream
        _tell(watches, note)
        raise
    _tell(watches, note)
    return done


def _stream(job: StreamJob, read: Callable[[], bytes], write: Callable[[bytes], None],
            ready: Callable[[], None] | None, watches: _Watches) -> int:
    write(HEADER.encode("ascii"))
    if ready is not None:
        ready()
    decoder = SampleDecoder(job.request.sample_format)
    done = 0
    while data := read():
        samples, error = decoder.feed(data)
        done = _process(job, samples, done, write, watches)
        if error is not None:
            raise error
    return _process(job, decoder.finish(), done, write, watches)


def _tell(watches: _Watches, note: Callable[[str], None] | None) -> None:
    if note is not None:
        for text in watches.notes():
            note(text)


#: Samples the watches gather before they look at them: a read of one sample then costs a copy
#: into a buffer, not the watches' dozen array calls (their notes come only at the end).
WATCH_BLOCK = 4096


@dataclass
class _Watches:
    """What the stream's samples and rows show, for the notes at its end; reads shorter than
    `WATCH_BLOCK` samples are gathered (the acceleration and the chain's output columns, two
    copies a read) and looked at `WATCH_BLOCK` at a time."""

    tracker: Tracker
    inputs: InputWatch
    outputs: OutputWatch
    acceleration: np.ndarray | None = None
    columns: np.ndarray | None = None
    filled: int = 0
    start: int = 0

    @classmethod
    def of(cls, tracker: Tracker) -> _Watches:
        return cls(tracker, InputWatch.for_tracker(tracker),
                   OutputWatch.for_tracker(tracker, SILENCE_NOTE_S))

    def add(self, acceleration_m_s2: np.ndarray, columns: np.ndarray) -> None:
        n = acceleration_m_s2.size
        if self.filled + n > WATCH_BLOCK:
            self._look()
        if n >= WATCH_BLOCK:
            self._see(acceleration_m_s2, columns)
            return
        if self.acceleration is None or self.columns is None:
            self.acceleration = np.empty(WATCH_BLOCK)
            self.columns = np.empty((WATCH_BLOCK, columns.shape[1]))
        self.acceleration[self.filled:self.filled + n] = acceleration_m_s2
        self.columns[self.filled:self.filled + n] = columns
        self.filled += n
        if self.filled == WATCH_BLOCK:
            self._look()

    def _look(self) -> None:
        """Look at the gathered samples (views of the buffers: the watches keep no arrays)."""
        if self.filled and self.acceleration is not None and self.columns is not None:
            n, self.filled = self.filled, 0
            self._see(self.acceleration[:n], self.columns[:n])

    def _see(self, acceleration_m_s2: np.ndarray, columns: np.ndarray) -> None:
        with signals_deferred():  # an interrupt waits: a block is counted once or not at all
            self.inputs.add(self.start, SignalBlock(acceleration_m_s2))
            self.outputs.add(self.start, None, self.tracker.block(columns))
            self.start += acceleration_m_s2.size

    def notes(self) -> list[str]:
        self._look()
        self.inputs.close()
        self.outputs.close()
        return signal_notes(self.inputs, self.outputs)


def _process(job: StreamJob, samples: np.ndarray, done: int,
             write: Callable[[bytes], None], watches: _Watches) -> int:
    """Run the chain on the samples after the first ``done``; write their due rows."""
    if samples.size == 0:
        return done
    request = job.request
    acceleration = to_m_s2(samples, request.unit, job.v_per_m_s2)
    columns = job.tracker.chain.process(acceleration)  # what Tracker.process names
    block = job.tracker.block(columns)
    watches.add(acceleration, columns)  # before the rows: a reader may stop the stream after them
    rows = due_rows(done, samples.size, request.every)
    if rows.size:
        write(format_rows((done + rows) / job.tracker.fs_hz, block.frequency_hz[rows],
                          block.frequency_std_hz[rows], block.position_m[rows],
                          block.position_std_m[rows], block.converged[rows],
                          block.motion[rows]).encode("ascii"))
    return done + samples.size
