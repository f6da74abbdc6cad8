"""The estimator: batch (one compiled loop over a whole signal) and online (block by block).

Both paths run the same compiled kernel (`estimator.kernels.run_kernel`) on state arrays kept
in an `Estimator`, so feeding a signal in blocks of any size gives bit-identical results to one
batch call.

Example
-------
>>> est = Estimator(settings, nominal, dt=1 / 25600)           # doctest: +SKIP
>>> theta_block, svmin_block = est.update(a, v, x)             # doctest: +SKIP
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from estimator import kernels as K
from estimator.errors import SettingsError
from estimator.observer import pb_vector
from estimator.regression import Regression, regression_for
from estimator.settings import EstimatorSettings
from reduction.model import ReducedModel


@dataclass(frozen=True)
class MethodSpec:
    """One selectable estimator: how the settings are interpreted.

    Parameters
    ----------
    name
        Registry key.
    description
        One line for ``--help`` and reports.
    rls
        Recursive least squares instead of MRAS.
    stack
        Stack kind forced by the method, or ``None`` to use ``settings.stack``.
    concurrent_learning
        ``False`` switches the CL term off whatever ``settings.cl_gain`` says.
    """

    name: str
    description: str
    rls: bool = False
    stack: str | None = None
    concurrent_learning: bool = True


#: The selectable estimators (``highrate estimate --method NAME``).
METHODS: dict[str, MethodSpec] = {
    spec.name: spec
    for spec in (
        MethodSpec("cl", "MRAS + concurrent learning with the stack named in the settings"),
        MethodSpec("cl-svmax", "MRAS + CL, singular-value maximising stack (paper, Algorithm 1)",
                   stack="svmax"),
        MethodSpec("cl-forget", "MRAS + CL, oldest-first (forgetting) stack", stack="fifo"),
        MethodSpec("no-cl", "MRAS with the instantaneous adaptive law only (Eq. 26)",
                   concurrent_learning=False),
        MethodSpec("rls", "recursive least squares with exponential forgetting (baseline)",
                   rls=True),
    )
}
#: The method used when none is named.
DEFAULT_METHOD = "cl"


def method_spec(name: str) -> MethodSpec:
    """The registry entry for a method name; SettingsError naming the known ones otherwise."""
    try:
        return METHODS[name]
    except KeyError:
        raise SettingsError(
            f"unknown estimator method {name!r} (known: {', '.join(METHODS)})"
        ) from None


@dataclass(frozen=True)
class EstimationResult:
    """Output of one estimator run over a signal of N samples.

    Attributes
    ----------
    theta
        N x P estimates; row n is theta after sample n.
    frequency_hz
        N estimated natural frequencies sqrt(theta_k k0/m0) / (2 pi) (NaN where theta_k <= 0).
    svmin
        N minimum singular values of the history stack (0 while it has fewer than P points;
        NaN for methods without a stack).
    skipped
        Number of samples skipped because a value was not finite.
    settings, method, nominal, dt_s
        What produced it.
    wall_s
        Wall-clock time of the run (compile time excluded when the kernel was cached).
    """

    theta: np.ndarray
    frequency_hz: np.ndarray
    svmin: np.ndarray
    skipped: int
    settings: EstimatorSettings
    method: str
    nominal: ReducedModel
    dt_s: float
    wall_s: float = 0.0
    parameters: tuple[str, ...] = field(default=())

    @property
    def time_s(self) -> np.ndarray:
        """Sample times n dt (s), from the first sample of the run."""
        return np.arange(self.theta.shape[0]) * self.dt_s

    @property
    def samples(self) -> int:
        """N, the number of samples processed (skipped ones included)."""
        return int(self.theta.shape[0])


_STATE_KEYS = ("theta", "istate", "fstate", "h", "yv", "g", "cv", "cov")


class Estimator:
    """Online estimator with its state; `update` feeds samples, `state_dict` saves the state.

    Parameters
    ----------
    settings
        Estimator settings.
    nominal
        Nominal reduced model (k0, m0, c0): the basis of the regression.
    dt
        Sample period in seconds.
    method
        A key of `METHODS`.

    Notes
    -----
    Measured acceleration a, velocity v and displacement x come in as arrays (or scalars for
    `step`). The paper's numerical cases give exact v and x; real recordings give them from a
    causal conditioner, sample by sample.
    """

    def __init__(self, settings: EstimatorSettings, nominal: ReducedModel, dt: float,
                 method: str = DEFAULT_METHOD) -> None:
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0.0):
            raise SettingsError(f"estimator: sample period dt must be finite and > 0, got {dt!r}")
        self.settings = settings
        self.nominal = nominal
        self.dt = float(dt)
        self.spec = method_spec(method)
        self.method = self.spec.name
        self.regression: Regression = regression_for(nominal, settings.unknown)
        self._icfg, self._fcfg, self._pcfg = _configuration(settings, self.regression, self.dt,
                                                            self.spec)
        p = settings.n_parameters
        j = settings.stack_size
        self._wmat = np.zeros((3, p, p))
        self._wvec = np.zeros((4, p))
        self._shape = {"theta": (p,), "istate": (K.N_ISTATE,), "fstate": (K.N_FSTATE,),
                       "h": (p, j), "yv": (j,), "g": (p, p), "cv": (p,), "cov": (p, p)}
        # One-sample buffers for `step`, so that a call allocates nothing but its result.
        self._a1 = np.zeros(1)
        self._v1 = np.zeros(1)
        self._x1 = np.zeros(1)
        self._t1 = np.zeros((1, p))
        self._s1 = np.zeros(1)
        self.reset()

    # -- state -------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the initial state (initial theta, empty stack, observer not initialised)."""
        s = self.settings
        p = s.n_parameters
        self._theta = np.array(s.initial_theta, dtype=float)
        self._istate = np.zeros(K.N_ISTATE, dtype=np.int64)
        self._fstate = np.zeros(K.N_FSTATE)
        self._h = np.zeros((p, s.stack_size))
        self._yv = np.zeros(s.stack_size)
        self._g = np.zeros((p, p))
        self._cv = np.zeros(p)
        self._cov = np.eye(p) * s.rls_initial_covariance

    def state_dict(self) -> dict[str, np.ndarray]:
        """A copy of the complete state as a dict of arrays (HDF5/npz ready)."""
        return {key: getattr(self, "_" + key).copy() for key in _STATE_KEYS}

    def load_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore a state saved by `state_dict` (of an estimator with the same settings)."""
        for key in _STATE_KEYS:
            if key not in state:
                raise ValueError(f"estimator state: missing array {key!r}")
            value = np.asarray(state[key])
            if value.shape != self._shape[key]:
                raise ValueError(f"estimator state: {key} has shape {value.shape}, "
                                 f"expected {self._shape[key]} for these settings")
        for key in _STATE_KEYS:
            dtype = np.int64 if key == "istate" else np.float64
            setattr(self, "_" + key, np.array(state[key], dtype=dtype, copy=True))

    @property
    def theta(self) -> np.ndarray:
        """The current estimate (a copy)."""
        return self._theta.copy()

    @property
    def skipped(self) -> int:
        """Non-finite samples skipped so far."""
        return int(self._istate[K.S_SKIPPED])

    @property
    def stack_count(self) -> int:
        """Points currently stored in the history stack."""
        return int(self._istate[K.S_COUNT])

    # -- feeding samples -----------------------------------------------------------------------
    def update(self, a: np.ndarray, v: np.ndarray, x: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """Process a block of samples; return (theta N x P, svmin N) for the block.

        Parameters
        ----------
        a, v, x
            Measured acceleration (m/s^2), velocity (m/s) and displacement (m), same length.
        """
        a, v, x = _signals(a, v, x)
        n = a.shape[0]
        theta_out = np.empty((n, self._theta.shape[0]))
        svmin_out = np.empty(n)
        self._run(a, v, x, theta_out, svmin_out)
        return theta_out, svmin_out

    def step(self, a: float, v: float, x: float) -> np.ndarray:
        """Process one sample; return theta after it (a copy)."""
        self._a1[0] = a
        self._v1[0] = v
        self._x1[0] = x
        self._run(self._a1, self._v1, self._x1, self._t1, self._s1)
        return self._t1[0].copy()

    def _run(self, a, v, x, theta_out, svmin_out) -> None:
        K.run_kernel(a, v, x, self._icfg, self._fcfg, self._pcfg, self._theta, self._istate,
                     self._fstate, self._h, self._yv, self._g, self._cv, self._cov,
                     self._wmat, self._wvec, theta_out, svmin_out)

    def frequency_hz(self, theta: np.ndarray) -> np.ndarray:
        """Natural frequency for estimates theta (... x P); see `Regression.frequency_hz`."""
        return self.regression.frequency_hz(theta)


def _signals(a, v, x) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # One dtype and layout, so that the kernel is compiled (and cached) once.
    arrays = tuple(np.ascontiguousarray(np.asarray(s, dtype=np.float64).reshape(-1))
                   for s in (a, v, x))
    if not arrays[0].shape == arrays[1].shape == arrays[2].shape:
        raise ValueError(f"a, v, x must have the same length, got "
                         f"{[s.shape[0] for s in arrays]}")
    return arrays  # type: ignore[return-value]


def _configuration(settings: EstimatorSettings, reg: Regression, dt: float, spec: MethodSpec
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pack settings into the kernel's configuration arrays (layouts in `estimator.kernels`)."""
    p = settings.n_parameters
    cl = settings.cl_gain if spec.concurrent_learning else 0.0
    stack = spec.stack or settings.stack
    kind = K.STACK_CODES[stack] if cl > 0.0 else K.STACK_NONE
    icfg = np.zeros(K.N_ICFG, dtype=np.int64)
    icfg[K.I_METHOD] = K.METHOD_RLS if spec.rls else K.METHOD_MRAS
    icfg[K.I_STACK] = kind
    fcfg = np.zeros(K.N_FCFG)
    fcfg[K.F_DT] = dt
    fcfg[K.F_CL] = cl
    fcfg[K.F_EPS] = settings.novelty
    fcfg[K.F_KX] = reg.kx
    fcfg[K.F_KV] = reg.kv
    fcfg[K.F_L0], fcfg[K.F_L1] = settings.observer_gain
    if not spec.rls:
        fcfg[K.F_PB0], fcfg[K.F_PB1] = pb_vector(settings.observer_gain, settings.lyapunov_q)
    fcfg[K.F_RLS_LAMBDA] = settings.rls_forgetting
    # The covariance may refill by forgetting, but never beyond its initial size (no wind-up
    # during quiet stretches without excitation).
    fcfg[K.F_RLS_PMAX] = settings.rls_initial_covariance * p
    pcfg = np.zeros((K.N_PCFG, p))
    pcfg[K.R_BX] = reg.bx
    pcfg[K.R_BV] = reg.bv
    pcfg[K.R_GAMMA] = settings.learning_rate
    pcfg[K.R_LO] = settings.theta_min
    pcfg[K.R_HI] = settings.theta_max
    return icfg, fcfg, pcfg


