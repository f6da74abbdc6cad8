"""Plot helpers: a long trace is drawn as its min/max envelope, which loses no extreme."""

from __future__ import annotations

import numpy as np

from highrate.plots import envelope


def test_envelope_keeps_every_bins_extremes_and_the_gaps():
    rng = np.random.default_rng(7)
    n, bins = 100_003, 97  # bins of unequal length
    t = np.arange(n) / 5000.0
    y = np.cumsum(rng.standard_normal(n))
    y[5000:7000] = np.nan  # a gap longer than a bin: at least one bin of NaN only
    y[20_000] = 1e6  # a spike of one sample must survive
    times, values = envelope(t, y, bins)
    assert times.size == values.size == 2 * bins
    edges = np.linspace(0, n, bins + 1).astype(int)
    for b in range(bins):
        part = y[edges[b]:edges[b + 1]]
        low, high = values[2 * b], values[2 * b + 1]
        if np.isnan(part).all():
            assert np.isnan(low) and np.isnan(high)
        else:
            assert low == np.nanmin(part) and high == np.nanmax(part)
        assert times[2 * b] == t[edges[b]] and times[2 * b + 1] == t[edges[b + 1] - 1]
    assert np.nanmax(values) == 1e6 and np.nanmin(values) == np.nanmin(y)
    assert np.isnan(values).any()
    assert np.all(np.diff(times) >= 0)


def test_short_traces_are_drawn_as_they_are():
    t = np.arange(50.0)
    y = np.sin(t)
    times, values = envelope(t, y, bins=25)
    np.testing.assert_array_equal(times, t)
    np.testing.assert_array_equal(values, y)
