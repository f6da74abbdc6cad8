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
        MethodSpec("cl-reset", "MRAS + CL, SV-max stack emptied when new data stop fitting it",
                   stack="svmax-reset"),
        MethodSpec("cl-exp", "MRAS + CL, exponentially forgetting history (memory_s)",
                   stack="exponential"),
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

    def attributes(self) -> dict[str, object]:
        """Flat, HDF5-attribute-ready description of the run (settings as a JSON string)."""
        import json

        settings = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                    for k, v in self.settings.to_dict().items()}
        for key in ("theta_min", "theta_max"):
            settings[key] = [None if not math.isfinite(v) else v for v in settings[key]]
        return {
            "method": self.method,
            "parameters": json.dumps(list(self.parameters)),
            "estimator_settings": json.dumps(settings),
            "nominal_k_n_m": self.nominal.k_n_m,
            "nominal_m_kg": self.nominal.m_kg,
            "nominal_c_ns_m": self.nominal.c_ns_m,
            "dt_s": self.dt_s,
            "skipped": self.skipped,
        }


# Named pieces of the state (views into the kernel's arrays), saved by `Estimator.state_dict`.
_STATE_KEYS = ("theta", "cvec", "gram", "covariance", "stack", "ints", "floats")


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
        try:
            dt_value = float(dt)
        except (TypeError, ValueError):
            dt_value = math.nan
        if not (math.isfinite(dt_value) and dt_value > 0.0):
            raise SettingsError(f"estimator: sample period dt must be finite and > 0, got {dt!r}")
        self.settings = settings
        self.nominal = nominal
        self.dt = dt_value
        self.spec = method_spec(method)
        self.method = self.spec.name
        self.regression: Regression = regression_for(nominal, settings.unknown)
        p = settings.n_parameters
        self._p = p
        self._ints = np.zeros(K.N_INTS, dtype=np.int64)
        self._floats = np.zeros(K.N_FLOATS)
        self._vecs = np.zeros((K.N_VECS, p))
        self._mats = np.zeros((K.N_MATS, p, p))
        self._hy = np.zeros((p + 1, settings.stack_size))
        _configure(self._ints, self._floats, self._vecs, settings, self.regression, self.dt,
                   self.spec)
        # Named views of the state (writing into them writes the kernel's arrays).
        self._views = {
            "theta": self._vecs[K.V_THETA], "cvec": self._vecs[K.V_CV],
            "gram": self._mats[K.M_G], "covariance": self._mats[K.M_COV], "stack": self._hy,
            "ints": self._ints[K.INT_STATE], "floats": self._floats[K.FLOAT_STATE],
        }
        # One-sample buffers for `step`, so that a call allocates nothing but its result.
        self._a1 = np.zeros(1)
        self._v1 = np.zeros(1)
        self._x1 = np.zeros(1)
        self._r1 = np.zeros(1, dtype=np.uint8)
        self._w1 = np.ones(1)
        self._out1 = np.zeros((1, p + 1))
        self.reset()

    # -- state -------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the initial state (initial theta, empty stack, observer not initialised)."""
        s = self.settings
        for view in self._views.values():
            view[...] = 0
        self._views["theta"][:] = s.initial_theta
        self._views["covariance"][:] = np.eye(self._p) * s.rls_initial_covariance
        self._floats[K.T_SINCE] = K.NEVER_RESET

    def state_dict(self) -> dict[str, np.ndarray]:
        """A copy of the complete state as a dict of arrays (HDF5/npz ready).

        Keys: theta, cvec (c), gram (G), covariance (RLS), stack ((P + 1) x J: the stored
        sigma_j in rows 0..P-1, their targets y_j in row P), ints and floats (counters, observer
        state, lambda_min; layouts in `estimator.kernels`), and config_method, config_dt,
        config_model: what gives the state its meaning (checked by `load_state`).
        """
        state = {key: view.copy() for key, view in self._views.items()}
        state.update({key: np.array(value) for key, value in self._meaning().items()})
        return state

    def _meaning(self) -> dict[str, np.ndarray]:
        """What gives the state its meaning: method, stack, time step, the nominal model's terms.

        Gains and thresholds are not in it: a state may go on with other tuning.
        """
        return {
            "config_method": self._ints[[K.I_METHOD, K.I_STACK]],
            "config_dt": self._floats[[K.F_DT]],
            "config_model": np.concatenate([self._floats[[K.F_KX, K.F_KV]],
                                            self._vecs[K.R_BX], self._vecs[K.R_BV]]),
        }

    def load_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore a state saved by `state_dict` of an estimator with the same configuration.

        Raises
        ------
        ValueError
            A missing array, a shape that does not fit these settings, or a state saved by an
            estimator with another method, stack, time step or nominal model (the same numbers
            would mean something else here). Other gains and thresholds are fine: tuning may
            change while the estimate goes on.
        """
        for key, view in self._views.items():
            if key not in state:
                raise ValueError(f"estimator state: missing array {key!r}")
            value = np.asarray(state[key])
            if value.shape != view.shape:
                raise ValueError(f"estimator state: {key} has shape {value.shape}, "
                                 f"expected {view.shape} for these settings")
        what = {"config_method": "method or stack", "config_dt": "time step dt",
                "config_model": "nominal model (k0, m0, c0) or unknowns"}
        for key, mine in self._meaning().items():
            if key in state:  # states saved before this was recorded have none
                theirs = np.asarray(state[key])
                if theirs.shape != mine.shape or not np.array_equal(theirs, mine):
                    raise ValueError(
                        f"estimator state: saved by an estimator with another configuration "
                        f"(its {what[key]} differs): the same numbers would mean something else "
                        "here; load it into one built with the same method, dt and model")
        for key, view in self._views.items():
            view[...] = np.asarray(state[key], dtype=view.dtype)

    @property
    def theta(self) -> np.ndarray:
        """The current estimate (a copy)."""
        return self._views["theta"].copy()

    @property
    def skipped(self) -> int:
        """Non-finite samples skipped so far."""
        return int(self._ints[K.S_SKIPPED])

    @property
    def stack_count(self) -> int:
        """Points currently stored in the history stack."""
        return int(self._ints[K.S_COUNT])

    @property
    def stack_resets(self) -> int:
        """Times the ``svmax-reset`` stack was emptied so far."""
        return int(self._ints[K.S_RESETS])

    # -- feeding samples -----------------------------------------------------------------------
    def update(self, a: np.ndarray, v: np.ndarray, x: np.ndarray,
               reset: np.ndarray | None = None,
               weight: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Process a block of samples; return (theta N x P, svmin N) for the block.

        Parameters
        ----------
        a, v, x
            Measured acceleration (m/s^2), velocity (m/s) and displacement (m), same length.
        reset
            Optional per-sample motion flags (the conditioner's ``motion``): where true, the
            memory restarts (RLS covariance / exponential history) and grows again.
        weight
            Optional per-sample least-squares weights (the conditioner's ``weight``, > 0; NaN
            skips the sample like a NaN signal): the history stack and RLS weigh the equation
            of sample n by weight[n]; the observer is not affected. None: all ones.
        """
        a, v, x = _signals(a, v, x)
        if weight is None:
            weights = np.ones(a.shape[0])
        else:
            weights = np.ascontiguousarray(np.asarray(weight, dtype=np.float64).reshape(-1))
            if weights.shape[0] != a.shape[0]:
                raise ValueError(f"weight must have the length of a ({a.shape[0]}), got "
                                 f"{weights.shape[0]}")
            bad = np.flatnonzero(weights <= 0.0)  # NaN passes: it skips the sample
            if bad.size:
                raise ValueError(f"weight must be > 0; sample {bad[0]} has {weights[bad[0]]!r}")
        if reset is None:
            flags = np.zeros(a.shape[0], dtype=np.uint8)
        else:
            flags = np.ascontiguousarray(np.asarray(reset).reshape(-1) != 0, dtype=np.uint8)
            if flags.shape[0] != a.shape[0]:
                raise ValueError(f"reset must have the length of a ({a.shape[0]}), got "
                                 f"{flags.shape[0]}")
        out = np.empty((a.shape[0], self._p + 1))
        K.run_kernel(a, v, x, flags, weights, self._ints, self._floats, self._vecs, self._mats,
                     self._hy, out)
        return out[:, : self._p].copy(), out[:, self._p].copy()

    def step(self, a: float, v: float, x: float, reset: bool = False,
             weight: float = 1.0) -> np.ndarray:
        """Process one sample (with its least-squares weight); return theta after it (a copy)."""
        self._a1[0] = a
        self._v1[0] = v
        self._x1[0] = x
        self._r1[0] = 1 if reset else 0
        if weight <= 0.0:
            raise ValueError(f"weight must be > 0, got {weight!r}")
        self._w1[0] = weight
        K.run_kernel(self._a1, self._v1, self._x1, self._r1, self._w1, self._ints, self._floats,
                     self._vecs, self._mats, self._hy, self._out1)
        return self._out1[0, : self._p].copy()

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


