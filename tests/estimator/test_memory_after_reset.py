"""Estimator memory after a motion reset (2-parameter RLS, exponential history) and stack ties."""

from __future__ import annotations

import math

import numpy as np

from estimator import Estimator, EstimatorSettings
from estimator.stacks import GramStack, ReferenceStack
from reduction.model import ReducedModel

FS = 5000.0
W0 = 2 * math.pi * 30.0
NOMINAL = ReducedModel(k_n_m=W0**2, m_kg=1.0, c_ns_m=2 * 0.01 * W0)


def _states(n: int, seed: int = 0):
    """Two-component motion plus noise in a: no single theta fits, so the memory matters."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / FS
    w1, w2 = 2 * math.pi * 31.0, 2 * math.pi * 27.0
    x = 1e-3 * (np.cos(w1 * t) + 0.5 * np.cos(w2 * t + 0.3))
    v = -1e-3 * (w1 * np.sin(w1 * t) + 0.5 * w2 * np.sin(w2 * t + 0.3))
    a = -1e-3 * (w1**2 * np.cos(w1 * t) + 0.5 * w2**2 * np.cos(w2 * t + 0.3))
    return a + 0.5 * rng.standard_normal(n), v, x


def _rls_information_form(a, v, x, reset, lam, cov0, theta0, pmax):
    """RLS in information form R, written from the recursion, independent of the kernel.

    One step with forgetting lam_n: M = R + s s^T / lam_n, theta = M^-1 (R theta + s y / lam_n),
    R <- M / scale, scale = 1 / lam_n unless trace(M^-1) / lam_n > pmax (then pmax / trace).
    A reset sets R = I / cov0 and restarts lam_n = min(lam, 1 - 1 / (k + 1)), k = samples since.
    """
    k0m, c0m = NOMINAL.k_n_m / NOMINAL.m_kg, NOMINAL.c_ns_m / NOMINAL.m_kg
    p = 2
    r_mat = np.eye(p) / cov0
    theta = np.array(theta0, float)
    since = 1e12
    out = np.empty((a.size, p))
    for n in range(a.size):
        if reset[n]:
            r_mat = np.eye(p) / cov0
            since = 0.0
        since += 1.0
        lam_n = min(lam, 1.0 - 1.0 / (since + 1.0))
        s = np.array([-k0m * x[n], -c0m * v[n]])
        m = r_mat + np.outer(s, s) / lam_n
        theta = np.linalg.solve(m, r_mat @ theta + s * a[n] / lam_n)
        tr = np.trace(np.linalg.inv(m))
        scale = pmax / tr if tr / lam_n > pmax else 1.0 / lam_n
        r_mat = m / scale
        out[n] = theta
    return out


def test_two_parameter_rls_with_resets_is_the_information_form_recursion():
    n = 3000
    a, v, x = _states(n)
    reset = np.zeros(n, bool)
    reset[[1200, 1201, 2100]] = True  # a move of two samples, then one of one sample
    cov0, lam = 1e-3, 0.995  # cov0 |sigma|^2 ~ 1: the prior and the clamp both matter
    settings = EstimatorSettings(unknown=("stiffness", "damping"), rls_forgetting=lam,
                                 rls_initial_covariance=cov0, learning_rate=(1.0, 1.0))
    est = Estimator(settings, NOMINAL, 1 / FS, "rls")
    theta, _ = est.update(a, v, x, reset)
    want = _rls_information_form(a, v, x, reset, lam, cov0, settings.initial_theta,
                                 pmax=2 * cov0)
    np.testing.assert_allclose(theta, want, rtol=1e-8, atol=1e-10)
    # and the reset does something: without it theta after the move differs
    plain = _rls_information_form(a, v, x, np.zeros(n, bool), lam, cov0,
                                  settings.initial_theta, pmax=2 * cov0)
    assert np.max(np.abs(plain[1300:] - want[1300:])) > 1e-3


def test_exponential_history_after_a_reset_is_the_growing_window_sum():
    # G_N = sum_n (prod_{m>n} lam_m) sigma_n sigma_n^T from the reset on, with
    # lam_m = min(lambda, 1 - 1/(k_m + 1)), k_m = samples since the reset (1 on the reset sample)
    n, r = 900, 400
    a, v, x = _states(n, seed=1)
    reset = np.zeros(n, bool)
    reset[r] = True
    settings = EstimatorSettings(unknown=("stiffness", "damping"), stack="exponential",
                                 memory_s=0.02, cl_gain=1.0, learning_rate=(1.0, 1.0))
    lam = math.exp(-1 / (FS * settings.memory_s))
    for stop in (r + 1, r + 3, r + 50, n):  # inside the growing phase and after it
        est = Estimator(settings, NOMINAL, 1 / FS, "cl-exp")
        _, svmin = est.update(a[:stop], v[:stop], x[:stop], reset[:stop])
        k0m, c0m = NOMINAL.k_n_m / NOMINAL.m_kg, NOMINAL.c_ns_m / NOMINAL.m_kg
        sig = np.column_stack([-k0m * x[r:stop], -c0m * v[r:stop]])
        lam_m = np.minimum(lam, 1.0 - 1.0 / (np.arange(1, stop - r + 1) + 1.0))
        # weight of sample j: product of lam_m over the later samples m = j+1 .. stop-1
        w = np.array([np.prod(lam_m[j + 1:]) for j in range(stop - r)])
        gram = (sig * w[:, None]).T @ sig
        np.testing.assert_allclose(est.state_dict()["gram"], gram, rtol=1e-10)
        # the stack has fewer than P points on the reset sample itself: no singular value yet
        assert svmin[r] == 0.0
        if stop > r + 1:
            assert svmin[r + 1] > 0.0


def test_svmax_keeps_the_stack_on_a_tie():
    # Algorithm 1 replaces a column only if that *beats* the current minimum singular value.
    # p = 1, J = 2, stored 1 and 2: offering -1 ties (G = 5 either way) and must be refused,
    # as by the SVD reference; storing it would flip the sign of that column's c term.
    for cls in (GramStack, ReferenceStack):
        stack = cls("svmax", 1, 2, novelty=0.0)
        assert [stack.push(np.array([s]), y) for s, y in ((1.0, 1.0), (2.0, 2.0))] == [0, 1]
        assert stack.push(np.array([-1.0]), 7.0) == -1
        assert np.allclose(stack.cvec, [5.0])
