"""The offline FFT oracles: on a tone that steps between two map positions they find both
positions, the centred one without lag and the trailing one late by about half its window."""

from __future__ import annotations

import numpy as np
import pytest

import highrate
from highrate.evaluation.columns import ArrayColumns
from highrate.evaluation.oracles import oracle_tracking
from highrate.evaluation.references import Dwell


@pytest.fixture(scope="module")
def position_map():
    return highrate.load_rig("dropbear-ds8").position_map()


@pytest.mark.parametrize("fs", [5000.0, 25600.0])
def test_a_stepping_tone_is_tracked_to_the_map_position(position_map, fs):
    x_a, x_b = 0.08, 0.16
    f_a, f_b = (float(position_map.frequency_at(x)) for x in (x_a, x_b))
    n = int(4.0 * fs)
    t = np.arange(n) / fs
    step = t >= 2.0
    phase = 2 * np.pi * np.cumsum(np.where(step, f_b, f_a)) / fs
    rng = np.random.default_rng(0)
    columns = ArrayColumns({
        "acceleration_m_s2": np.sin(phase) + 0.01 * rng.standard_normal(n),
        "true_pin_position_m": np.where(step, x_b, x_a)}, fs)
    still = [Dwell(0, 0, int(2.0 * fs), fs, x_a), Dwell(1, int(2.0 * fs), n, fs, x_b)]
    oracles = oracle_tracking(columns, position_map, still)
    trailing, centred = oracles["trailing"], oracles["centred"]
    assert centred.lag_s <= 0.005
    assert 0.3 * trailing.window_s <= trailing.lag_s <= 1.0 * trailing.window_s
    # the trailing oracle's error is the 80 mm step itself, held for about its lag: an RMSE of
    # 80 mm sqrt(lag / 4 s) (less by what the windows that straddle the step get half right)
    assert trailing.rmse_m == pytest.approx(0.08 * np.sqrt(trailing.lag_s / 4.0), rel=0.15)
    # the centred one splits the step across one window: a few mm
    assert centred.rmse_m < 0.003 and centred.rmse_m < trailing.rmse_m
    assert np.isnan(trailing.rmse_moving_m)  # no sample lies between the two stops


def test_the_batched_fft_tracker_is_the_dwell_reference_of_each_window():
    import math

    from highrate.evaluation.oracles import fft_track
    from highrate.evaluation.references import dwell_reference_frequency_hz

    fs = 1000.0
    t = np.arange(6000) / fs
    rng = np.random.default_rng(3)
    a = np.sin(2 * np.pi * (25 + 4 * np.sin(0.5 * t)) * t) + 0.3 * rng.standard_normal(t.size)
    a[2000:2600] = 0.0  # constant windows: no frequency
    for window in (40, 97, 300):
        starts, freqs = fft_track(a, fs, window, 7, (18.0, 44.0))
        expected = []
        for i in starts:
            try:
                expected.append(dwell_reference_frequency_hz(a[i:i + window], fs, (18.0, 44.0)))
            except ValueError:
                expected.append(math.nan)
        np.testing.assert_array_equal(freqs, np.array(expected))
        assert np.isnan(freqs).any() and np.isfinite(freqs).sum() > 0.8 * freqs.size
