"""Offline references and accuracy figures for an online frequency/position estimate.

Nothing here is causal or meant to run online: the dwell detector and the frequency reference
look at whole recordings (centred windows, FFT over a whole dwell). They give the "truth" an
online estimate is compared with on real recordings, where the true frequency is unknown.

* :func:`detect_dwells_reference`: intervals where the roller stands still, from the position
  transducer (PinLoc) signal.
* :func:`dwell_reference_frequency_hz`: the first-mode frequency of one dwell from the peak of a
  Hann-window FFT of the raw acceleration over the whole dwell (zero-padded, peak interpolated).
* :func:`accuracy`: relative frequency error, settle time and position error per dwell and
  summarised over dwells.

Each has a form that reads the run through `highrate.evaluation.columns.Columns` a slice at a
time (:func:`detect_dwells_columns`, :func:`reference_frequencies_columns`,
:func:`accuracy_columns`), whose memory does not grow with the recording; the whole-array
forms of the references and the accuracy read their arrays through the same code.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from highrate.evaluation.columns import (
    ACCELERATION,
    FREQUENCY,
    POSITION,
    SLICE,
    TRUE_POSITION,
    ArrayColumns,
    Columns,
    slices,
)
from highrate.evaluation.streaming import HUGE, median, percentiles

__all__ = [
    "Dwell",
    "DwellAccuracy",
    "AccuracySummary",
    "ReferenceDwells",
    "detect_dwells_reference",
    "detect_dwells_columns",
    "thinning_factor",
    "thinned",
    "dwell_reference_frequency_hz",
    "reference_frequencies_hz",
    "reference_frequencies_columns",
    "accuracy",
    "accuracy_columns",
    "runs_of_true",
    "SCORE_SKIP_S",
    "EVALUATION_RATE_HZ",
    "REFERENCE_MAX_SAMPLES",
]


@dataclass(frozen=True)
class Dwell:
    """One interval with the roller stationary: samples ``start <= n < stop``.

    ``level`` is the mean of the position signal over the dwell, in the signal's unit (volts for
    PinLoc).
    """

    index: int
    start: int
    stop: int
    fs_hz: float
    level: float

    @property
    def start_s(self) -> float:
        """Start time in seconds from the first sample."""
        return self.start / self.fs_hz

    @property
    def stop_s(self) -> float:
        """End time (exclusive) in seconds from the first sample."""
        return self.stop / self.fs_hz

    @property
    def duration_s(self) -> float:
        """Length of the dwell in seconds."""
        return (self.stop - self.start) / self.fs_hz


#: Errors are scored from this long after each dwell start (the estimator needs some time after
#: the jolt of a move); the run notes look at the same instant.
SCORE_SKIP_S = 0.1

#: Lowest frequency the FFT reference looks at without a map (below: drift and leakage from DC);
#: with one, half the map's lowest first mode.
MIN_SEARCH_HZ = 5.0

#: With a map, the FFT reference looks no higher than this many times the map's highest first
#: mode: a first mode that far above the map means the rig model is wrong by far more than a
#: calibration leaves, while mode 2 can lie within 1.5 times the map's top on a long travel
#: (near the roller's home) and carry more displacement than mode 1 right after a stop.
MAX_SEARCH_ABOVE_MAP = 1.25


def _moving_average(x: np.ndarray, width: int) -> np.ndarray:
    """Centred moving average of odd ``width``, edges padded with the end values."""
    width = max(1, int(width) | 1)
    pad = width // 2
    padded = np.concatenate([np.full(pad, x[0]), x, np.full(pad, x[-1])])
    c = np.concatenate([[0.0], np.cumsum(padded)])
    return (c[width:] - c[:-width]) / width


def runs_of_true(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of the runs of True in a boolean array."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True))


def _mad_sigma(x: np.ndarray) -> float:
    """Standard deviation from the median absolute deviation (exact for a Gaussian)."""
    return float(1.4826 * np.median(np.abs(x - np.median(x))))


#: The 10th percentile of |z| for a standard Gaussian z.
_ABS_Z_P10 = 0.1257


def _stationary_speed_sigma(speed: np.ndarray, clip: float = 3.0,
                            max_iterations: int = 100) -> float:
    """Robust standard deviation of the speed over the samples where the roller stands still.

    Start from the smaller of the whole signal's MAD and its 10th percentile of |speed| /
    0.1257 (a Gaussian's), then keep only the samples within ``clip`` standard deviations of
    zero and recompute the MAD, until it no longer changes (to 1e-6). The MAD alone breaks down
    once half the samples move; the percentile holds while a tenth of them stand (a synthetic
    record moving 70-81 % of the time lost every dwell without it). Each pass drops the fastest
    motion and the value falls towards that of the stationary samples, a fixed point. For
    Gaussian noise a clip at 3 sigma lowers the MAD by 0.3 % (median of |z| given |z| < 3:
    0.6724 against 0.6745), so no correction is applied; what remains is the slowest creep,
    which no statistic can tell from noise: on a synthetic random record
    (`tests/highrate/test_evaluation.py`) the value is 1.5-1.7 times the noise, against 50 times
    for the whole-record MAD.
    """
    sigma = _mad_sigma(speed)
    low = float(np.quantile(np.abs(speed), 0.1)) / _ABS_Z_P10
    if low < sigma:  # 0 when a tenth of the samples stand exactly still (a noise-free record)
        sigma = low
    for _ in range(max_iterations):
        kept = speed[np.abs(speed) <= clip * sigma]
        if kept.size < max(16, speed.size // 100):  # too few to say: keep the last value
            break
        new = _mad_sigma(kept)
        if abs(new - sigma) <= 1e-6 * sigma:
            return new
        sigma = new
    return sigma


#: A speed whose median size is this many standard deviations of its own change over one
#: smoothing window is a smooth motion, not noise (whose median size is 0.67 of them).
SMOOTH_SPEED_RATIO = 3.0


def _smooth_throughout(speed: np.ndarray, width: int) -> bool:
    """Whether the speed is a smooth motion's throughout: its median size above
    `SMOOTH_SPEED_RATIO` robust standard deviations of its change over one window (two speeds a
    window apart hold independent noise, so that change carries sqrt(2) times the noise's
    deviation, and a smooth motion's changes little). A still roller's noise, with a drift of
    the transducer or not, is not."""
    if speed.size <= width:
        return False
    change = _mad_sigma(speed[width:] - speed[:-width]) / math.sqrt(2.0)
    return bool(np.median(np.abs(speed)) > SMOOTH_SPEED_RATIO * change)


def _merge_close_runs(runs: list[tuple[int, int]], gap: int) -> list[tuple[int, int]]:
    """Join runs separated by fewer than ``gap`` samples."""
    merged: list[tuple[int, int]] = []
    for start, stop in runs:
        if merged and start - merged[-1][1] < gap:
            merged[-1] = (merged[-1][0], stop)
        else:
            merged.append((start, stop))
    return merged


def detect_dwells_reference(
    position: np.ndarray,
    fs_hz: float,
    *,
    min_duration_s: float = 0.3,
    smoothing_s: float = 0.05,
    speed_fraction: float = 0.03,
    noise_factor: float = 6.0,
    edge_smoothing_s: float = 0.01,
    include_initial: bool = False,
) -> list[Dwell]:
    """Offline reference: the intervals where the roller stands still, from its position signal.

    1. The position is smoothed by a centred moving average over ``smoothing_s`` and its speed
       is the difference of two smoothed values ``smoothing_s`` apart. On DROPBEAR the PinLoc
       signal carries about 2 mV RMS of white noise and 1-2 kHz tones (averaged down to well
       under 1 mV over 50 ms, a speed resolution near 0.02 V/s against travel speeds of
       3-5 V/s), under 0.5 mV of beam vibration, and at times a slow 2-15 Hz wander of a few mV
       (the cart settling or rocking), which is real motion and delays the dwell start.
    2. The roller counts as stationary while ``|speed|`` stays below the larger of
       ``speed_fraction`` of the fastest move in the record (scale-free, so volts or metres both
       work; a move slowed to 3 % of its travel speed has practically arrived) and
       ``noise_factor`` robust standard deviations of the speed *while stationary* (noise never
       reads as motion), and at least two quanta of a quantised transducer across the
       difference. That standard deviation comes from the speeds within 3 of it, iterated to
       a fixed point (`_stationary_speed_sigma`): over the whole record it would
       count the moves as noise, 18-24 times the stationary value on the random-dwell trials,
       where the roller moves about half of the time, and the limit would then depend on how
       much motion the record holds. A roller that never stops (a continuous sweep) leaves no
       stationary samples to take it from: where ``noise_factor`` of those deviations reach the
       fastest speed while the speed is a smooth motion's (`_smooth_throughout`: its median
       size three deviations of its own change over a window, where noise's is 0.67), only the
       fastest-move term counts.
       Two stationary runs less than one smoothing window apart are one dwell: the speed is a
       difference over that window, so an excursion shorter than it is a wobble of the cart
       (rocking), not a resolved move.
    3. The long smoothing makes a stationary run begin late (by up to ``smoothing_s``); the start
       is moved back over the samples whose lightly smoothed (``edge_smoothing_s``) position is
       already within the dwell's own noise band (4 robust standard deviations of that signal
       about its median over the run). So a dwell starts when the roller has stopped, to
       about 10 ms, and ends where it starts moving again.

    Runs shorter than ``min_duration_s`` are dropped, and so is a run that starts with the
    record (``include_initial=False``): no stop was observed there, and the beam was not jolted,
    so it has no ringing to measure. A record shorter than ``min_duration_s`` or than one
    smoothing window (too short for a speed) has no dwells.

    Parameters
    ----------
    position
        Roller position signal (PinLoc volts, or metres).
    fs_hz
        Sample rate.
    min_duration_s
        Shortest dwell kept.
    smoothing_s, speed_fraction, noise_factor, edge_smoothing_s, include_initial
        See above.

    Returns
    -------
    list of Dwell
        In time order, ``index`` counting from 0.
    """
    p = np.asarray(position, dtype=float)
    if p.ndim != 1:
        raise ValueError(f"position must be a 1-D signal, got shape {p.shape}")
    width = max(3, round(smoothing_s * fs_hz))
    lag = max(1, width // 2)
    min_len = round(min_duration_s * fs_hz)
    finite = np.isfinite(p)
    if p.size <= max(2 * lag, min_len - 1) or not finite.any():
        return []  # too short to measure a speed, or to hold a dwell
    if not finite.all():  # missing samples: bridged linearly (offline, a reference only)
        index = np.arange(p.size)
        p = np.interp(index, index[finite], p[finite])
    smooth = _moving_average(p, width)
    # speed at n from smooth[n + lag] - smooth[n - lag]: a centred derivative over 'width'
    speed = np.zeros_like(smooth)
    speed[lag:-lag] = (smooth[2 * lag :] - smooth[: -2 * lag]) * fs_hz / (2 * lag)
    speed[:lag] = speed[lag]
    speed[-lag:] = speed[-lag - 1]
    abs_speed = np.abs(speed)
    noise = _stationary_speed_sigma(speed)
    # Speeds below rounding of the position's own magnitude are no motion (a noise-free,
    # constant transducer signal would otherwise split into "dwells" on rounding noise), nor
    # below two quanta of a quantised transducer across the difference (its noise can be all
    # zero steps, so its standard deviation 0, and one flip then reads as a move).
    rounding = 1e-9 * float(np.max(np.abs(p))) * fs_hz
    steps = np.abs(np.diff(p))
    steps = steps[steps > 0]
    quantum = float(np.min(steps)) if steps.size else 0.0
    quantised = 2.0 * quantum * fs_hz / (2 * lag)
    fastest = float(np.max(abs_speed))
    noise_term = noise_factor * noise
    if noise_term >= fastest and _smooth_throughout(speed, width):
        # no sample moves clear of that "noise", yet the speed is a smooth motion's: the roller
        # never stops (a continuous sweep), and the speeds behind the estimate were all motion
        noise_term = 0.0
    tolerance = max(speed_fraction * fastest, noise_term, rounding, quantised)
    light = _moving_average(p, max(1, round(edge_smoothing_s * fs_hz)))
    dwells: list[Dwell] = []
    previous_stop = 0
    for start, stop in _merge_close_runs(runs_of_true(abs_speed < tolerance), width):
        if start == 0 and not include_initial:
            previous_stop = int(stop)
            continue
        run = light[start:stop]
        centre = np.median(run)
        band = 4.0 * _mad_sigma(run)
        first = int(start)
        while first > previous_stop and abs(light[first - 1] - centre) <= band:
            first -= 1
        previous_stop = int(stop)
        if stop - first >= min_len:
            level = float(np.mean(p[first:stop]))
            dwells.append(Dwell(len(dwells), first, int(stop), float(fs_hz), level))
    return dwells


#: The true position is averaged down to about this rate before the dwell detector runs (Hz).
EVALUATION_RATE_HZ = 1000.0


def thinning_factor(fs_hz: float) -> int:
    """Samples averaged into one for the dwell detector: ``max(1, floor(fs / 1000 Hz))``.

    Examples
    --------
    >>> thinning_factor(25600.0), thinning_factor(5000.0), thinning_factor(800.0)
    (25, 5, 1)
    """
    return max(1, math.floor(fs_hz / EVALUATION_RATE_HZ))


def thinned(columns: Columns, name: str, k: int, *, slice_size: int = SLICE) -> np.ndarray:
    """Column `name` averaged over consecutive blocks of `k` samples (the last may be shorter).

    A missing sample (NaN) is left out of its block's mean, and a block of missing samples is
    NaN (the detector bridges it). Each block is summed over its samples in order, and every
    slice read holds whole blocks, so the result does not depend on `slice_size`; with
    ``k = 1`` it is the column itself.

    Parameters
    ----------
    columns
        The run.
    name
        The column to average.
    k
        Samples per block.
    slice_size
        Samples read at once (rounded down to whole blocks, at least one).

    Returns
    -------
    numpy.ndarray
        ``ceil(N / k)`` block means (float64).

    Examples
    --------
    >>> cols = ArrayColumns({"true_pin_position_m": np.array([1.0, 3.0, np.nan, 4.0, 6.0])},
    ...                     fs_hz=2000.0)
    >>> thinned(cols, "true_pin_position_m", 2).tolist()
    [2.0, 4.0, 6.0]
    """
    n = columns.samples
    out = np.empty(-(-n // k))
    for start, stop in slices(n, size=max(k, slice_size - slice_size % k)):
        x = columns.read(name, start, stop)
        if k == 1:
            out[start:stop] = x
            continue
        blocks = -(-x.size // k)
        padded = np.full(blocks * k, np.nan)
        padded[: x.size] = x
        padded = padded.reshape(blocks, k)
        finite = np.isfinite(padded)
        values = np.where(finite, padded, 0.0)
        total = values[:, 0].copy()
        for j in range(1, k):
            total += values[:, j]
        with np.errstate(invalid="ignore"):  # 0 / 0: a block of missing samples is NaN
            out[start // k : start // k + blocks] = total / np.count_nonzero(finite, axis=1)
    return out


@dataclass(frozen=True)
class ReferenceDwells:
    """The dwells of one recording at its full sample rate, from one thinned detection.

    ``scored``: the stops after a move (``include_initial=False``), which have dwell accuracy
    figures. ``still``: every stationary interval (``include_initial=True``), the tracking's
    stationary samples and the initial stop's note.
    """

    scored: tuple[Dwell, ...]
    still: tuple[Dwell, ...]


def detect_dwells_columns(columns: Columns, name: str = TRUE_POSITION, *,
                          slice_size: int = SLICE) -> ReferenceDwells:
    """`detect_dwells_reference` on the true position averaged to about 1 kS/s.

    The position column is read in slices and averaged over blocks of
    ``k = max(1, floor(fs / EVALUATION_RATE_HZ))`` samples; the detector runs on that signal
    at ``fs / k``, once without and once with the initial stop, and each dwell maps back to the
    full-rate samples ``k start <= n < min(k stop, N)`` (``fs_hz`` the full rate, ``level``
    the thinned signal's mean over the dwell).

    Why 1 kS/s loses nothing: the detector's speed is a difference of positions smoothed over
    ``smoothing_s`` = 50 ms, and it places edges from a position smoothed over
    ``edge_smoothing_s`` = 10 ms; a roller that moves and stops within 1 ms does not exist
    (DROPBEAR's travels at 3-5 V/s of PinLoc). Both windows still span 50 and 10 thinned
    samples, and a stop lands within ``k`` samples (1 ms) of the full-rate detection's. A
    start can move further where the roller creeps into its noise band: the walk-back edge
    then follows small changes of the band (the figures on Dataset-8:
    docs/theory/evaluation.md).

    Memory: the thinned signal takes 8 bytes per millisecond of recording whatever the sample
    rate, and the detector's working arrays several times as much at their peak, against
    ``k`` times as much at the full rate. This is the one part of the scoring that grows with
    the recording (``bench/bench_scoring.py`` measures it).

    Parameters
    ----------
    columns
        The run; column `name` holds the true position.
    name
        The position column.
    slice_size
        Samples read at once (the result does not depend on it).

    Returns
    -------
    ReferenceDwells
        Both sets of dwells, in time order.
    """
    k = thinning_factor(columns.fs_hz)
    position = thinned(columns, name, k, slice_size=slice_size)

    def full_rate(dwells: list[Dwell]) -> tuple[Dwell, ...]:
        return tuple(Dwell(d.index, d.start * k, min(d.stop * k, columns.samples),
                           columns.fs_hz, d.level) for d in dwells)

    fs = columns.fs_hz / k
    return ReferenceDwells(full_rate(detect_dwells_reference(position, fs)),
                           full_rate(detect_dwells_reference(position, fs, include_initial=True)))


def dwell_reference_frequency_hz(
    acceleration: np.ndarray,
    fs_hz: float,
    band_hz: tuple[float, float] | None = None,
    *,
    min_search_hz: float = MIN_SEARCH_HZ,
    pad_factor: int = 16,
    max_search_hz: float = math.inf,
) -> float:
    """Offline reference: first-mode frequency of a stationary segment from its FFT peak.

    The segment (raw acceleration, mean removed) is multiplied by a Hann window, zero-padded to
    at least ``pad_factor`` times its length and transformed; the peak bin inside ``band_hz``
    is refined by a parabola through the log magnitudes of it and its neighbours (for a Hann
    window this leaves a bias far below 0.01 % of the bin spacing once zero-padded).

    Without ``band_hz`` the first mode is found as the largest local peak of the *displacement*
    spectrum ``|A(f)| / f^2`` between ``min_search_hz`` and ``max_search_hz``: in acceleration,
    mode 2 (about 6 f1) is weighted by (6)^2 = 36 relative to mode 1 and can be the largest
    peak; in displacement mode 1 dominates a cantilever's response. The weighting tilts the main
    lobe, so that peak lies a few bins below the acceleration spectrum's (2-4 bins on a 0.3-0.5 s
    dwell): the bin then climbs to the acceleration spectrum's own local maximum before the
    parabola refines it (a parabola through a bin off the peak is biased by hundreds of ppm).
    """
    a = np.asarray(acceleration, dtype=float)
    n = a.size
    if n < 16:
        raise ValueError("segment too short for a frequency reference (< 16 samples)")
    finite = np.isfinite(a)
    if not finite.any():
        raise ValueError("no finite sample in the segment")
    # Missing samples (NaN) count as zero after the mean is removed: a gap, not a spike.
    centred = np.where(finite, a - np.mean(a[finite]), 0.0)
    # A constant segment (a sensor at rest, DC-coupled) leaves only the rounding of the mean,
    # whose "peaks" are noise: no reference rather than a number from it.
    if not np.any(np.abs(centred) > 1e-12 * np.max(np.abs(a[finite]))):
        raise ValueError("the segment is constant: no vibration to take a frequency from")
    nfft = 1 << int(math.ceil(math.log2(n * pad_factor)))
    spectrum = np.abs(np.fft.rfft(centred * np.hanning(n), nfft))
    freqs = np.fft.rfftfreq(nfft, 1.0 / fs_hz)
    if band_hz is None:
        weighted = spectrum / np.maximum(freqs, min_search_hz) ** 2
        # Only interior local maxima count: leakage from DC and from a slow drift (AC-coupled
        # sensor) falls off monotonically and, weighted by 1/f^2, would otherwise win at the
        # lowest allowed bin.
        peak = (weighted[1:-1] > weighted[:-2]) & (weighted[1:-1] >= weighted[2:])
        inside = (freqs[1:-1] >= min_search_hz) & (freqs[1:-1] <= max_search_hz)
        candidates = np.flatnonzero(peak & inside) + 1
        if candidates.size == 0:
            raise ValueError(f"no spectral peak between {min_search_hz} and {max_search_hz} Hz "
                             "in the segment")
        k = int(candidates[np.argmax(weighted[candidates])])
        while 0 < k < spectrum.size - 1 and max(spectrum[k - 1], spectrum[k + 1]) > spectrum[k]:
            k += 1 if spectrum[k + 1] > spectrum[k - 1] else -1
    else:
        lo, hi = band_hz
        if not 0 <= lo < hi <= fs_hz / 2:
            raise ValueError(f"band_hz must satisfy 0 <= lo < hi <= fs/2, got {band_hz}")
        idx = np.flatnonzero((freqs >= lo) & (freqs <= hi))
        k = int(idx[np.argmax(spectrum[idx])])
    if 0 < k < spectrum.size - 1:
        ym, y0, yp = np.log(spectrum[k - 1 : k + 2] + 1e-300)
        denom = ym - 2 * y0 + yp
        delta = 0.5 * (ym - yp) / denom if denom < 0 else 0.0
    else:
        delta = 0.0
    return float((k + delta) * fs_hz / nfft)


#: A dwell's reference frequency comes from its first this many samples at most.
REFERENCE_MAX_SAMPLES = 1 << 18


#: A second spectral peak of this fraction of the first's height, within a fifth of the first
#: mode's frequency, makes a dwell's reference uncertain: two components (a beat), not one mode.
SPLIT_PEAK_RATIO = 0.5


def reference_is_split(acceleration: np.ndarray, fs_hz: float, reference_hz: float,
                       pad_factor: int = 16) -> bool:
    """Whether a dwell's spectrum has a second peak near its reference (a split reference).

    The displacement spectrum of the segment (as in `dwell_reference_frequency_hz`) within
    +-20 % of the reference: True when another local maximum than the reference's reaches
    `SPLIT_PEAK_RATIO` of its height (a Hann window's side lobes stay below 0.03). Such a
    dwell holds two components a few hertz apart (the roller's own near its home, a beat with
    the second mode's response) and its reference is not the single mode the scores assume.
    """
    a = np.asarray(acceleration, dtype=float)
    finite = np.isfinite(a)
    if a.size < 16 or not finite.any() or not math.isfinite(reference_hz):
        return False
    centred = np.where(finite, a - np.mean(a[finite]), 0.0)
    nfft = 1 << int(math.ceil(math.log2(a.size * pad_factor)))
    spectrum = np.abs(np.fft.rfft(centred * np.hanning(a.size), nfft))
    freqs = np.fft.rfftfreq(nfft, 1.0 / fs_hz)
    weighted = spectrum / np.maximum(freqs, 1e-9) ** 2
    near = (freqs >= 0.8 * reference_hz) & (freqs <= 1.2 * reference_hz)
    peak = np.zeros_like(near)
    peak[1:-1] = (weighted[1:-1] > weighted[:-2]) & (weighted[1:-1] >= weighted[2:])
    candidates = np.flatnonzero(peak & near)
    if candidates.size < 2:
        return False
    main = candidates[np.argmin(np.abs(freqs[candidates] - reference_hz))]
    others = candidates[candidates != main]
    return bool(others.size and np.max(weighted[others]) >= SPLIT_PEAK_RATIO * weighted[main])


def reference_frequencies_columns(
    columns: Columns,
    dwells: Sequence[Dwell],
    band_hz: tuple[float, float] | None = None,
    min_search_hz: float = MIN_SEARCH_HZ,
    *,
    max_samples: int | None = REFERENCE_MAX_SAMPLES,
    name: str = ACCELERATION,
    max_search_hz: float = math.inf,
) -> np.ndarray:
    """Offline reference frequency of every dwell, from the acceleration column `name`.

    Each dwell's segment is read on its own and cut to its first `max_samples` samples (2^18,
    10 s at 25.6 kS/s; None: the whole dwell): the ringing after a stop is at its start, and
    a zero-padded FFT of a longer segment costs memory without adding information. At the cap
    one reference takes about 70 MB while it is computed (an FFT of 2^22 points), the largest
    fixed part of the scoring's memory. NaN for a dwell that has no reference (no spectral
    peak: a silent or all-missing accelerometer). See :func:`dwell_reference_frequency_hz`.

    Parameters
    ----------
    columns
        The run; column `name` holds the acceleration.
    dwells
        The dwells (full-rate samples).
    band_hz, min_search_hz, max_search_hz
        Where the peak is searched (see :func:`dwell_reference_frequency_hz`).
    max_samples
        Longest segment transformed, from the dwell start (None: the whole dwell).
    name
        The acceleration column.

    Returns
    -------
    numpy.ndarray
        One frequency per dwell (Hz), NaN where there is none.
    """
    out = np.full(len(dwells), math.nan)
    for i, d in enumerate(dwells):
        stop = d.stop if max_samples is None else min(d.stop, d.start + max_samples)
        try:
            out[i] = dwell_reference_frequency_hz(columns.read(name, d.start, stop), d.fs_hz,
                                                  band_hz, min_search_hz=min_search_hz,
                                                  max_search_hz=max_search_hz)
        except ValueError:
            pass
    return out


def reference_frequencies_hz(
    acceleration: np.ndarray,
    dwells: Sequence[Dwell],
    band_hz: tuple[float, float] | None = None,
    min_search_hz: float = MIN_SEARCH_HZ,
    max_search_hz: float = math.inf,
) -> np.ndarray:
    """Offline reference frequency of every dwell over the whole dwell, from an array.

    NaN for a dwell that has none. See :func:`reference_frequencies_columns`.
    """
    a = np.asarray(acceleration, dtype=float)
    columns = ArrayColumns({ACCELERATION: a}, _fs_of(dwells), stored_precision=False)
    return reference_frequencies_columns(columns, dwells, band_hz, min_search_hz,
                                         max_samples=None, max_search_hz=max_search_hz)


def _fs_of(dwells: Sequence[Dwell]) -> float:
    """The sample rate the dwells are counted at (1 Hz for none: nothing is read then)."""
    return dwells[0].fs_hz if dwells else 1.0


@dataclass(frozen=True)
class DwellAccuracy:
    """Accuracy of an estimate over one dwell.

    ``median_error`` and ``p90_error`` are relative (0.01 = 1 %) and use samples from
    ``skip_s`` after the dwell start to its end. ``settle_time_s`` is from the dwell start until
    the estimate stays within the tolerance up to the dwell end; NaN when it never does.
    ``position_error_mm`` is the median absolute position error over the same samples (NaN
    without position data).
    """

    dwell: Dwell
    reference_hz: float
    median_error: float
    p90_error: float
    settle_time_s: float
    position_error_mm: float

    @property
    def settled(self) -> bool:
        """Whether the estimate settled within the tolerance before the dwell ended."""
        return not math.isnan(self.settle_time_s)


@dataclass(frozen=True)
class AccuracySummary:
    """Accuracy figures over all dwells of one record.

    * ``median_error``, ``p90_error``: median and 90th percentile *over dwells of the per-dwell
      median* relative errors (each dwell counts once, however long it is).
    * ``pooled_median_error``, ``pooled_p90_error``: the same percentiles over all evaluated
      samples pooled (long dwells weigh more).
    * ``median_settle_s``: median settle time over the dwells that settle; ``never_settled``
      counts the others.
    * ``median_position_error_mm``: median over dwells of the per-dwell median position error.
    """

    dwells: tuple[DwellAccuracy, ...]
    median_error: float
    p90_error: float
    pooled_median_error: float
    pooled_p90_error: float
    median_settle_s: float
    never_settled: int
    median_position_error_mm: float

    def as_dict(self) -> dict[str, float | int]:
        """The summary figures (without the per-dwell rows), for printing or JSON."""
        return {
            "dwells": len(self.dwells),
            "median_error": self.median_error,
            "p90_error": self.p90_error,
            "pooled_median_error": self.pooled_median_error,
            "pooled_p90_error": self.pooled_p90_error,
            "median_settle_s": self.median_settle_s,
            "never_settled": self.never_settled,
            "median_position_error_mm": self.median_position_error_mm,
        }


def _percentile(values: np.ndarray, q: float) -> float:
    """Percentile by linear interpolation (numpy's default), with +inf entries allowed.

    +inf (a missing estimate, infinitely wrong) is ranked last; a percentile that interpolates
    towards it is +inf, one at a finite rank is the same number as without any inf. (A switch
    to nearest-rank whenever one value is missing would make a median jump by half a rank when
    a single estimate goes NaN.) `streaming.percentiles` gives the same numbers from slices.
    """
    v = np.asarray(values, dtype=float)
    finite = np.isfinite(v)
    if finite.all():
        return float(np.percentile(v, q))
    value = float(np.percentile(np.where(finite, v, HUGE), q))
    return math.inf if value > np.max(v[finite], initial=-math.inf) else value


def _relative_error(frequency_hz: np.ndarray, reference_hz: float) -> np.ndarray:
    """|f - f_ref| / f_ref, with a missing estimate (NaN) infinitely wrong."""
    rel = np.abs(frequency_hz - reference_hz) / reference_hz
    return np.where(np.isnan(rel), np.inf, rel)


def _settle_time_s(columns: Columns, dwell: Dwell, reference_hz: float, tolerance: float,
                   slice_size: int) -> float:
    """Time from the dwell start until |error| stays <= tolerance to its end (NaN: never)."""
    last = -1  # the last sample (from the dwell start) outside the tolerance
    for start, stop in slices(columns.samples, dwell.start, dwell.stop, slice_size):
        bad = np.flatnonzero(~(_relative_error(columns.read(FREQUENCY, start, stop),
                                               reference_hz) <= tolerance))
        if bad.size:
            last = start - dwell.start + int(bad[-1])
    if last < 0:
        return 0.0
    if last == dwell.stop - dwell.start - 1:
        return math.nan
    return (last + 1) / dwell.fs_hz


def _relative_errors(columns: Columns, reference_hz: float, start: int, stop: int,
                     slice_size: int) -> Iterator[np.ndarray]:
    """The relative errors of samples ``start <= n < stop``, a slice at a time."""
    for a, b in slices(columns.samples, start, stop, slice_size):
        yield _relative_error(columns.read(FREQUENCY, a, b), reference_hz)


def _position_errors(columns: Columns, start: int, stop: int,
                     slice_size: int) -> Iterator[np.ndarray]:
    """|x - x_true| of samples ``start <= n < stop`` (a missing one +inf), a slice at a time."""
    for a, b in slices(columns.samples, start, stop, slice_size):
        diff = np.abs(columns.read(POSITION, a, b) - columns.read(TRUE_POSITION, a, b))
        yield np.where(np.isnan(diff), np.inf, diff)


def accuracy_columns(
    columns: Columns,
    dwells: Sequence[Dwell],
    reference_hz: Sequence[float],
    *,
    with_position: bool = False,
    skip_s: float = SCORE_SKIP_S,
    settle_tolerance: float = 0.01,
    slice_size: int = SLICE,
) -> AccuracySummary:
    """Accuracy of a run's frequency (and position) estimate against dwell references.

    Everything is read in slices of `slice_size` samples: per dwell, the settle time from one
    scan for the last sample outside the tolerance, and the median and 90th percentile of the
    relative error (and the median position error) as exact order statistics
    (`streaming.percentiles`, `streaming.median`); the pooled percentiles over every dwell's
    evaluated samples likewise. The figures are the numbers whole arrays give, whatever
    `slice_size`.

    Parameters
    ----------
    columns
        The run: ``frequency_hz`` (NaN = no estimate, counted as wrong), and with
        `with_position` ``pin_position_m`` and ``true_pin_position_m``.
    dwells, reference_hz
        Dwells and their reference frequencies.
    with_position
        Whether to score the position too.
    skip_s
        Errors are evaluated from this long after each dwell start (the estimator needs some
        time after the jolt of a move; 100 ms by default).
    settle_tolerance
        Relative band for the settle time (1 %).
    slice_size
        Samples read at once.

    Returns
    -------
    AccuracySummary
        The per-dwell rows and the summary figures (NaN figures without dwells).
    """
    if len(dwells) != len(reference_hz):
        raise ValueError("one reference frequency per dwell is needed")
    rows: list[DwellAccuracy] = []
    evaluated: list[tuple[int, int, float]] = []  # (first, stop, reference) of each dwell
    for dwell, ref in zip(dwells, reference_hz, strict=True):
        if dwell.stop > columns.samples:
            raise ValueError(f"dwell {dwell.index} ends after the estimate "
                             f"({columns.samples} samples)")
        first = dwell.start + min(round(skip_s * dwell.fs_hz), dwell.stop - dwell.start - 1)
        span = (first, dwell.stop, ref)
        evaluated.append(span)
        median_error, p90_error = percentiles(
            lambda span=span: _relative_errors(columns, span[2], span[0], span[1], slice_size),
            (50, 90))
        pos_err = math.nan
        if with_position:
            pos_err = median(lambda span=span: _position_errors(columns, span[0], span[1],
                                                                slice_size)) * 1e3
        rows.append(
            DwellAccuracy(
                dwell=dwell,
                reference_hz=float(ref),
                median_error=median_error,
                p90_error=p90_error,
                settle_time_s=_settle_time_s(columns, dwell, ref, settle_tolerance, slice_size),
                position_error_mm=pos_err,
            )
        )
    if not rows:
        nan = math.nan
        return AccuracySummary((), nan, nan, nan, nan, nan, 0, nan)

    def pooled() -> Iterator[np.ndarray]:
        for first, stop, ref in evaluated:
            yield from _relative_errors(columns, ref, first, stop, slice_size)

    pooled_median, pooled_p90 = percentiles(pooled, (50, 90))
    medians = np.array([r.median_error for r in rows])
    settles = np.array([r.settle_time_s for r in rows])
    settled = settles[~np.isnan(settles)]
    pos = np.array([r.position_error_mm for r in rows])
    return AccuracySummary(
        dwells=tuple(rows),
        median_error=_percentile(medians, 50),
        p90_error=_percentile(medians, 90),
        pooled_median_error=pooled_median,
        pooled_p90_error=pooled_p90,
        median_settle_s=float(np.median(settled)) if settled.size else math.nan,
        never_settled=int(np.isnan(settles).sum()),
        median_position_error_mm=float(np.median(pos)) if with_position else math.nan,
    )


def accuracy(
    frequency_hz: np.ndarray,
    dwells: Sequence[Dwell],
    reference_hz: Sequence[float],
    *,
    position_m: np.ndarray | None = None,
    true_position_m: np.ndarray | None = None,
    skip_s: float = SCORE_SKIP_S,
    settle_tolerance: float = 0.01,
) -> AccuracySummary:
    """Accuracy of a per-sample frequency (and position) estimate against dwell references.

    `accuracy_columns` over the arrays as given (float64).

    Parameters
    ----------
    frequency_hz
        The online estimate, one value per sample of the record (NaN = no estimate, counted as
        wrong).
    dwells, reference_hz
        Dwells and their reference frequencies.
    position_m, true_position_m
        Optional estimated and true roller positions (metres, per sample).
    skip_s
        Errors are evaluated from this long after each dwell start (the estimator needs some
        time after the jolt of a move; 100 ms by default).
    settle_tolerance
        Relative band for the settle time (1 %).
    """
    with_position = position_m is not None and true_position_m is not None
    arrays = {FREQUENCY: np.asarray(frequency_hz, dtype=float)}
    if with_position:
        arrays |= {POSITION: position_m, TRUE_POSITION: true_position_m}
    columns = ArrayColumns(arrays, _fs_of(dwells), stored_precision=False)
    return accuracy_columns(columns, dwells, reference_hz, with_position=with_position,
                            skip_s=skip_s, settle_tolerance=settle_tolerance)
