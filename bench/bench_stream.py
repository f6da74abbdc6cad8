"""`highrate stream` through real pipes: sustained samples per second, and the latency from writing
one sample to reading its row.

The samples are a simulated `dropbear-ds8` recording at 25.6 kS/s (`highrate.simulation`,
random roller schedule, seed 0), as float32; each run is a fresh
``highrate stream --rig dropbear-ds8 --fs 25600`` subprocess, timed from its ready line on.

1. throughput: --samples samples (default 10^6, 39 s of signal) written in 64 KiB pieces while
   another thread reads the rows; samples per second from the first write to the last row read,
   the median of --repeat runs, for f32le with a row per sample and per 26 samples (about one
   per millisecond) and for text with a row per sample (the clock stops at the last row, not
   at the process's exit); the real-time factor is that rate over 25.6 kS/s;
2. latency: --latency-samples single-sample writes (f32le, a row per sample), each written only
   once the row of the one before has been read: median, 99th percentile and worst of the time
   from the write to the row read back (two pipe hops, the stream's read, the chain, the row's
   text, and this script's wake-up), after 500 untimed writes; the same for a tenth as many
   writes of 26 samples (1 ms) with --every 26; and, for scale, the chain alone in one process
   (`Tracker.process` on one sample and the row's text).

The machine may be shared: the percentiles are the machine's as much as the stream's.

    python bench/bench_stream.py [--samples 1000000] [--repeat 3] [--latency-samples 5000]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import threading
import time

import numpy as np

FS = 25_600.0
RIG = "dropbear-ds8"
READY = b"highrate stream: ready\n"
PIECE = 1 << 16


def _signal(samples: int) -> np.ndarray:
    """A simulated dropbear-ds8 recording at 25.6 kS/s, float32."""
    from highrate.rigs import resolve_rig
    from highrate.simulation import simulate_recording

    rig = resolve_rig(RIG)
    recording = simulate_recording(rig, "random", samples / FS + 0.01, FS, 0)
    return recording.acceleration_m_s2[:samples].astype("<f4")


def _start(*options: str) -> subprocess.Popen:
    proc = subprocess.Popen(
        [sys.executable, "-m", "highrate", "stream", "--rig", RIG, "--fs", str(FS), *options],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0)
    line = proc.stderr.readline()
    if line != READY:
        raise SystemExit(f"highrate stream did not start: {(line + proc.stderr.read()).decode()}")
    return proc


def _finish(proc: subprocess.Popen) -> None:
    if not proc.stdin.closed:
        proc.stdin.close()
    code = proc.wait(timeout=600)
    rest = proc.stderr.read().decode()
    errors = [line for line in rest.splitlines() if not line.startswith("highrate stream: note:")]
    if code != 0 or errors:  # notes on the signal (a latency run never converges) are fine
        raise SystemExit(f"highrate stream failed ({code}): {rest}")


def _throughput(data: bytes, rows_expected: int, *options: str) -> float:
    """Seconds of one run: from the first write to reading the last row (not to the end of
    the output, which comes when the interpreter has shut down)."""
    proc = _start(*options)
    fd = proc.stdout.fileno()
    seen = {"rows": -1, "last": None}  # the header is not a row

    def read_all() -> None:
        while chunk := os.read(fd, 1 << 20):
            seen["rows"] += chunk.count(b"\n")
            if seen["rows"] >= rows_expected and seen["last"] is None:
                seen["last"] = time.perf_counter()

    reader = threading.Thread(target=read_all)
    start = time.perf_counter()
    reader.start()
    view, into = memoryview(data), proc.stdin.fileno()
    for first in range(0, len(data), PIECE):
        piece = view[first:first + PIECE]
        while piece:
            piece = piece[os.write(into, piece):]
    proc.stdin.close()
    reader.join()
    _finish(proc)
    if seen["rows"] != rows_expected:
        raise SystemExit(f"expected {rows_expected} rows, read {seen['rows']}")
    return seen["last"] - start


def _read_line(fd: int, pending: bytearray) -> None:
    """Read from ``fd`` until ``pending`` holds a line end; drop that line."""
    while (end := pending.find(b"\n")) == -1:
        chunk = os.read(fd, 4096)
        if not chunk:
            raise SystemExit("highrate stream ended early")
        pending += chunk
    del pending[:end + 1]


def _latencies(samples: np.ndarray, warm: int, block: int = 1) -> np.ndarray:
    """Seconds from writing each block of ``block`` samples to reading its row (``--every
    block``), one block at a time; the first ``warm`` blocks untimed."""
    proc = _start("--format", "f32le", "--every", str(block))
    out, into = proc.stdout.fileno(), proc.stdin.fileno()
    pending = bytearray()
    _read_line(out, pending)  # the header
    raw = [samples[i:i + block].tobytes() for i in range(0, samples.size - block + 1, block)]
    clock = time.perf_counter_ns
    times = np.empty(len(raw) - warm)
    for i, piece in enumerate(raw):
        start = clock()
        os.write(into, piece)
        _read_line(out, pending)
        if i >= warm:
            times[i - warm] = clock() - start
    _finish(proc)
    return times * 1e-9


def _in_process(samples: np.ndarray) -> np.ndarray:
    """Seconds per sample of the chain and the row's text in one process, one sample a call."""
    from highrate.io.sample_stream import format_rows
    from highrate.rigs import resolve_rig
    from highrate.runtime.settings import resolve_settings
    from highrate.runtime.setup import setup_from_rig
    from highrate.runtime.tracker import Tracker

    setup = setup_from_rig(resolve_rig(RIG))
    tracker = Tracker(setup, resolve_settings(setup, None, None, base_source=RIG), FS)
    tracker.process(np.zeros(2))
    one = np.arange(1)
    times = np.empty(samples.size)
    clock = time.perf_counter_ns
    for i, value in enumerate(samples.astype(np.float64)):
        start = clock()
        b = tracker.process(np.array([value]))
        format_rows(one / FS, b.frequency_hz, b.frequency_std_hz, b.position_m,
                    b.position_std_m, b.converged, b.motion).encode()
        times[i] = clock() - start
    return times * 1e-9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--latency-samples", type=int, default=5000)
    args = parser.parse_args()
    warm = 500
    signal = _signal(max(args.samples, args.latency_samples + warm))
    binary = signal[:args.samples].tobytes()
    text = "".join(f"{v!r}\n" for v in signal[:args.samples].astype(float).tolist()).encode()
    n = args.samples
    print(f"highrate stream, {RIG}, {FS:g} Hz: {n} samples ({n / FS:.1f} s of signal), "
          f"median of {args.repeat} runs")
    print(f"{'input':>6s} {'--every':>7s} {'samples/s':>11s} {'x real time':>11s} "
          f"{'runs (s)':>s}")
    for fmt, every, data in (("f32le", 1, binary), ("f32le", 26, binary), ("text", 1, text)):
        runs = [_throughput(data, n // every, "--format", fmt, "--every", str(every))
                for _ in range(args.repeat)]
        rate = n / statistics.median(runs)
        print(f"{fmt:>6s} {every:7d} {rate:11.0f} {rate / FS:11.1f}   "
              + " ".join(f"{r:.2f}" for r in runs))
    count = args.latency_samples
    lat = _latencies(signal[:count + warm], warm)
    blocks = _latencies(signal[:26 * (count // 10 + warm)], warm, 26)
    own = _in_process(signal[:count + warm])[warm:]
    print(f"\nlatency, f32le written -> its row read (after {warm} untimed writes; sample period "
          f"{1e6 / FS:.0f} us)")
    print(f"{'':>36s} {'writes':>6s} {'median (us)':>11s} {'p99 (us)':>9s} {'worst (us)':>10s}")
    for name, t in (("one sample, through the pipes", lat),
                    ("26 samples (1 ms), --every 26", blocks),
                    ("one sample, chain + row, in-process", own)):
        print(f"{name:>36s} {t.size:6d} {1e6 * np.median(t):11.0f} "
              f"{1e6 * np.percentile(t, 99):9.0f} {1e6 * t.max():10.0f}")


if __name__ == "__main__":
    main()
