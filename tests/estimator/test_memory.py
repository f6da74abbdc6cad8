"""The forgetting memory (2-parameter RLS, exponential history) against its rule, and stack ties."""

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


def _memory_policy(moving: np.ndarray, move: float, longest: float) -> np.ndarray:
    """lambda_n of the forgetting history, written from its rule: the memory L is the move
    memory while moving; else it restarts from no less than twice the move memory and grows by
    half a sample per sample up to the longest; it starts as after a move; lambda = 1 - 1 / L."""
    restart = min(2.0 * move, longest)
    memory = restart
    lam = np.empty(moving.size)
    for n in range(moving.size):
        memory = move if moving[n] else min(max(memory, restart) + 0.5, longest)
        lam[n] = 1.0 - 1.0 / memory
    return lam


def _rls_information_form(a, v, x, lam, cov0, theta0, pmax):
    """RLS in information form R, written from the recursion, independent of the kernel.

    One step with forgetting lam_n: M = R + s s^T / lam_n, theta = M^-1 (R theta + s y / lam_n),
    R <- M / scale, scale = 1 / lam_n unless trace(M^-1) / lam_n > pmax (then pmax / trace).
    """
    k0m, c0m = NOMINAL.k_n_m / NOMINAL.m_kg, NOMINAL.c_ns_m / NOMINAL.m_kg
    p = 2
    r_mat = np.eye(p) / cov0
    theta = np.array(theta0, float)
    out = np.empty((a.size, p))
    for n in range(a.size):
        s = np.array([-k0m * x[n], -c0m * v[n]])
        m = r_mat + np.outer(s, s) / lam[n]
        theta = np.linalg.solve(m, r_mat @ theta + s * a[n] / lam[n])
        tr = np.trace(np.linalg.inv(m))
        scale = pmax / tr if tr / lam[n] > pmax else 1.0 / lam[n]
        r_mat = m / scale
        out[n] = theta
    return out


SETTINGS = EstimatorSettings(unknown=("stiffness", "damping")).with_history(
    kind="exponential", memory_s=0.04, move_memory_s=0.004).with_mras(
    cl_gain=1.0, learning_rate=(1.0, 1.0))


def test_two_parameter_rls_follows_the_memory_policy_as_the_information_form_recursion():
    from estimator.core import RLS_INITIAL_COVARIANCE

    n = 3000
    a, v, x = _states(n)
    moving = np.zeros(n, bool)
    moving[1200:1300] = True  # a move of 20 ms, then one of a sample
    moving[2100] = True
    est = Estimator(SETTINGS, NOMINAL, 1 / FS, "rls")
    theta, _ = est.update(a, v, x, moving)
    lam = _memory_policy(moving, 0.004 * FS, 0.04 * FS)
    want = _rls_information_form(a, v, x, lam, RLS_INITIAL_COVARIANCE, SETTINGS.initial_theta,
                                 pmax=2 * RLS_INITIAL_COVARIANCE)
    np.testing.assert_allclose(theta, want, rtol=1e-8, atol=1e-10)
    # and the move shortens the memory: without the flags theta after the move differs
    still = _rls_information_form(a, v, x, _memory_policy(np.zeros(n, bool), 20.0, 200.0),
                                  RLS_INITIAL_COVARIANCE, SETTINGS.initial_theta,
                                  pmax=2 * RLS_INITIAL_COVARIANCE)
    assert np.max(np.abs(still[1300:1500] - want[1300:1500])) > 1e-3


def test_the_exponential_history_is_the_sum_weighted_by_the_memory_policy():
    # G_N = sum_n (prod_{m>n} lam_m) sigma_n sigma_n^T, lam_m from the memory policy
    n = 900
    a, v, x = _states(n, seed=1)
    moving = np.zeros(n, bool)
    moving[400:430] = True
    lam = _memory_policy(moving, 0.004 * FS, 0.04 * FS)
    k0m, c0m = NOMINAL.k_n_m / NOMINAL.m_kg, NOMINAL.c_ns_m / NOMINAL.m_kg
    for stop in (401, 431, 480, n):  # in the move, after it while the memory grows, capped
        est = Estimator(SETTINGS, NOMINAL, 1 / FS, "cl-exp")
        est.update(a[:stop], v[:stop], x[:stop], moving[:stop])
        sig = np.column_stack([-k0m * x[:stop], -c0m * v[:stop]])
        w = np.array([np.prod(lam[j + 1:stop]) for j in range(stop)])
        gram = (sig * w[:, None]).T @ sig
        np.testing.assert_allclose(est.state_dict()["gram"], gram, rtol=1e-10)


def test_svmax_keeps_the_stack_on_a_tie():
    # Algorithm 1 replaces a column only if that *beats* the current minimum singular value.
    # p = 1, J = 2, stored 1 and 2: offering -1 ties (G = 5 either way) and must be refused,
    # as by the SVD reference; storing it would flip the sign of that column's c term.
    for cls in (GramStack, ReferenceStack):
        stack = cls("svmax", 1, 2, novelty=0.0)
        assert [stack.push(np.array([s]), y) for s, y in ((1.0, 1.0), (2.0, 2.0))] == [0, 1]
        assert stack.push(np.array([-1.0]), 7.0) == -1
        assert np.allclose(stack.cvec, [5.0])
