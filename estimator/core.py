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
from estimator.settings import MEMORY_GROWTH, EstimatorSettings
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
        MethodSpec("cl", "MRAS + concurrent learning with the history named in the settings"),
        MethodSpec("cl-svmax", "MRAS + CL, singular-value maximising stack (paper, Algorithm 1)",
                   stack="svmax"),
        MethodSpec("cl-forget", "MRAS + CL, oldest-first (forgetting) stack", stack="fifo"),
        MethodSpec("cl-reset", "MRAS + CL, SV-max stack emptied when new data stop fitting it",
                   stack="svmax-reset"),
        MethodSpec("cl-exp", "MRAS + CL, exponentially forgetting history",
                   stack="exponential"),
        MethodSpec("no-cl", "MRAS with the instantaneous adaptive law only (Eq. 26)",
                   concurrent_learning=False),
        MethodSpec("rls", "recursive least squares with exponential forgetting (baseline)",
                   rls=True),
    )
}
#: The method used when none is named.
DEFAULT_METHOD = "cl"
#: Initial covariance of RLS (times the identity): a weak prior on theta's start.
RLS_INITIAL_COVARIANCE = 100.0
#: The change test's short history, in move memories.
CHANGE_TEST_MEMORIES = 4.0
#: How long (in move memories) its disagreement must last to count as a move.
CHANGE_TEST_HOLD = 2.0
#: Its gate in standard deviations of the short fit.
CHANGE_TEST_GATE = 3.0


def method_spec(name: str) -> MethodSpec:
    """The registry entry for a method name.

    Parameters
    ----------
    name : str
        The method's name (a key of `METHODS`).

    Returns
    -------
    MethodSpec
        Its name, description, whether it is RLS and the stack kind it forces.

    Raises
    ------
    SettingsError
        An unknown name (the message lists the known ones).
    """
    try:
        return METHODS[name]
    except KeyError:
        raise SettingsError(
            f"unknown estimator method {name!r} (known: {', '.join(METHODS)})"
        ) from None


@dataclass(frozen=True)
class EstimatorOutput:
    """What the estimator gives for a block of N samples (see `Estimator.run`)."""

    theta: np.ndarray  # N x P
    svmin: np.ndarray
    frequency_variance: np.ndarray
    relative_residual: np.ndarray
    age_samples: np.ndarray
    changed: np.ndarray  # True where the change test found a move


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


