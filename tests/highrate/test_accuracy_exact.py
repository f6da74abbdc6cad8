"""Accuracy figures and the FFT reference on exact cases (settle time, medians, percentiles)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from highrate.evaluation import Dwell, accuracy, dwell_reference_frequency_hz

FS = 5000.0


def test_settle_time_is_the_first_sample_after_the_last_bad_one():
    # error 2 % on the first k samples of the dwell, exactly 0 after: settle = k / fs
    dwell = [Dwell(0, 1000, 4000, FS, 0.0)]
    for k in (1, 250, 2999):
        f = np.full(5000, 30.0)
        f[1000:1000 + k] = 30.6
        (row,) = accuracy(f, dwell, [30.0]).dwells
        assert row.settle_time_s == pytest.approx(k / FS, rel=1e-12)
    f = np.full(5000, 30.0)
    assert accuracy(f, dwell, [30.0]).dwells[0].settle_time_s == 0.0
    f[3999] = 31.0  # bad on the last sample: never settled
    assert math.isnan(accuracy(f, dwell, [30.0]).dwells[0].settle_time_s)


def test_summary_takes_medians_over_dwells_not_means():
    # three dwells settling after 10, 20 and 200 ms with position errors 1, 2 and 10 mm:
    # medians 20 ms and 2 mm (means would be 76.7 ms and 4.33 mm)
    dwells = [Dwell(i, 2000 * i, 2000 * i + 1500, FS, 0.0) for i in range(3)]
    f = np.full(6000, 30.0)
    truth = np.zeros(6000)
    est = np.zeros(6000)
    for d, settle_ms, err_mm in zip(dwells, (10, 20, 200), (1.0, 2.0, 10.0), strict=True):
        f[d.start:d.start + int(settle_ms * 1e-3 * FS)] = 33.0
        est[d.start:d.stop] = err_mm * 1e-3
    summary = accuracy(f, dwells, [30.0] * 3, position_m=est, true_position_m=truth)
    assert [d.settle_time_s for d in summary.dwells] == pytest.approx([0.01, 0.02, 0.2])
    assert summary.median_settle_s == pytest.approx(0.02, rel=1e-12)
    assert summary.median_position_error_mm == pytest.approx(2.0, rel=1e-12)


def test_mode_one_is_found_when_mode_two_is_twenty_times_larger_in_acceleration():
    # displacement weighting 1/f^2: mode 2 (186 Hz, 6.2 f1) at 20x in acceleration is
    # 20 / 38 = 0.5x mode 1 in displacement; a 1/f weighting (20 / 6.2 = 3.2x) would pick mode 2
    n = int(0.6 * FS)
    t = np.arange(n) / FS
    a = (np.exp(-0.003 * 2 * np.pi * 30 * t) * np.cos(2 * np.pi * 30.0 * t)
         + 20.0 * np.exp(-0.002 * 2 * np.pi * 186 * t) * np.cos(2 * np.pi * 186.0 * t))
    assert dwell_reference_frequency_hz(a, FS) == pytest.approx(30.0, rel=5e-4)


def test_min_duration_is_the_shortest_dwell_kept_as_reported():
    # "min_duration_s: shortest dwell kept": a dwell is kept iff its reported duration (from
    # the start moved back to the stop) reaches it, whatever the smoothing delays the run by
    from highrate.evaluation import detect_dwells_reference
    from tests.highrate.test_evaluation import _fake_pinloc

    p, _ = _fake_pinloc(np.random.default_rng(1))
    every = detect_dwells_reference(p, FS, min_duration_s=0.05)
    assert len(every) == 3
    for minimum in (0.1, 0.15, 0.17, 0.175, 0.18, 0.3, 0.8):
        kept = detect_dwells_reference(p, FS, min_duration_s=minimum)
        want = [(d.start, d.stop) for d in every if d.stop - d.start >= round(minimum * FS)]
        assert [(d.start, d.stop) for d in kept] == want


def test_percentiles_with_missing_estimates_interpolate_as_without_them():
    # 1000 evaluated samples, errors 0.001 k (k = 0..949) then 50 missing (infinitely wrong):
    # the median and p90 interpolate between the order statistics at ranks 499.5 and 899.1, as
    # numpy's default does on finite data; only where the rank reaches a missing one is it inf
    dwell = [Dwell(0, 0, 1000, FS, 0.0)]
    f = np.full(1000, np.nan)
    f[:950] = 30.0 * (1 + 1e-3 * np.arange(950))
    (row,) = accuracy(f, dwell, [30.0], skip_s=0.0).dwells
    assert row.median_error == pytest.approx(1e-3 * 499.5, rel=1e-9)
    assert row.p90_error == pytest.approx(1e-3 * 899.1, rel=1e-9)
    # one missing sample does not move a median whose ranks stay finite
    f = 30.0 * (1 + 1e-3 * np.arange(1001))
    whole = accuracy(f[:1000], dwell, [30.0], skip_s=0.0).dwells[0].median_error
    f[999] = np.nan  # the largest error becomes missing: still ranked last
    assert accuracy(f[:1000], dwell, [30.0], skip_s=0.0).dwells[0].median_error == whole
    # and when the rank falls among the missing ones, the figure is inf
    f[:] = np.nan
    f[:400] = 30.0
    assert math.isinf(accuracy(f[:1000], dwell, [30.0], skip_s=0.0).dwells[0].median_error)
