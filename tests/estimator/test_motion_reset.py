"""Move detector of the conditioner and the estimator's memory reset at a move."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimator import Estimator, EstimatorSettings
from estimator.conditioning import Conditioner, ConditioningSettings, unwarp_frequency_hz
from reduction.model import ReducedModel

FS = 5000.0


def _record(seed=0):
    """Free ringing at 28 Hz, a 100 ms rolling burst (broadband), then ringing at 31 Hz."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(1.0 * FS)) / FS
    a = np.exp(-1.0 * t) * np.cos(2 * math.pi * 28.0 * t)
    burst = slice(int(0.4 * FS), int(0.5 * FS))
    a[burst] += 3.0 * rng.standard_normal(burst.stop - burst.start)
    t2 = t[burst.stop :] - t[burst.stop]
    a[burst.stop :] = 1.5 * np.exp(-1.0 * t2) * np.cos(2 * math.pi * 31.0 * t2 + 0.3)
    return a + 1e-3 * rng.standard_normal(t.size), burst


def test_motion_flags_the_burst_only():
    a, burst = _record()
    out = Conditioner(ConditioningSettings(motion_reset=True), FS, center_hz=30.0).process(a)
    assert out.motion[burst].mean() > 0.8
    quiet = np.r_[int(0.05 * FS) : burst.start, burst.stop + int(0.03 * FS) : a.size]
    assert not out.motion[quiet].any()
    off = Conditioner(ConditioningSettings(), FS, center_hz=30.0).process(a)
    assert not off.motion.any()
    assert np.array_equal(off.displacement, out.displacement)  # flags change nothing else


@pytest.mark.parametrize("move_end", [False, True])
def test_motion_blocks_are_bit_identical(move_end):
    a, _ = _record(1)
    settings = ConditioningSettings(motion_reset=True,
                                    motion_end_ratio=20.0 if move_end else 0.0)
    whole = Conditioner(settings, FS, center_hz=30.0).process(a)
    cond = Conditioner(settings, FS, center_hz=30.0)
    cuts = np.sort(np.random.default_rng(3).choice(np.arange(1, a.size), 30, replace=False))
    edges = zip(np.r_[0, cuts], np.r_[cuts, a.size], strict=True)
    parts = [cond.process(a[lo:hi]) for lo, hi in edges]
    assert np.array_equal(np.concatenate([p.motion for p in parts]), whole.motion)
    assert np.array_equal(np.concatenate([p.displacement for p in parts]), whole.displacement)
    cond = Conditioner(settings, FS, center_hz=30.0)
    steps = []
    for value in a[:3000]:
        cond.step(value)
        steps.append(cond.last_motion)
    assert np.array_equal(np.array(steps), whole.motion[:3000])


@pytest.mark.parametrize("method", ["rls", "cl-exp"])
def test_reset_forgets_the_old_dwell(method):
    a, burst = _record(2)
    out = Conditioner(ConditioningSettings(motion_reset=True), FS, center_hz=30.0).process(a)
    w0 = 2 * math.pi * 30.0
    nominal = ReducedModel(k_n_m=w0**2, m_kg=1.0, c_ns_m=2 * 0.001 * w0)
    settings = EstimatorSettings(unknown=("stiffness",), memory_s=0.1, rls_forgetting=0.998,
                                 stack="exponential", cl_gain=1.0, learning_rate=(1.0,))

    def run(reset):
        est = Estimator(settings, nominal, 1 / FS, method)
        theta, _ = est.update(out.acceleration, out.velocity, out.displacement, reset)
        return unwarp_frequency_hz(est.frequency_hz(theta), FS)

    plain, with_reset = run(None), run(out.motion)
    assert np.array_equal(plain, run(np.zeros(a.size, bool)), equal_nan=True)  # no flag: same
    late = slice(burst.stop + int(0.15 * FS), burst.stop + int(0.25 * FS))
    assert np.max(np.abs(with_reset[late] / 31.0 - 1)) < 0.005
    assert np.max(np.abs(with_reset[late] / 31.0 - 1)) < np.max(np.abs(plain[late] / 31.0 - 1))


