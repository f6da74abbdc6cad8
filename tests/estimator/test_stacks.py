"""History stacks: the fast Gram-matrix stack against the SVD-per-candidate reference."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.stacks import GramStack, ReferenceStack


def _random_points(rng, n, p):
    # Mixed scales and occasional repeats / near-repeats / zeros, as a stream of sigma would have.
    sig = rng.normal(size=(n, p)) * rng.uniform(0.1, 10.0, size=(n, 1))
    repeat = rng.random(n) < 0.2
    jitter = 1.0 + 1e-3 * rng.normal(size=(repeat[1:].sum(), 1))
    sig[1:][repeat[1:]] = sig[:-1][repeat[1:]] * jitter
    sig[rng.random(n) < 0.02] = 0.0
    return sig, rng.normal(size=n)


@pytest.mark.parametrize("kind", ["svmax", "fifo", "svmax-reset"])
@pytest.mark.parametrize(("p", "j"), [(1, 5), (2, 10), (2, 30), (3, 12)])
def test_fast_stack_chooses_the_same_columns_as_the_reference(kind, p, j):
    rng = np.random.default_rng(100 * p + j)
    sig, y = _random_points(rng, 3000 if p < 3 else 1500, p)
    if kind == "svmax-reset":
        # Targets from a model that changes every 500 points, with small noise: resets happen.
        sig = rng.normal(size=sig.shape) + 2.0
        theta = np.where((np.arange(y.size) // 500 % 2 == 0)[:, None], 1.0, 3.0)
        y = np.sum(sig * theta, axis=1) * (1.0 + 0.01 * rng.normal(size=y.size))
    fast = GramStack(kind, p, j, novelty=0.05, reset_threshold=0.1, reset_samples=5)
    slow = ReferenceStack(kind, p, j, novelty=0.05, reset_threshold=0.1, reset_samples=5)
    cols_fast, _ = fast.push_many(sig, y)
    cols_slow = np.array([slow.push(s, yy) for s, yy in zip(sig, y, strict=True)])
    assert np.array_equal(cols_fast, cols_slow)
    # Replacements really happened, so the comparison covers the full-stack branch.
    assert np.sum(cols_fast >= 0) > j + 10
    assert np.array_equal(fast.columns, slow.columns)
    assert np.allclose(fast.gram, slow.gram, rtol=1e-12, atol=1e-12)
    assert np.allclose(fast.cvec, slow.cvec, rtol=1e-12, atol=1e-12)
    assert np.isclose(fast.min_singular_value(), slow.min_singular_value(), rtol=1e-9)
    if kind == "svmax-reset":
        assert fast.resets == slow.resets and 2 <= fast.resets <= 20


def test_svmax_min_singular_value_never_decreases():
    rng = np.random.default_rng(7)
    sig, y = _random_points(rng, 2000, 2)
    stack = GramStack("svmax", 2, 10, novelty=0.05)
    _, lmins = stack.push_many(sig, y)
    full = lmins[np.flatnonzero(np.isfinite(lmins))]
    assert np.all(np.diff(full[20:]) >= -1e-12 * full[20:-1])


def test_fifo_replaces_the_oldest_point():
    stack = GramStack("fifo", 1, 3, novelty=0.0)
    cols = [stack.push(np.array([s]), float(s)) for s in (1.0, 2.0, 3.0, 4.0, 5.0)]
    assert cols == [0, 1, 2, 0, 1]
    assert np.array_equal(stack.columns[0], [4.0, 5.0, 3.0])
    assert np.array_equal(stack.targets, [4.0, 5.0, 3.0])


def test_novelty_rule_of_algorithm_1():
    stack = GramStack("svmax", 2, 5, novelty=0.1)
    assert stack.push(np.zeros(2), 1.0) == -1  # sigma = 0 never enters
    assert stack.push(np.array([1.0, 0.0]), 1.0) == 0
    assert stack.push(np.array([1.05, 0.0]), 1.0) == -1  # not novel, no new rank
    # Not novel either (5 % away) but raises the rank: it enters (line 1, second condition).
    assert stack.push(np.array([1.0, 0.05]), 1.0) == 1
    assert stack.push(np.array([1.0, 0.3]), 1.0) == 2  # novel
    assert np.allclose(stack.gram, stack.columns @ stack.columns.T)
    assert np.allclose(stack.cvec, stack.columns @ stack.targets)


def test_exponential_history_is_the_discounted_sum():
    rng = np.random.default_rng(3)
    sig, y = rng.normal(size=(400, 2)), rng.normal(size=400)
    lam = 0.99
    fast = GramStack("exponential", 2, 2, novelty=0.05, forgetting=lam)
    slow = ReferenceStack("exponential", 2, 2, novelty=0.05, forgetting=lam)
    cols, _ = fast.push_many(sig, y)
    for s_, y_ in zip(sig, y, strict=True):
        slow.push(s_, y_)
    w = lam ** np.arange(399, -1, -1)  # every sample enters, the oldest weighs lam^399
    assert np.all(cols == 0)
    assert np.allclose(fast.gram, (sig * w[:, None]).T @ sig, rtol=1e-12)
    assert np.allclose(fast.cvec, (sig * w[:, None]).T @ y, rtol=1e-12)
    assert np.allclose(slow.gram, fast.gram, rtol=1e-12)
    assert np.isclose(fast.min_singular_value(), slow.min_singular_value(), rtol=1e-9)


@pytest.mark.parametrize("kind", ["svmax", "svmax-reset", "fifo"])
def test_fast_stack_matches_reference_on_a_real_regression_stream(kind):
    # Smooth, strongly correlated sigma from the paper's Sec. 4.2 (impulse at 50 ms, change at
    # 300 ms): the stream the estimator actually sees, not just random points.
    from estimator import regression_for
    from highrate.paper import case_4_2

    case = case_4_2()
    sim = case.simulate()
    reg = regression_for(case.nominal, case.settings.unknown)
    rows = np.r_[1270:3400, 7670:8400]
    sigma, kappa = reg.basis(sim.x[rows], sim.v[rows])
    y = sim.a[rows] - kappa
    fast = GramStack(kind, 2, 30, novelty=0.05)
    slow = ReferenceStack(kind, 2, 30, novelty=0.05)
    cols_fast, _ = fast.push_many(sigma, y)
    cols_slow = np.array([slow.push(s, yy) for s, yy in zip(sigma, y, strict=True)])
    assert np.array_equal(cols_fast, cols_slow)
    assert np.sum(cols_fast >= 0) > 40
