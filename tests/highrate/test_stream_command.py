"""`highrate stream`: the rows equal the tracker's numbers on the whole signal, to the bit, in
every sample format and row spacing and however the input is cut; through a real pipe a row
comes back before stdin closes; the errors are one line; a reader that goes away ends it
quietly, SIGINT with 130.

The in-process tests run `highrate.jobs.stream.run_stream` with reads cut at odd places; the
subprocess tests run the command itself (each loads the compiled chain: a few seconds).
"""

from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

from highrate.errors import UserError
from highrate.io.readers import read_time_series
from highrate.io.recording import signals_from_series
from highrate.io.sample_stream import HEADER
from highrate.io.timeseries import write_time_series
from highrate.jobs.estimate import EstimateRequest, run_estimate_job
from highrate.jobs.stream import StreamJob, StreamRequest, prepare_stream, run_stream
from highrate.rigs import resolve_rig
from highrate.runtime.settings import resolve_settings
from highrate.runtime.setup import setup_from_rig
from highrate.runtime.tracker import Tracker

FS = 5000.0
RIG = "dropbear-ds8"
READY = b"highrate stream: ready\n"
#: Long enough for the first compile of the chain on a cold cache (later runs load it).
READY_TIMEOUT_S = 600
TIMEOUT_S = 60


@pytest.fixture(scope="module")
def ds8():
    setup = setup_from_rig(resolve_rig(RIG))
    return setup, resolve_settings(setup, None, None, base_source=RIG)


@pytest.fixture(scope="module")
def signal_m_s2(shipped_recording, ds8):
    """2.4 s of a DROPBEAR recording (moves and dwells) in m/s^2, with missing samples."""
    setup, _ = ds8
    series = read_time_series(shipped_recording("randdwell_set0_test0"))
    a = signals_from_series(series, setup.instrumentation).acceleration_m_s2[:12000].copy()
    a[[100, 101, 5000, 9999]] = np.nan
    return a


def _whole(ds8, samples: np.ndarray):
    """The tracker on the whole signal in one call: what every row must equal."""
    setup, settings = ds8
    return Tracker(setup, settings, FS).process(samples)


def _job(ds8, **request) -> StreamJob:
    setup, settings = ds8
    return StreamJob(StreamRequest(fs_hz=FS, rig=RIG, **request), Tracker(setup, settings, FS),
                     setup.instrumentation.accelerometer_v_per_m_s2)


def _encoded(samples: np.ndarray, sample_format: str) -> tuple[bytes, np.ndarray]:
    """The bytes a program writes for `samples`, and the samples as the stream reads them."""
    if sample_format == "text":
        return "".join(f"{v!r}\n" for v in samples.tolist()).encode(), samples
    narrowed = samples.astype("<f4" if sample_format == "f32le" else "<f8")
    return narrowed.tobytes(), narrowed.astype(np.float64)


def _odd_pieces(data: bytes, seed: int = 0) -> list[bytes]:
    """`data` cut into pieces of 1 to 997 bytes: partial samples and lines across the cuts."""
    rng = np.random.default_rng(seed)
    cuts = np.cumsum(rng.integers(1, 998, len(data)))
    cuts = [0, *cuts[cuts < len(data)].tolist(), len(data)]
    return [data[a:b] for a, b in zip(cuts, cuts[1:], strict=False)]


def _streamed(job: StreamJob, pieces: list[bytes], notes: list[str] | None = None
              ) -> tuple[str, UserError | None]:
    """What `run_stream` writes for reads of `pieces`, and the error it ends with; the notes
    it tells go to `notes`."""
    reads = iter(pieces)
    out: list[bytes] = []
    try:
        run_stream(job, lambda: next(reads, b""), out.append,
                   note=None if notes is None else notes.append)
    except UserError as exc:
        return b"".join(out).decode(), exc
    return b"".join(out).decode(), None


