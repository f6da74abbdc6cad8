"""A slow, literal pure-numpy estimator: one Python step per sample, an SVD per stack candidate.

It follows the same equations and discretisation as the compiled kernel
(`estimator.kernels.run_kernel`) but is written for reading, not speed: the history stack is
`estimator.stacks.ReferenceStack` (Algorithm 1 of Hong et al. 2021 with an SVD per candidate,
after Chowdhary & Johnson 2011), the semi-implicit CL step uses ``numpy.linalg.solve``. It exists
to test the kernel against and to measure what compiling buys (``bench/bench_estimator.py``).
"""

from __future__ import annotations

import numpy as np

from estimator.core import method_spec
from estimator.kernels import MOVE_END_FACTOR
from estimator.observer import pb_vector
from estimator.regression import regression_for
from estimator.settings import MEMORY_GROWTH, EstimatorSettings
from estimator.stacks import ReferenceStack
from reduction.model import ReducedModel


def reference_estimate(a: np.ndarray, v: np.ndarray, x: np.ndarray, dt: float,
                       settings: EstimatorSettings, nominal: ReducedModel,
                       method: str = "cl") -> tuple[np.ndarray, np.ndarray]:
    """Run the estimator sample by sample in Python; return (theta N x P, svmin N).

    MRAS methods only (``cl``, ``cl-svmax``, ``cl-forget``, ``cl-reset``, ``cl-exp``, ``no-cl``);
    see
    `estimator.kernels.run_kernel` for the equations.
    """
    spec = method_spec(method)
    if spec.rls:
        raise ValueError("the reference implementation covers the MRAS methods only")
    if settings.history.memory_s is None or settings.history.move_memory_s is None:
        settings = settings.resolved(nominal.frequency_hz)
    reg = regression_for(nominal, settings.unknown)
    p = settings.n_parameters
    h = settings.history
    m = settings.mras
    cl = m.cl_gain if spec.concurrent_learning else 0.0
    stack = None
    # the forgetting history's memory: from the restart memory (MOVE_END_FACTOR times the move
    # memory), growing by MEMORY_GROWTH samples per sample up to the longest. Move flags and
    # the change test are outside this reference (no flags here; `move_change` must be 0).
    if h.move_change:
        raise ValueError("the reference implementation has no change test: move_change must be 0")
    longest = max(h.memory_s / dt, 2.0)
    memory = min(MOVE_END_FACTOR * min(max(h.move_memory_s / dt, 2.0), longest), longest)
    if cl > 0.0:
        stack = ReferenceStack(spec.stack or h.kind, p, h.size, h.novelty, h.reset_threshold,
                               h.reset_samples)
    gamma = np.asarray(m.learning_rate, dtype=float)
    gain = np.asarray(m.observer_gain, dtype=float)
    pb = pb_vector(m.observer_gain, m.lyapunov_q)
    lo = np.asarray(settings.theta_min, dtype=float)
    hi = np.asarray(settings.theta_max, dtype=float)
    theta = np.array(settings.initial_theta, dtype=float)
    zhat = None
    n = len(a)
    theta_out = np.empty((n, p))
    svmin_out = np.full(n, np.nan)
    for i in range(n):
        memory = min(memory + MEMORY_GROWTH, longest)
        if stack is not None:
            stack.forgetting = 1.0 - 1.0 / memory
        z = np.array([x[i], v[i]], dtype=float)
        if np.all(np.isfinite(z)) and np.isfinite(a[i]):
            if zhat is None:
                zhat = z.copy()
            sigma = reg.bx * z[0] + reg.bv * z[1]
            kappa = reg.kx * z[0] + reg.kv * z[1]
            y = a[i] - kappa
            if stack is not None:
                stack.push(sigma, y)
                g, c = stack.gram, stack.cvec
            else:
                g, c = np.zeros((p, p)), np.zeros(p)
            s = (zhat - z) @ pb  # ztilde^T P b
            # (I + dt gamma Gamma G) theta_next = theta + dt (-Gamma sigma s + gamma Gamma c)
            rhs = theta + dt * gamma * (cl * c - sigma * s)
            m = np.eye(p) + dt * cl * gamma[:, None] * g
            theta_next = np.linalg.solve(m, rhs)
            ghat = theta @ sigma + kappa + gain @ (z - zhat)
            zhat = zhat + dt * np.array([zhat[1], ghat])
            theta = np.clip(theta_next, lo, hi)
        theta_out[i] = theta
        if stack is not None:
            svmin_out[i] = stack.min_singular_value()
    return theta_out, svmin_out
