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
