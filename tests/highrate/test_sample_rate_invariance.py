"""The chain is a continuous-time design: a recording resampled to another rate gives its figures.

Every setting is derived in seconds or in multiples of the rig's frequencies (memories, band
edges, drift and move-detector cuts, hold times, learning gains per second), so the same beam
recorded by a data acquisition at 2.5 or 12.5 kS/s instead of 5 kS/s must be estimated alike.
The test resamples a shipped real recording with a polyphase filter (edges padded by reflection,
so the resampler's own start-up transient does not read as a roller move), runs the whole chain
at the new rate, and compares it with the 5 kS/s run on the *same* dwells and references
(the offline dwell detector is not under test here).

The sample-wise check catches a memory or a filter defined in samples rather than seconds (a
factor of two in a memory moves the outputs by about 5e-4); resampling itself moves them by
well under 1.5e-4.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from scipy.signal import resample_poly

from highrate.evaluation import Dwell, accuracy
from highrate.io.readers import TimeSeries, read_time_series
from highrate.io.recording import signals_from_series
from highrate.rigs import resolve_rig
from highrate.runtime.estimate import estimate_signals
from highrate.runtime.settings import resolve_settings
from highrate.runtime.setup import setup_from_rig

PAD = 2000  # samples reflected at each end before resampling (0.4 s at 5 kS/s)


def _resampled(series: TimeSeries, fs_hz: float) -> TimeSeries:
    ratio = Fraction(fs_hz / series.fs_hz).limit_denominator(100)
    channels = {}
    for name, values in series.channels.items():
        padded = np.concatenate([values[PAD:0:-1], values, values[-2:-PAD - 2:-1]])
        out = resample_poly(padded, ratio.numerator, ratio.denominator, padtype="line")
        first = round(PAD * ratio)
        channels[name] = out[first : first + round(values.size * ratio)]
    return TimeSeries(channels, fs_hz, dict(series.units), series.source, series.t0_s)


@pytest.fixture(scope="module")
def at_5k(shipped_recording):
    setup = setup_from_rig(resolve_rig("dropbear-ds8"))
    settings = resolve_settings(setup)
    series = read_time_series(shipped_recording("randdwell_set0_test0"))
    signals = signals_from_series(series, setup.instrumentation)
    result = estimate_signals(signals, setup, settings)
    return (setup, settings, series, result, result.dwell_accuracy, result.dwells,
            result.references_hz)


@pytest.mark.parametrize("fs_hz", [2500.0, 12500.0])
def test_resampled_recording_gives_the_same_accuracy(at_5k, fs_hz):
    setup, settings, series, result, summary, dwells, references = at_5k
    signals = signals_from_series(_resampled(series, fs_hz), setup.instrumentation)
    resampled = estimate_signals(signals, setup, settings)
    scale = fs_hz / series.fs_hz
    same_dwells = [Dwell(d.index, round(d.start * scale), round(d.stop * scale), fs_hz, d.level)
                   for d in dwells]
    figures = accuracy(resampled.frequency_hz, same_dwells, references,
                       position_m=resampled.position_m,
                       true_position_m=signals.true_position_m)
    # At 2.5 kS/s the move detector sees less of the rolling noise (up to 1250 Hz), some
    # moves end sooner and a few of the eight dwells move; the outputs themselves agree (below).
    loose = fs_hz < series.fs_hz
    assert figures.median_error == pytest.approx(summary.median_error,
                                                 abs=0.0005 if loose else 0.0002)
    assert figures.p90_error == pytest.approx(summary.p90_error, abs=0.0025 if loose else 0.0005)
    # the settle time is a threshold crossing (the last exit from 1 %): a dwell that hovers
    # near 1 % moves it by tens of ms while the outputs agree to 1e-5 (below)
    assert figures.median_settle_s == pytest.approx(summary.median_settle_s, abs=0.025)
    assert figures.never_settled == summary.never_settled
    assert figures.median_position_error_mm == pytest.approx(
        summary.median_position_error_mm, abs=0.15)
    # Sample by sample, the dwell-averaged outputs agree at common instants (every dwell from
    # 100 ms on), well inside what a rate-dependent memory or filter would do (module notes).
    diffs = []
    for d5, dr in zip(dwells, same_dwells, strict=True):
        t = np.arange(d5.start + round(0.1 * d5.fs_hz), d5.stop) / d5.fs_hz
        there = np.interp(t, np.arange(resampled.samples) / fs_hz, resampled.frequency_hz)
        diffs.append(np.abs(there - result.frequency_hz[round(0.1 * d5.fs_hz) + d5.start:d5.stop])
                     / result.frequency_hz[round(0.1 * d5.fs_hz) + d5.start:d5.stop])
        assert dr.stop <= resampled.samples
    assert np.median(np.concatenate(diffs)) < 1.5e-4
