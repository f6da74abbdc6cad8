"""Causal conditioner: causality, block identity, a/v/x consistency, mode-2 rejection, settings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimator.conditioning import (
    CONDITIONING_KEYS,
    Conditioner,
    ConditioningSettings,
    butterworth_q,
    condition,
    unwarp_frequency_hz,
)
from estimator.errors import SettingsError

FS = 5000.0
DT = 1.0 / FS


def _free_response(f_hz: float, zeta: float, n: int) -> tuple[np.ndarray, complex]:
    """Acceleration of a free SDOF response, exp(s t) with s a root of s^2 + 2 zeta w s + w^2."""
    w = 2 * math.pi * f_hz
    s = complex(-zeta * w, w * math.sqrt(1 - zeta**2))
    t = np.arange(n) * DT
    return np.imag(s**2 * np.exp(s * t)), s


def _fit(out, start: int, stop: int | None = None) -> np.ndarray:
    """Least squares a = p0 x + p1 v over [start, stop), with the conditioner's weights if any.

    Returns (-p0, -p1) = (w^2, 2 zeta w).
    """
    sl = slice(start, stop)
    root_w = np.ones_like(out.acceleration[sl]) if out.weight is None else np.sqrt(out.weight[sl])
    m = np.c_[out.displacement[sl], out.velocity[sl]] * root_w[:, None]
    coef, *_ = np.linalg.lstsq(m, out.acceleration[sl] * root_w, rcond=None)
    return -coef


@pytest.mark.parametrize("tilt", [0.0, 10.0])
@pytest.mark.parametrize("normalise", [False, "rms", "energy"])
@pytest.mark.parametrize("order", [2, 4])
def test_regression_recovers_sdof_after_conditioning(normalise: bool | str, order: int,
                                                     tilt: float) -> None:
    f0, zeta = 31.0, 0.004
    a, _ = _free_response(f0, zeta, int(2.5 * FS))
    # AC-coupled sensor reality: an offset and a slow drift that the model does not explain
    raw = 2.0 * a + 0.3 + 0.05 * np.arange(a.size) * DT
    settings = ConditioningSettings(
        band_order=order,
        normalise=bool(normalise),
        normalise_mode=normalise if normalise else "rms",
        tilt_ratio=tilt,
    )
    out = condition(raw, FS, settings, center_hz=30.0)
    w2, c = _fit(out, int(1.0 * FS))  # after the filters' start-up transient
    w = 2 * math.pi * f0
    f_warped = math.sqrt(w2) / (2 * math.pi)
    # trapezoidal warping makes the fitted w the bilinear-warped one, (pi f0 / fs)^2 / 3 =
    # 1.26e-4 high at 31 Hz; the filtering itself adds nothing measurable (about 4e-9)
    assert f_warped / f0 - 1 == pytest.approx((math.pi * f0 / FS) ** 2 / 3, rel=0.02)
    assert f_warped / f0 - 1 > 1e-4  # without unwarping: off by more than 1e-4 ...
    # ... unwarped: on the truth to 2e-6 (a missing or wrong-way unwarp is 60-120 times that)
    assert unwarp_frequency_hz(f_warped, FS) == pytest.approx(f0, rel=2e-6)
    assert c == pytest.approx(2 * zeta * w, rel=1e-3)


@pytest.mark.parametrize("tilt", [0.0, 10.0])
def test_two_components_weigh_in_by_displacement_or_velocity_power(tilt: float) -> None:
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
    settings = ConditioningSettings(normalise=False, tilt_ratio=tilt)
    start = int(1.0 * FS)
    beat = round(FS / 8.5)  # whole beats of 33 - 24.5 Hz in the window
    stop = start + beat * ((n - start) // beat)

    # each component's acceleration is -w^2 x (the exact second derivative of a cosine)
    alone = [condition(-(w**2) * x, FS, settings, center_hz=30.0) for w, x in ((w1, x1), (w2, x2))]
    both = condition(-(w1**2) * x1 - (w2**2) * x2, FS, settings, center_hz=30.0)
    weights = [np.mean(o.displacement[start:stop] ** 2) for o in alone]
    warped = [(2 * FS * math.tan(w * DT / 2)) ** 2 for w in (w1, w2)]
    predicted = (warped[0] * weights[0] + warped[1] * weights[1]) / sum(weights)
    sl = slice(start, stop)
    fitted = -np.sum(both.acceleration[sl] * both.displacement[sl]) / np.sum(
        both.displacement[sl] ** 2)
    assert fitted == pytest.approx(predicted, rel=2e-4)  # measured: 1.1e-5 and 1.2e-5
    pull = 1 - math.sqrt(fitted / warped[0])  # how far below mode 1 the fit comes out
    if tilt:
        untilted = ConditioningSettings(normalise=False)
        plain = [condition(-(w**2) * x, FS, untilted, center_hz=30.0)
                 for w, x in ((w1, x1), (w2, x2))]
        w_plain = [np.mean(o.displacement[sl] ** 2) for o in plain]
        ratio = (weights[1] / weights[0]) / (w_plain[1] / w_plain[0])
        # the tilt's |G(f2) / G(f1)|^2: 0.5540 for the bilinear filter at 10 x 30 Hz (the ideal
        # differentiator's (24.5 / 33)^2 is 0.5512; a corner at 20 x 30 Hz would give 0.5518)
        exact = (_bilinear_tilt_gain(24.5, tilt, 30.0, FS)
                 / _bilinear_tilt_gain(33.0, tilt, 30.0, FS)) ** 2
        assert ratio == pytest.approx(exact, rel=2e-3)
        both_plain = condition(-(w1**2) * x1 - (w2**2) * x2, FS, untilted, center_hz=30.0)
        plain_fit = -np.sum(both_plain.acceleration[sl] * both_plain.displacement[sl]) / np.sum(
            both_plain.displacement[sl] ** 2)
        assert pull < 0.6 * (1 - math.sqrt(plain_fit / warped[0]))  # measured 0.57 x
    assert 0.005 < pull < 0.05  # measured: 1.94 % untilted, 1.11 % tilted


def test_unwarp_inverts_the_bilinear_map() -> None:
    f = np.array([10.0, 40.0, 400.0])
    warped = FS / math.pi * np.tan(math.pi * f / FS)
    np.testing.assert_allclose(unwarp_frequency_hz(warped, FS), f, rtol=1e-12)
    # at 40 Hz and 5 kS/s the warp is 2.1e-4 relative: the size of the effect corrected
    assert warped[1] / f[1] - 1 == pytest.approx((math.pi * 40 / FS) ** 2 / 3, rel=1e-2)


def test_causal_future_samples_do_not_change_the_past() -> None:
    rng = np.random.default_rng(3)
    raw = rng.standard_normal(4000)
    changed = raw.copy()
    changed[2500:] = rng.standard_normal(1500) * 10
    s = ConditioningSettings(normalise=True)
    out1 = condition(raw, FS, s, center_hz=30.0)
    out2 = condition(changed, FS, s, center_hz=30.0)
    for name in ("acceleration", "velocity", "displacement", "scale"):
        a1, a2 = getattr(out1, name), getattr(out2, name)
        np.testing.assert_array_equal(a1[:2500], a2[:2500])
        assert not np.array_equal(a1[2500:], a2[2500:])


@pytest.mark.parametrize("gaps", [False, True])
@pytest.mark.parametrize("track", [False, True])
def test_blocks_are_bit_identical_to_one_call(track: bool, gaps: bool) -> None:
    rng = np.random.default_rng(4)
    a, _ = _free_response(28.0, 0.005, 3000)
    raw = a + 0.01 * rng.standard_normal(a.size)
    if gaps:  # missing samples, some on block edges (cuts below)
        raw[[0, 6, 7, 500, 1200, 1998, 1999, 2999]] = np.nan
        raw[1201:1230] = np.nan
        raw[1230] = -np.inf
    s = ConditioningSettings(track=track, band_low_ratio=0.7, band_high_ratio=1.4)
    centre = 30.0 + 5.0 * np.sin(np.arange(a.size) / 500.0) if track else None
    whole = Conditioner(s, FS, 30.0).process(raw, centre)
    cond = Conditioner(s, FS, 30.0)
    parts = []
    cuts = [0, 1, 7, 500, 501, 1999, 3000]
    for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
        parts.append(cond.process(raw[lo:hi], None if centre is None else centre[lo:hi]))
    for name in ("acceleration", "velocity", "displacement", "scale"):
        joined = np.concatenate([getattr(p, name) for p in parts])
        np.testing.assert_array_equal(joined, getattr(whole, name))
        assert np.array_equal(np.isnan(joined), ~np.isfinite(raw))  # NaN exactly at the gaps


def test_non_finite_sample_gives_nan_and_step_agrees() -> None:
    rng = np.random.default_rng(9)
    raw = rng.standard_normal(1000)
    s = ConditioningSettings(normalise=True, motion_reset=True)
    gaps = np.array([0, 10, 11, 12, 400, 999])
    dirty = raw.copy()
    dirty[gaps] = [np.nan, np.inf, -np.inf, np.nan, np.nan, np.nan]
    out = Conditioner(s, FS, 30.0).process(dirty)
    for name in ("acceleration", "velocity", "displacement", "scale"):
        values = getattr(out, name)
        assert np.array_equal(np.isnan(values), np.isin(np.arange(raw.size), gaps)), name
    cond = Conditioner(s, FS, 30.0)
    steps = [cond.step(float(v)) for v in dirty]
    np.testing.assert_array_equal(np.array(steps)[:, 2], out.displacement)


@pytest.mark.parametrize("f_hz", [26.2, 33.2, 42.0])
def test_missing_samples_are_bridged_by_a_prediction_not_closed_up(f_hz: float) -> None:
    # A ringing mode with 1 % of its samples missing at random (none of them adjacent). The
    # conditioner runs its filters on the prediction of each missing sample (a sinusoid at the
    # band centre, 33.2 Hz), which is wrong by about |w^2 - w_c^2| dt^2 of the amplitude, so
    # the good samples come out as without the gaps to that order times the filters' gain.
    # Closing the gap up instead shifts all later samples by one: a phase error of w dt
    # (4-5 % of the amplitude) after the first gap, growing with every further one.
    n = int(2.0 * FS)
    a, _ = _free_response(f_hz, 0.003, n)
    rng = np.random.default_rng(5)
    gaps = np.unique(rng.choice(np.arange(100, n, 2), size=n // 100, replace=False))
    dirty = a.copy()
    dirty[gaps] = np.nan
    settings = ConditioningSettings(normalise=False)
    clean = Conditioner(settings, FS, 33.2).process(a)
    bridged = Conditioner(settings, FS, 33.2).process(dirty)
    good = np.setdiff1d(np.arange(n), gaps)
    amplitude = np.max(np.abs(clean.displacement[good]))
    error = np.max(np.abs(bridged.displacement[good] - clean.displacement[good])) / amplitude
    w, wc = 2 * math.pi * f_hz, 2 * math.pi * 33.2
    one_sample = abs(w**2 - wc**2) * DT**2 + (1 - math.exp(-33.2 * DT / 10)) * w * DT
    assert error < 0.2 * one_sample + 1e-5  # measured: 1.7e-5 (26.2 Hz) to 5.6e-6 (33.2 Hz)


@pytest.mark.parametrize("offset", [0.5, 9.81])
def test_a_gap_keeps_an_offset_constant(offset: float) -> None:
    # The prediction continues the oscillation about the input's slow level, so an offset (a
    # DC-coupled sensor reads 9.81 m/s^2 at rest) goes through a gap as a constant, which the
    # band-pass removes; predicted about zero it came out as a tone at the band centre of the
    # offset's size (this 20 ms gap: errors of 0.5 and 10 times the ring's amplitude).
    n = int(1.5 * FS)
    a, _ = _free_response(33.0, 0.003, n)
    a = a / np.max(np.abs(a))
    gap = slice(int(0.5 * FS), int(0.5 * FS) + 100)
    settings = ConditioningSettings(normalise=False)
    errors = []
    for level in (0.0, offset):
        raw = a + level
        clean = Conditioner(settings, FS, 33.2).process(raw)
        raw[gap] = np.nan
        bridged = Conditioner(settings, FS, 33.2).process(raw)
        good = ~np.isnan(raw)
        errors.append(np.max(np.abs(bridged.displacement[good] - clean.displacement[good])))
    amplitude = np.max(np.abs(Conditioner(settings, FS, 33.2).process(a).displacement[gap]))
    # a 20 ms gap at 33.0 against a 33.2 Hz prediction: at most the fade over the gap plus the
    # phase drift, and the same with the offset (measured: 4.0 % of the ring's amplitude, with
    # or without it, against a bound of 9 %)
    count = gap.stop - gap.start
    fade = 1 - math.exp(-count * DT * 33.2 / 10)
    drift = 2 * math.pi * 0.2 * count * DT
    assert errors[0] < (fade + drift) * amplitude
    assert abs(errors[1] - errors[0]) < 1e-3 * amplitude


def test_a_long_gap_fades_to_rest() -> None:
    # The prediction fades with a time constant of 10 periods of the centre: after a 2 s gap
    # (66 periods at 33.2 Hz, e^-6.6 = 1.4e-3) the filters hold almost nothing of the ringing
    # before it, so silence after the gap comes out nearly silent (a prediction that did not
    # fade would ring on at the full amplitude).
    a, _ = _free_response(33.2, 0.003, int(1.0 * FS))
    gap, tail = int(2.0 * FS), int(0.2 * FS)
    raw = np.concatenate([a, np.full(gap, np.nan), np.zeros(tail)])
    out = Conditioner(ConditioningSettings(normalise=False), FS, 33.2).process(raw)
    before = np.max(np.abs(out.displacement[: a.size]))
    after = np.max(np.abs(out.displacement[-tail:]))
    assert after < 3 * math.exp(-gap * DT * 33.2 / 10) * before


@pytest.mark.parametrize("k", [1, 2, 5, 20])
def test_gaps_in_quick_succession_do_not_build_up(k: int) -> None:
    # For 1 s, k missing samples and then a single real one, on a mode at 26.2 Hz (the band
    # centre is 33.2 Hz). Each real sample corrects the last prediction by k / (k + 1) of its
    # error; without it the pair (real, predicted) carried that error as a slope, which the
    # next gap multiplied by about k: for k >= 2 the filters overflowed within the second.
    # Bound: k predictions from an exact pair are wrong by at most the sum 1 + 2 + ... + k of
    # the one-step error |w^2 - w_c^2| dt^2 (the frequency) plus k (1 - rho) (the fade).
    f_hz = 26.2
    a, _ = _free_response(f_hz, 0.003, int(3.0 * FS))
    dirty = a.copy()
    lo, hi = int(0.5 * FS), int(1.5 * FS)
    for i in range(lo, hi, k + 1):
        dirty[i : i + k] = np.nan
    settings = ConditioningSettings(normalise=False)
    clean = Conditioner(settings, FS, 33.2).process(a)
    bridged = Conditioner(settings, FS, 33.2).process(dirty)
    amplitude = np.max(np.abs(clean.displacement))
    diff = np.abs(bridged.displacement - clean.displacement) / amplitude
    real = np.isfinite(dirty)
    w, wc = 2 * math.pi * f_hz, 2 * math.pi * 33.2
    bound = k * (k + 1) / 2 * abs(w**2 - wc**2) * DT**2 + k * (1 - math.exp(-33.2 * DT / 10))
    assert np.max(diff[lo:hi][real[lo:hi]]) < bound  # measured: 0.29-0.45 of it
    assert np.max(diff[hi + int(0.5 * FS) :]) < 1e-6  # and the filters forget the gaps


def test_a_value_beyond_the_input_limit_is_a_missing_sample() -> None:
    # A corrupt row (1e38, the largest float) is no reading: as NaN, bit for bit. Fed to the
    # filters, 1e38 held the running scale up for about a minute and 1e160 overflowed them.
    rng = np.random.default_rng(4)
    raw = rng.standard_normal(2000)
    settings = ConditioningSettings(input_limit_m_s2=50.0, motion_reset=True)
    corrupt, missing = raw.copy(), raw.copy()
    corrupt[[300, 301, 900]] = [1e38, np.finfo(float).max, -60.0]
    missing[[300, 301, 900]] = np.nan
    corrupt[1500] = missing[1500] = 50.0  # at the limit: a reading
    got = Conditioner(settings, FS, 30.0).process(corrupt)
    want = Conditioner(settings, FS, 30.0).process(missing)
    for name in ("acceleration", "velocity", "displacement", "scale", "motion"):
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
    assert np.isnan(got.acceleration[[300, 301, 900]]).all()
    assert np.isfinite(got.acceleration[1500])
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(SettingsError, match="input_limit_m_s2 must be a finite number > 0"):
            ConditioningSettings(input_limit_m_s2=bad)


F_RING, ZETA_RING = 33.0, 0.004


def _ring(seed: int) -> np.ndarray:
    """3 s of a ringing 33 Hz mode as a sensor gives it: scaled, offset, with a little noise."""
    a, _ = _free_response(F_RING, ZETA_RING, int(3.0 * FS))
    return 2.0 * a + 0.2 + 0.002 * np.random.default_rng(seed).standard_normal(a.size)


def _estimate_online(raw: np.ndarray, method: str):
    """Conditioner + estimator in blocks of 1000, as the pipeline runs them: (estimator, theta, f).

    Nominal 30 Hz, damping known (the rig's defaults: stiffness only, a 67 ms memory).
    """
    from estimator import Estimator, EstimatorSettings
    from reduction.model import ReducedModel

    nominal = ReducedModel((2 * math.pi * 30.0) ** 2, 1.0, 2 * ZETA_RING * 2 * math.pi * F_RING)
    settings = EstimatorSettings(
        unknown=("stiffness",), stack="exponential", memory_s=0.067, cl_gain=1.0,
        learning_rate=(1.0,), rls_forgetting=0.99702,
    )  # fmt: skip
    cond = Conditioner(ConditioningSettings(), FS, 30.0)
    est = Estimator(settings, nominal, DT, method)
    thetas = []
    for lo in range(0, raw.size, 1000):
        out = cond.process(raw[lo : lo + 1000])
        theta, _ = est.update(out.acceleration, out.velocity, out.displacement)
        thetas.append(theta)
    theta = np.vstack(thetas)
    return est, theta, unwarp_frequency_hz(est.frequency_hz(theta), FS)


@pytest.mark.parametrize("method", ["cl", "rls"])
def test_nan_burst_in_the_chain_is_skipped_and_the_estimate_recovers(method: str) -> None:
    # conditioner + estimator on a ringing 33 Hz mode with a 10 ms burst of missing samples:
    # the conditioner passes NaN, the estimator skips (and counts) them and holds; the filters
    # run on through the gap on its prediction (a sinusoid at the 30 Hz centre: 0.19 rad of phase
    # error after 10 ms), so the estimate hardly moves. Closing the gap up instead was a phase
    # jump of w x 10 ms = 2.1 rad and a transient of 7.2 % that took 0.26 s to fall below 0.5 %.
    raw = _ring(11)
    start, stop = int(1.5 * FS), int(1.5 * FS) + 50
    raw[start:stop] = np.nan
    raw[start + 10] = np.inf
    est, theta, f = _estimate_online(raw, method)
    assert est.skipped == stop - start
    assert np.all(np.isfinite(theta))
    assert f[start - 1] == pytest.approx(F_RING, rel=1e-3)  # converged before the burst
    np.testing.assert_array_equal(theta[start:stop], np.repeat(theta[start - 1 : start], 50, 0))
    assert np.all(np.abs(f[stop:] / F_RING - 1) < 2e-3)  # measured: 7e-4 (cl), 9e-4 (rls)
    after = int(0.25 * FS)
    assert np.all(np.abs(f[stop + after :] / F_RING - 1) < 2e-4)


@pytest.mark.parametrize("method", ["cl", "rls"])
def test_scattered_missing_samples_do_not_compress_time(method: str) -> None:
    # 1 % of the samples missing at random. Closing each gap up (the conditioner before its
    # prediction) compresses time by 1 %, and every frequency came out 1 / (1 - 0.01) - 1 = 1 %
    # high (measured: +0.99 % median); bridged by the prediction the estimate stays on the truth.
    raw = _ring(3)
    raw[np.random.default_rng(4).random(raw.size) < 0.01] = np.nan
    est, _, f = _estimate_online(raw, method)
    f = f[int(1.0 * FS) :]
    assert est.skipped == np.isnan(raw).sum()
    assert abs(np.median(f) / F_RING - 1) < 1e-4  # measured: 3e-8
    assert np.max(np.abs(f / F_RING - 1)) < 1e-3  # measured: 1e-5


def test_step_matches_process() -> None:
    rng = np.random.default_rng(8)
    raw = rng.standard_normal(300)
    whole = Conditioner(ConditioningSettings(), FS, 30.0).process(raw)
    cond = Conditioner(ConditioningSettings(), FS, 30.0)
    steps = np.array([cond.step(float(v)) for v in raw])
    np.testing.assert_array_equal(steps[:, 0], whole.acceleration)
    np.testing.assert_array_equal(steps[:, 1], whole.velocity)
    np.testing.assert_array_equal(steps[:, 2], whole.displacement)


def test_velocity_and_displacement_are_trapezoid_integrals_of_the_output() -> None:
    # The same total filtering on a, v, x: v' must be exactly the trapezoidal integral of a'
    # (and x' of v'), whatever the band does -- even when it moves every sample (tracking).
    rng = np.random.default_rng(5)
    raw = rng.standard_normal(2000)
    s = ConditioningSettings(track=True, normalise=False)
    centre = np.linspace(25.0, 45.0, raw.size)
    out = Conditioner(s, FS, 30.0).process(raw, centre)

    def trapz(y: np.ndarray) -> np.ndarray:
        return np.concatenate(
            [[0.5 * DT * y[0]], 0.5 * DT * np.cumsum(y[1:] + y[:-1]) + 0.5 * DT * y[0]]
        )

    scale_v = np.max(np.abs(out.velocity))
    scale_x = np.max(np.abs(out.displacement))
    assert np.max(np.abs(trapz(out.acceleration) - out.velocity)) < 1e-9 * scale_v
    assert np.max(np.abs(trapz(out.velocity) - out.displacement)) < 1e-9 * scale_x


def _steady_gain(settings: ConditioningSettings, f_hz: float) -> float:
    t = np.arange(int(3.0 * FS)) * DT
    out = condition(np.sin(2 * math.pi * f_hz * t), FS, settings, center_hz=30.0)
    return float(np.max(np.abs(out.acceleration[int(2.0 * FS) :])))


def _bilinear_tilt_gain(f_hz: float, ratio: float, centre_hz: float, fs_hz: float) -> float:
    """|G(f)| of the bilinear one-pole high-pass at ratio x centre, scaled to 1 at the centre."""
    g = math.tan(math.pi * ratio * centre_hz / fs_hz)

    def raw(f: float) -> float:
        t = math.tan(math.pi * f / fs_hz)
        return t / math.hypot(t, g)

    return raw(f_hz) / raw(centre_hz)


@pytest.mark.parametrize("fs_hz", [2500.0, 5000.0, 25600.0])
def test_the_tilt_has_unit_gain_at_the_centre_and_differentiates_across_the_band(fs_hz):
    # steady sines through the chain with and without the tilt: the ratio of the outputs is the
    # tilt's own gain, 1 at the centre at any sample rate (the analog factor sqrt(1 + R^2) was
    # 0.943 at 2.5 kS/s), and about f / f_c across the band (a differentiator)
    t = np.arange(int(3.0 * fs_hz)) / fs_hz
    plain = ConditioningSettings(normalise=False)
    tilted = ConditioningSettings(normalise=False, tilt_ratio=10.0)
    for f in (21.0, 30.0, 45.0):  # 0.7, 1 and 1.5 f_c
        x = np.sin(2 * math.pi * f * t)
        tail = slice(int(2.0 * fs_hz), None)
        ratio = (np.max(np.abs(condition(x, fs_hz, tilted, 30.0).displacement[tail]))
                 / np.max(np.abs(condition(x, fs_hz, plain, 30.0).displacement[tail])))
        assert ratio == pytest.approx(_bilinear_tilt_gain(f, 10.0, 30.0, fs_hz), rel=1e-3)
        assert ratio == pytest.approx(f / 30.0, rel=0.01)


def test_the_tilt_corner_stays_at_the_fixed_centre_when_the_band_tracks():
    # With a tracked band the tilt still is one fixed LTI filter G after the band, and every
    # later stage (integrators, drift control) is LTI too: so without normalisation the tilted
    # displacement is exactly G applied to the untilted one, however the centre jitters.
    from scipy.signal import lfilter

    rng = np.random.default_rng(7)
    n = int(2.0 * FS)
    a, _ = _free_response(33.0, 0.003, n)
    centre = 33.0 * (1 + 0.01 * rng.standard_normal(n))
    plain = Conditioner(ConditioningSettings(normalise=False, track=True), FS, 33.0)
    tilted = Conditioner(ConditioningSettings(normalise=False, track=True, tilt_ratio=10.0),
                         FS, 33.0)
    x_plain = plain.process(a, centre).displacement
    x_tilted = tilted.process(a, centre).displacement
    g = math.tan(math.pi * 10.0 * 33.0 / FS)
    gain = _bilinear_tilt_gain(33.0, 10.0, 33.0, FS) / (
        math.tan(math.pi * 33.0 / FS) / math.hypot(math.tan(math.pi * 33.0 / FS), g))
    # the TPT one-pole high-pass is the bilinear H(z) = (1 - z^-1) / ((1 + g) - (1 - g) z^-1)
    expected = gain * lfilter([1.0, -1.0], [1.0 + g, -(1.0 - g)], x_plain)
    np.testing.assert_allclose(x_tilted, expected, rtol=0, atol=1e-9 * np.max(np.abs(expected)))


@pytest.mark.parametrize("bad, message", [
    ({"tilt_ratio": -1.0}, "tilt_ratio must be a finite number >= 0"),
    ({"tilt_ratio": math.nan}, "tilt_ratio must be a finite number >= 0"),
    ({"tilt_ratio": 1.2}, "tilt_ratio must lie above the band"),
])
def test_tilt_settings_are_checked(bad, message):
    with pytest.raises(SettingsError, match=message):
        ConditioningSettings(**bad)


def test_tilt_corner_is_checked_against_nyquist():
    with pytest.raises(SettingsError, match="tilt_ratio x centre = 300 Hz is not below"):
        Conditioner(ConditioningSettings(tilt_ratio=10.0), 600.0, 30.0)
    Conditioner(ConditioningSettings(tilt_ratio=10.0), 700.0, 30.0)  # 300 Hz < 0.49 x 700


@pytest.mark.parametrize("order", [2, 4])
def test_mode_two_rejection(order: int) -> None:
    # Mode 2 of a cantilever sits near 6 f1. The low-pass corner is at 1.5 f_c, so the
    # Butterworth skirt attenuates mode 2 by about (6 / 1.5)^order relative to mode 1.
    s = ConditioningSettings(band_order=order, normalise=False)
    rejection = _steady_gain(s, 180.0) / _steady_gain(s, 30.0)
    def gain(f: float) -> float:  # analog Butterworth LP x HP, times the two drift high-passes
        lp = 1 / math.sqrt(1 + (f / (1.5 * 30.0)) ** (2 * order))
        hp = 1 / math.sqrt(1 + (0.7 * 30.0 / f) ** (2 * order))
        return lp * hp / (1 + (0.1 * 30.0 / f) ** 2)

    assert rejection == pytest.approx(gain(180.0) / gain(30.0), rel=0.03)
    assert rejection < 0.08 if order == 2 else rejection < 0.005


def test_mode_two_biases_frequency_less_with_higher_order() -> None:
    f1, f2 = 30.0, 186.0
    n = int(2.5 * FS)
    a1, _ = _free_response(f1, 0.004, n)
    a2, _ = _free_response(f2, 0.002, n)
    raw = a1 + 3.0 * a2  # in acceleration mode 2 is 3 times mode 1
    errors = {}
    for order in (2, 4):
        out = condition(raw, FS, ConditioningSettings(band_order=order), center_hz=30.0)
        w2, _ = _fit(out, int(0.5 * FS))
        errors[order] = abs(unwarp_frequency_hz(math.sqrt(w2) / (2 * math.pi), FS) / f1 - 1)
    assert errors[4] < 1e-3  # mode 2 kept out: < 0.1 % frequency error
    assert errors[4] < errors[2]


def test_drift_is_controlled() -> None:
    # A DC offset and a ramp (AC coupling, thermal drift) integrate to nothing lasting.
    t = np.arange(int(4.0 * FS)) * DT
    out = condition(0.5 + 0.2 * t, FS, ConditioningSettings(normalise=False), center_hz=30.0)
    naive_x = 0.25 * t[-1] ** 2  # what double integration of the offset alone would give
    assert np.max(np.abs(out.displacement[int(2 * FS) :])) < 1e-6 * naive_x


def test_normalisation_is_common_and_bounded() -> None:
    a, _ = _free_response(30.0, 0.004, 5000)
    plain = condition(50.0 * a, FS, ConditioningSettings(normalise=False), center_hz=30.0)
    normed_settings = ConditioningSettings(normalise=True, normalise_time_s=0.1)
    normed = condition(50.0 * a, FS, normed_settings, center_hz=30.0)
    np.testing.assert_allclose(normed.acceleration * normed.scale, plain.acceleration, rtol=1e-12)
    np.testing.assert_allclose(normed.displacement * normed.scale, plain.displacement, rtol=1e-12)
    # after the running mean square has filled (5 time constants), the RMS of a' is about 1
    tail = normed.acceleration[3000:]
    assert np.sqrt(np.mean(tail**2)) == pytest.approx(1.0, rel=0.1)


def _two_components(f1: float, f2: float, ratio: float, n: int) -> np.ndarray:
    """Acceleration of two lightly damped components; ``ratio``: displacement amplitude 2 / 1."""
    t = np.arange(n) * DT

    def accel(w: float, phase: float) -> np.ndarray:
        # second derivative of exp(-t/2) cos(w t + phase)
        arg = w * t + phase
        return np.exp(-0.5 * t) * ((0.25 - w**2) * np.cos(arg) + w * np.sin(arg))

    return accel(2 * math.pi * f1, 0.0) + ratio * accel(2 * math.pi * f2, 0.7)


def _amplitude(signal: np.ndarray, f_hz: float, start: int) -> float:
    """Amplitude of the component at f_hz, by least squares on cos/sin (an independent check)."""
    t = np.arange(signal.size)[start:] * DT
    w = 2 * math.pi * f_hz
    basis = np.c_[np.cos(w * t), np.sin(w * t)]
    coef, *_ = np.linalg.lstsq(basis, signal[start:], rcond=None)
    return float(np.hypot(*coef))


def test_energy_normalisation_follows_the_dominant_of_two_components() -> None:
    # A weaker component 4 Hz below the mode in the same band (what the DROPBEAR roller adds
    # near home): over a window of whole beat periods (1 / 4 Hz = 0.25 s) an energy-weighted
    # fit returns the energy-weighted mean of the two w^2; the phase-uniform fit returns the
    # dominant component's frequency, up to the wobble that the weaker one adds.
    f1, f2, ratio = 30.0, 26.0, 0.35
    raw = _two_components(f1, f2, ratio, int(3.0 * FS))
    start, stop = int(1.0 * FS), int(3.0 * FS)  # 2 s = 8 whole beat periods

    def fitted_hz(mode: str, centre_hz: float = 30.0) -> float:
        settings = ConditioningSettings(normalise_mode=mode)
        w2 = _fit(condition(raw, FS, settings, center_hz=centre_hz), start, stop)[0]
        return unwarp_frequency_hz(math.sqrt(w2) / (2 * math.pi), FS)

    plain = condition(raw, FS, ConditioningSettings(normalise=False), center_hz=30.0)
    x1 = _amplitude(plain.displacement[:stop], f1, start)
    x2 = _amplitude(plain.displacement[:stop], f2, start)
    mean_w2 = (f1**2 * x1**2 + f2**2 * x2**2) / (x1**2 + x2**2)  # closed form, energy weights
    rms_hz, energy_hz = fitted_hz("rms"), fitted_hz("energy")
    assert rms_hz == pytest.approx(math.sqrt(mean_w2), rel=2e-3)
    assert rms_hz / f1 - 1 < -0.01  # biased 1.3 % low
    assert abs(energy_hz / f1 - 1) < 1e-3  # on the dominant component (measured: 4e-6)
    # the phase-uniform result hardly depends on the oscillator frequency used for the weights
    assert abs(fitted_hz("energy", centre_hz=26.0) / f1 - 1) < 1e-3


def test_butterworth_q() -> None:
    np.testing.assert_allclose(butterworth_q(2), [1 / math.sqrt(2)])
    np.testing.assert_allclose(butterworth_q(4), [0.5411961, 1.3065630], rtol=1e-6)
    assert butterworth_q(3)[-1] == 0.0  # the first-order section


def test_settings_from_mapping_and_errors() -> None:
    s = ConditioningSettings.from_mapping({"band_order": 4, "normalise": False}, "rig.toml")
    assert s.band_order == 4 and not s.normalise
    assert ConditioningSettings.from_mapping(s.to_dict()) == s
    with pytest.raises(SettingsError, match=r"rig\.toml.*unknown key \[conditioning\] 'bandwidth'"):
        ConditioningSettings.from_mapping({"bandwidth": 3}, "rig.toml")
    with pytest.raises(SettingsError, match="band_order must be an integer"):
        ConditioningSettings.from_mapping({"band_order": 2.5})
    with pytest.raises(SettingsError, match="must bracket 1"):
        ConditioningSettings.from_mapping({"band_low_ratio": 1.2})
    with pytest.raises(SettingsError, match='normalise_mode must be "rms" or "energy"'):
        ConditioningSettings.from_mapping({"normalise_mode": "peak"}, "rig.toml")
    assert ConditioningSettings.from_mapping({"normalise_mode": "energy"}).normalise_mode == (
        "energy"
    )
    with pytest.raises(SettingsError, match="needs normalise = true"):
        ConditioningSettings(normalise=False, normalise_mode="energy")
    with pytest.raises(SettingsError, match="track must be true or false"):
        ConditioningSettings.from_mapping({"track": "yes"})
    with pytest.raises(SettingsError, match="no centre frequency"):
        Conditioner(ConditioningSettings(), FS)
    with pytest.raises(SettingsError, match="Nyquist"):
        Conditioner(ConditioningSettings(), FS, center_hz=2000.0)


def test_conditioning_keys_can_share_the_estimator_section() -> None:
    from dataclasses import fields

    from estimator.settings import EstimatorSettings

    estimator_keys = {f.name for f in fields(EstimatorSettings)} - {"source"}
    assert not CONDITIONING_KEYS & estimator_keys
    assert {"band_order", "drift_ratio", "normalise"} <= CONDITIONING_KEYS


def test_energy_weights_are_causal_block_identical_and_unit_for_one_mode() -> None:
    a, _ = _free_response(30.0, 0.002, int(1.5 * FS))
    settings = ConditioningSettings(normalise_mode="energy")
    whole = Conditioner(settings, FS, 30.0).process(a)
    cond = Conditioner(settings, FS, 30.0)
    parts = [cond.process(a[lo:hi]).weight for lo, hi in [(0, 3), (3, 4000), (4000, a.size)]]
    np.testing.assert_array_equal(np.concatenate(parts), whole.weight)
    cond = Conditioner(settings, FS, 30.0)
    steps = []
    for value in a[:500]:
        cond.step(value)
        steps.append(cond.last_weight)
    np.testing.assert_array_equal(np.array(steps), whole.weight[:500])
    # the definition, from the outputs in SI units: w = s^2 / (w_c^2 (w_c^2 X^2 + V^2) / 2 + f^2)
    w2 = (2 * math.pi * 30.0) ** 2
    big_x, big_v = whole.displacement * whole.scale, whole.velocity * whole.scale
    floor2 = settings.normalise_floor_m_s2**2
    expected = whole.scale**2 / (0.5 * w2 * (w2 * big_x**2 + big_v**2) + floor2)
    np.testing.assert_allclose(whole.weight, expected, rtol=1e-9)
    # one mode at f_c: the oscillator's mean square is the signal's, so w ~ 1, up to the lag of
    # the running mean square (time constant T) behind the decay exp(-2 sigma t), 1 / (1 - 2
    # sigma T) = 1.29, and its ripple at 2 f_c
    tail = whole.weight[int(1.0 * FS) :]
    sigma = 0.002 * 2 * math.pi * 30.0
    assert np.mean(tail) == pytest.approx(1 / (1 - 2 * sigma * 0.3), rel=0.1)
    assert ConditioningSettings().normalise_mode == "rms"
    assert Conditioner(ConditioningSettings(), FS, 30.0).process(a).weight is None


def test_a_conditioner_refuses_a_state_of_another_sample_rate() -> None:
    saved = Conditioner(ConditioningSettings(), FS, 30.0)
    saved.process(np.ones(10))
    with pytest.raises(ValueError, match="saved at 5000 Hz, this conditioner runs at 10000 Hz"):
        Conditioner(ConditioningSettings(), 2 * FS, 30.0).load_state(saved.state_dict())
    same = Conditioner(ConditioningSettings(), FS, 30.0)
    same.load_state({"conditioner": saved.state_dict()["conditioner"]})  # saved without a rate
    np.testing.assert_array_equal(same.state_dict()["conditioner"],
                                  saved.state_dict()["conditioner"])