def test_state_round_trip_keeps_the_reset_counter():
    a, _ = _record(4)
    out = Conditioner(ConditioningSettings(motion_reset=True), FS, center_hz=30.0).process(a)
    w0 = 2 * math.pi * 30.0
    nominal = ReducedModel(k_n_m=w0**2, m_kg=1.0, c_ns_m=2 * 0.001 * w0)
    settings = EstimatorSettings(unknown=("stiffness",), rls_forgetting=0.998)
    n = int(0.45 * FS)  # inside the burst
    first = Estimator(settings, nominal, 1 / FS, "rls")
    first.update(out.acceleration[:n], out.velocity[:n], out.displacement[:n], out.motion[:n])
    second = Estimator(settings, nominal, 1 / FS, "rls")
    second.load_state(first.state_dict())
    t1, _ = first.update(out.acceleration[n:], out.velocity[n:], out.displacement[n:],
                         out.motion[n:])
    t2, _ = second.update(out.acceleration[n:], out.velocity[n:], out.displacement[n:],
                          out.motion[n:])
    assert np.array_equal(t1, t2)


def _record_with_rolling_tail(seed=0, burst_level=10.0):
    """Ringing at 28 Hz; a loud 100 ms burst (a jolt), then 80 ms of quieter broadband noise
    (the roller slowing down: below the move flag's threshold, above the move-end one), then
    free ringing."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(1.0 * FS)) / FS
    a = 1.5 * np.exp(-1.0 * t) * np.cos(2 * math.pi * 28.0 * t)
    burst = slice(int(0.4 * FS), int(0.5 * FS))
    tail = slice(burst.stop, burst.stop + int(0.08 * FS))
    a[burst] += burst_level * rng.standard_normal(burst.stop - burst.start)
    a[tail] += 1.0 * rng.standard_normal(tail.stop - tail.start)
    return a + 1e-3 * rng.standard_normal(t.size), burst, tail


END = {"motion_reset": True, "motion_end_ratio": 20.0, "motion_end_threshold": 0.3}


def test_move_end_detector_holds_the_flag_while_the_roller_rolls():
    a, burst, tail = _record_with_rolling_tail()
    main_only = Conditioner(ConditioningSettings(motion_reset=True), FS, 30.0).process(a).motion
    held = Conditioner(ConditioningSettings(**END), FS, 30.0).process(a).motion
    assert main_only[tail].mean() < 0.2  # the move flag alone drops while the roller still rolls
    assert held[tail].all()  # the move-end detector holds it to the end of the rolling noise
    assert not held[tail.stop + int(0.02 * FS) :].any()  # and lets go within 20 ms
    before = slice(int(0.05 * FS), burst.start)  # after the filters' start-up, before the jolt
    assert not held[before].any() and not main_only[before].any()
    # rolling noise alone (no jolt before it) never starts a move (after the filters' start-up)
    quiet, _, _ = _record_with_rolling_tail(burst_level=0.0)
    flags = Conditioner(ConditioningSettings(**END), FS, 30.0).process(quiet).motion
    assert not flags[int(0.05 * FS) :].any()


def test_move_end_hold_is_bounded():
    # Rolling noise that never stops (or a noisy sensor on a quiet beam) holds the move for
    # motion_end_max_s after the move flag dropped, and no longer.
    a, burst, _ = _record_with_rolling_tail()
    a[burst.stop :] += np.random.default_rng(9).standard_normal(a.size - burst.stop)
    main_only = Conditioner(ConditioningSettings(motion_reset=True), FS, 30.0).process(a).motion
    for hold in (0.05, 0.1):
        held = Conditioner(ConditioningSettings(**END, motion_end_max_s=hold), FS,
                           30.0).process(a).motion
        dropped = int(np.flatnonzero(main_only)[-1]) + 1
        assert held[dropped : dropped + round(hold * FS)].all()
        assert not held[dropped + round(hold * FS) :].any()


def test_move_flags_match_an_independent_filter_bank():
    # The kernel's TPT filters are the bilinear Butterworths scipy designs: the flags of the
    # move detector and the move-end detector recomputed from scipy.signal agree.
    from scipy import signal

    a, _, _ = _record_with_rolling_tail(seed=5)
    s = ConditioningSettings(**END)
    fc = 30.0

    def sos(kind, corner):
        return signal.butter(4, corner, kind, fs=FS, output="sos")

    def mean_square(x, time_s):
        alpha = 1.0 - math.exp(-1.0 / (time_s * FS))
        return signal.lfilter([alpha], [1.0, alpha - 1.0], x * x)

    band = signal.sosfilt(sos("highpass", s.band_low_ratio * fc),
                          signal.sosfilt(sos("lowpass", s.band_high_ratio * fc), a))
    p_hf = mean_square(signal.sosfilt(sos("highpass", s.motion_hf_ratio * fc), a),
                       s.motion_hf_time_s)
    p_end = mean_square(signal.sosfilt(sos("highpass", s.motion_end_ratio * fc), a),
                        s.motion_hf_time_s)
    level = np.sqrt(mean_square(band, s.motion_band_time_s)) + s.normalise_floor_m_s2
    main = p_hf > (s.motion_threshold * level) ** 2
    expected = main.copy()
    cap, held = round(s.motion_end_max_s * FS), 0
    for n in range(1, a.size):
        if main[n]:
            held = 0
        elif expected[n - 1] and held < cap and p_end[n] > (s.motion_end_threshold
                                                             * level[n]) ** 2:
            expected[n], held = True, held + 1
    got = Conditioner(s, FS, fc).process(a).motion
    assert main.any() and (expected & ~main).sum() > 0.05 * FS  # the end detector acts
    assert np.count_nonzero(got != expected) <= 2  # at most rounding at a threshold crossing


def test_the_tilt_leaves_the_move_flags_alone():
    # the tilt is on the estimation path only: the detectors compare with the band's level H a,
    # so the flags are the same to the sample (with the tilt's level instead, about f / f_c of
    # it, moves would be flagged on a different threshold)
    a, _, _ = _record_with_rolling_tail(seed=3)
    plain = Conditioner(ConditioningSettings(**END), FS, 30.0).process(a)
    tilted = Conditioner(ConditioningSettings(**END, tilt_ratio=10.0), FS, 30.0).process(a)
    assert plain.motion.any()
    assert np.array_equal(tilted.motion, plain.motion)
    assert not np.array_equal(tilted.displacement, plain.displacement)


def test_move_end_detector_is_checked_against_nyquist():
    from estimator.errors import SettingsError

    with pytest.raises(SettingsError, match="motion_end_ratio"):
        Conditioner(ConditioningSettings(**END), 1000.0, 30.0)  # 600 Hz > 500 Hz
    with pytest.raises(SettingsError, match="motion_end_ratio"):
        ConditioningSettings(motion_end_ratio=-1.0)
    with pytest.raises(SettingsError, match="motion_end_ratio must lie above the band"):
        ConditioningSettings(motion_end_ratio=1.2)  # inside the 0.7-1.5 f_c band
    with pytest.raises(SettingsError, match="motion_end_max_s = 0.0001 s is shorter than one"):
        Conditioner(ConditioningSettings(**END, motion_end_max_s=1e-4), FS, 30.0)


def test_conditioner_state_round_trip_and_older_states_without_the_newer_slots():
    a, _, _ = _record_with_rolling_tail(seed=7)
    n = int(0.55 * FS)  # inside the rolling tail: the hold is under way
    whole = Conditioner(ConditioningSettings(**END), FS, 30.0).process(a)
    first = Conditioner(ConditioningSettings(**END), FS, 30.0)
    first.process(a[:n])
    second = Conditioner(ConditioningSettings(**END), FS, 30.0)
    second.load_state(first.state_dict())
    rest = second.process(a[n:])
    assert np.array_equal(rest.motion, whole.motion[n:])
    assert np.array_equal(rest.displacement, whole.displacement[n:])
    # a state saved before the prediction flag (its slot comes last), or also before the tilt
    # (one more before it), or also before the missing-sample predictor (four more): they load
    # at rest, and without gaps and without the tilt the chain carries on bit-identically ...
    for lacking in (1, 2, 6):
        previous = Conditioner(ConditioningSettings(**END), FS, 30.0)
        previous.load_state({"conditioner": first.state_dict()["conditioner"][:-lacking]})
        carried = previous.process(a[n:])
        assert np.array_equal(carried.motion, whole.motion[n:])
        assert np.array_equal(carried.displacement, whole.displacement[n:])
    # ... and by a version without the move-end detector either: its six slots come before
    # those six, and load at rest too
    plain = Conditioner(ConditioningSettings(motion_reset=True), FS, 30.0)
    plain.process(a[:n])
    old = {"conditioner": plain.state_dict()["conditioner"][:-12]}
    third = Conditioner(ConditioningSettings(motion_reset=True), FS, 30.0)
    third.load_state(old)
    fresh = Conditioner(ConditioningSettings(motion_reset=True), FS, 30.0).process(a)
    assert np.array_equal(third.process(a[n:]).displacement, fresh.displacement[n:])
    with pytest.raises(ValueError, match="conditioner state has shape"):
        third.load_state({"conditioner": np.zeros(5)})
