"""The regression a = theta^T sigma + kappa and theta -> frequency."""

from __future__ import annotations

import math

import numpy as np

from estimator import regression_for
from reduction.model import ReducedModel

NOMINAL = ReducedModel(500.0, 1.0, 1.0)


def test_true_theta_reproduces_true_acceleration():
    # True system k = 500 N/m, m = 0.5 kg, c = 1: theta = (k/m)/(k0/m0) = 2, (c/m)/(c0/m0) = 2.
    rng = np.random.default_rng(1)
    x, v = rng.normal(size=50), rng.normal(size=50)
    a = -(500.0 / 0.5) * x - (1.0 / 0.5) * v
    reg = regression_for(NOMINAL, ("stiffness", "damping"))
    sigma, kappa = reg.basis(x, v)
    assert np.allclose(sigma @ np.array([2.0, 2.0]) + kappa, a, rtol=1e-13, atol=1e-12)


def test_one_unknown_keeps_damping_known():
    rng = np.random.default_rng(2)
    x, v = rng.normal(size=50), rng.normal(size=50)
    a = -400.0 * x - 1.0 * v  # k = 400: theta = 0.8, damping nominal
    reg = regression_for(NOMINAL, ("stiffness",))
    sigma, kappa = reg.basis(x, v)
    assert sigma.shape == (50, 1)
    assert np.allclose(sigma[:, 0] * 0.8 + kappa, a, rtol=1e-13)


def test_frequency_from_theta():
    reg = regression_for(NOMINAL, ("stiffness", "damping"))
    f = reg.frequency_hz(np.array([[1.0, 3.0], [0.8, 1.0], [0.0, 1.0], [-0.5, 1.0]]))
    assert math.isclose(f[0], NOMINAL.frequency_hz, rel_tol=1e-14)
    assert math.isclose(f[1], math.sqrt(400.0) / (2 * math.pi), rel_tol=1e-14)
    assert np.isnan(f[2]) and np.isnan(f[3])  # no real frequency: NaN, never 0 Hz
    only_damping = regression_for(NOMINAL, ("damping",))
    assert math.isclose(only_damping.frequency_hz(np.array([5.0])), NOMINAL.frequency_hz)
