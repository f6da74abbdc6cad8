"""theta -> frequency -> position, and the causal convergence flag."""

from __future__ import annotations

import numpy as np

from estimator.position import convergence_flag, position_from_frequency
from maps import PositionMap


def test_convergence_flag_is_causal_and_correct():
    fs = 1000.0
    f = np.concatenate([np.linspace(10, 30, 500), np.full(500, 30.0)])
    flag = convergence_flag(f, fs, window_s=0.05, tolerance=0.01)
    # the ramp changes by 2 % per 50 ms: never flagged; the plateau is, once 50 ms old
    assert flag[549:].all() and not flag[:540].any()
    g = f.copy()
    g[800:] = 40.0  # changing the future must not change the past
    np.testing.assert_array_equal(convergence_flag(g, fs)[:800], flag[:800])
    assert not convergence_flag(np.full(100, np.nan), fs).any()


def test_position_from_frequency_inverts_the_map():
    a = np.linspace(0.05, 0.2, 16)
    f = 20.0 + 100.0 * a**2
    m = PositionMap(a, f, np.ones(16), np.ones(16), np.zeros(16))
    out = position_from_frequency(m, 20.0 + 100.0 * np.array([0.07, 0.15, 0.3]) ** 2)
    np.testing.assert_allclose(out.position_m[:2], [0.07, 0.15], atol=1e-5)
    assert out.position_m[2] == 0.2 and list(out.in_range) == [True, True, False]