def _check_rows(text: str, whole, every: int, samples: int) -> None:
    """The rows are the header, then the tracker's numbers at the last sample of each group."""
    assert text.startswith(HEADER)
    rows = [line.split(",") for line in text[len(HEADER):].splitlines()]
    due = np.arange(every - 1, samples, every)
    assert len(rows) == due.size
    columns = list(zip(*rows, strict=True))
    np.testing.assert_array_equal([float(v) for v in columns[0]], due / FS)
    for j, name in enumerate(("frequency_hz", "frequency_std_hz", "position_m",
                              "position_std_m"), start=1):
        expected = getattr(whole, name)[due]  # a result file's float32, or the tracker's own
        rows_j = np.array([float(v) for v in columns[j]]).astype(expected.dtype)
        np.testing.assert_array_equal(rows_j, expected, err_msg=name)
    for j, name in ((5, "converged"), (6, "motion")):
        assert list(columns[j]) == ["1" if f else "0" for f in getattr(whole, name)[due]], name


@pytest.mark.parametrize("sample_format, every", [
    ("f32le", 1), ("f32le", 50), ("f64le", 1), ("f64le", 7), ("text", 1), ("text", 3)])
def test_rows_equal_the_tracker_on_the_whole_signal(ds8, signal_m_s2, sample_format, every):
    data, read_as = _encoded(signal_m_s2, sample_format)
    text, error = _streamed(_job(ds8, sample_format=sample_format, every=every),
                            _odd_pieces(data, seed=every))
    assert error is None
    whole = _whole(ds8, read_as)
    _check_rows(text, whole, every, read_as.size)
    assert whole.converged.any() and not whole.converged.all()  # both flags are exercised
    assert whole.motion.any() and not whole.motion.all()


def test_rows_equal_highrate_estimate_on_the_same_samples_in_g(ds8, signal_m_s2, tmp_path):
    in_g = signal_m_s2[:6000] / 9.80665
    path = write_time_series(tmp_path / "rec.h5", {"acceleration": in_g}, FS,
                             {"acceleration": "g"})
    estimate = run_estimate_job(EstimateRequest(data=str(path), rig=RIG,
                                                out=str(tmp_path / "r.h5")))
    job = prepare_stream(StreamRequest(fs_hz=FS, rig=RIG, sample_format="f64le", unit="g"))
    text, error = _streamed(job, _odd_pieces(in_g.astype("<f8").tobytes()))
    assert error is None
    _check_rows(text, estimate, 1, in_g.size)


def test_a_bad_text_line_ends_the_stream_after_the_rows_of_the_lines_before_it(ds8):
    samples = np.linspace(-1.0, 1.0, 40)
    lines = _encoded(samples, "text")[0].splitlines(keepends=True)
    data = b"".join([*lines[:30], b"abc\n", *lines[30:]])  # line 31 is bad
    for seed in range(3):
        text, error = _streamed(_job(ds8), _odd_pieces(data, seed))
        assert str(error) == "stdin: line 31 is not numeric: 'abc'"
        _check_rows(text, _whole(ds8, samples[:30]), 1, 30)


def test_a_partial_sample_at_the_end_comes_after_the_rows_of_the_whole_ones(ds8):
    samples = np.linspace(-1.0, 1.0, 25)
    data = samples.astype("<f4").tobytes() + b"\x00\x01"
    text, error = _streamed(_job(ds8, sample_format="f32le"), _odd_pieces(data))
    assert "the input ends inside a sample: 2 byte(s) left at byte offset 100" in str(error)
    _check_rows(text, _whole(ds8, samples.astype("<f4").astype(float)), 1, 25)


def test_at_its_end_the_stream_tells_the_signal_notes_highrate_estimate_gives(
        ds8, signal_m_s2, tmp_path):
    samples = signal_m_s2.copy()
    samples[4000:6000] = 0.0  # 0.4 s of a dead channel
    samples[7000] = 1e30  # a corrupt value, beyond twice the accelerometer's +-5 g
    notes: list[str] = []
    text, error = _streamed(_job(ds8, sample_format="f64le"),
                            _odd_pieces(samples.astype("<f8").tobytes()), notes)
    assert error is None
    path = write_time_series(tmp_path / "rec.h5", {"acceleration": samples}, FS,
                             {"acceleration": "m/s^2"})
    estimate = run_estimate_job(EstimateRequest(data=str(path), rig=RIG,
                                                out=str(tmp_path / "r.h5")))
    assert len(notes) == 2, notes
    assert notes[0].startswith("1 sample(s) beyond +-98.06 m/s^2")
    assert "at sample 7000 (t = 1.4000 s, 1e+30 m/s^2)" in notes[0]
    span = re.search(r"no usable signal for \S+ s \((\S+)-(\S+) s\)", notes[1])
    assert span and 0.8 <= float(span[1]) < 0.9 and 1.2 <= float(span[2]) < 1.3, notes[1]
    assert set(notes) <= set(estimate.notes)  # the same words for the same samples


