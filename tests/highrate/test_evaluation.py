"""Offline references and accuracy figures, against synthetic signals with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from highrate.evaluation import (
    Dwell,
    accuracy,
    detect_dwells_reference,
    dwell_reference_frequency_hz,
    reference_frequencies_hz,
)

FS = 5000.0


def _fake_pinloc(rng: np.random.Generator) -> tuple[np.ndarray, list[tuple[float, float]]]:
    """Steps between plateaus with 0.2 s ramps, white noise and a 30 Hz pick-up of the beam."""
    plan = [(0.0, 1.2), (0.5, 1.6), (1.5, 2.1), (1.9, 1.4), (2.5, 1.4)]  # (ramp start s, level)
    n = int(3.0 * FS)
    t = np.arange(n) / FS
    p = np.full(n, plan[0][1])
    stops = []
    level = plan[0][1]
    for t_ramp, target in plan[1:4]:
        ramp = (t >= t_ramp) & (t < t_ramp + 0.2)
        p[ramp] = level + (target - level) * (t[ramp] - t_ramp) / 0.2
        p[t >= t_ramp + 0.2] = target
        stops.append(t_ramp + 0.2)
        level = target
    p += 0.002 * rng.standard_normal(n) + 0.005 * np.sin(2 * np.pi * 30 * t)
    # dwells: [stop of a ramp, start of the next ramp)
    ends = [1.5, 1.9, 3.0]
    return p, list(zip(stops, ends, strict=True))


def test_dwells_found_where_the_roller_stands_still() -> None:
    p, truth = _fake_pinloc(np.random.default_rng(1))
    dwells = detect_dwells_reference(p, FS, min_duration_s=0.3)
    # the 0.2 s dwell (1.7-1.9 s) is shorter than 0.3 s and dropped; the initial one too
    assert len(dwells) == 2
    for dwell, (start, stop) in zip(dwells, [truth[0], truth[2]], strict=True):
        assert dwell.start_s == pytest.approx(start, abs=0.015)  # starts when the roller stops
        assert dwell.stop_s == pytest.approx(stop, abs=0.03)
    assert dwells[0].level == pytest.approx(1.6, abs=0.002)
    assert dwells[1].level == pytest.approx(1.4, abs=0.002)
    assert [d.index for d in dwells] == [0, 1]


def _random_moves(rng: np.random.Generator, moves: int = 24) -> np.ndarray:
    """A random-dwell-like PinLoc record: the roller moves about 45 % of the time.

    Cosine ramps of 0.25-0.45 s cover 95 % of each step; the last 5 % is an exponential creep
    (time constant 50-80 ms) inside the 0.45-0.7 s plateaus, as on DROPBEAR's random trials.
    """
    pieces, level = [np.full(int(0.4 * FS), 1.5)], 1.5
    for _ in range(moves):
        n = int(rng.uniform(0.25, 0.45) * FS)
        step = rng.uniform(0.3, 1.5) * rng.choice([-1, 1])
        if not 0.5 < level + step < 4.5:
            step = -step
        creep, tau = 0.05 * step, rng.uniform(0.05, 0.08)
        ramp = level + (step - creep) * (1 - np.cos(np.pi * np.arange(1, n + 1) / n)) / 2
        t = np.arange(1, int(rng.uniform(0.45, 0.7) * FS) + 1) / FS
        pieces += [ramp, level + step - creep * np.exp(-t / tau)]
        level += step
    p = np.concatenate(pieces)
    return p + 0.002 * rng.standard_normal(p.size)


def _speed_sigma_closed_form(noise: float, width: int, fs: float) -> float:
    """Standard deviation of the detector's speed for white position noise: two centred means
    of ``width`` samples, ``width - 1`` apart (so sharing one sample), differenced over that lag."""
    lag = width // 2
    var_difference = 2 * noise**2 / width - 2 * noise**2 / width**2
    return math.sqrt(var_difference) * fs / (2 * lag)


def test_speed_noise_is_measured_where_the_roller_stands() -> None:
    from highrate.evaluation.references import _moving_average, _stationary_speed_sigma

    rng = np.random.default_rng(4)
    width, lag = 251, 125  # what the detector uses at 5 kS/s (50 ms, odd)
    want = _speed_sigma_closed_form(0.002, width, FS)

    def speed_of(p: np.ndarray) -> np.ndarray:
        smooth = _moving_average(p, width)
        return (smooth[2 * lag:] - smooth[:-2 * lag]) * FS / (2 * lag)

    still = speed_of(1.5 + 0.002 * rng.standard_normal(100_000))
    # no moves: the clip at 3 sigma takes 0.2 % off the MAD
    assert _stationary_speed_sigma(still) == pytest.approx(want, rel=0.03)
    moves = speed_of(_random_moves(rng))
    whole_record_mad = 1.4826 * np.median(np.abs(moves - np.median(moves)))
    assert whole_record_mad > 30 * want  # the moves and the creep, counted as noise
    # the slowest creep is indistinguishable from noise and stays in (1.5-1.7x measured)
    assert want < _stationary_speed_sigma(moves) < 2 * want


def test_random_dwells_hold_no_creep_and_do_not_depend_on_the_crop() -> None:
    from highrate.evaluation.references import _moving_average

    for seed in range(1, 5):
        p = _random_moves(np.random.default_rng(seed))
        dwells = detect_dwells_reference(p, FS)
        assert len(dwells) == 24
        light = _moving_average(p, 51)
        # inside a dwell the position moves by its noise only (the creep is 15-75 mV at the
        # ramp's end; the whole-record noise estimate let 100-180 mV of it in)
        assert max(np.ptp(light[d.start:d.stop]) for d in dwells) < 0.025
        # a record cut 2 s later holds the same dwells, to the sample
        cut = round(2.0 * FS)
        later = [(d.start + cut, d.stop + cut) for d in detect_dwells_reference(p[cut:], FS)
                 if d.start > 20]
        same = [(d.start, d.stop) for d in dwells if d.start > cut + 20]
        assert len(later) == len(same)
        assert np.max(np.abs(np.array(later) - np.array(same))) <= 2


@pytest.mark.parametrize("noise", [0.002, 0.0])
@pytest.mark.parametrize("ramp_s", [0.8, 1.5])
def test_dwells_are_found_when_the_roller_moves_most_of_the_time(ramp_s: float,
                                                                 noise: float) -> None:
    # ten 0.35 s stops between cosine ramps: the roller moves 70 / 81 % of the time, past the
    # whole-record MAD's 50 % breakdown (the MAD alone loses every dwell from about 70 %; the
    # 10th percentile of |speed| still finds them). Without noise (a simulated truth) that
    # percentile is 0: the stops' speed is exactly 0, and the limit is then the moves' own
    rng = np.random.default_rng(5)
    levels = [1.2, 2.0, 1.4, 2.5, 1.8, 3.0, 1.3, 2.2, 1.6, 2.8]
    n_ramp, n_stop = int(ramp_s * FS), int(0.35 * FS)
    pieces, ends = [np.full(int(0.5 * FS), levels[0])], []
    for before, after in zip(levels[:-1], levels[1:], strict=True):
        k = np.arange(1, n_ramp + 1)
        pieces += [before + (after - before) * (1 - np.cos(np.pi * k / n_ramp)) / 2,
                   np.full(n_stop, after)]
        ends.append(sum(x.size for x in pieces))
    p = np.concatenate(pieces) + noise * rng.standard_normal(ends[-1])
    dwells = detect_dwells_reference(p, FS)
    assert [round(d.level, 1) for d in dwells] == levels[1:]
    for dwell, end in zip(dwells, ends, strict=True):
        # each ends where its stop ends, to one smoothing window (a slow ramp starts below 3 %)
        assert abs(dwell.stop - end) < 0.05 * FS


@pytest.mark.parametrize("noise", [0.002, 0.0])
def test_a_roller_that_never_stops_has_no_dwells_and_one_that_never_moves_one(noise) -> None:
    # a continuous sweep (0.25 Hz, 2 V peak to peak): no sample stands, so the speeds behind
    # the stationary noise estimate are all motion, whose six deviations exceed the fastest
    # speed; the speed is smooth, so only the fastest-move term counts and nothing is still
    rng = np.random.default_rng(8)
    t = np.arange(int(20 * FS)) / FS
    sweep = 2.0 + np.sin(2 * np.pi * 0.25 * t) + noise * rng.standard_normal(t.size)
    assert detect_dwells_reference(sweep, FS, include_initial=True) == []
    # the same noise on a roller that stands: one still stretch, the whole record
    still = 2.0 + max(noise, 1e-6) * rng.standard_normal(t.size)
    [whole] = detect_dwells_reference(still, FS, include_initial=True)
    assert whole.start < 0.05 * FS and whole.stop > t.size - 0.05 * FS  # to a window
    # and a sweep with a 0.5 s stop at each turn (a tenth of the time) keeps its stops
    turns = np.clip(1.1 * np.sin(2 * np.pi * 0.25 * t), -1.0, 1.0)
    stops = detect_dwells_reference(2.0 + turns + noise * rng.standard_normal(t.size), FS)
    assert len(stops) == 10 and all(0.4 < d.duration_s < 0.6 for d in stops)


@pytest.mark.parametrize(("fs", "seconds", "drift"), [(5000.0, 20.0, 0.002),
                                                    (1000.0, 30.0, 0.001),
                                                    (5000.0, 60.0, 0.001)])
def test_a_still_transducer_that_drifts_stays_one_still_stretch(fs, seconds, drift) -> None:
    # 2 mV of white noise and a slow linear drift of 1-2 mV over the record (about 0.06 mm on
    # DS8's PinLoc): the speed is noise, not a smooth motion, and the record stays still
    rng = np.random.default_rng(9)
    n = int(seconds * fs)
    p = 2.0 + 0.002 * rng.standard_normal(n) + drift * np.arange(n) / n
    [whole] = detect_dwells_reference(p, fs, include_initial=True)
    assert whole.start < 0.05 * fs and whole.stop > n - 0.05 * fs


def test_a_still_quantised_transducer_has_no_dwells() -> None:
    # 0.08 LSB of noise on a 14-bit +-10 V channel: all steps are 0 or one quantum, the speed's
    # standard deviation can be 0, and single flips read as moves (3-5 "dwells") without the
    # two-quanta floor
    q = 20.0 / 2**14
    p = np.round((1.5 + 0.08 * q * np.random.default_rng(6).standard_normal(50000)) / q) * q
    assert detect_dwells_reference(p, FS) == []
    assert len(detect_dwells_reference(p, FS, include_initial=True)) == 1


def test_a_rocking_swing_shorter_than_the_smoothing_does_not_split_a_dwell() -> None:
    # one 12 Hz swing of 12 mV, as DROPBEAR's cart rocks after some stops: its speed passes
    # the limit for less than the 50 ms window, twice (unjoined: dwells ending at 2.48 and 3.0)
    p, truth = _fake_pinloc(np.random.default_rng(9))
    t = np.arange(p.size) / FS
    swing = (t >= 2.45) & (t < 2.45 + 1 / 12)
    p[swing] += 0.012 * np.sin(2 * np.pi * 12 * (t[swing] - 2.45))
    dwells = detect_dwells_reference(p, FS, min_duration_s=0.3)
    assert [(round(d.start_s, 1), round(d.stop_s, 1)) for d in dwells] == [(0.7, 1.5), (2.1, 3.0)]


def test_a_small_real_step_inside_a_plateau_still_ends_a_dwell() -> None:
    # one smoothing window joins runs split by a wobble; a step over 100 ms is a move
    p, _ = _fake_pinloc(np.random.default_rng(8))
    t = np.arange(p.size) / FS
    ramp = np.clip((t - 2.4) / 0.1, 0.0, 1.0)
    p += 0.05 * ramp  # 50 mV, 7 % of the smallest step, in the last dwell (1.9-3.0 s)
    dwells = detect_dwells_reference(p, FS, min_duration_s=0.3)
    assert [round(d.stop_s, 1) for d in dwells] == [1.5, 2.4, 3.0]


def test_short_dwell_kept_when_minimum_is_lowered() -> None:
    p, _ = _fake_pinloc(np.random.default_rng(2))
    dwells = detect_dwells_reference(p, FS, min_duration_s=0.1)
    assert [round(d.level, 1) for d in dwells] == [1.6, 2.1, 1.4]
    with_initial = detect_dwells_reference(p, FS, min_duration_s=0.1, include_initial=True)
    assert with_initial[0].start == 0 and with_initial[0].level == pytest.approx(1.2, abs=0.002)


def _ringing(f_hz: float, n: int, zeta: float = 0.003, f2_hz: float | None = None) -> np.ndarray:
    t = np.arange(n) / FS
    w = 2 * np.pi * f_hz
    a = np.exp(-zeta * w * t) * np.cos(w * np.sqrt(1 - zeta**2) * t)
    if f2_hz is not None:  # mode 2: in acceleration it can dominate
        a += 3.0 * np.exp(-0.002 * 2 * np.pi * f2_hz * t) * np.cos(2 * np.pi * f2_hz * t)
    return a


@pytest.mark.parametrize("f_hz", [26.2, 33.9, 41.98])
def test_fft_reference_recovers_damped_frequency(f_hz: float) -> None:
    n = int(0.4 * FS)  # a short dwell: 0.4 s holds 10-17 periods, bin spacing 2.5 Hz
    a = _ringing(f_hz, n) + 1e-3 * np.random.default_rng(0).standard_normal(n)
    fd = f_hz * math.sqrt(1 - 0.003**2)
    assert dwell_reference_frequency_hz(a, FS, (15.0, 60.0)) == pytest.approx(fd, rel=2e-4)


def test_fft_reference_finds_mode_one_when_mode_two_dominates_acceleration() -> None:
    n = int(0.6 * FS)
    a = _ringing(30.0, n, f2_hz=186.0)
    spec = np.abs(np.fft.rfft(a * np.hanning(n), 1 << 16))
    freqs = np.fft.rfftfreq(1 << 16, 1 / FS)
    assert freqs[np.argmax(spec)] > 150  # acceleration peak is mode 2 ...
    assert dwell_reference_frequency_hz(a, FS) == pytest.approx(30.0, rel=5e-4)  # ... found: 1


def _two_dwells() -> tuple[list[Dwell], np.ndarray]:
    dwells = [Dwell(0, 1000, 3000, FS, 1.5), Dwell(1, 4000, 7000, FS, 2.0)]
    return dwells, np.array([30.0, 40.0])


def test_accuracy_figures_on_a_known_estimate() -> None:
    dwells, ref = _two_dwells()
    f = np.full(8000, np.nan)
    t0 = np.arange(2000) / FS
    # dwell 0: exponential approach, error 10 % * exp(-t/0.05): inside 1 % after 0.05 ln 10
    f[1000:3000] = 30.0 * (1 + 0.1 * np.exp(-t0 / 0.05))
    # dwell 1: error ramps 0.5 -> 0.9 %, then a late excursion to 2 % in its last 10 samples
    k = np.arange(3000)
    e1 = np.where(k < 2990, 0.005 + 0.004 * k / 3000, 0.02)
    f[4000:7000] = 40.0 * (1 + e1)
    summary = accuracy(f, dwells, ref)
    d0, d1 = summary.dwells
    assert d0.settle_time_s == pytest.approx(0.05 * math.log(10), abs=2 / FS)
    assert not d1.settled and summary.never_settled == 1
    assert summary.median_settle_s == pytest.approx(d0.settle_time_s)
    # dwell 0 from 100 ms: errors 10 % e^{-t/50ms}, t in [0.1, 0.4) s, falling with t; the median
    # sits at t = 0.25 s, the 90th percentile at t = 0.1 + 0.1 (0.3 s) = 0.13 s
    assert d0.median_error == pytest.approx(0.1 * math.exp(-0.25 / 0.05), rel=3e-3)
    assert d0.p90_error == pytest.approx(0.1 * math.exp(-0.12998 / 0.05), rel=1e-4)
    # dwell 1 from 100 ms (k >= 500): 2490 ramp values, then the 10 excursion samples on top
    assert d1.median_error == pytest.approx(0.005 + 0.004 * (500 + 1249.5) / 3000, rel=1e-9)
    assert d1.p90_error == pytest.approx(0.005 + 0.004 * (500 + 2249.1) / 3000, rel=1e-9)
    medians = [d0.median_error, d1.median_error]
    assert summary.median_error == pytest.approx(0.5 * sum(medians))
    assert summary.p90_error == pytest.approx(medians[0] + 0.9 * (medians[1] - medians[0]))
    # pooled over both dwells' evaluated samples (1500 + 2500), from the closed forms
    pooled = np.concatenate([0.1 * np.exp(-t0[500:] / 0.05), e1[500:]])
    assert summary.pooled_median_error == pytest.approx(np.percentile(pooled, 50), rel=1e-9)
    assert summary.pooled_p90_error == pytest.approx(np.percentile(pooled, 90), rel=1e-9)
    assert summary.pooled_p90_error > summary.pooled_median_error * 1.2


def test_accuracy_position_error_and_missing_estimates() -> None:
    dwells, ref = _two_dwells()
    f = np.full(8000, 30.0)
    f[4000:7000] = 40.0
    truth = np.zeros(8000)
    est = truth + 0.001  # 1 mm off, and 10 mm off at every 10th sample: median 1, mean 1.9 mm
    est[::10] = 0.010
    summary = accuracy(f, dwells, ref, position_m=est, true_position_m=truth)
    assert summary.median_error == 0.0 and summary.median_settle_s == 0.0
    assert [d.position_error_mm for d in summary.dwells] == pytest.approx([1.0, 1.0])
    assert summary.median_position_error_mm == pytest.approx(1.0)
    f[4000:7000] = np.nan  # no estimate: never settled, infinite error
    summary = accuracy(f, dwells, ref)
    assert summary.never_settled == 1 and math.isinf(summary.dwells[1].median_error)


@pytest.mark.parametrize("f_hz", [26.3, 30.8, 41.9])
def test_short_dwell_reference_is_the_acceleration_peak(f_hz: float) -> None:
    # a clean 0.31 s ringing (the shortest dwell scored): the displacement spectrum that picks
    # mode 1 peaks 2-3 bins below the acceleration spectrum; refined from there, the reference
    # would be up to 262 ppm low, so it is refined at the acceleration peak, within 2e-5 of f_d
    n = round(0.31 * FS)
    t = np.arange(n) / FS
    zeta, w = 0.003, 2 * np.pi * f_hz
    wd = w * np.sqrt(1 - zeta**2)
    a = np.exp(-zeta * w * t) * np.cos(wd * t + 0.7)
    assert dwell_reference_frequency_hz(a, FS) == pytest.approx(wd / (2 * np.pi), rel=2e-5)


def test_reference_frequencies_per_dwell() -> None:
    a = np.concatenate([_ringing(28.0, 3000), _ringing(37.5, 3000)])
    dwells = [Dwell(0, 0, 3000, FS, 0.0), Dwell(1, 3000, 6000, FS, 0.0)]
    np.testing.assert_allclose(reference_frequencies_hz(a, dwells, (15, 60)), [28, 37.5], rtol=3e-4)


def test_transducer_spikes_do_not_split_a_dwell() -> None:
    p, truth = _fake_pinloc(np.random.default_rng(6))
    spikes = np.random.default_rng(7).choice(p.size, 20, replace=False)
    p[spikes] += 0.5  # single-sample glitches of 0.5 V, a quarter of a whole step
    dwells = detect_dwells_reference(p, FS, min_duration_s=0.3)
    assert len(dwells) == 2
    assert dwells[0].start_s == pytest.approx(truth[0][0], abs=0.015)


def test_shipped_steps_trial_dwells_and_frequencies(shipped_recording) -> None:
    from highrate.io.readers import read_time_series

    ts = read_time_series(shipped_recording("steps10_test0"))
    dwells = detect_dwells_reference(ts.channel("PinLoc"), ts.fs_hz)
    f = reference_frequencies_hz(ts.channel("Low G Accel"), dwells)
    # 5 steps up and 5 down; the initial rest (no stop observed) is not a dwell
    assert len(dwells) == 10
    levels = np.array([d.level for d in dwells])
    assert np.all(np.diff(levels[:5]) > 0.3) and np.all(np.diff(levels[4:]) < -0.3)
    # the roller moving out along the beam (higher PinLoc) stiffens mode 1: f1 rises with it
    assert np.all(np.diff(f[:5]) > 1.0) and np.all(np.diff(f[4:]) < -1.0)
    assert f[4] == pytest.approx(42.0, abs=0.1) and f[-1] == pytest.approx(26.2, abs=0.15)
    # the same plateau reached going up and coming down agrees to 0.1 Hz
    np.testing.assert_allclose(f[1:4], f[7:4:-1], atol=0.1)


def test_shipped_random_trial_dwells_do_not_depend_on_where_the_record_starts(
        shipped_recording) -> None:
    from highrate.evaluation.references import _moving_average
    from highrate.io.readers import read_time_series

    ts = read_time_series(shipped_recording("randdwell_set0_test0"))
    p, fs = ts.channel("PinLoc"), ts.fs_hz
    whole = [(d.start, d.stop) for d in detect_dwells_reference(p, fs)]
    # the roller stands still in them: at most 0.03 V (1.7 mm) of creep or rocking (the
    # whole-record noise estimate let 0.04-0.13 V in, and found 11 "dwells", not 8)
    light = _moving_average(p, round(0.01 * fs))
    assert len(whole) == 8
    assert max(np.ptp(light[a:b]) for a, b in whole) < 0.03
    for start_s in (0.5, 1.0, 2.0):
        cut = round(start_s * fs)
        later = [(d.start + cut, d.stop + cut) for d in detect_dwells_reference(p[cut:], fs)]
        assert later == [w for w in whole if w[0] > cut + 0.1 * fs]
    # 0.5-2.75 s: the roller moves 78 % of that time, and the one stop is still found
    a, b = round(0.5 * fs), round(2.75 * fs)
    assert [(d.start + a, d.stop + a) for d in detect_dwells_reference(p[a:b], fs)] == whole[:1]


def test_a_still_noise_free_transducer_has_no_dwells():
    # rounding noise of a constant signal is not motion: no move, so no dwell (not three)
    assert detect_dwells_reference(np.full(25000, 1.2345678), 5000.0) == []


def test_reference_search_floor_skips_slow_components():
    fs = 5000.0
    t = np.arange(int(1.0 * fs)) / fs
    ring = np.exp(-0.5 * t) * np.sin(2 * np.pi * 41.5 * t)
    slow = 0.5 * np.sin(2 * np.pi * 6.0 * t)  # a kick-rate harmonic: large in displacement
    a = ring + slow
    assert abs(dwell_reference_frequency_hz(a, fs) - 6.0) < 0.1  # what a 5 Hz floor picks
    assert abs(dwell_reference_frequency_hz(a, fs, min_search_hz=20.0) - 41.5) < 0.01


def test_scoring_searches_mode_1_from_half_the_maps_lowest_frequency():
    from highrate.evaluation.score import score_estimate

    fs = 5000.0
    t = np.arange(int(3.0 * fs)) / fs
    position = np.where(t < 1.0, 0.06, np.where(t < 1.2, 0.06 + 0.2 * (t - 1.0), 0.10))
    ring = np.where(t > 1.2, np.exp(-(t - 1.2)) * np.sin(2 * np.pi * 31.0 * t), 0.0)
    a = ring + 0.5 * np.sin(2 * np.pi * 6.0 * t)  # a slow rig component, large in displacement
    estimate = np.full(t.size, 31.0)
    unbounded = score_estimate(a, position, fs, estimate, None, None, None).references_hz
    bounded = score_estimate(a, position, fs, estimate, None, None, (25.3, 46.3)).references_hz
    assert abs(unbounded[0] - 6.0) < 0.1  # a 5 Hz floor takes the slow component
    assert abs(bounded[0] - 31.0) < 0.01  # half of 25.3 Hz keeps mode 1


def test_scoring_searches_mode_1_up_to_a_quarter_above_the_maps_highest_frequency():
    from highrate.evaluation.score import score_estimate

    # the roller at home on a long travel: mode 1 at 11.8 Hz, mode 2 at 75.3 Hz with twice its
    # displacement right after the stop; the map spans 10.7-46.9 Hz
    fs = 5000.0
    t = np.arange(int(3.0 * fs)) / fs
    position = np.where(t < 1.0, 0.30, np.where(t < 1.2, 0.30 - 1.1 * (t - 1.0), 0.08))
    after = np.clip(t - 1.2, 0.0, None)
    a = np.where(t > 1.2, -(2 * np.pi * 11.8) ** 2 * np.exp(-0.5 * after)
                 * np.sin(2 * np.pi * 11.8 * t) - 2.0 * (2 * np.pi * 75.3) ** 2
                 * np.exp(-0.5 * after) * np.sin(2 * np.pi * 75.3 * t), 0.0)
    estimate = np.full(t.size, 11.8)
    unbounded = score_estimate(a, position, fs, estimate, None, None, None).references_hz
    bounded = score_estimate(a, position, fs, estimate, None, None, (10.7, 46.9)).references_hz
    assert abs(unbounded[0] - 75.3) < 0.05  # the displacement peak is mode 2 ...
    assert abs(bounded[0] - 11.8) < 0.05  # ... and 1.25 x 46.9 Hz keeps mode 1


def test_scoring_of_a_beam_of_a_few_hertz_searches_below_the_default_floor():
    from highrate.evaluation.references import MIN_SEARCH_HZ
    from highrate.evaluation.score import score_estimate

    # a long beam with a heavy tip: mode 1 at 2.9 Hz on a map of 1.86-4.31 Hz, below the 5 Hz
    # a recording without a map starts from; a 6 s dwell after a move, a ringing at 7 Hz beside
    fs = 1000.0
    t = np.arange(int(9.0 * fs)) / fs
    position = np.where(t < 1.0, 0.70, np.where(t < 2.0, 0.70 - 0.4 * (t - 1.0), 0.30))
    after = np.clip(t - 2.0, 0.0, None)
    a = np.where(t > 2.0, np.exp(-0.1 * after) * (np.sin(2 * np.pi * 2.9 * t)
                                                   + 0.5 * np.sin(2 * np.pi * 7.0 * t)), 0.0)
    estimate = np.full(t.size, 2.9)
    default = score_estimate(a, position, fs, estimate, None, None, None).references_hz
    mapped = score_estimate(a, position, fs, estimate, None, None, (1.86, 4.31)).references_hz
    assert MIN_SEARCH_HZ > 2.9 and abs(default[0] - 7.0) < 0.05  # without a map: the 7 Hz
    assert abs(mapped[0] - 2.9) < 0.01  # half of 1.86 Hz keeps mode 1


@pytest.mark.parametrize(("second", "split"), [(0.0, False), (0.1, False), (0.9, True)])
def test_a_reference_with_two_peaks_is_marked_split(second, split):
    from highrate.evaluation.references import dwell_reference_frequency_hz, reference_is_split

    fs = 5000.0
    t = np.arange(int(0.4 * fs)) / fs  # a 0.4 s dwell: the two peaks 5 Hz apart are resolved
    # displacement amplitudes 1 and `second`: acceleration scales with f^2
    a = (27.0 ** 2 * np.sin(2 * np.pi * 27.0 * t)
         + second * 22.0 ** 2 * np.sin(2 * np.pi * 22.0 * t + 0.3))
    reference = dwell_reference_frequency_hz(a, fs)
    assert reference == pytest.approx(27.0, rel=0.02)
    assert reference_is_split(a, fs, reference) is split
