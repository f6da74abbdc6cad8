"""The fit's frequency-parameter variance against the scatter of many independent runs.

A single-DOF oscillator in stationary random vibration gives exact states and an equation
error that is the force itself (plus, in one case, a tone the model does not explain); the
variance the estimator reports for theta_k must match the spread of theta_k over independent
seeds, with the forgetting history and with RLS.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import estimator.kernels as K
from estimator import Estimator, EstimatorSettings
from estimator.presets import settings_from_layers
from reduction.model import ReducedModel

FS = 2000.0
F0 = 30.0
W0 = 2 * math.pi * F0
ZETA = 0.01
NOMINAL = ReducedModel(k_n_m=W0**2, m_kg=1.0, c_ns_m=2 * ZETA * W0)
SAMPLES = 4000
SEEDS = 160


def _random_vibration(seed: int, correlation: float, tone: float = 0.0, loud_start: int = 0,
                      start_gain: float = 10.0, start_correlation: float = 0.8
                      ) -> tuple[np.ndarray, ...]:
    """Exact (a, v, x) of x'' + 2 zeta w0 x' + w0^2 x = f, f an AR(1) force of unit variance
    whose successive samples correlate by `correlation` (0: white), integrated exactly per
    sample with the force held (zero-order hold); `tone` adds a sinusoid of that amplitude at
    3 f0 to the measured acceleration (outside the model, away from the mode). With
    `loud_start` the force's first that many samples are `start_gain` times as strong and
    correlated by `start_correlation` (an event of another kind, such as a move, before a
    dwell); the first 2000 samples are dropped as the response's warm-up, so the estimator sees
    loud_start - 2000 of them."""
    rng = np.random.default_rng(seed)
    white = rng.standard_normal(loud_start + SAMPLES + 2000)
    force = np.empty_like(white)
    acc = 0.0
    for n, w in enumerate(white):
        r = start_correlation if n < loud_start else correlation
        acc = r * acc + math.sqrt(1.0 - r**2) * w
        force[n] = start_gain * acc if n < loud_start else acc
    a_mat = np.array([[0.0, 1.0], [-W0**2, -2 * ZETA * W0]])
    from scipy.linalg import expm

    dt = 1.0 / FS
    big = np.zeros((3, 3))
    big[:2, :2] = a_mat * dt
    big[1, 2] = dt
    phi = expm(big)
    step, gain = phi[:2, :2], phi[:2, 2]
    z = np.zeros(2)
    xs = np.empty(force.size)
    vs = np.empty(force.size)
    for n, f in enumerate(force):
        xs[n], vs[n] = z
        z = step @ z + gain * f
    acc_out = -W0**2 * xs - 2 * ZETA * W0 * vs + force
    t = np.arange(force.size) / FS
    acc_out += tone * np.sin(3 * W0 * t + rng.uniform(0, 2 * math.pi))
    keep = slice(2000, None)  # the response has reached its stationary level
    return acc_out[keep], vs[keep], xs[keep]


def _settings(parameters: int) -> EstimatorSettings:
    if parameters == 1:
        return EstimatorSettings().resolved(F0)
    return settings_from_layers([({"unknown": ["stiffness", "damping"],
                                   "initial_theta": [1.0, 1.0], "theta_min": [0.0, 0.0],
                                   "theta_max": [10.0, 100.0]}, None)]).resolved(F0)


def _spread_and_reported(method: str, correlation: float, tone: float, parameters: int = 1,
                         loud_start: int = 0, samples: int | None = None,
                         start_gain: float = 10.0, move_at: int | None = None,
                         seeds: int = SEEDS) -> tuple[float, float]:
    """(standard deviation of theta_k over the seeds, root mean reported variance), at the end
    of the recording or after its first `samples`; `move_at` flags a move over the 20 samples
    before that sample of the estimator's.

    The estimator is told the error's correlation (its long-run factor (1 + r) / (1 - r)), as
    the conditioner tells it the band's, so that its change test sees no move in the force.
    """
    settings = _settings(parameters)
    kappa = (1 + correlation) / (1 - correlation)
    finals, variances = [], []
    for seed in range(seeds):
        est = Estimator(settings, NOMINAL, 1.0 / FS, method=method, residual_correlation=kappa)
        a, v, x = (signal[:samples] for signal in _random_vibration(
            seed, correlation, tone, loud_start, start_gain))
        moving = np.zeros(a.size, dtype=np.uint8)
        if move_at is not None:
            moving[move_at - 20:move_at] = 1
        out = est.run(a, v, x, moving=moving)
        finals.append(out.theta[-1, 0])
        variances.append(out.frequency_variance[-1])
    return float(np.std(finals, ddof=1)), float(np.sqrt(np.mean(variances)))


@pytest.mark.parametrize(("method", "correlation", "tone", "parameters"), [
    ("cl", 0.0, 0.0, 1), ("rls", 0.0, 0.0, 1), ("cl", 0.8, 0.0, 1), ("cl", 0.0, 0.0, 2),
    ("cl", 0.0, 3.0, 1),
])
def test_reported_sigma_matches_the_scatter_over_seeds(method, correlation, tone, parameters):
    # 160 seeds give the spread to about 6 % (1 sigma); the reported sigma lies within
    # 0.85-1.2 of it. A variance that counts the history's weights once instead of squared
    # (sigma about 1.4 times too large here), that counts the tone's power as noise at the
    # mode (about 2 times), or that takes the tone's share from the one-period window alone
    # (1.6 times) falls outside.
    spread, reported = _spread_and_reported(method, correlation, tone, parameters)
    assert 0.85 < reported / spread < 1.2, (spread, reported)


@pytest.mark.parametrize("rate", [1.0, 0.5, 0.03, 0.002])
def test_the_cascade_s_squared_weights_sum_as_in_closed_form(rate):
    # the impulse response of two one-pole means in cascade, summed numerically
    n = int(40 / rate) + 2
    first = rate * (1.0 - rate) ** np.arange(n)
    weights = np.convolve(first, first)[:n]
    assert K.cascade_squared_weights(rate) == pytest.approx(np.sum(weights**2), rel=1e-9)


def test_the_squared_weights_of_a_steady_memory_sum_to_one_over_one_plus_lambda():
    # G2_kk / G_kk = sum lambda^(2j) / sum lambda^j = 1 / (1 + lambda) for a steady regressor
    # (a sinusoid of constant amplitude, many periods in the memory, for ten memories)
    est = Estimator(EstimatorSettings().resolved(F0), NOMINAL, 1.0 / FS)
    t = np.arange(10_000) / FS
    x = np.sin(W0 * t)
    est.run(-W0**2 * x, W0 * np.cos(W0 * t), x)
    floats, mats = est.arrays[1], est.arrays[3]
    lam = floats[K.T_LAM]
    assert floats[K.T_G2] / mats[K.M_G][0, 0] == pytest.approx(1.0 / (1.0 + lam), rel=0.01)


def test_a_loud_start_of_another_kind_does_not_set_the_variance_of_the_quiet_end():
    # The estimator sees 1000 samples of a force 10 times as strong and correlated (0.8),
    # then 6000 samples of white force: at the end the fit has forgotten the loud start, and
    # so must the score's running means. Weighed by level, the loud start would still hold
    # most of their weight (its u^2 is 10^4 times larger), and its correlation would make
    # sigma about 2.6 times the scatter.
    spread, reported = _spread_and_reported("cl", 0.0, 0.0, loud_start=3000)
    assert 0.85 < reported / spread < 1.2, (spread, reported)


def test_a_history_the_fit_forgot_at_a_move_does_not_set_the_variance_after_it():
    # 1000 samples of a force as strong as the rest but correlated (0.8), a flagged move, then
    # 600 samples of white force: the fit's memory restarts at the move, and the score's slow
    # means must forget what the fit forgot. Over the longest memory they would still hold the
    # correlated stretch, and sigma would be about 1.6 times the scatter. The final theta is
    # heavy-tailed here (the ratio over 160 seeds scatters by about 0.08), so 320 seeds.
    spread, reported = _spread_and_reported("cl", 0.0, 0.0, loud_start=3000, start_gain=1.0,
                                            move_at=1000, samples=1600, seeds=320)
    assert 0.85 < reported / spread < 1.2, (spread, reported)


def test_the_variance_is_honest_from_its_first_memories_on():
    # 1000 samples (a little over one longest memory): the score's running means have just
    # gathered their weight, and the level the score is divided by must be bias-corrected
    # from its start at zero as they are (uncorrected, the first samples' scores are about
    # 1 / alpha and sigma comes out 0.6 of the scatter here)
    spread, reported = _spread_and_reported("cl", 0.0, 0.0, samples=1000)
    assert 0.8 < reported / spread < 1.2, (spread, reported)