def test_a_bad_sample_ends_the_stream_with_its_error_and_no_notes(ds8):
    notes: list[str] = []
    text, error = _streamed(_job(ds8), [b"0.0\n" * 10 + b"abc\n"], notes)
    assert str(error) == "stdin: line 11 is not numeric: 'abc'"
    assert notes == []


def test_empty_input_writes_just_the_header(ds8):
    assert _streamed(_job(ds8), []) == (HEADER, None)
    assert _streamed(_job(ds8, sample_format="f32le"), [b""]) == (HEADER, None)


# -- the command itself, in subprocesses --------------------------------------------------


class _Run:
    """`highrate stream` in a subprocess: writes to its stdin, its output lines as they come."""

    def __init__(self, *options: str, read_output: bool = True) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "highrate", "stream", "--rig", RIG, "--fs", str(FS),
             *options], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        self.lines: queue.Queue[bytes] = queue.Queue()
        if read_output:
            threading.Thread(target=self._read_lines, daemon=True).start()

    def _read_lines(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line)
        self.lines.put(b"")  # the end

    def wait_ready(self) -> None:
        line = self.proc.stderr.readline()  # waits for the chain to be loaded
        assert line == READY, line + self.proc.stderr.read()

    def write(self, data: bytes) -> None:
        self.proc.stdin.write(data)
        self.proc.stdin.flush()

    def line(self) -> bytes:
        return self.lines.get(timeout=TIMEOUT_S)

    def finish(self) -> tuple[int, str]:
        """Close stdin; the exit code and the rest of stderr."""
        try:
            self.proc.stdin.close()
        except BrokenPipeError:
            pass
        stderr = self.proc.stderr.read().decode()
        return self.proc.wait(timeout=TIMEOUT_S), stderr


def _run_once(stdin: bytes, *options: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "highrate", "stream", "--rig", RIG, "--fs", str(FS), *options],
        input=stdin, capture_output=True, timeout=READY_TIMEOUT_S, check=False)


@pytest.mark.parametrize("sample_format, every", [("f32le", 1), ("text", 7)])
def test_through_a_pipe_a_row_comes_before_stdin_closes_and_odd_writes_give_the_same_rows(
        ds8, signal_m_s2, sample_format, every):
    data, read_as = _encoded(signal_m_s2, sample_format)
    run = _Run("--format", sample_format, "--every", str(every))
    run.wait_ready()
    assert run.line() == HEADER.encode()
    first = every  # the first group: one row, written while stdin stays open
    head = data[:4 * first] if sample_format == "f32le" else b"".join(
        data.splitlines(keepends=True)[:first])
    run.write(head[:-1])
    with pytest.raises(queue.Empty):
        run.lines.get(timeout=0.2)  # the last sample of the group is not complete yet
    run.write(head[-1:])
    rows = [run.line()]
    for piece in _odd_pieces(data[len(head):]):
        run.write(piece)
    code, stderr = run.finish()
    while (line := run.line()) != b"":
        rows.append(line)
    assert code == 0 and stderr == "", stderr
    _check_rows(HEADER + b"".join(rows).decode(), _whole(ds8, read_as), every, read_as.size)


def test_a_partial_trailing_sample_is_one_line_naming_its_offset():
    done = _run_once(np.arange(10, dtype="<f8").tobytes() + b"\x00" * 5, "--format", "f64le")
    assert done.returncode == 2
    assert done.stderr.decode().splitlines() == [
        "highrate stream: ready",
        "highrate stream: error: stdin: the input ends inside a sample: 5 byte(s) left at byte "
        "offset 80 (f64le samples are 8 bytes; the input is 85 bytes, not a multiple of 8)"]
    assert len(done.stdout.decode().splitlines()) == 1 + 10  # the header and every whole sample


