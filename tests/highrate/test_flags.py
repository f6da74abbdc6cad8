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
    assert "check the rig" not in note  # less than half the run: the rig is not in doubt
    returned = np.flatnonzero(res.converged[cut + zeros:])
    assert returned.size and returned[0] / fs <= 0.5


@pytest.mark.parametrize("rate", [3.0, 0.7])
def test_a_recording_run_at_the_wrong_sample_rate_says_what_to_check(recording, rate):
    """Read at 3 or 0.7 times its rate, the beam's 26-42 Hz ringing is 78-126 or 18-29 Hz to
    the chain: converged estimates outside the map's 25.3-46.3 Hz, which a note names."""
    rig, rec = recording
    res = highrate.estimate(rec.acceleration_m_s2, rate * rec.fs_hz, rig)
    [note] = [n for n in res.notes if "outside the map" in n]
    lo, hi = rig.position_map().frequency_range_hz
    f, sf = res.frequency_hz[res.converged], res.frequency_std_hz[res.converged]
    share = np.mean((f + 2 * sf < lo) | (f - 2 * sf > hi))
    assert share > 0.5
    assert note.startswith(f"on {100 * share:.0f} % of its converged samples the estimate lay "
                           "outside the map's 25.33-46.31 Hz by more than its 2-sigma")
    assert note.endswith("check the rig and the sample rate against the recording")
    right = highrate.estimate(rec.acceleration_m_s2, rec.fs_hz, rig)
    assert not [n for n in right.notes if "outside the map" in n]


def test_a_run_silent_for_most_of_its_length_says_what_to_check(recording):
    rig, rec = recording
    fs = rec.fs_hz
    a = np.concatenate([rec.acceleration_m_s2[: int(4 * fs)], np.zeros(int(6 * fs))])
    [note] = [n for n in highrate.estimate(a, fs, rig).notes
              if n.startswith("no usable signal")]
    assert note.endswith("; if the beam did ring, its ringing lies outside the first-mode "
                         "band the rig gives: check the rig (a tip mass in grams read as "
                         "kilograms?) and the sample rate against the recording")


@pytest.mark.parametrize("method", ["cl", "rls"])
def test_the_estimate_does_not_depend_on_the_signals_scale(recording, method):
    rig, rec = recording
    a = rec.acceleration_m_s2[: int(8 * rec.fs_hz)]
    one = highrate.estimate(a, rec.fs_hz, rig, method=method)
    tiny = highrate.estimate(1e-9 * a, rec.fs_hz, rig, method=method)
    np.testing.assert_allclose(tiny.frequency_hz, one.frequency_hz, rtol=1e-9)
    np.testing.assert_array_equal(tiny.converged, one.converged)
    assert one.converged.mean() > 0.5
