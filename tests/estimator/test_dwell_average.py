"""Dwell averaging of the frequency estimate (`estimator.averaging`).

Against the window computed directly (random moves, NaNs, block splits), a closed-form ramp, and
the physics it is for: two components in one dwell make the estimate beat; its mean over whole
beat periods is the dominant component's frequency, its median is not.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimator import Estimator, EstimatorSettings, SettingsError
from estimator.averaging import DwellAverager, dwell_average_reference, dwell_window_bounds
from estimator.conditioning import Conditioner, ConditioningSettings, unwarp_frequency_hz
from reduction.model import ReducedModel

FS = 5000.0


def _brute_force(values: np.ndarray, reset: np.ndarray, skip: int, longest: int) -> np.ndarray:
    """The window rule as written in the module notes, one set of indices per sample."""
    out = np.empty_like(values)
    last_move = -1
    for n in range(values.size):
        if reset[n]:
            last_move = n
        window = [m for m in range(n + 1)
                  if m > last_move + skip and m >= n - (n - last_move) // 2 and m > n - longest
                  and np.isfinite(values[m])]
        out[n] = np.mean(values[window]) if window else values[n]
    return out


@pytest.mark.parametrize("seed", range(6))
def test_kernel_matches_the_direct_window_in_any_blocks(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(200, 1200))
    values = 30.0 + rng.standard_normal(n)
    values[rng.random(n) < 0.05] = np.nan
    reset = rng.random(n) < 0.006
    reset[: int(rng.integers(0, 3))] = True  # a move on the very first samples
    skip, longest = int(rng.integers(0, 60)), int(rng.integers(1, 400))
    if seed == 0:
        skip, longest = 0, 1  # the degenerate ends: every sample its own window
    elif seed == 1:
        skip = 0
    expected = dwell_average_reference(values, reset, skip, longest)
    np.testing.assert_allclose(expected, _brute_force(values, reset, skip, longest),
                               rtol=0, atol=1e-10)
    averager = DwellAverager(skip, longest)
    cuts = np.sort(rng.integers(0, n, 6))
    out = np.concatenate([averager.process(values[p], reset[p])
                          for p in np.split(np.arange(n), cuts)])
    np.testing.assert_array_equal(np.isnan(out), np.isnan(expected))
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-10)
    stepper = DwellAverager(skip, longest)
    stepped = np.array([stepper.step(v, bool(r)) for v, r in zip(values, reset, strict=True)])
    np.testing.assert_array_equal(stepped, out)  # bit-identical to blocks


def test_ramp_gives_the_window_midpoint() -> None:
    # values = sample index: the mean over the window [first, n] is (first + n) / 2, in closed form
    n, move, skip, longest = 3000, 700, 50, 400
    reset = np.zeros(n, dtype=bool)
    reset[move] = True
    out = DwellAverager(skip, longest).process(np.arange(n, dtype=float), reset)
    for k in (move - 1, move, move + skip, move + skip + 1, move + 300, move + 900, n - 1):
        t0 = -1 if k < move else move
        first, last = dwell_window_bounds(k, t0, skip, longest)
        want = k if first > last else 0.5 * (first + last)  # an empty window passes through
        assert out[k] == pytest.approx(want, abs=1e-9)
    # long after the move the window is the cap: (n - 1) - (longest - 1) / 2
    assert out[-1] == pytest.approx(n - 1 - 0.5 * (longest - 1), abs=1e-9)
    # half the time since the move (plus the cap) bounds the lag on a ramp
    k = move + 300
    assert k - out[k] == pytest.approx(0.5 * (k - max(move + skip + 1, k - 150)), abs=1e-9)


def test_constant_passes_unchanged_and_nans_are_left_out_of_the_mean() -> None:
    values = np.full(1000, 27.0)
    values[300:340] = np.nan
    values[501::2] = np.nan
    out = DwellAverager(10, 200).process(values)
    # a NaN sample gets the mean of the finite values in its window, not NaN
    assert np.all(out[300:] == 27.0)
    # the skipped samples after the start have no window: they pass through
    assert np.all(out[:11] == 27.0)
    assert np.isnan(DwellAverager(5, 50).process(np.array([np.nan, 1.0, 2.0]))[0])


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="skip_samples"):
        DwellAverager(-1, 10)
    with pytest.raises(ValueError, match="max_samples"):
        DwellAverager(0, 0)
    with pytest.raises(ValueError, match="reset has shape"):
        DwellAverager(0, 10).process(np.zeros(5), np.zeros(4, dtype=bool))
    with pytest.raises(SettingsError, match="dwell_average_max_s"):
        EstimatorSettings(unknown=("stiffness",), dwell_average_max_s=0.0)
    with pytest.raises(SettingsError, match="dwell_average must be true or false"):
        EstimatorSettings.from_mapping({"unknown": ["stiffness"], "dwell_average": 1})
    on = EstimatorSettings.from_mapping({"unknown": ["stiffness"], "dwell_average": True})
    assert on.dwell_average and on.to_dict()["dwell_average"] is True


def _two_component_estimate(f1: float, f2: float, ratio: float) -> tuple[np.ndarray, np.ndarray]:
    """Raw and dwell-averaged frequency of the conditioned chain on a two-component free ring."""
    n = int(2.0 * FS)
    t = np.arange(n) / FS
    w1, w2 = 2 * math.pi * f1, 2 * math.pi * f2
    a = -(w1**2) * np.cos(w1 * t) - ratio * w2**2 * np.cos(w2 * t + 0.3)
    signals = Conditioner(ConditioningSettings(normalise_mode="energy"), FS, f1).process(a)
    settings = EstimatorSettings(unknown=("stiffness",), stack="exponential", memory_s=0.1,
                                 cl_gain=30.0, learning_rate=(1.0,), dwell_average=True)
    w0 = 2 * math.pi * f1
    est = Estimator(settings, ReducedModel(w0**2, 1.0, 2 * 0.002 * w0), 1.0 / FS)
    reset = np.zeros(n, dtype=bool)
    reset[int(0.5 * FS)] = True  # a "move" at 0.5 s: the dwell is 0.5-2 s
    theta, _ = est.update(signals.acceleration, signals.velocity, signals.displacement, reset,
                          signals.weight)
    raw = unwarp_frequency_hz(est.frequency_hz(theta), FS)
    averaged = DwellAverager.from_times(settings.memory_s, 0.5, FS).process(raw, reset)
    late = slice(int(1.0 * FS), n)  # 1-2 s: four whole beat periods of 4 Hz
    return raw[late], averaged[late]


@pytest.mark.parametrize("ratio", [0.3, 0.6])
def test_beat_of_two_components_averages_to_the_dominant_frequency(ratio: float) -> None:
    # The estimator's 0.1 s memory is shorter than the 0.25 s beat period, so its estimate
    # follows the instantaneous frequency of the sum: mean over whole beats = f1 exactly,
    # median pulled towards the weaker component (measured 26.97 / 26.87 Hz for 0.3 / 0.6).
    f1 = 27.0
    raw, averaged = _two_component_estimate(f1, 23.0, ratio)
    assert abs(raw.mean() / f1 - 1) < 2e-4  # measured 1e-5
    assert np.median(raw) / f1 - 1 < -0.0007 * ratio / 0.3
    assert abs(np.median(averaged) / f1 - 1) < 2e-4  # measured 1e-5
    assert np.ptp(averaged) < 0.25 * np.ptp(raw)  # measured 0.16-0.17


def test_a_saved_averager_goes_on_bit_for_bit_and_refuses_another_window() -> None:
    rng = np.random.default_rng(3)
    values = 30.0 + rng.standard_normal(3000)
    reset = np.zeros(values.size, dtype=bool)
    reset[[100, 1700]] = True
    whole = DwellAverager(50, 400).process(values, reset)
    first = DwellAverager(50, 400)
    first.process(values[:1000], reset[:1000])
    second = DwellAverager(50, 400)
    second.load_state(first.state_dict())
    np.testing.assert_array_equal(second.process(values[1000:], reset[1000:]), whole[1000:])
    with pytest.raises(ValueError, match="saved with skip 50 and window 400 samples"):
        DwellAverager(50, 800).load_state(first.state_dict())
    with pytest.raises(ValueError, match="missing array 'total'"):
        DwellAverager(50, 400).load_state({"ints": np.zeros(4)})