def test_a_bad_text_line_is_one_line_naming_it():
    done = _run_once(b"0.1\n0.2\n0.3 0.4\n0.5\n")
    assert done.returncode == 2
    assert done.stderr.decode().splitlines()[1:] == [
        "highrate stream: error: stdin: line 3 has 2 values, expected 1 (truncated or "
        "malformed file)"]
    assert len(done.stdout.decode().splitlines()) == 1 + 2


def test_volts_without_the_rigs_sensitivity_is_one_line_naming_the_key():
    done = subprocess.run(
        [sys.executable, "-m", "highrate", "stream", "--rig", "dropbear", "--fs", "5000",
         "--unit", "V"], input=b"0.1\n", capture_output=True, timeout=TIMEOUT_S, check=False)
    assert done.returncode == 2 and done.stdout == b""
    assert done.stderr.decode().splitlines() == [
        "highrate stream: error: --unit V: dropbear has no [instrumentation] "
        "accelerometer_v_per_m_s2 (the accelerometer's V per m/s^2); give the samples in m/s^2 "
        "or g, or add the key to the rig file"]


def test_a_reader_that_goes_away_ends_the_stream_quietly_with_exit_0():
    run = _Run("--format", "f32le", read_output=False)
    head = subprocess.Popen(["head", "-n", "3"], stdin=run.proc.stdout, stdout=subprocess.PIPE)
    run.proc.stdout.close()  # head is the only reader now
    run.wait_ready()
    chunk = np.zeros(100, dtype="<f4").tobytes()
    try:
        for _ in range(1000):  # goes on writing, as an acquisition does, until the stream ends
            run.write(chunk)
            if run.proc.poll() is not None:
                break
            threading.Event().wait(0.01)
    except BrokenPipeError:
        pass
    code, stderr = run.finish()
    assert head.communicate(timeout=TIMEOUT_S)[0].decode().splitlines()[0] == HEADER.strip()
    assert code == 0 and stderr == "", stderr


def test_with_no_reader_of_its_notes_the_stream_still_gives_its_rows():
    """Standard error closed before 'ready' (`2>&1 1>rows.csv | true`): the rows go on."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    samples = np.zeros(50, dtype="<f4").tobytes()
    try:
        done = subprocess.run(
            [sys.executable, "-m", "highrate", "stream", "--rig", RIG, "--fs", str(FS),
             "--format", "f32le"], input=samples, stdout=subprocess.PIPE, stderr=write_end,
            timeout=READY_TIMEOUT_S, check=False)
    finally:
        os.close(write_end)
    assert done.returncode == 0
    assert len(done.stdout.decode().splitlines()) == 1 + 50


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full here")
def test_standard_output_that_cannot_be_written_is_named():
    with open("/dev/full", "wb") as full:
        done = subprocess.run(
            [sys.executable, "-m", "highrate", "stream", "--rig", RIG, "--fs", str(FS)],
            input=b"0.0\n", stdout=full, stderr=subprocess.PIPE, timeout=READY_TIMEOUT_S,
            check=False)
    assert done.returncode == 2
    assert done.stderr.decode().splitlines()[-1].startswith(
        "highrate stream: error: standard output: cannot write the rows (No space left")


def test_sigint_ends_the_stream_with_130_and_no_traceback():
    run = _Run("--format", "f32le")
    run.wait_ready()
    run.write(np.zeros(5, dtype="<f4").tobytes())
    for _ in range(6):  # the header and a row per sample: the stream is in its loop
        run.line()
    run.proc.send_signal(signal.SIGINT)
    stderr = run.proc.stderr.read().decode()
    assert run.proc.wait(timeout=TIMEOUT_S) == 130
    assert stderr.splitlines() == [  # the notes on the samples read, then why it ended
        "highrate stream: note: no excitation: the estimator never had information, so theta "
        "is still its initial value and the frequency and position are the nominal ones",
        "highrate stream: interrupted"]
    run.proc.stdin.close()

