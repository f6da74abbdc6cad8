"""The compiled kernel against the literal pure-numpy reference implementation."""

from __future__ import annotations

import numpy as np
import pytest

from estimator import estimate
from estimator.reference import reference_estimate
from highrate.paper import case_4_2


@pytest.mark.parametrize("method", ["cl-svmax", "cl-forget", "cl-reset", "cl-exp", "no-cl"])
def test_kernel_matches_reference(method):
    case = case_4_2()
    sim = case.simulate()
    n = 9000  # through the first impulse and the parameter change at 300 ms
    a, v, x = sim.a[:n], sim.v[:n], sim.x[:n]
    fast = estimate(a, v, x, sim.dt, case.settings, case.nominal, method=method)
    theta, svmin = reference_estimate(a, v, x, sim.dt, case.settings, case.nominal, method)
    assert np.allclose(fast.theta, theta, rtol=1e-9, atol=1e-9)
    assert np.allclose(fast.svmin, svmin, rtol=1e-9, atol=1e-12, equal_nan=True)
    if method != "no-cl":  # and it is doing the real thing: theta_1 has converged to 2
        assert abs(theta[-1, 0] - 2.0) < 0.05 * 2.0


@pytest.mark.parametrize(("move_memory_s", "memory_s"), [(0.002, 0.05), (0.02, 0.03)])
def test_the_growing_memory_matches_the_reference(move_memory_s, memory_s):
    # the exponential history from its restart memory (twice the move memory, capped at the
    # longest) growing by half a sample per sample: through the first impulse, the memory is
    # short, growing and then at its cap, where any other restart or growth changes theta
    case = case_4_2(stack="exponential")
    settings = case.settings.with_history(memory_s=memory_s, move_memory_s=move_memory_s,
                                          move_change=0.0)
    sim = case.simulate()
    n = 9000
    a, v, x = sim.a[:n], sim.v[:n], sim.x[:n]
    fast = estimate(a, v, x, sim.dt, settings, case.nominal, method="cl-exp")
    theta, _ = reference_estimate(a, v, x, sim.dt, settings, case.nominal, "cl-exp")
    assert np.allclose(fast.theta, theta, rtol=1e-9, atol=1e-9)
    if 4 * move_memory_s <= memory_s:  # an uncapped restart: another one gives other numbers
        other = settings.with_history(move_memory_s=2 * move_memory_s)
        moved, _ = reference_estimate(a, v, x, sim.dt, other, case.nominal, "cl-exp")
        assert not np.allclose(moved, theta, rtol=1e-6, atol=1e-6)
