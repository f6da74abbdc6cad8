"""Flags that tell the truth: a silent beam is not converged and says so; the flag comes back
with the ringing; the estimate does not depend on the signal's scale. For both methods."""

from __future__ import annotations

import numpy as np
import pytest

import highrate

ZEROS_S = 10.0


@pytest.fixture(scope="module")
def recording(shipped_recording):
    rig = highrate.load_rig("dropbear-ds8")
    return rig, highrate.read_recording(shipped_recording("steps10_test0"), rig)


@pytest.mark.parametrize("method", ["cl", "rls"])
def test_ten_seconds_of_zeros_are_not_converged_named_and_left_behind(recording, method):
    rig, rec = recording
    fs = rec.fs_hz
    cut, zeros = int(6.0 * fs), int(ZEROS_S * fs)  # a dead channel in the middle of a dwell
    a = np.concatenate([rec.acceleration_m_s2[:cut], np.zeros(zeros),
                        rec.acceleration_m_s2[cut:]])
    x = np.concatenate([rec.true_position_m[:cut], np.full(zeros, rec.true_position_m[cut]),
                        rec.true_position_m[cut:]])
    res = highrate.estimate(a, fs, rig, true_position_m=x, method=method)
    span = slice(cut, cut + zeros)
    assert res.converged[span].mean() <= 0.05
    assert not res.usable[cut + int(0.2 * fs):cut + zeros].any()
    # the uncertainty grows over the silence instead of a frozen number held as known, up to
    # what "anywhere on the travel" gives: twice it reaches the travel's farther end
    sx, held = res.position_std_m[span], res.position_m[span]
    assert sx[-1] > 10 * sx[0] and np.all(np.diff(sx[int(0.5 * fs):]) >= 0)
    lo, hi = rig.position_map().position_range_m
    a, b = held[-1] - lo, hi - held[-1]
    assert sx[-1] == pytest.approx(np.sqrt((a**3 + b**3) / (3 * (hi - lo))), rel=1e-9)
    assert 2 * sx[-1] >= max(a, b)
    [note] = [n for n in res.notes if n.startswith("no usable signal")]
    assert "6.0" in note and "16.0" in note.replace("16.1", "16.0")
    returned = np.flatnonzero(res.converged[cut + zeros:])
    assert returned.size and returned[0] / fs <= 0.5


@pytest.mark.parametrize("method", ["cl", "rls"])
def test_the_estimate_does_not_depend_on_the_signals_scale(recording, method):
    rig, rec = recording
    a = rec.acceleration_m_s2[: int(8 * rec.fs_hz)]
    one = highrate.estimate(a, rec.fs_hz, rig, method=method)
    tiny = highrate.estimate(1e-9 * a, rec.fs_hz, rig, method=method)
    np.testing.assert_allclose(tiny.frequency_hz, one.frequency_hz, rtol=1e-9)
    np.testing.assert_array_equal(tiny.converged, one.converged)
    assert one.converged.mean() > 0.5
