"""The causal conditioner: what it does to a ringing mode, to gaps, to a second component, to
mode 2 and drift; its blocks, steps and states; the parameters it derives for a rig."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from estimator.conditioning import (
    Conditioner,
    ConditioningSettings,
    ModalRange,
    MotionSettings,
    butterworth_q,
    conditioning_parameters,
    group_delay_s,
    unwarp_frequency_hz,
)
from estimator.errors import SettingsError

FS = 5000.0
DT = 1.0 / FS
#: A rig whose first mode spans 20-45 Hz: the band's centre is sqrt(20 x 45) = 30 Hz.
MODES_30 = ModalRange(20.0, 45.0, 125.0, 282.0)
#: A narrower rig centred on 33.2 Hz (the missing-sample predictor runs at the centre).
MODES_33 = ModalRange(24.6, 44.8, 154.0, 281.0)


def _params(modes: ModalRange = MODES_30, fs: float = FS, *, tilt: bool = False,
            motion: bool = False, normalise: bool = True, weights: bool = True,
            input_range: float | None = None):
    settings = ConditioningSettings(tilt=tilt, motion=MotionSettings(enabled=motion))
    p = conditioning_parameters(settings, modes, fs, input_range)
    return replace(p, normalise_time_s=p.normalise_time_s if normalise else math.inf,
                   phase_weights=weights)


def _cond(**kwargs) -> Conditioner:
    return Conditioner(_params(**kwargs))


def _free_response(f_hz: float, zeta: float, n: int) -> tuple[np.ndarray, complex]:
    """Acceleration of a free SDOF response, exp(s t) with s a root of s^2 + 2 zeta w s + w^2."""
    w = 2 * math.pi * f_hz
    s = complex(-zeta * w, w * math.sqrt(1 - zeta**2))
    t = np.arange(n) * DT
    return np.imag(s**2 * np.exp(s * t)), s


def _fit(out, start: int, stop: int | None = None) -> np.ndarray:
    """Weighted least squares a = p0 x + p1 v over [start, stop); returns (w^2, 2 zeta w)."""
    sl = slice(start, stop)
    root_w = np.sqrt(out.weight[sl])
    m = np.c_[out.displacement[sl], out.velocity[sl]] * root_w[:, None]
    coef, *_ = np.linalg.lstsq(m, out.acceleration[sl] * root_w, rcond=None)
    return -coef


@pytest.mark.parametrize("tilt", [False, True])
@pytest.mark.parametrize(("normalise", "weights"), [(False, False), (True, False), (True, True)])
def test_the_regression_recovers_a_single_mode_after_conditioning(tilt, normalise, weights):
    f0, zeta = 31.0, 0.004
    a, _ = _free_response(f0, zeta, int(2.5 * FS))
    # AC-coupled sensor reality: an offset and a slow drift that the model does not explain
    raw = 2.0 * a + 0.3 + 0.05 * np.arange(a.size) * DT
    out = _cond(tilt=tilt, normalise=normalise, weights=weights).process(raw)
    w2, c = _fit(out, int(1.0 * FS))  # after the filters' start-up transient
    w = 2 * math.pi * f0
    f_warped = math.sqrt(w2) / (2 * math.pi)
    # trapezoidal warping makes the fitted w the bilinear-warped one, (pi f0 / fs)^2 / 3 =
    # 1.26e-4 high at 31 Hz; the filtering itself adds nothing measurable
    assert f_warped / f0 - 1 == pytest.approx((math.pi * f0 / FS) ** 2 / 3, rel=0.02)
    # unwarped: on the truth to 2e-6 (a missing or wrong-way unwarp is 60-120 times that)
    assert unwarp_frequency_hz(f_warped, FS) == pytest.approx(f0, rel=2e-6)
    assert c == pytest.approx(2 * zeta * w, rel=2e-3)


@pytest.mark.parametrize("tilt", [False, True])
def test_two_components_weigh_in_by_displacement_or_velocity_power(tilt: bool) -> None:
    # Mode 1 at 33 Hz and a weaker component at 24.5 Hz (a third of its displacement), steady.
    # Over whole beats the least-squares fit of a' = -theta x' returns the mean of the two
    # (warped) w^2 weighted by the mean square each has in x' alone: a linear chain, so that is
    # measured by passing each component alone. The tilt (a differentiator across the band)
    # multiplies each weight by about (f / f_c)^2, so the lower component pulls the fit
    # (24.5 / 33)^2 = 0.55 as much.
    n = int(4.0 * FS)
    t = np.arange(n) * DT
    w1, w2 = 2 * math.pi * 33.0, 2 * math.pi * 24.5
    x1, x2 = np.cos(w1 * t), np.cos(w2 * t + 0.4) / 3
    start = int(1.0 * FS)
    beat = round(FS / 8.5)  # whole beats of 33 - 24.5 Hz in the window
    stop = start + beat * ((n - start) // beat)
    sl = slice(start, stop)

    def run(signal: np.ndarray, tilted: bool):
        return _cond(tilt=tilted, normalise=False, weights=False).process(signal)

    alone = [run(-(w**2) * x, tilt) for w, x in ((w1, x1), (w2, x2))]
    both = run(-(w1**2) * x1 - (w2**2) * x2, tilt)
    weights = [np.mean(o.displacement[sl] ** 2) for o in alone]
    warped = [(2 * FS * math.tan(w * DT / 2)) ** 2 for w in (w1, w2)]
    predicted = (warped[0] * weights[0] + warped[1] * weights[1]) / sum(weights)
    fitted = -np.sum(both.acceleration[sl] * both.displacement[sl]) / np.sum(
        both.displacement[sl] ** 2)
    assert fitted == pytest.approx(predicted, rel=2e-4)
    pull = 1 - math.sqrt(fitted / warped[0])  # how far below mode 1 the fit comes out
    if tilt:
        plain = [run(-(w**2) * x, False) for w, x in ((w1, x1), (w2, x2))]
        w_plain = [np.mean(o.displacement[sl] ** 2) for o in plain]
        ratio = (weights[1] / weights[0]) / (w_plain[1] / w_plain[0])
        centre = math.sqrt(MODES_30.f1_min * MODES_30.f1_max)
        exact = (_bilinear_tilt_gain(24.5, 10.0, centre, FS)
                 / _bilinear_tilt_gain(33.0, 10.0, centre, FS)) ** 2
        assert ratio == pytest.approx(exact, rel=2e-3)
        both_plain = run(-(w1**2) * x1 - (w2**2) * x2, False)
        plain_fit = -np.sum(both_plain.acceleration[sl] * both_plain.displacement[sl]) / np.sum(
            both_plain.displacement[sl] ** 2)
        assert pull < 0.6 * (1 - math.sqrt(plain_fit / warped[0]))
    assert 0.005 < pull < 0.05


def test_unwarp_inverts_the_bilinear_map() -> None:
    f = np.array([10.0, 40.0, 400.0])
    warped = FS / math.pi * np.tan(math.pi * f / FS)
    np.testing.assert_allclose(unwarp_frequency_hz(warped, FS), f, rtol=1e-12)
    # at 40 Hz and 5 kS/s the warp is 2.1e-4 relative: the size of the effect corrected
    assert warped[1] / f[1] - 1 == pytest.approx((math.pi * 40 / FS) ** 2 / 3, rel=1e-2)


def test_future_samples_do_not_change_the_past() -> None:
    rng = np.random.default_rng(3)
    raw = rng.standard_normal(4000)
    changed = raw.copy()
    changed[2500:] = rng.standard_normal(1500) * 10
    out1 = _cond(motion=True).process(raw)
    out2 = _cond(motion=True).process(changed)
    for name in ("acceleration", "velocity", "displacement", "scale", "weight", "motion"):
        a1, a2 = getattr(out1, name), getattr(out2, name)
        np.testing.assert_array_equal(a1[:2500], a2[:2500])
    assert not np.array_equal(out1.acceleration[2500:], out2.acceleration[2500:])


@pytest.mark.parametrize("gaps", [False, True])
def test_blocks_and_steps_are_bit_identical_to_one_call(gaps: bool) -> None:
    rng = np.random.default_rng(4)
    a, _ = _free_response(28.0, 0.005, 3000)
    raw = a + 0.01 * rng.standard_normal(a.size)
    if gaps:  # missing samples, some on block edges (cuts below)
        raw[[0, 6, 7, 500, 1200, 1998, 1999, 2999]] = np.nan
        raw[1201:1230] = np.nan
        raw[1230] = -np.inf
    whole = _cond(motion=True).process(raw)
    cond = _cond(motion=True)
    cuts = [0, 1, 7, 500, 501, 1999, 3000]
    parts = [cond.process(raw[lo:hi]) for lo, hi in zip(cuts[:-1], cuts[1:], strict=True)]
    stepper = _cond(motion=True)
    steps = np.array([stepper.step(float(v)) for v in raw])
    for name in ("acceleration", "velocity", "displacement", "scale", "weight", "motion"):
        joined = np.concatenate([getattr(p, name) for p in parts])
        np.testing.assert_array_equal(joined, getattr(whole, name))
    assert np.array_equal(np.isnan(whole.acceleration), ~np.isfinite(raw))  # NaN at the gaps
    np.testing.assert_array_equal(steps[:, 0], whole.acceleration)
    np.testing.assert_array_equal(steps[:, 2], whole.displacement)


@pytest.mark.parametrize("f_hz", [26.2, 33.2, 42.0])
def test_missing_samples_are_bridged_by_a_prediction_not_closed_up(f_hz: float) -> None:
    # A ringing mode with 1 % of its samples missing at random (none adjacent). The filters run
    # on the prediction of each missing sample (a sinusoid at the band centre, 33.2 Hz), wrong
    # by about |w^2 - w_c^2| dt^2 of the amplitude, so the good samples come out as without the
    # gaps to that order. Closing a gap up would shift all later samples by one: a phase error
    # of w dt (4-5 % of the amplitude) after the first gap, growing with every further one.
    n = int(2.0 * FS)
    a, _ = _free_response(f_hz, 0.003, n)
    rng = np.random.default_rng(5)
    gaps = np.unique(rng.choice(np.arange(100, n, 2), size=n // 100, replace=False))
    dirty = a.copy()
    dirty[gaps] = np.nan
    clean = _cond(modes=MODES_33, normalise=False).process(a)
    bridged = _cond(modes=MODES_33, normalise=False).process(dirty)
    good = np.setdiff1d(np.arange(n), gaps)
    amplitude = np.max(np.abs(clean.displacement[good]))
    error = np.max(np.abs(bridged.displacement[good] - clean.displacement[good])) / amplitude
    w, wc = 2 * math.pi * f_hz, 2 * math.pi * 33.2
    one_sample = abs(w**2 - wc**2) * DT**2 + (1 - math.exp(-33.2 * DT / 10)) * w * DT
    assert error < one_sample + 1e-5


@pytest.mark.parametrize("offset", [0.5, 9.81])
def test_a_gap_keeps_an_offset_constant(offset: float) -> None:
    # The prediction continues the oscillation about the input's slow level, so an offset (a
    # DC-coupled sensor reads 9.81 m/s^2 at rest) goes through a gap as a constant, which the
    # band-pass removes, not as a tone at the band centre of the offset's size.
    n = int(1.5 * FS)
    a, _ = _free_response(33.0, 0.003, n)
    a = a / np.max(np.abs(a))
    gap = slice(int(0.5 * FS), int(0.5 * FS) + 100)
    errors = []
    for level in (0.0, offset):
        raw = a + level
        clean = _cond(modes=MODES_33, normalise=False).process(raw)
        raw[gap] = np.nan
        bridged = _cond(modes=MODES_33, normalise=False).process(raw)
        good = ~np.isnan(raw)
        errors.append(np.max(np.abs(bridged.displacement[good] - clean.displacement[good])))
    amplitude = np.max(np.abs(_cond(modes=MODES_33, normalise=False).process(a)
                              .displacement[gap]))
    count = gap.stop - gap.start
    fade = 1 - math.exp(-count * DT * 33.2 / 10)
    drift = 2 * math.pi * 0.2 * count * DT
    assert errors[0] < (fade + drift) * amplitude
    assert abs(errors[1] - errors[0]) < 1e-3 * amplitude


def test_a_long_gap_fades_to_rest() -> None:
    # The prediction fades with a time constant of 10 periods of the centre: after a 2 s gap
    # (66 periods at 33.2 Hz, e^-6.6 = 1.4e-3) silence after it comes out nearly silent.
    a, _ = _free_response(33.2, 0.003, int(1.0 * FS))
    gap, tail = int(2.0 * FS), int(0.2 * FS)
    raw = np.concatenate([a, np.full(gap, np.nan), np.zeros(tail)])
    out = _cond(modes=MODES_33, normalise=False).process(raw)
    before = np.max(np.abs(out.displacement[: a.size]))
    after = np.max(np.abs(out.displacement[-tail:]))
    assert after < 3 * math.exp(-gap * DT * 33.2 / 10) * before


@pytest.mark.parametrize("k", [1, 2, 5, 20])
def test_gaps_in_quick_succession_do_not_build_up(k: int) -> None:
    # For 1 s, k missing samples and then a single real one, on a mode at 26.2 Hz (the band
    # centre is 33.2 Hz). Each real sample corrects the last prediction by k / (k + 1) of its
    # error, so k predictions from an exact pair are wrong by at most the sum 1 + 2 + ... + k
    # of the one-step error |w^2 - w_c^2| dt^2 plus k (1 - rho) (the fade).
    f_hz = 26.2
    a, _ = _free_response(f_hz, 0.003, int(3.0 * FS))
    dirty = a.copy()
    lo, hi = int(0.5 * FS), int(1.5 * FS)
    for i in range(lo, hi, k + 1):
        dirty[i : i + k] = np.nan
    clean = _cond(modes=MODES_33, normalise=False).process(a)
    bridged = _cond(modes=MODES_33, normalise=False).process(dirty)
    amplitude = np.max(np.abs(clean.displacement))
    diff = np.abs(bridged.displacement - clean.displacement) / amplitude
    real = np.isfinite(dirty)
    w, wc = 2 * math.pi * f_hz, 2 * math.pi * 33.2
    bound = k * (k + 1) / 2 * abs(w**2 - wc**2) * DT**2 + k * (1 - math.exp(-33.2 * DT / 10))
    assert np.max(diff[lo:hi][real[lo:hi]]) < bound
    assert np.max(diff[hi + int(1.0 * FS) :]) < 1e-6  # and the filters forget the gaps


def test_a_value_beyond_twice_the_accelerometers_range_is_a_missing_sample() -> None:
    # A corrupt row (1e38, the largest float) is no reading: as NaN, bit for bit; fed to the
    # filters it would hold the running scale up for a minute.
    rng = np.random.default_rng(4)
    raw = rng.standard_normal(2000)
    corrupt, missing = raw.copy(), raw.copy()
    corrupt[[300, 301, 900]] = [1e38, np.finfo(float).max, -60.0]
    missing[[300, 301, 900]] = np.nan
    corrupt[1500] = missing[1500] = 50.0  # at the limit (twice the 25 m/s^2 range): a reading
    got = _cond(motion=True, input_range=25.0).process(corrupt)
    want = _cond(motion=True, input_range=25.0).process(missing)
    for name in ("acceleration", "velocity", "displacement", "scale", "motion"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
    assert np.isnan(got.acceleration[[300, 301, 900]]).all()
    assert np.isfinite(got.acceleration[1500])


def test_velocity_and_displacement_are_trapezoid_integrals_of_the_output() -> None:
    # The same total filtering on a, v, x: v' is exactly the trapezoidal integral of a' (and x'
    # of v'), whatever the band does
    rng = np.random.default_rng(5)
    out = _cond(normalise=False, tilt=True).process(rng.standard_normal(2000))

    def trapz(y: np.ndarray) -> np.ndarray:
        return np.concatenate(
            [[0.5 * DT * y[0]], 0.5 * DT * np.cumsum(y[1:] + y[:-1]) + 0.5 * DT * y[0]]
        )

    scale_v = np.max(np.abs(out.velocity))
    scale_x = np.max(np.abs(out.displacement))
    assert np.max(np.abs(trapz(out.acceleration) - out.velocity)) < 1e-9 * scale_v
    assert np.max(np.abs(trapz(out.velocity) - out.displacement)) < 1e-9 * scale_x


def _steady_gain(params, f_hz: float) -> float:
    t = np.arange(int(3.0 * FS)) * DT
    out = Conditioner(params).process(np.sin(2 * math.pi * f_hz * t))
    return float(np.max(np.abs(out.acceleration[int(2.0 * FS):])))


def _bilinear_tilt_gain(f_hz: float, ratio: float, centre_hz: float, fs_hz: float) -> float:
    """|G(f)| of the bilinear one-pole high-pass at ratio x centre, scaled to 1 at the centre."""
    g = math.tan(math.pi * ratio * centre_hz / fs_hz)

    def raw(f: float) -> float:
        t = math.tan(math.pi * f / fs_hz)
        return t / math.hypot(t, g)

    return raw(f_hz) / raw(centre_hz)


@pytest.mark.parametrize("fs_hz", [2500.0, 5000.0, 25600.0])
def test_the_tilt_has_unit_gain_at_the_centre_and_differentiates_across_the_band(fs_hz):
    # the ratio of steady sines with and without the tilt is the tilt's own gain: 1 at the
    # centre at any sample rate, and about f / f_c across the band (a differentiator)
    t = np.arange(int(3.0 * fs_hz)) / fs_hz
    plain = _params(fs=fs_hz, normalise=False, weights=False)
    tilted = _params(fs=fs_hz, normalise=False, weights=False, tilt=True)
    for f in (21.0, 30.0, 45.0):
        x = np.sin(2 * math.pi * f * t)
        tail = slice(int(2.0 * fs_hz), None)
        ratio = (np.max(np.abs(Conditioner(tilted).process(x).displacement[tail]))
                 / np.max(np.abs(Conditioner(plain).process(x).displacement[tail])))
        assert ratio == pytest.approx(_bilinear_tilt_gain(f, 10.0, 30.0, fs_hz), rel=1e-3)
        assert ratio == pytest.approx(f / 30.0, rel=0.01)


def test_the_tilt_and_the_band_are_checked_against_nyquist():
    with pytest.raises(SettingsError, match="tilt needs a corner at 10 x 30 Hz below 0.45"):
        conditioning_parameters(ConditioningSettings(tilt=True), MODES_30, 600.0)
    conditioning_parameters(ConditioningSettings(tilt=True), MODES_30, 700.0)  # 300 < 315 Hz
    with pytest.raises(SettingsError, match="low-pass corner 49.5 Hz is not below 0.45"):
        conditioning_parameters(ConditioningSettings(), MODES_30, 100.0)


def test_mode_two_is_rejected_by_the_order_4_low_pass() -> None:
    # mode 2 of a cantilever near 6 f1: the analog Butterworth skirts (low-pass order 4, high-
    # pass order 2) and the two drift high-passes predict the chain's steady gain
    p = _params(normalise=False, weights=False)
    rejection = _steady_gain(p, 180.0) / _steady_gain(p, 30.0)

    def gain(f: float) -> float:
        lp = 1 / math.sqrt(1 + (f / p.lowpass_hz) ** 8)
        hp = 1 / math.sqrt(1 + (p.highpass_hz / f) ** 4)
        return lp * hp / (1 + (p.drift_hz / f) ** 2)

    assert rejection == pytest.approx(gain(180.0) / gain(30.0), rel=0.03)
    assert rejection < 0.02


def test_mode_two_three_times_stronger_biases_the_frequency_by_under_0_1_percent() -> None:
    f1, f2 = 30.0, 186.0
    n = int(2.5 * FS)
    a1, _ = _free_response(f1, 0.004, n)
    a2, _ = _free_response(f2, 0.002, n)
    out = _cond().process(a1 + 3.0 * a2)  # in acceleration mode 2 is 3 times mode 1
    w2, _ = _fit(out, int(0.5 * FS))
    assert abs(unwarp_frequency_hz(math.sqrt(w2) / (2 * math.pi), FS) / f1 - 1) < 1e-3


def test_drift_is_controlled() -> None:
    # A DC offset and a ramp (AC coupling, thermal drift) integrate to nothing lasting.
    t = np.arange(int(4.0 * FS)) * DT
    out = _cond(normalise=False).process(0.5 + 0.2 * t)
    naive_x = 0.25 * t[-1] ** 2  # what double integration of the offset alone would give
    assert np.max(np.abs(out.displacement[int(2 * FS):])) < 1e-6 * naive_x


def test_normalisation_is_common_and_the_chain_is_invariant_to_the_signals_scale() -> None:
    a, _ = _free_response(30.0, 0.001, 10000)
    plain = _cond(normalise=False).process(50.0 * a)
    normed = _cond().process(50.0 * a)
    np.testing.assert_allclose(normed.acceleration * normed.scale, plain.acceleration,
                               rtol=1e-12)
    np.testing.assert_allclose(normed.displacement * normed.scale, plain.displacement,
                               rtol=1e-12)
    # after the running mean square has filled, the RMS of a' is 1 up to the lag of the mean
    # square (time constant T) behind the decay exp(-2 sigma t): sqrt(1 - 2 sigma T)
    tail = normed.acceleration[6000:]
    sigma = 0.001 * 2 * math.pi * 30.0
    lag = math.sqrt(1 - 2 * sigma * _params().normalise_time_s)
    assert np.sqrt(np.mean(tail**2)) == pytest.approx(lag, rel=0.05)
    # volts or m/s^2, a sensitivity off by 1e-9: the same normalised signals and weights
    ours = _cond(motion=True).process(50.0 * a)
    tiny = _cond(motion=True).process(1e-9 * 50.0 * a)
    np.testing.assert_array_equal(tiny.motion, ours.motion)
    for name in ("acceleration", "velocity", "displacement", "weight"):
        np.testing.assert_allclose(getattr(tiny, name), getattr(ours, name), rtol=1e-9,
                                   atol=1e-12)


def _two_components(f1: float, f2: float, ratio: float, n: int) -> np.ndarray:
    """Acceleration of two lightly damped components; ``ratio``: displacement amplitude 2 / 1."""
    t = np.arange(n) * DT

    def accel(w: float, phase: float) -> np.ndarray:
        arg = w * t + phase  # second derivative of exp(-t/2) cos(w t + phase)
        return np.exp(-0.5 * t) * ((0.25 - w**2) * np.cos(arg) + w * np.sin(arg))

    return accel(2 * math.pi * f1, 0.0) + ratio * accel(2 * math.pi * f2, 0.7)


def _amplitude(signal: np.ndarray, f_hz: float, start: int) -> float:
    """Amplitude of the component at f_hz, by least squares on cos/sin (an independent check)."""
    t = np.arange(signal.size)[start:] * DT
    w = 2 * math.pi * f_hz
    basis = np.c_[np.cos(w * t), np.sin(w * t)]
    coef, *_ = np.linalg.lstsq(basis, signal[start:], rcond=None)
    return float(np.hypot(*coef))


def test_phase_uniform_weights_follow_the_dominant_of_two_components() -> None:
    # A weaker component 4 Hz below the mode in the same band (what the DROPBEAR roller adds
    # near home): over whole beat periods an energy-weighted fit returns the energy-weighted
    # mean of the two w^2; the phase-uniform fit returns the dominant component's frequency.
    f1, f2, ratio = 30.0, 26.0, 0.35
    raw = _two_components(f1, f2, ratio, int(3.0 * FS))
    start, stop = int(1.0 * FS), int(3.0 * FS)  # 2 s = 8 whole beat periods

    def fitted_hz(weights: bool, modes: ModalRange = MODES_30) -> float:
        w2 = _fit(_cond(modes=modes, weights=weights).process(raw), start, stop)[0]
        return unwarp_frequency_hz(math.sqrt(w2) / (2 * math.pi), FS)

    plain = _cond(normalise=False, weights=False).process(raw)
    x1 = _amplitude(plain.displacement[:stop], f1, start)
    x2 = _amplitude(plain.displacement[:stop], f2, start)
    mean_w2 = (f1**2 * x1**2 + f2**2 * x2**2) / (x1**2 + x2**2)  # closed form, energy weights
    energy_hz, uniform_hz = fitted_hz(False), fitted_hz(True)
    assert energy_hz == pytest.approx(math.sqrt(mean_w2), rel=2e-3)
    assert energy_hz / f1 - 1 < -0.01
    assert abs(uniform_hz / f1 - 1) < 1e-3
    # the result hardly depends on the oscillator frequency used for the weights
    assert abs(fitted_hz(True, ModalRange(20.0, 33.8)) / f1 - 1) < 1e-3


def test_the_weights_are_one_over_the_oscillators_energy_and_one_while_a_move_is_flagged():
    a, _ = _free_response(30.0, 0.002, int(1.5 * FS))
    p = _params(motion=True)
    out = Conditioner(p).process(a)
    w2 = (2 * math.pi * p.centre_hz) ** 2
    big_x, big_v = out.displacement * out.scale, out.velocity * out.scale
    floor = p.floor_relative * np.maximum.accumulate(np.abs(out.scale))  # an upper bound
    expected = out.scale**2 / (0.5 * w2 * (w2 * big_x**2 + big_v**2) + floor**2)
    still = ~out.motion
    np.testing.assert_allclose(out.weight[still][500:], expected[still][500:], rtol=1e-6)
    burst = a.copy()
    burst[3000:3100] += 20.0 * np.random.default_rng(1).standard_normal(100)  # a jolt
    jolted = Conditioner(p).process(burst)
    assert jolted.motion.any() and np.all(jolted.weight[jolted.motion] == 1.0)


def test_the_scale_and_the_weights_keep_their_floor_where_the_signal_falls_silent():
    """80 dB below the recording's running peak level (its RMS, decaying over
    `peak_memory_s`) the scale stops at that floor, and the weights' oscillator energy holds it
    too: a ringing that fades into the noise keeps weights of about one instead of the
    weight of its own, vanishing, energy."""
    ring, _ = _free_response(30.0, 0.002, int(1.0 * FS))
    faded, _ = _free_response(30.0, 0.002, int(12.0 * FS))  # 30 normalisation times
    a = np.concatenate([ring, 1e-7 * faded])
    p = _params()
    out = Conditioner(p).process(a)
    decay = math.exp(-1.0 / (p.peak_memory_s * FS))
    # the running peak: the ringing's RMS (its scale, 1e-8 above it there) decayed since
    k = np.arange(ring.size)
    tail = np.arange(a.size - int(0.2 * FS), a.size)
    peak = np.array([np.max(out.scale[k] * decay ** (n - k)) for n in tail])
    floor = p.floor_relative * peak
    np.testing.assert_allclose(out.scale[tail], floor, rtol=1e-4)
    w2 = (2 * math.pi * p.centre_hz) ** 2
    big_x, big_v = out.displacement[tail] * out.scale[tail], out.velocity[tail] * out.scale[tail]
    energy = 0.5 * w2 * (w2 * big_x**2 + big_v**2)
    assert np.median(energy / floor**2) < 1e-3  # the ringing's own energy is far below it
    np.testing.assert_allclose(out.weight[tail], out.scale[tail] ** 2 / (energy + floor**2),
                               rtol=1e-6)


def test_a_quantised_ringing_below_one_step_is_not_a_move():
    """An ADC's quantum q puts white noise of variance q^2 / 12 into the input; a ringing that
    decays below one step, with sensor noise of a fifth of a step, leaves a constant input with
    sparse single-step flips, whose power above the detector's corner stands out against a
    quiet level that has fallen to nothing (a quiet level free to fall flags 76 % of this beam
    as moving). The quiet level stops at that quantisation noise: no move is flagged."""
    q = 0.05
    t = np.arange(int(8.0 * FS)) / FS
    ring = np.exp(-3.0 * t) * np.sin(2 * np.pi * 30.0 * t)  # below one step from 1 s on
    sensed = ring + 0.2 * q * np.random.default_rng(5).standard_normal(t.size)
    quantised = q * np.round(sensed / q)
    p = _params(motion=True)
    warm = int(p.motion_warmup_s * FS) + 1
    flips = np.count_nonzero(np.diff(quantised[int(3.0 * FS):]))
    assert 100 < flips < 0.05 * quantised[int(3.0 * FS):].size  # sparse single steps
    flagged = Conditioner(p).process(quantised).motion[warm:]
    assert flagged.mean() < 0.01
    # the same ringing unquantised is no move, and a roller's noise well above the quantum is
    # one
    assert not Conditioner(p).process(ring).motion[warm:].any()
    noisy = ring + np.where((t > 4.0) & (t < 4.5), 0.5 * np.random.default_rng(2).standard_normal(
        t.size), 0.0)
    rolling = Conditioner(p).process(q * np.round(noisy / q)).motion
    assert rolling[int(4.05 * FS):int(4.45 * FS)].mean() > 0.9


def test_butterworth_q() -> None:
    np.testing.assert_allclose(butterworth_q(2), [1 / math.sqrt(2)])
    np.testing.assert_allclose(butterworth_q(4), [0.5411961, 1.3065630], rtol=1e-6)
    assert butterworth_q(3)[-1] == 0.0  # the first-order section


def test_settings_from_mapping_and_their_errors() -> None:
    s = ConditioningSettings.from_mapping({"tilt": True, "motion": {"threshold": 3.0}},
                                          "rig.toml")
    assert s.tilt and s.motion.threshold == 3.0 and s.motion.enabled
    assert ConditioningSettings.from_mapping(s.to_dict()) == s
    with pytest.raises(SettingsError, match=r"rig\.toml.*\[conditioning\] 'bandwidth' is not "
                                            r"a setting \(known: band_hz, motion, tilt\)"):
        ConditioningSettings.from_mapping({"bandwidth": 3}, "rig.toml")
    with pytest.raises(SettingsError, match=r"\[conditioning.motion\] threshold must be > 1"):
        ConditioningSettings.from_mapping({"motion": {"threshold": 1.0}})
    with pytest.raises(SettingsError, match="tilt must be true or false"):
        ConditioningSettings.from_mapping({"tilt": "yes"})
    with pytest.raises(SettingsError, match="band_hz must be"):
        ConditioningSettings.from_mapping({"band_hz": [40.0, 20.0]})


def test_the_derived_parameters_follow_the_rigs_modes_and_the_sample_rate() -> None:
    p = conditioning_parameters(ConditioningSettings(), ModalRange(25.0, 46.0, 150.0, 300.0),
                                5000.0, input_range_m_s2=49.0)
    assert p.highpass_hz == pytest.approx(25.0 / 1.5)
    assert p.lowpass_hz == pytest.approx(1.1 * 46.0)
    assert p.centre_hz == pytest.approx(math.sqrt(25.0 * 46.0))
    assert p.motion_hf_hz == pytest.approx(600.0)  # 2 x f2_max, above the long-ringing modes
    assert p.motion_hf_time_s == pytest.approx(0.5 / (2 * p.lowpass_hz))
    assert p.normalise_time_s == pytest.approx(8 / 25.0)
    assert p.input_limit_m_s2 == pytest.approx(98.0)
    # mode 2 close above mode 1: the low-pass stays at f2_min / 2.5, but never below f1_max
    close = conditioning_parameters(ConditioningSettings(), ModalRange(25.0, 46.0, 100.0, 150.0),
                                    5000.0)
    assert close.lowpass_hz == pytest.approx(1.05 * 46.0)
    # no room above the long-ringing modes at 1 kS/s: the detector looks above twice the band
    slow = conditioning_parameters(ConditioningSettings(), ModalRange(25.0, 46.0, 150.0, 300.0),
                                   1000.0)
    assert slow.motion_hf_hz == pytest.approx(2 * slow.lowpass_hz)


#: A long travel: mode 2 at the roller's home (67.8 Hz) lies 1.45 times above mode 1 at the
#: far end (46.9 Hz), so no fixed corner passes the one and keeps out the other.
MODES_LONG_TRAVEL = ModalRange(10.7, 46.9, 67.8, 158.2)


def _with_estimate(params, f_hz: float) -> Conditioner:
    """A conditioner whose fed-back first-mode estimate is held at `f_hz` (as the chain sets
    it before every sample)."""
    from estimator.conditioning import kernel as CK

    cond = Conditioner(params)
    cond.state[CK.S_F_ESTIMATE] = f_hz
    return cond


def test_where_no_fixed_corner_keeps_mode_two_out_the_low_pass_follows_the_estimate() -> None:
    p = conditioning_parameters(ConditioningSettings(), MODES_LONG_TRAVEL, FS)
    assert p.follows_estimate
    assert p.lowpass_hz == pytest.approx(1.05 * 46.9)
    assert p.lowpass_follow_ratio == 2.0
    assert p.lowpass_min_hz == pytest.approx(2.0 * 10.7)
    assert p.lowpass_at_hz(np.array([5.0, 12.0, 20.0, 40.0])) == pytest.approx(
        [21.4, 24.0, 40.0, 1.05 * 46.9])
    # where a fixed corner keeps mode 2 32 dB down, or the range leaves no room below the
    # corner, or the user sets the band, it stays fixed
    assert not conditioning_parameters(ConditioningSettings(), MODES_30, FS).follows_estimate
    narrow = ModalRange(25.0, 46.0, 100.0, 150.0)
    assert not conditioning_parameters(ConditioningSettings(), narrow, FS).follows_estimate
    given = ConditioningSettings(band_hz=(7.0, 49.0))
    assert not conditioning_parameters(given, MODES_LONG_TRAVEL, FS).follows_estimate


@pytest.mark.parametrize(("estimate_hz", "corner_hz"),
                         [(12.0, 24.0), (5.0, 21.4), (40.0, 1.05 * 46.9), (0.0, 1.05 * 46.9)])
def test_a_followed_corner_runs_the_band_of_that_fixed_corner(estimate_hz, corner_hz) -> None:
    # an estimate of 0 is none yet: the fixed, highest corner
    p = replace(conditioning_parameters(ConditioningSettings(), MODES_LONG_TRAVEL, FS),
                normalise_time_s=math.inf)
    fixed = replace(p, lowpass_hz=corner_hz, lowpass_follow_ratio=0.0, lowpass_min_hz=0.0)
    rng = np.random.default_rng(3)
    a = rng.standard_normal(4000)
    followed = _with_estimate(p, estimate_hz).process(a)
    reference = Conditioner(fixed).process(a)
    for name in ("acceleration", "velocity", "displacement"):
        assert np.allclose(getattr(followed, name), getattr(reference, name), rtol=1e-9,
                           atol=1e-12 * np.max(np.abs(getattr(reference, name))))


def test_mode_two_near_home_is_kept_out_by_the_followed_corner() -> None:
    # the roller at home: mode 1 at 11.8 Hz, mode 2 at 75.3 Hz. The followed corner (23.6 Hz)
    # passes mode 1 and takes mode 2 down by the order-4 skirt at 75.3 / 23.6, the fixed one
    # (49.2 Hz) by the skirt at 75.3 / 49.2 only: (75.3 / 23.6)^4 against (75.3 / 49.2)^4
    p = replace(conditioning_parameters(ConditioningSettings(), MODES_LONG_TRAVEL, FS),
                normalise_time_s=math.inf, phase_weights=False)
    fixed = replace(p, lowpass_follow_ratio=0.0, lowpass_min_hz=0.0)

    def rejection(cond_of) -> float:
        return _steady_gain_of(cond_of, 75.3) / _steady_gain_of(cond_of, 11.8)

    def skirt(corner: float) -> float:
        return math.sqrt((1 + (11.8 / corner) ** 8) / (1 + (75.3 / corner) ** 8))

    followed = rejection(lambda: _with_estimate(p, 11.8))
    held = rejection(lambda: Conditioner(fixed))
    assert followed == pytest.approx(held * skirt(23.6) / skirt(p.lowpass_hz), rel=0.03)
    assert followed < held / 15  # (3.19 / 1.53)^4 = 19 times less


def _steady_gain_of(make, f_hz: float) -> float:
    t = np.arange(int(3.0 * FS)) * DT
    out = make().process(np.sin(2 * math.pi * f_hz * t))
    return float(np.max(np.abs(out.acceleration[int(2.0 * FS):])))


def test_the_group_delay_of_a_followed_band_is_the_phase_slope_at_its_corner() -> None:
    p = replace(conditioning_parameters(ConditioningSettings(), MODES_LONG_TRAVEL, FS),
                normalise_time_s=math.inf, phase_weights=False)
    impulse = np.zeros(1 << 15)
    impulse[0] = 1.0
    freq = np.fft.rfftfreq(1 << 18, DT)
    for f in (12.0, 18.0, 30.0):
        h = _with_estimate(p, f).process(impulse).acceleration
        phase = np.unwrap(np.angle(np.fft.rfft(h, 1 << 18)))
        numeric = -np.gradient(phase, 2 * np.pi * freq)
        assert group_delay_s(p, np.array([f]))[0] == pytest.approx(np.interp(f, freq, numeric),
                                                                    rel=1e-3)


def test_the_group_delay_is_the_phase_slope_of_the_impulse_response() -> None:
    p = _params(normalise=False, weights=False, tilt=True)
    impulse = np.zeros(1 << 15)
    impulse[0] = 1.0
    h = Conditioner(p).process(impulse).acceleration
    spectrum = np.fft.rfft(h, 1 << 18)
    freq = np.fft.rfftfreq(1 << 18, DT)
    phase = np.unwrap(np.angle(spectrum))
    numeric = -np.gradient(phase, 2 * np.pi * freq)
    for f in (22.0, 30.0, 40.0):
        assert group_delay_s(p, np.array([f]))[0] == pytest.approx(np.interp(f, freq, numeric),
                                                                    rel=1e-3)


def test_a_conditioner_refuses_a_state_of_other_parameters() -> None:
    saved = _cond()
    saved.process(np.ones(10))
    with pytest.raises(ValueError, match="other parameters"):
        _cond(fs=2 * FS).load_state(saved.state_dict())
    same = _cond()
    same.load_state(saved.state_dict())
    np.testing.assert_array_equal(same.state, saved.state)