class Estimator:
    """Online estimator with its state; `run` (or `update`) feeds samples, `state_dict` saves.

    Parameters
    ----------
    settings
        Estimator settings; their memories must be set (`EstimatorSettings.resolved`) when the
        method forgets (``exponential`` history or RLS).
    nominal
        Nominal reduced model (k0, m0, c0): the basis of the regression.
    dt
        Sample period in seconds.
    method
        A key of `METHODS`.
    residual_correlation
        Samples per independent residual (1 for exact states; for band-limited signals the
        conditioner's `residual_correlation_samples`): the variance of theta scales with it.

    Notes
    -----
    Measured acceleration a, velocity v and displacement x come in as arrays (or scalars for
    `step`). The paper's numerical cases give exact v and x; real recordings give them from a
    causal conditioner, sample by sample, with move flags and least-squares weights.

    Examples
    --------
    >>> from reduction.model import ReducedModel
    >>> est = Estimator(EstimatorSettings().resolved(30.0), ReducedModel(3.6e4, 1.0, 1.0),
    ...                 dt=1 / 5000)
    >>> t = np.arange(2000) / 5000
    >>> w = 2 * np.pi * 31.0
    >>> out = est.run(-w**2 * np.sin(w * t), w * np.cos(w * t), np.sin(w * t))
    >>> round(float(est.frequency_hz(out.theta[-1:])[0]), 2)
    31.0
    """

    def __init__(self, settings: EstimatorSettings, nominal: ReducedModel, dt: float,
                 method: str = DEFAULT_METHOD, residual_correlation: float = 1.0) -> None:
        try:
            dt_value = float(dt)
        except (TypeError, ValueError):
            dt_value = math.nan
        if not (math.isfinite(dt_value) and dt_value > 0.0):
            raise SettingsError(f"estimator: sample period dt must be finite and > 0, got {dt!r}")
        if not (math.isfinite(residual_correlation) and residual_correlation >= 1.0):
            raise SettingsError(f"estimator: residual correlation must be >= 1 sample, got "
                                f"{residual_correlation!r}")
        if settings.history.memory_s is None or settings.history.move_memory_s is None:
            # no rig to derive them from: the nominal frequency stands for the lowest one
            settings = settings.resolved(nominal.frequency_hz)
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
        self._hy = np.zeros((p + 1, settings.history.size))
        _configure(self._ints, self._floats, self._vecs, settings, self.regression, self.dt,
                   self.spec, residual_correlation)
        self._bind()
        self._a1 = np.zeros(1)
        self._v1 = np.zeros(1)
        self._x1 = np.zeros(1)
        self._r1 = np.zeros(1, dtype=np.uint8)
        self._w1 = np.ones(1)
        self._out1 = np.zeros((1, p + K.N_OUT_EXTRA))
        self.reset()

    def _bind(self) -> None:
        """Named views of the state (writing into them writes the kernel's arrays)."""
        self._views = {
            "theta": self._vecs[K.V_THETA], "cvec": self._vecs[K.V_CV],
            "gram": self._mats[K.M_G], "covariance": self._mats[K.M_COV], "stack": self._hy,
            "ints": self._ints[K.INT_STATE], "floats": self._floats[K.FLOAT_STATE],
            "test_gram": self._mats[K.M_GT], "test_cvec": self._vecs[K.V_CT],
        }
        self.arrays = (self._ints, self._floats, self._vecs, self._mats, self._hy)

    def hold_arrays_in(self, ints: np.ndarray, floats: np.ndarray, vecs: np.ndarray,
                       mats: np.ndarray, hy: np.ndarray) -> None:
        """Keep the configuration and state in the given arrays from now on (copied there).

        The arrays must have the shapes and dtypes of `arrays`; `estimator.chain.Chain` passes
        views of one buffer, so that one compiled call per sample needs few arguments.
        """
        for mine, theirs in zip(self.arrays, (ints, floats, vecs, mats, hy), strict=True):
            if theirs.shape != mine.shape or theirs.dtype != mine.dtype:
                raise ValueError(f"estimator arrays: expected {mine.dtype} {mine.shape}, got "
                                 f"{theirs.dtype} {theirs.shape}")
            theirs[...] = mine
        self._ints, self._floats, self._vecs, self._mats, self._hy = ints, floats, vecs, mats, hy
        self._bind()

    @property
    def output_width(self) -> int:
        """Columns of the kernel's output per sample: theta (P), then `K.N_OUT_EXTRA`."""
        return self._p + K.N_OUT_EXTRA

    # -- state -------------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the initial state (initial theta, empty history, observer not initialised)."""
        s = self.settings
        for view in self._views.values():
            view[...] = 0
        self._views["theta"][:] = s.initial_theta
        self._views["covariance"][:] = np.eye(self._p) * RLS_INITIAL_COVARIANCE
        # the memory starts as after a move: it grows from the restart memory
        self._floats[K.T_MEM] = K.restart_memory(self._floats)
        self._floats[K.T_LAM] = 1.0 - 1.0 / self._floats[K.T_MEM]

    def state_dict(self) -> dict[str, np.ndarray]:
        """A copy of the complete state as a dict of arrays (HDF5/npz ready).

        Keys: theta, cvec (c), gram (G), covariance (RLS), stack ((P + 1) x J: the stored
        sigma_j in rows 0..P-1, their targets y_j in row P), ints and floats (counters, observer
        state, memory, statistics; layouts in `estimator.kernels`), and config_method,
        config_dt, config_model: what gives the state its meaning (checked by `load_state`).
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
        for key in (*self._views, *self._meaning()):
            if key not in state:
                raise ValueError(f"estimator state: missing array {key!r}")
        for key, view in self._views.items():
            value = np.asarray(state[key])
            if value.shape != view.shape:
                raise ValueError(f"estimator state: {key} has shape {value.shape}, "
                                 f"expected {view.shape} for these settings")
        what = {"config_method": "method or stack", "config_dt": "time step dt",
                "config_model": "nominal model (k0, m0, c0) or unknowns"}
        for key, mine in self._meaning().items():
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
    def changes_found(self) -> int:
        """Moves the change test has found so far (where no move was flagged)."""
        return int(self._ints[K.S_CHANGES])

    @property
    def stack_resets(self) -> int:
        """Times the ``svmax-reset`` stack was emptied so far."""
        return int(self._ints[K.S_RESETS])

    @property
    def memory_samples(self) -> float:
        """The forgetting history's current memory (samples)."""
        return float(self._floats[K.T_MEM])

    # -- feeding samples -----------------------------------------------------------------------
    def run(self, a: np.ndarray, v: np.ndarray, x: np.ndarray,
            moving: np.ndarray | None = None,
            weight: np.ndarray | None = None) -> EstimatorOutput:
        """Process a block of samples; return theta and the fit's statistics for the block.

        Parameters
        ----------
        a, v, x
            Measured acceleration (m/s^2), velocity (m/s) and displacement (m), same length.
        moving
            Optional per-sample move flags (the conditioner's ``motion``): while true the
            forgetting history's memory is the short move memory; it grows again after.
        weight
            Optional per-sample least-squares weights (the conditioner's ``weight``, > 0; NaN
            skips the sample like a NaN signal): the history and RLS weigh the equation of
            sample n by weight[n]; the observer is not affected. None: all ones.
        """
        a, v, x = _signals(a, v, x)
        n = a.shape[0]
        if weight is None:
            weights = np.ones(n)
        else:
            weights = np.ascontiguousarray(np.asarray(weight, dtype=np.float64).reshape(-1))
            if weights.shape[0] != n:
                raise ValueError(f"weight must have the length of a ({n}), got "
                                 f"{weights.shape[0]}")
            bad = np.flatnonzero(weights <= 0.0)  # NaN passes: it skips the sample
            if bad.size:
                raise ValueError(f"weight must be > 0; sample {bad[0]} has {weights[bad[0]]!r}")
        if moving is None:
            flags = np.zeros(n, dtype=np.uint8)
        else:
            flags = np.ascontiguousarray(np.asarray(moving).reshape(-1) != 0, dtype=np.uint8)
            if flags.shape[0] != n:
                raise ValueError(f"moving must have the length of a ({n}), got "
                                 f"{flags.shape[0]}")
        out = np.empty((n, self.output_width))
        K.run_kernel(a, v, x, flags, weights, *self.arrays, out)
        p = self._p
        return EstimatorOutput(theta=out[:, :p].copy(), svmin=out[:, p + K.OUT_SVMIN].copy(),
                               frequency_variance=out[:, p + K.OUT_VAR].copy(),
                               relative_residual=out[:, p + K.OUT_REL].copy(),
                               age_samples=out[:, p + K.OUT_AGE].copy(),
                               changed=out[:, p + K.OUT_CHANGE] > 0.5)

    def update(self, a: np.ndarray, v: np.ndarray, x: np.ndarray,
               moving: np.ndarray | None = None,
               weight: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """`run`, returning (theta N x P, svmin N) only."""
        out = self.run(a, v, x, moving, weight)
        return out.theta, out.svmin

    def step(self, a: float, v: float, x: float, moving: bool = False,
             weight: float = 1.0) -> np.ndarray:
        """Process one sample (with its move flag and weight); return theta after it (a copy)."""
        self._a1[0] = a
        self._v1[0] = v
        self._x1[0] = x
        self._r1[0] = 1 if moving else 0
        if weight <= 0.0:
            raise ValueError(f"weight must be > 0, got {weight!r}")
        self._w1[0] = weight
        K.run_kernel(self._a1, self._v1, self._x1, self._r1, self._w1, *self.arrays, self._out1)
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
               settings: EstimatorSettings, reg: Regression, dt: float, spec: MethodSpec,
               residual_correlation: float) -> None:
    """Write the settings into the configuration parts of the kernel's arrays."""
    p = settings.n_parameters
    m = settings.mras
    h = settings.history
    cl = m.cl_gain if spec.concurrent_learning else 0.0
    stack = spec.stack or h.kind
    forgets = spec.rls or (cl > 0.0 and stack == "exponential")
    if forgets and (h.memory_s is None or h.move_memory_s is None):
        raise SettingsError("estimator: the memories of the forgetting history are not set "
                            "(EstimatorSettings.resolved derives them from the rig)")
    ints[K.I_METHOD] = K.METHOD_RLS if spec.rls else K.METHOD_MRAS
    ints[K.I_STACK] = K.STACK_CODES[stack] if cl > 0.0 and not spec.rls else K.STACK_NONE
    ints[K.I_FREQ] = settings.unknown.index("stiffness") if "stiffness" in settings.unknown \
        else -1
    floats[K.F_DT] = dt
    floats[K.F_CL] = cl
    floats[K.F_EPS] = h.novelty
    floats[K.F_KX] = reg.kx
    floats[K.F_KV] = reg.kv
    floats[K.F_L0], floats[K.F_L1] = m.observer_gain
    if not spec.rls:
        floats[K.F_PB0], floats[K.F_PB1] = pb_vector(m.observer_gain, m.lyapunov_q)
    floats[K.F_RESET_THR] = h.reset_threshold
    ints[K.I_RESET_N] = h.reset_samples
    if h.memory_s is not None and h.move_memory_s is not None:
        floats[K.F_L_MAX] = max(h.memory_s / dt, 2.0)
        floats[K.F_L_MOVE] = min(max(h.move_memory_s / dt, 2.0), floats[K.F_L_MAX])
    else:
        floats[K.F_L_MAX] = floats[K.F_L_MOVE] = 2.0  # not used: no forgetting history
    floats[K.F_GROW] = MEMORY_GROWTH
    floats[K.F_KAPPA] = residual_correlation
    # the memory a fit restarts from at a move's end (half a period of the lowest first mode,
    # as derived) sets the time scales of the fit's statistics and of the change test
    restart = K.restart_memory(floats)
    # the residual's running mean square over twice the restart memory (a period)
    floats[K.F_ALPHA_RES] = 1.0 - math.exp(-1.0 / (2.0 * restart))
    floats[K.F_PEAK_DECAY] = math.exp(-dt / K.PEAK_MEMORY_S)
    # the change test: a short history over four restart memories (two periods of the lowest
    # first mode as derived), a disagreement held for two (one period), at 3 sigma
    floats[K.F_LAM_TEST] = 1.0 - 1.0 / (CHANGE_TEST_MEMORIES * restart)
    floats[K.F_CHANGE] = h.move_change if h.move_change is not None else 0.0
    floats[K.F_CHANGE_GATE] = CHANGE_TEST_GATE
    ints[K.I_CHANGE_HOLD] = max(1, round(CHANGE_TEST_HOLD * restart))
    # The covariance may refill by forgetting, but never beyond its initial size (no wind-up
    # during quiet stretches without excitation).
    floats[K.F_RLS_PMAX] = RLS_INITIAL_COVARIANCE * p
    vecs[K.R_BX] = reg.bx
    vecs[K.R_BV] = reg.bv
    vecs[K.R_GAMMA] = m.learning_rate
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
    settings = est.settings
    start = time.perf_counter()
    theta, svmin = est.update(a, v, x)
    wall = time.perf_counter() - start
    return EstimationResult(theta=theta, frequency_hz=est.frequency_hz(theta), svmin=svmin,
                            skipped=est.skipped, settings=settings, method=est.method,
                            nominal=nominal, dt_s=est.dt, wall_s=wall,
                            parameters=tuple(settings.unknown))


def run_method(name: str, a: np.ndarray, v: np.ndarray, x: np.ndarray, dt: float,
               settings: EstimatorSettings, nominal: ReducedModel) -> EstimationResult:
    """`estimate` with the method named first (for registries and command lines).

    Parameters
    ----------
    name : str
        The method (`METHODS`: ``"cl"``, ``"rls"``, ``"cl-forget"``, ...).
    a, v, x : numpy.ndarray
        Acceleration, velocity and displacement of the single-DOF response, one per sample.
    dt : float
        Sample period (s).
    settings : EstimatorSettings
        The estimator's settings.
    nominal : ReducedModel
        The nominal single-DOF model theta scales.

    Returns
    -------
    EstimationResult
        theta, the frequency and the fit's statistics per sample.

    Raises
    ------
    SettingsError
        An unknown method or settings it cannot run with.
    """
    return estimate(a, v, x, dt, settings, nominal, method=name)
