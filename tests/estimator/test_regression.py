"""The regression a = theta^T sigma + kappa and theta -> frequency."""

from __future__ import annotations

import math

import numpy as np
import pytest

from estimator import Estimator, EstimatorSettings, regression_for
from estimator.errors import SettingsError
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


def test_the_model_theta_describes():
    # theta = (2, 3) on k0 = 500 N/m, m0 = 1 kg, c0 = 1 N s/m: k = 1000, c = 3, the mass held
    model = regression_for(NOMINAL, ("stiffness", "damping")).model_for([2.0, 3.0])
    assert (model.k_n_m, model.m_kg, model.c_ns_m) == (1000.0, 1.0, 3.0)
    assert math.isclose(model.frequency_hz, math.sqrt(1000.0) / (2 * math.pi), rel_tol=1e-14)
    stiffness_only = regression_for(NOMINAL, ("stiffness",)).model_for([0.8])
    assert (stiffness_only.k_n_m, stiffness_only.c_ns_m) == (400.0, 1.0)  # damping nominal


def test_frequency_from_theta():
    reg = regression_for(NOMINAL, ("stiffness", "damping"))
    f = reg.frequency_hz(np.array([[1.0, 3.0], [0.8, 1.0], [0.0, 1.0], [-0.5, 1.0]]))
    assert math.isclose(f[0], NOMINAL.frequency_hz, rel_tol=1e-14)
    assert math.isclose(f[1], math.sqrt(400.0) / (2 * math.pi), rel_tol=1e-14)
    assert np.isnan(f[2]) and np.isnan(f[3])  # no real frequency: NaN, never 0 Hz
    only_damping = regression_for(NOMINAL, ("damping",))
    assert math.isclose(only_damping.frequency_hz(np.array([5.0])), NOMINAL.frequency_hz)


def test_damping_with_zero_nominal_damping_is_a_settings_error():
    # c0 = 0: sigma_c = -(c0/m0) v is identically zero, the stack could never reach rank 2
    undamped = ReducedModel(500.0, 1.0, 0.0)
    message = (
        r"damping cannot be estimated when the nominal damping c0 is 0 \(the basis term "
        r"-\(c0/m0\) v vanishes\)"
    )
    for unknown in (("stiffness", "damping"), ("damping",)):
        with pytest.raises(SettingsError, match=message):
            regression_for(undamped, unknown)
    both = EstimatorSettings(unknown=("stiffness", "damping"))
    with pytest.raises(SettingsError, match=message):  # where the estimator builds it
        Estimator(both, undamped, 1e-4)
    # stiffness alone is fine (damping known, zero): kappa carries no damping term
    reg = regression_for(undamped, ("stiffness",))
    assert reg.bx[0] == -500.0 and reg.kv == 0.0
    est = Estimator(EstimatorSettings(unknown=("stiffness",)), undamped, 1e-4)
    assert est.theta.shape == (1,)