def _configure(ints: np.ndarray, floats: np.ndarray, vecs: np.ndarray,
               settings: EstimatorSettings, reg: Regression, dt: float, spec: MethodSpec
               ) -> None:
    """Write the settings into the configuration parts of the kernel's arrays."""
    p = settings.n_parameters
    cl = settings.cl_gain if spec.concurrent_learning else 0.0
    stack = spec.stack or settings.stack
    ints[K.I_METHOD] = K.METHOD_RLS if spec.rls else K.METHOD_MRAS
    ints[K.I_STACK] = K.STACK_CODES[stack] if cl > 0.0 and not spec.rls else K.STACK_NONE
    floats[K.F_DT] = dt
    floats[K.F_CL] = cl
    floats[K.F_EPS] = settings.novelty
    floats[K.F_KX] = reg.kx
    floats[K.F_KV] = reg.kv
    floats[K.F_L0], floats[K.F_L1] = settings.observer_gain
    if not spec.rls:
        floats[K.F_PB0], floats[K.F_PB1] = pb_vector(settings.observer_gain,
                                                     settings.lyapunov_q)
    floats[K.F_RLS_LAMBDA] = settings.rls_lambda(dt)
    floats[K.F_RESET_THR] = settings.reset_threshold
    floats[K.F_MEM_LAMBDA] = math.exp(-dt / settings.memory_s)
    ints[K.I_RESET_N] = settings.reset_samples
    # The covariance may refill by forgetting, but never beyond its initial size (no wind-up
    # during quiet stretches without excitation).
    floats[K.F_RLS_PMAX] = settings.rls_initial_covariance * p
    vecs[K.R_BX] = reg.bx
    vecs[K.R_BV] = reg.bv
    vecs[K.R_GAMMA] = settings.learning_rate
    vecs[K.R_LO] = settings.theta_min
    vecs[K.R_HI] = settings.theta_max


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
