"""Checks the readers share: sample rates, and time columns against them."""

from __future__ import annotations

import numpy as np

from highrate.errors import UserError

#: Highest sample rate a recording may have. Accelerometer acquisitions for shock go to about
#: 1 MHz; beyond 10 MHz the per-rate buffers of the chain (the dwell averager's ring buffer holds
#: rate x 0.5 s) would need gigabytes, and the run would end in a MemoryError rather than an
#: answer. A rate above this is a typo (``--fs 1e12``) or a damaged file, refused as such.
MAX_SAMPLE_RATE_HZ = 1e7


def positive_rate(value: float, where: str) -> float:
    """A sample rate that is a finite positive number of Hz, at most `MAX_SAMPLE_RATE_HZ`."""
    if not np.isfinite(value) or value <= 0:
        raise UserError(f"{where}: sample rate must be a positive number of Hz, got {value!r}")
    if value > MAX_SAMPLE_RATE_HZ:
        raise UserError(
            f"{where}: sample rate {value:g} Hz is implausible for a vibration recording "
            f"(above {MAX_SAMPLE_RATE_HZ / 1e6:g} MHz)"
        )
    return float(value)


def check_caller_rate(fs_file: float, fs_hz: float | None, where: str) -> None:
    """A caller's rate must agree with the file's own (to 1e-6 relative)."""
    if fs_hz is None:
        return
    positive_rate(fs_hz, where)
    if abs(fs_hz - fs_file) > 1e-6 * fs_file:
        raise UserError(
            f"{where}: sample rate given as {fs_hz:g} Hz but the file says {fs_file:g} Hz"
        )


def check_time_column(
    time: np.ndarray, fs_hz: float, where: str, first_line: int, column: str,
    t0: float | None = None, offset: int = 0, before: float | None = None,
) -> None:
    """The time column must be t0 + n / fs to within its printed precision.

    ``time`` may be one block of a longer column: ``t0`` is then the column's first value,
    ``offset`` the index of the block's first sample in the column and ``before`` the value on
    the row before the block (``first_line`` stays the file's line of the block's first sample).
    By default the block is the whole column.

    Each time may differ from its place on the grid by a tenth of a sample, plus half the last
    digit it is printed with, plus its float spacing. A file that prints six significant digits
    (``%.5E``, as DROPBEAR's) rounds t = 14 s to 1e-4 s, half a sample at 5 kS/s; one that
    prints six decimals rounds every time to 1e-6 s, an epoch time as well, so a missing row is
    found anywhere in a long file. The last digit is each value's `printed_step`, or its
    predecessor's where both lie in one decade, which a column prints alike: 0.2470 read as
    0.247 is held to the 1e-4 that 0.2466 before it shows.
    """
    if t0 is None:
        t0 = time[0]
    block = 1 << 20  # samples at a time: the temporaries stay small on a long recording
    for lo in range(0, time.size, block):
        part = time[lo : lo + block]
        expected = t0 + np.arange(offset + lo, offset + lo + part.size) / fs_hz
        error = np.abs(part - expected)
        tolerance = 0.1 / fs_hz + 2.0 * np.spacing(np.abs(part))
        # the printed step is worked out only where the tenth of a sample does not suffice
        suspect = np.flatnonzero(error > tolerance)
        if not suspect.size:
            continue
        step = _last_digit(part[suspect], _predecessors(time, lo + suspect, before))
        bad = suspect[error[suspect] > tolerance[suspect] + 0.5 * step]
        if bad.size:
            i = int(bad[0])
            raise UserError(
                f"{where}: column {column!r} is not uniformly sampled at {fs_hz:g} Hz: line "
                f"{first_line + lo + i} has t = {part[i]:.6g} s, expected {expected[i]:.6g} s"
            )


def _predecessors(time: np.ndarray, rows: np.ndarray, before: float | None) -> np.ndarray:
    """The values on the rows before `rows` (`before` for row 0; NaN without one)."""
    previous = time[np.maximum(rows - 1, 0)].astype(float)
    previous[rows == 0] = np.nan if before is None else before
    return previous


def _last_digit(values: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """Each value's printed step, or its predecessor's where that is finer and in its decade."""
    step = printed_step(values)
    same = np.isfinite(previous) & (values != 0) & (previous != 0)
    same[same] = (np.floor(np.log10(np.abs(values[same])))
                  == np.floor(np.log10(np.abs(previous[same]))))
    if same.any():
        step[same] = np.minimum(step[same], printed_step(previous[same]))
    return step


def printed_step(values: np.ndarray) -> np.ndarray:
    """The last printed digit's step of each value: the largest power of ten it is a multiple of.

    A value read from text is its decimal rounded to the nearest float, so it is a multiple of
    its last digit's step to within a few float spacings: 14.0002 gives 1e-4, 1734567890.123456
    gives 1e-6, and a value with more digits than a float holds gives about its spacing. A
    value whose last printed digits are zeros gives a coarser step than it was printed with
    (0.0010 read as 0.001 gives 1e-3, as 0.0012 printed with three decimals would): its own
    tolerance widens, and the rows after it, which show their digits, still hold the column to
    the grid. Zero gives 0.

    Parameters
    ----------
    values
        Finite values as read from text.

    Returns
    -------
    numpy.ndarray
        The step of each value (same shape, >= 0).
    """
    v = np.abs(np.asarray(values, dtype=float))
    step = np.zeros_like(v)
    left = np.flatnonzero(v > 0.0)
    exponent = np.floor(np.log10(v[left]))  # each value's leading digit
    while left.size:
        q = 10.0 ** exponent
        ratio = v[left] / q
        # a multiple to within float precision (once the step is a few spacings, every value is)
        found = np.abs(ratio - np.round(ratio)) <= 4.0 * np.spacing(v[left]) / q
        step[left[found]] = q[found]
        left = left[~found]
        exponent = exponent[~found] - 1.0
    return step


def check_time_finite(time: np.ndarray, where: str, first_line: int, column: str) -> None:
    """A time column must have a finite value on every line (a missing time is an error)."""
    bad = np.flatnonzero(~np.isfinite(time))
    if bad.size:
        raise UserError(
            f"{where}: column {column!r} has no finite time on line {first_line + int(bad[0])} "
            "(missing samples may be NaN, their times may not)"
        )
