"""`highrate stream --rig RIG --fs HZ [--format text|f32le|f64le] [--every N] [--unit U] ...`."""

from __future__ import annotations

import argparse
import os
import sys

from highrate.cli.options import add_model_options, positive_int
from highrate.errors import UserError

#: Bytes read from standard input at a time at most: a read returns what has arrived, so a
#: single sample is answered at once, and a fast writer is taken in blocks of this size.
READ_BYTES = 1 << 16
#: The line on standard error that says the chain is loaded and samples are read from now on.
READY = "highrate stream: ready"

# The choices, here as well as in highrate.io.sample_stream: the parser imports no numerics.
_FORMATS = ("text", "f32le", "f64le")
_UNITS = ("m/s^2", "g", "V")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register `highrate stream` and its options on the sub-command parser."""
    p = sub.add_parser(
        "stream",
        help="run the online estimator live: samples on stdin, CSV rows on stdout",
        description="Reads acceleration samples from standard input as a data-acquisition "
        "program writes them and writes one CSV line per --every samples to standard output "
        "as soon as they are in: time_s, frequency_hz, frequency_std_hz, pin_position_m, "
        "pin_position_std_m, converged, move (after a header line). The numbers are those "
        "highrate estimate gives for the same samples. Once the chain is loaded (the first "
        "run compiles it: a minute or two) it says 'highrate stream: ready' on standard "
        "error; start the acquisition then. Ends at the end of the input (or at Ctrl-C), "
        "then tells on standard error what highrate estimate would note on the same samples "
        "(values beyond twice the accelerometer's range, taken as missing; a constant or "
        "clipped channel; stretches without a usable signal; an estimate that never "
        "converged), or quietly when the reader of its output goes away (docs/howto/live.md).",
    )
    add_model_options(p)
    p.add_argument("--fs", type=float, required=True, metavar="HZ",
                   help="sample rate of the acquisition (no default: a wrong rate gives wrong "
                   "frequencies without a word)")
    p.add_argument(
        "--format",
        dest="sample_format",
        choices=_FORMATS,
        default="text",
        help="how the samples come: text (default: one number per line, nan for a missing "
        "sample; binary data read as text fails at once, where the reverse would give noise), "
        "f32le or f64le (little-endian IEEE floats, 4 or 8 bytes each, back to back: the "
        "cheapest for a program to write and for highrate to read)",
    )
    p.add_argument(
        "--every",
        type=positive_int,
        default=1,
        metavar="N",
        help="one row per N samples, at the last of each N (default 1: a row for every "
        "sample, as in highrate estimate's result file; e.g. 26 at 25.6 kHz for a row about "
        "every millisecond)",
    )
    p.add_argument(
        "--unit",
        choices=_UNITS,
        default="m/s^2",
        help="unit of the samples: m/s^2 (default), g (times 9.80665) or V (divided by the "
        "rig's [instrumentation] accelerometer_v_per_m_s2)",
    )
    p.set_defaults(func=run)


def _write_all(fd: int, data: bytes) -> None:
    """Write all of ``data`` to ``fd`` now (no buffer: a reader of a pipe sees it at once).

    A reader that went away raises `BrokenPipeError`; any other failure is a `UserError`
    naming standard output (a closed descriptor, a full disk)."""
    view = memoryview(data)
    try:
        while view:
            view = view[os.write(fd, view):]
    except BrokenPipeError:
        raise
    except OSError as exc:
        raise UserError(f"standard output: cannot write the rows ({exc.strerror or exc})") \
            from None


def _say(line: str) -> None:
    """A line on standard error; where no one reads it (closed), the rows go on without it."""
    try:
        print(line, file=sys.stderr, flush=True)
    except OSError:
        pass


def run(args: argparse.Namespace) -> int:
    """Carry out `highrate stream` as parsed; return the exit code (errors raise)."""
    from highrate.jobs.stream import StreamRequest, prepare_stream, run_stream

    job = prepare_stream(StreamRequest(
        fs_hz=args.fs, rig=args.rig, map=args.map, config=args.config, method=args.method,
        sample_format=args.sample_format, every=args.every, unit=args.unit))
    for note in job.notes:
        _say(f"highrate stream: note: {note}")
    stdin, stdout = 0, 1
    try:
        run_stream(job, lambda: os.read(stdin, READ_BYTES),
                   lambda data: _write_all(stdout, data), lambda: _say(READY),
                   lambda note: _say(f"highrate stream: note: {note}"))
    except BrokenPipeError:  # the reader went away (`| head`): the stream has no one to serve
        pass
    return 0