def estimate(a: np.ndarray, v: np.ndarray, x: np.ndarray, dt: float,
             settings: EstimatorSettings, nominal: ReducedModel,
             method: str = DEFAULT_METHOD) -> EstimationResult:
    """Run an estimator over whole signals in one compiled loop.

    Parameters
    ----------
    a, v, x
        Measured acceleration (m/s^2), velocity (m/s) and displacement (m), same length N.
    dt
        Sample period (s).
    settings
        Estimator settings.
    nominal
        Nominal reduced model (k0, m0, c0).
    method
        A key of `METHODS` (default `DEFAULT_METHOD`).

    Returns
    -------
    EstimationResult
    """
    est = Estimator(settings, nominal, dt, method)
    start = time.perf_counter()
    theta, svmin = est.update(a, v, x)
    wall = time.perf_counter() - start
    return EstimationResult(theta=theta, frequency_hz=est.frequency_hz(theta), svmin=svmin,
                            skipped=est.skipped, settings=settings, method=est.method,
                            nominal=nominal, dt_s=est.dt, wall_s=wall,
                            parameters=tuple(settings.unknown))


def run_method(name: str, a: np.ndarray, v: np.ndarray, x: np.ndarray, dt: float,
               settings: EstimatorSettings, nominal: ReducedModel) -> EstimationResult:
    """`estimate` with the method named first (for registries and command lines)."""
    return estimate(a, v, x, dt, settings, nominal, method=name)
