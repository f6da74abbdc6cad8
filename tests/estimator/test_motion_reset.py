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


def test_motion_blocks_are_bit_identical():
    a, _ = _record(1)
    settings = ConditioningSettings(motion_reset=True)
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
