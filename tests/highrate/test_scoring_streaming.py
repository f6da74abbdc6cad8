"""Scoring a run read in slices: exact streaming percentiles, figures that do not depend on the
slice size, and the same figures as whole arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from highrate.evaluation.columns import (
    ACCELERATION,
    FREQUENCY,
    MOVE_FLAG,
    POSITION,
    POSITION_STD,
    TRUE_POSITION,
    ArrayColumns,
    as_stored,
)
from highrate.evaluation.references import (
    _percentile,
    accuracy,
    detect_dwells_columns,
    dwell_reference_frequency_hz,
    reference_frequencies_columns,
    reference_frequencies_hz,
    thinned,
    thinning_factor,
)
from highrate.evaluation.score import Scores, score_columns, score_estimate
from highrate.evaluation.streaming import Float32Median, RunningSum, median, percentiles
from highrate.evaluation.tracking import best_lag, tracking_accuracy
from highrate.runtime import notes as N
from tests.conftest import SHARED_DATA
from tests.highrate import whole_array_scoring as W


def _same(a: float, b: float) -> bool:
    """Equal as floats, NaN equal to NaN."""
    return a == b or (math.isnan(a) and math.isnan(b))


def _chunks(values: np.ndarray, cuts: list[int]):
    """A source that yields `values` split at `cuts` (empty pieces included)."""
    parts = np.split(values, sorted(c % (values.size + 1) for c in cuts))
    return lambda: iter(parts)


_floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.floats(min_value=0.0, max_value=1e-2),  # relative errors
    st.sampled_from([0.0, -0.0, 1.0, math.inf, math.nan, 1e300, 5e-324]),  # ties, edges
)
_values = st.lists(_floats, min_size=1, max_size=300).map(np.array)
_qs = st.lists(st.one_of(st.sampled_from([0, 10, 50, 90, 100]),
                         st.floats(min_value=0, max_value=100)), min_size=1, max_size=4)


@settings(max_examples=300, deadline=None)
@given(values=_values, qs=_qs, cuts=st.lists(st.integers(0, 300), max_size=4),
       cap=st.sampled_from([1, 2, 7, 1 << 16]))
def test_streaming_percentiles_equal_the_whole_array_ones(values, qs, cuts, cap):
    # cap 1-7 makes every selection narrow the candidates over several passes (16 bits each)
    got = percentiles(_chunks(values, cuts), qs, cap=cap)
    assert all(_same(g, _percentile(values, q)) for g, q in zip(got, qs, strict=True))
    finite = values[np.isfinite(values)]
    if finite.size:  # on finite values that is numpy's own percentile
        got = percentiles(_chunks(finite, cuts), qs, cap=cap)
        assert got == [float(np.percentile(finite, q)) for q in qs]


@settings(max_examples=300, deadline=None)
@given(values=_values, cuts=st.lists(st.integers(0, 300), max_size=4),
       cap=st.sampled_from([1, 2, 7, 1 << 16]))
def test_streaming_median_equals_numpys(values, cuts, cap):
    with np.errstate(invalid="ignore"):  # inf - inf in numpy's mean of the middle pair
        want = float(np.median(values))
    assert _same(median(_chunks(values, cuts), cap=cap), want)


_float32s = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False, width=32),
    st.floats(min_value=0.0, max_value=float(np.float32(1e-2)), width=32),  # uncertainties (m)
    st.sampled_from([0.0, -0.0, 1.0, float(np.float32(1e-45)), float(np.float32(3.4e38))]),
)


@settings(max_examples=300, deadline=None)
@given(values=st.lists(_float32s, min_size=0, max_size=300).map(np.array),
       cuts=st.lists(st.integers(0, 300), max_size=4),
       recuts=st.lists(st.integers(0, 300), max_size=4))
def test_the_two_pass_float32_median_equals_numpys_whatever_the_slices(values, cuts, recuts):
    m = Float32Median()
    for part in _chunks(values, cuts)():
        m.count(part)
    for part in _chunks(values, recuts)():
        m.recount(part)
    want = float(np.median(values)) if values.size else math.nan
    assert _same(m.value(), want)


def test_the_float32_median_of_a_long_stream_with_a_crowded_bucket():
    # most values in one 16-bit bucket: the second pass resolves it by its low digit alone
    rng = np.random.default_rng(5)
    values = np.float32(1.5e-3) + rng.integers(0, 3000, 1_000_001).astype(np.float32) * 1e-10
    values = values.astype(np.float32).astype(float)
    m = Float32Median()
    for part in np.array_split(values, 17):
        m.count(part)
    for part in np.array_split(values, 5):
        m.recount(part)
    assert m.value() == float(np.median(values))


def test_streaming_percentiles_of_many_ties_and_a_long_stream():
    # a million values in 1000 distinct levels, and a bucket of a single repeated value that
    # never fits the candidates: selection ends when all 64 bits are known
    rng = np.random.default_rng(3)
    values = rng.integers(0, 1000, size=1_000_000) * 1e-6
    values[:600_000] = 0.5e-3
    source = _chunks(values, list(range(0, 1_000_000, 65_536)))
    qs = (0, 50, 59.99, 60, 90, 100)
    assert percentiles(source, qs, cap=1000) == [float(np.percentile(values, q)) for q in qs]
    assert median(source, cap=1000) == float(np.median(values))


def test_running_sum_is_sequential_whatever_the_slices():
    rng = np.random.default_rng(4)
    values = rng.normal(size=5000) * 10.0 ** rng.integers(-8, 8, size=5000)
    sequential = 0.0
    for v in values:
        sequential += float(v)
    for size in (1, 7, 4096, 5000):
        total = RunningSum()
        for start in range(0, values.size, size):
            total.add(values[start:start + size])
        assert total.value == sequential
    assert RunningSum().value == 0.0


@pytest.mark.parametrize("n", [1, 2, 3])
def test_streaming_percentiles_of_one_to_three_values(n):
    values = np.array([3.0, np.nan, 1.0][:n])
    got = percentiles(_chunks(values, [1]), [0, 50, 90, 100])
    assert all(_same(g, _percentile(values, q)) for g, q in zip(got, [0, 50, 90, 100],
                                                               strict=True))


# --- a synthetic run ---------------------------------------------------------------------------

def _synthetic_run(fs: float, seconds: float = 12.0, seed: int = 0) -> dict[str, np.ndarray]:
    """A run of a roller that stops 8-9 times (0.5-1.2 s each), starting at rest, with its
    ringing acceleration and an estimate that is mostly right, late, and sometimes missing."""
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    t = np.arange(n) / fs
    # knots of a piecewise-linear position: an initial stop, then moves of 0.15 s and stops
    times, levels, level, now = [0.0, 0.8], [0.10, 0.10], 0.10, 0.8
    while now < seconds:
        level = float(rng.uniform(0.08, 0.22)) if abs(level - 0.15) < 0.03 else 0.15
        now += 0.15
        times.append(now)
        levels.append(level)
        now += float(rng.uniform(0.5, 1.2))
        times.append(now)
        levels.append(level)
    truth = np.interp(t, times, levels) + rng.normal(0.0, 2e-5, n)
    f_true = 26.0 + 150.0 * (np.interp(t, times, levels) - 0.10)
    # ringing after each stop at the stop's frequency, on a noise floor
    ends = np.array(times[2::2])  # the ends of the moves
    since = t - ends[np.clip(np.searchsorted(ends, t, side="right") - 1, 0, None)]
    since = np.where(t >= ends[0], since, t)
    phase = np.cumsum(2 * np.pi * f_true / fs)
    acceleration = 3.0 * np.exp(-1.0 * since) * np.sin(phase) + rng.normal(0.0, 0.02, n)
    segment = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    moving = np.diff(levels)[segment] != 0  # during the moves
    frequency = f_true * (1.0 + 0.003 * rng.standard_normal(n))
    frequency[moving] *= 1.05
    frequency[(t > 5.0) & (t < 7.0) & (rng.random(n) < 0.01)] = np.nan
    lag = round(0.03 * fs)
    position = np.r_[np.full(lag, truth[0]), truth[:-lag]] + rng.normal(0.0, 1e-3, n)
    position[rng.random(n) < 0.005] = np.nan
    std = np.full(n, 1.5e-3)
    std[moving & (rng.random(n) < 0.01)] = np.nan
    std[rng.random(n) < 0.002] = np.inf
    flags = moving.copy()
    flags[(t > times[4]) & (t < times[5] + 0.2)] = False  # one move the conditioner misses
    return {ACCELERATION: acceleration, TRUE_POSITION: truth, FREQUENCY: frequency,
            POSITION: position, POSITION_STD: std, MOVE_FLAG: flags}


MAP_RANGE_HZ = (25.0, 45.0)


def _figures(scores: Scores) -> np.ndarray:
    """Every number of a score, flattened (dwell bounds and levels, references, figures)."""
    return np.r_[_dwell_figures(scores), list(scores.tracking_accuracy.as_dict().values())]


def _dwell_figures(scores: Scores) -> np.ndarray:
    """The dwells, their references and the dwell accuracy figures, flattened."""
    values: list[float] = []
    for d in scores.dwells:
        values += [d.index, d.start, d.stop, d.fs_hz, d.level]
    values += list(scores.references_hz)
    values += list(scores.dwell_accuracy.as_dict().values())
    for row in scores.dwell_accuracy.dwells:
        values += [row.reference_hz, row.median_error, row.p90_error, row.settle_time_s,
                   row.position_error_mm]
    return np.array(values, dtype=float)


def _notes(arrays: dict[str, np.ndarray], fs: float, scores: Scores,
           slice_size: int) -> tuple[str | None, ...]:
    """The notes from the truth, and the offset note once more with the estimate 10 mm off."""
    columns = ArrayColumns(arrays, fs)
    off = ArrayColumns(arrays | {POSITION: arrays[POSITION] + 0.01}, fs)
    return (N.unflagged_moves_note_columns(columns, scores.dwells, True, slice_size=slice_size),
            N.initial_stop_note_columns(columns, slice_size=slice_size),
            N.position_offset_note_columns(columns, scores.dwells, slice_size=slice_size),
            N.position_offset_note_columns(off, scores.dwells, slice_size=slice_size))


@pytest.mark.parametrize("fs", [1000.0, 5000.0])
def test_no_figure_depends_on_the_slice_size(fs):
    # k = 1 and k = 5: the thinning, the dwell scans, the lag's carried tail and the running
    # sums all meet slice edges at different samples
    arrays = _synthetic_run(fs)
    arrays[TRUE_POSITION][100] = np.nan  # a missing truth sample, bridged by the detector
    columns = ArrayColumns(arrays, fs)
    runs = {size: score_columns(columns, MAP_RANGE_HZ, True, slice_size=size)
            for size in (1000, 4096, 65536)}
    first = _figures(runs[1000])
    assert len(runs[1000].dwells) >= 6 and np.isfinite(first).sum() > 60
    for size, scores in runs.items():
        assert np.array_equal(_figures(scores), first, equal_nan=True), size
        assert _notes(arrays, fs, scores, size) == _notes(arrays, fs, runs[1000], 1000)
    moves, initial, offset, shifted = _notes(arrays, fs, runs[1000], 1000)
    assert moves and initial and offset is None and "+10.0 mm" in shifted


def test_at_1_kS_s_the_figures_are_the_whole_array_ones():
    # k = 1: the detector sees the position itself, so dwells, references, every percentile,
    # settle time, count and the lag are the whole-array numbers to the bit; sums run in
    # stream order rather than numpy's pairwise order, within 1e-12 of them
    fs = 1000.0
    arrays = _synthetic_run(fs, seed=1)
    stored = {name: as_stored(name, values) for name, values in arrays.items()}
    columns = ArrayColumns(arrays, fs)
    got = score_columns(columns, MAP_RANGE_HZ, True, slice_size=4096)
    want = W.score_estimate(stored[ACCELERATION], stored[TRUE_POSITION], fs, stored[FREQUENCY],
                            stored[POSITION], stored[POSITION_STD], MAP_RANGE_HZ)
    assert got.dwells == want.dwells
    assert np.array_equal(_dwell_figures(got), _dwell_figures(want), equal_nan=True)
    assert got.dwell_accuracy.never_settled > 0  # a NaN settle time among the figures
    ours, theirs = got.tracking_accuracy.as_dict(), want.tracking_accuracy.as_dict()
    summed = {"rmse_m", "snr_db", "trac", "rmse_moving_m", "rmse_dwell_m", "rmse_at_lag_m"}
    for name, value in theirs.items():
        if name in summed:
            assert ours[name] == pytest.approx(value, rel=1e-12), name
        else:
            assert _same(ours[name], value), name
    still = W.detect_dwells_reference(stored[TRUE_POSITION], fs, include_initial=True)
    assert detect_dwells_columns(columns).still == tuple(still)
    off = as_stored(POSITION, arrays[POSITION] + 0.01)
    assert _notes(arrays, fs, got, 4096) == (
        W.unflagged_moves_note(stored[MOVE_FLAG], got.dwells, True),
        W.initial_stop_note(stored[TRUE_POSITION], fs),
        W.position_offset_note(stored[POSITION], stored[TRUE_POSITION], got.dwells),
        W.position_offset_note(off, stored[TRUE_POSITION], got.dwells))


def test_the_whole_array_functions_keep_their_float64_figures():
    # accuracy() and tracking_accuracy() read their arrays as given (no float32 rounding)
    fs = 1000.0
    arrays = _synthetic_run(fs, seed=2)
    dwells = W.detect_dwells_reference(arrays[TRUE_POSITION], fs)
    refs = W.reference_frequencies_hz(arrays[ACCELERATION], dwells)
    assert np.array_equal(reference_frequencies_hz(arrays[ACCELERATION], dwells), refs)
    kwargs = {"position_m": arrays[POSITION], "true_position_m": arrays[TRUE_POSITION]}
    assert accuracy(arrays[FREQUENCY], dwells, refs, **kwargs) == \
        W.accuracy(arrays[FREQUENCY], dwells, refs, **kwargs)
    still = W.detect_dwells_reference(arrays[TRUE_POSITION], fs, include_initial=True)
    got = tracking_accuracy(arrays[POSITION], arrays[TRUE_POSITION], fs, still,
                            arrays[POSITION_STD]).as_dict()
    want = W.tracking_accuracy(arrays[POSITION], arrays[TRUE_POSITION], fs, still,
                               arrays[POSITION_STD]).as_dict()
    assert got == pytest.approx(want, rel=1e-12) and math.isfinite(got["half_width_dwell_m"])
    assert best_lag(arrays[POSITION], arrays[TRUE_POSITION], fs) == pytest.approx(
        W.best_lag(arrays[POSITION], arrays[TRUE_POSITION], fs), rel=1e-12)


def test_the_thinned_dwells_map_back_to_full_rate_samples():
    fs = 5000.0
    arrays = _synthetic_run(fs, seconds=6.0, seed=3)
    columns = ArrayColumns(arrays, fs)
    k = thinning_factor(fs)
    thin = thinned(columns, TRUE_POSITION, k)
    assert k == 5 and thin.size == columns.samples // 5
    found = detect_dwells_columns(columns)
    for got, include_initial in ((found.scored, False), (found.still, True)):
        at_1k = W.detect_dwells_reference(thin, fs / k, include_initial=include_initial)
        assert [(d.start, d.stop, d.level) for d in got] == \
            [(k * d.start, min(k * d.stop, columns.samples), d.level) for d in at_1k]
        assert all(d.fs_hz == fs for d in got)
    assert found.still[0].start == 0 and found.scored[0].start > 0


def test_a_long_dwell_takes_its_reference_from_its_first_samples():
    fs = 1000.0
    arrays = _synthetic_run(fs, seed=4)
    columns = ArrayColumns(arrays, fs)
    dwells = detect_dwells_columns(columns).scored
    capped = reference_frequencies_columns(columns, dwells, max_samples=300)
    a = as_stored(ACCELERATION, arrays[ACCELERATION])
    assert capped.tolist() == [dwell_reference_frequency_hz(a[d.start:d.start + 300], fs)
                               for d in dwells]
    whole = reference_frequencies_columns(columns, dwells, max_samples=None)
    assert whole.tolist() == [dwell_reference_frequency_hz(a[d.start:d.stop], fs)
                              for d in dwells]


# --- the DS8 recordings ------------------------------------------------------------------------

DS8 = ("steps10_test0", "steps10_test1", "randdwell_set0_test0", "randdwell_set0_test1")


@pytest.fixture(scope="module")
def ds8_runs():
    """Each Dataset-8 trial with the default estimate over it (skipped without the data)."""
    if not all((SHARED_DATA / f"{name}.txt").is_file() for name in DS8):
        pytest.skip(f"the Dataset-8 trials are not in {SHARED_DATA} (set HIGHRATE_SHARED_DATA)")
    from highrate.io.readers import read_time_series
    from highrate.io.recording import signals_from_series
    from highrate.rigs import resolve_rig
    from highrate.runtime.estimate import estimate_signals
    from highrate.runtime.settings import resolve_settings
    from highrate.runtime.setup import setup_from_rig

    setup = setup_from_rig(resolve_rig("dropbear-ds8"))
    settings = resolve_settings(setup)
    runs = {}
    for name in DS8:
        signals = signals_from_series(read_time_series(SHARED_DATA / f"{name}.txt"),
                                      setup.instrumentation)
        result = estimate_signals(signals, setup, settings)
        runs[name] = (signals.acceleration_m_s2, signals.true_position_m, signals.fs_hz,
                      result.frequency_hz, result.position_m, result.position_std_m,
                      setup.position_map.frequency_range_hz)
    return runs


@pytest.mark.parametrize("name", DS8)
def test_ds8_figures_agree_with_the_whole_array_scoring(ds8_runs, name):
    # Thinned to 1 kS/s (k = 5 at 5 kS/s) and read at float32, against the full-rate float64
    # whole-array scoring. Measured on the four trials (36 dwells): stops move by at most 4
    # samples; 33 starts by at most k, the others by 10, 15 and 90 samples, where the roller
    # creeps into its noise band and the detector's walk-back edge moves with a 2-7 % change of
    # the band. That moves a reference by up to 3.5e-5 of itself, a settle time by the start's
    # shift, a relative error by up to 2.8e-5 (medians) and 2.2e-4 (90th percentiles).
    run = ds8_runs[name]
    fs = run[2]
    k = thinning_factor(fs)
    got, want = score_estimate(*run), W.score_estimate(*run)
    assert len(got.dwells) == len(want.dwells) >= 8
    starts = np.array([g.start - w.start for g, w in zip(got.dwells, want.dwells, strict=True)])
    stops = np.array([g.stop - w.stop for g, w in zip(got.dwells, want.dwells, strict=True)])
    assert np.abs(stops).max() <= k
    assert np.count_nonzero(np.abs(starts) > k) <= 2 and np.abs(starts).max() <= 0.02 * fs
    assert got.references_hz == pytest.approx(want.references_hz, rel=5e-5)
    for g, w, shift in zip(got.dwell_accuracy.dwells, want.dwell_accuracy.dwells, starts,
                           strict=True):
        assert g.median_error == pytest.approx(w.median_error, abs=1e-4)
        assert g.p90_error == pytest.approx(w.p90_error, abs=5e-4)
        assert g.position_error_mm == pytest.approx(w.position_error_mm, abs=0.02)
        assert g.settle_time_s == pytest.approx(w.settle_time_s, abs=abs(shift) / fs + 1 / fs,
                                                nan_ok=True)
    ours, theirs = got.dwell_accuracy.as_dict(), want.dwell_accuracy.as_dict()
    for figure in ("median_error", "p90_error", "pooled_median_error", "pooled_p90_error"):
        assert ours[figure] == pytest.approx(theirs[figure], abs=1e-4), figure
    assert ours["never_settled"] == theirs["never_settled"]
    assert ours["median_settle_s"] == pytest.approx(theirs["median_settle_s"], abs=1e-3)
    assert ours["median_position_error_mm"] == pytest.approx(
        theirs["median_position_error_mm"], abs=0.01)
    ours, theirs = got.tracking_accuracy.as_dict(), want.tracking_accuracy.as_dict()
    for figure in ("scored_fraction", "rmse_m", "snr_db", "trac"):
        assert ours[figure] == pytest.approx(theirs[figure], rel=1e-6), figure  # float32 only
    assert ours["lag_s"] == pytest.approx(theirs["lag_s"], abs=1e-3)  # found on a 1 ms grid
    assert ours["rmse_at_lag_m"] == pytest.approx(theirs["rmse_at_lag_m"], rel=1e-3)
    for figure in ("rmse_moving_m", "rmse_dwell_m"):  # the stationary samples move
        assert ours[figure] == pytest.approx(theirs[figure], rel=1e-2), figure
    assert ours["coverage"] == pytest.approx(theirs["coverage"], abs=1e-4)
    assert ours["coverage_dwell"] == pytest.approx(theirs["coverage_dwell"], abs=1e-3)
    assert ours["half_width_dwell_m"] == pytest.approx(theirs["half_width_dwell_m"],
                                                       rel=1e-2)  # over the same samples
