"""The whole online chain in one compiled step: conditioner -> estimator -> output stage.

`Chain` holds the three stages' parameter and state arrays and runs them sample by sample:
a block in two compiled loops (the conditioner's `condition_block`, then `estimate_block` for
the estimator and the output stage, which a caller may run on two threads, a block apart), a
single sample in one compiled call (`step`, its arrays held in two buffers: three
arguments); a block of any size and single samples give bit-identical numbers. With measured
velocity and displacement (the paper's numerical cases) the conditioner is left out
(`measured_block`). Where the conditioner's low-pass corner follows the estimate
(`ConditioningParameters.follows_estimate`), each sample is conditioned with the output
stage's last frequency, so a block runs in one loop (`followed_block`) and the conditioner
cannot run ahead.

Output columns per sample (`Chain.columns`): the output stage's results
(`estimator.tracking`: frequency, raw frequency, frequency sigma, position, position sigma,
inside the map, converged, usable signal), the move flag (flagged by the conditioner or found by
the estimator's change test), then theta (P values) and the history's minimum singular value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from numba import njit

from estimator import kernels as K
from estimator import tracking as T
from estimator.compiled import KERNEL
from estimator.conditioning import kernel as CK
from estimator.conditioning.conditioner import Conditioner
from estimator.core import Estimator
from estimator.tracking import TrackingTables, parameter_difference

#: Column names of the chain's output, before theta's P columns and the singular value.
RESULT_COLUMNS = ("frequency_hz", "frequency_raw_hz", "frequency_std_hz", "position_m",
                  "position_std_m", "in_range", "converged", "usable", "motion")
C_MOTION = len(RESULT_COLUMNS) - 1
C_THETA = len(RESULT_COLUMNS)


@njit(**KERNEL, inline="always")
def _estimate_sample(cbuf, ints, floats, vecs, mats, hy, o, z, ebuf, tbuf, row, p):
    """One conditioned sample (cbuf, layout ``O_*`` of the conditioner's kernel) through the
    estimator and the output stage; row gets the sample's output columns."""
    moving = cbuf[CK.O_MOTION] > 0.5
    K.estimator_step(cbuf[CK.O_A], cbuf[CK.O_V], cbuf[CK.O_X], moving, cbuf[CK.O_WEIGHT], ints,
                     floats, vecs, mats, hy, ebuf)
    k = ints[K.I_FREQ]
    theta_k = ebuf[k] if k >= 0 else 1.0
    # a move the change test found is a move for the output stage too
    moved = moving or ebuf[p + K.OUT_CHANGE] > 0.5
    T.tracking_step(theta_k, ebuf[p + K.OUT_VAR], ebuf[p + K.OUT_REL], ebuf[p + K.OUT_AGE],
                    moved, o, z, tbuf)
    for i in range(T.N_RESULTS):
        row[i] = tbuf[i]
    row[T.N_RESULTS] = 1.0 if moved else 0.0
    for i in range(p):
        row[T.N_RESULTS + 1 + i] = ebuf[i]
    row[T.N_RESULTS + 1 + p] = ebuf[p + K.OUT_SVMIN]


@njit(**KERNEL, nogil=True)
def estimate_block(cout, ints, floats, vecs, mats, hy, o, z, scratch, out):
    """The estimator and the output stage over a conditioned block (`CK.condition_block`):
    out[:, n] gets sample n's columns.

    Column-major output (`width` x N), so that each column is contiguous; the GIL is released,
    so that another thread can take the previous block's outputs meanwhile.
    """
    p = vecs.shape[1]
    width = out.shape[0]
    ebuf = scratch[CK.N_OUT:CK.N_OUT + p + K.N_OUT_EXTRA]
    at = CK.N_OUT + p + K.N_OUT_EXTRA
    tbuf = scratch[at:at + T.N_RESULTS]
    row = scratch[at + T.N_RESULTS:at + T.N_RESULTS + width]
    for n in range(cout.shape[0]):
        _estimate_sample(cout[n], ints, floats, vecs, mats, hy, o, z, ebuf, tbuf, row, p)
        for i in range(width):
            out[i, n] = row[i]


@njit(**KERNEL, inline="always")
def _followed_step(acc, c, cstate, ints, floats, vecs, mats, hy, o, z, scratch, width, p):
    """One raw sample through the whole chain; returns the row of its output columns (a view
    of `scratch`).

    Where the low-pass corner follows the estimate, the output stage's last frequency goes into
    the conditioner's state first (0 before there is one: the fixed corner), and the running
    band's residual correlation into the estimator's after (the variance and the change test
    count independent residuals in the band that ran)."""
    cbuf = scratch[0:CK.N_OUT]
    ebuf = scratch[CK.N_OUT:CK.N_OUT + p + K.N_OUT_EXTRA]
    at = CK.N_OUT + p + K.N_OUT_EXTRA
    tbuf = scratch[at:at + T.N_RESULTS]
    row = scratch[at + T.N_RESULTS:at + T.N_RESULTS + width]
    follows = c[CK.C_LP_RATIO] > 0.0
    if follows:
        f = z[T.Z_F]
        cstate[CK.S_F_ESTIMATE] = f if math.isfinite(f) and f > 0.0 else 0.0
    CK.condition_step(acc, c, cstate, cbuf)
    if follows:
        kappa = cstate[CK.S_CORRELATION]
        floats[K.F_KAPPA] = kappa if kappa > 0.0 else c[CK.C_CORRELATION]
    _estimate_sample(cbuf, ints, floats, vecs, mats, hy, o, z, ebuf, tbuf, row, p)
    return row


@njit(**KERNEL, nogil=True)
def followed_block(a, c, cstate, ints, floats, vecs, mats, hy, o, z, scratch, out):
    """The whole chain over a block of raw acceleration, each sample conditioned with the
    estimate of the one before (`_followed_step`): out[:, n] gets sample n's columns
    (column-major like `estimate_block`)."""
    p = vecs.shape[1]
    width = out.shape[0]
    for n in range(a.shape[0]):
        row = _followed_step(a[n], c, cstate, ints, floats, vecs, mats, hy, o, z, scratch,
                             width, p)
        for i in range(width):
            out[i, n] = row[i]


@njit(**KERNEL, nogil=True)
def measured_block(a, v, x, ints, floats, vecs, mats, hy, o, z, scratch, out):
    """The estimator and output stage over measured (a, v, x): no conditioner, no move flags.

    Column-major output like `estimate_block`.
    """
    p = vecs.shape[1]
    ebuf = scratch[0:p + K.N_OUT_EXTRA]
    tbuf = scratch[p + K.N_OUT_EXTRA:p + K.N_OUT_EXTRA + T.N_RESULTS]
    for n in range(a.shape[0]):
        K.estimator_step(a[n], v[n], x[n], False, 1.0, ints, floats, vecs, mats, hy, ebuf)
        k = ints[K.I_FREQ]
        theta_k = ebuf[k] if k >= 0 else 1.0
        moved = ebuf[p + K.OUT_CHANGE] > 0.5
        T.tracking_step(theta_k, ebuf[p + K.OUT_VAR], ebuf[p + K.OUT_REL], ebuf[p + K.OUT_AGE],
                        moved, o, z, tbuf)
        for i in range(T.N_RESULTS):
            out[i, n] = tbuf[i]
        out[T.N_RESULTS, n] = 1.0 if moved else 0.0
        for i in range(p):
            out[T.N_RESULTS + 1 + i, n] = ebuf[i]
        out[T.N_RESULTS + 1 + p, n] = ebuf[p + K.OUT_SVMIN]


# Layout of the chain's two buffers (`Chain`): the int buffer starts with the offsets of the
# float buffer's parts and the sizes P and J, then holds the estimator's ints.
(H_C, H_CSTATE, H_FLOATS, H_VECS, H_MATS, H_HY, H_O, H_Z, H_SCRATCH, H_END, H_P, H_J) = range(12)
N_HEADER = 12


@njit(**KERNEL)
def chain_step(acc, f, i):
    """One raw acceleration sample through the chain held in the buffers f (floats) and i
    (ints); returns (frequency, its sigma, position, its sigma, converged, motion)."""
    p = i[H_P]
    c = f[i[H_C]:i[H_CSTATE]]
    cstate = f[i[H_CSTATE]:i[H_FLOATS]]
    floats = f[i[H_FLOATS]:i[H_VECS]]
    vecs = f[i[H_VECS]:i[H_MATS]].reshape((K.N_VECS, p))
    mats = f[i[H_MATS]:i[H_HY]].reshape((K.N_MATS, p, p))
    hy = f[i[H_HY]:i[H_O]].reshape((p + 1, i[H_J]))
    o = f[i[H_O]:i[H_Z]]
    z = f[i[H_Z]:i[H_SCRATCH]]
    scratch = f[i[H_SCRATCH]:i[H_END]]
    ints = i[N_HEADER:]
    width = scratch.shape[0] - (CK.N_OUT + p + K.N_OUT_EXTRA + T.N_RESULTS)
    row = _followed_step(acc, c, cstate, ints, floats, vecs, mats, hy, o, z, scratch, width, p)
    return (row[T.R_F], row[T.R_SF], row[T.R_X], row[T.R_SX], row[T.R_CONVERGED] > 0.5,
            row[C_MOTION] > 0.5)


class ChainSample(NamedTuple):
    """What the chain gives for one sample."""

    frequency_hz: float
    frequency_std_hz: float
    position_m: float  # NaN without a map
    position_std_m: float
    converged: bool
    motion: bool


_new_sample = tuple.__new__


class Chain:
    """The online chain with its state (see the module notes).

    The stages' parameter and state arrays are views of two buffers the chain owns (floats and
    ints), so that `step` is one compiled call with three arguments.

    Parameters
    ----------
    conditioner
        The conditioner (None: measured states, no conditioning).
    estimator
        The estimator.
    tables
        The output stage's tables (map, calibration, group delay, speed limit).
    """

    def __init__(self, conditioner: Conditioner | None, estimator: Estimator,
                 tables: TrackingTables) -> None:
        self.conditioner = conditioner
        self.estimator = estimator
        self.tables = tables
        p = estimator.settings.n_parameters
        self.p = p
        self.width = C_THETA + p + 1
        ints, floats, vecs, mats, hy = estimator.arrays
        o, z = tables.parameter_array(), tables.initial_state()
        c = conditioner.params if conditioner is not None else np.zeros(0)
        cstate = conditioner.state if conditioner is not None else np.zeros(0)
        scratch = np.zeros(CK.N_OUT + p + K.N_OUT_EXTRA + T.N_RESULTS + self.width)
        parts = (c, cstate, floats, vecs, mats, hy, o, z, scratch)
        offsets = np.cumsum([0, *(part.size for part in parts)])
        self._f = np.zeros(offsets[-1])
        self._i = np.zeros(N_HEADER + ints.size, dtype=np.int64)
        self._i[H_C:H_END + 1] = offsets
        self._i[H_P], self._i[H_J] = p, hy.shape[1]
        views = [self._f[a:b].reshape(part.shape)
                 for a, b, part in zip(offsets[:-1], offsets[1:], parts, strict=True)]
        if conditioner is not None:
            conditioner.hold_arrays_in(views[0], views[1])
        estimator.hold_arrays_in(self._i[N_HEADER:], *views[2:6])
        self.o, self.z, self._scratch = views[6], views[7], views[8]
        self.o[...] = o
        self.z[...] = z

    @property
    def follows_estimate(self) -> bool:
        """Whether the conditioner's low-pass corner follows the estimate: the conditioner
        then needs each sample's estimate and cannot run ahead (`condition` refuses)."""
        return self.conditioner is not None and self.conditioner.parameters.follows_estimate

    @property
    def columns(self) -> tuple[str, ...]:
        """Names of the output columns."""
        return (*RESULT_COLUMNS, *(f"theta_{name}" for name in self.estimator.settings.unknown),
                "svmin")

    def process(self, acceleration: np.ndarray) -> np.ndarray:
        """Run a block of raw acceleration (m/s^2); return its N x `width` output columns
        (a view of a column-major array: each column is contiguous)."""
        if not self.follows_estimate:
            return self.estimate(self.condition(acceleration))
        a = np.ascontiguousarray(np.asarray(acceleration, dtype=np.float64).reshape(-1))
        out = np.empty((self.width, a.shape[0]))
        followed_block(a, self.conditioner.params, self.conditioner.state,
                       *self.estimator.arrays, self.o, self.z, self._scratch, out)
        return out.T

    def condition(self, acceleration: np.ndarray) -> np.ndarray:
        """The conditioner's part of `process`: a block of raw acceleration (m/s^2) in, its
        N x 6 conditioned samples out, for `estimate` (the conditioner's state carries on)."""
        if self.conditioner is None:
            raise ValueError("this chain takes measured states: use process_measured")
        if self.follows_estimate:
            raise ValueError("this rig's band follows the estimate sample by sample (its "
                             "mode 2 lies close above mode 1 over the roller's travel), so "
                             "its conditioner cannot run ahead of the estimator: use process "
                             "(or step) instead of condition and estimate")
        a = np.ascontiguousarray(np.asarray(acceleration, dtype=np.float64).reshape(-1))
        conditioned = np.empty((a.shape[0], CK.N_OUT))
        CK.condition_block(a, self.conditioner.params, self.conditioner.state, conditioned)
        return conditioned

    def estimate(self, conditioned: np.ndarray) -> np.ndarray:
        """The rest of `process`: conditioned samples (`condition`, in their order) in, the
        N x `width` output columns out. `condition` may run a block ahead on another thread:
        the two parts share no state."""
        if (conditioned.ndim != 2 or conditioned.shape[1] != CK.N_OUT
                or conditioned.dtype != np.float64 or not conditioned.flags.c_contiguous):
            raise ValueError(f"conditioned: expected a C-contiguous N x {CK.N_OUT} float64 "
                             f"block from condition, got {conditioned.shape} {conditioned.dtype}")
        out = np.empty((self.width, conditioned.shape[0]))
        estimate_block(conditioned, *self.estimator.arrays, self.o, self.z, self._scratch, out)
        return out.T

    def process_measured(self, a: np.ndarray, v: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Run measured acceleration, velocity and displacement (no conditioner); the output as
        `process` gives it."""
        arrays = [np.ascontiguousarray(np.asarray(s, dtype=np.float64).reshape(-1))
                  for s in (a, v, x)]
        if not arrays[0].shape == arrays[1].shape == arrays[2].shape:
            raise ValueError("a, v and x must have the same length")
        out = np.empty((self.width, arrays[0].shape[0]))
        measured_block(*arrays, *self.estimator.arrays, self.o, self.z, self._scratch, out)
        return out.T

    def step(self, acceleration: float) -> ChainSample:
        """One raw acceleration sample in, its outputs out (one compiled call; the same numbers
        as `process` on a block of one)."""
        return _new_sample(ChainSample, chain_step(acceleration, self._f, self._i))

    def state_dict(self) -> dict[str, np.ndarray]:
        """A copy of the whole chain's state, one flat dict of arrays (npz/HDF5 ready).

        Keys ``conditioner.*`` and ``estimator.*`` (each stage's `state_dict`), ``output.state``
        and ``output.config`` (the output stage's state and the tables it belongs to).
        """
        state: dict[str, np.ndarray] = {"output.state": self.z.copy(),
                                        "output.config": self.o.copy()}
        if self.conditioner is not None:
            state.update({f"conditioner.{k}": v for k, v in
                          self.conditioner.state_dict().items()})
        state.update({f"estimator.{k}": v for k, v in self.estimator.state_dict().items()})
        return state

    def load_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore a state saved by `state_dict` of a chain built the same way.

        Raises
        ------
        ValueError
            A state of a chain with other stages or other parameters; the chain is then
            unchanged.
        """
        for key in ("output.state", "output.config"):
            if key not in state:
                raise ValueError(f"chain state: missing {key!r} (not a state saved by "
                                 "Chain.state_dict)")
        parts = {}
        for prefix, stage in (("conditioner", self.conditioner), ("estimator", self.estimator)):
            part = {k[len(prefix) + 1:]: v for k, v in state.items() if k.startswith(prefix + ".")}
            if (stage is None) != (not part):
                raise ValueError(f"chain state: it {'holds' if part else 'lacks'} the {prefix} "
                                 f"part, but this chain {'has no' if stage is None else 'has a'}"
                                 f" {prefix}")
            parts[prefix] = part
        if not np.array_equal(np.asarray(state["output.config"], dtype=float), self.o):
            difference = parameter_difference(state["output.config"], self.o)
            raise ValueError(f"chain state: saved with {difference}")
        if np.asarray(state["output.state"]).shape != self.z.shape:
            raise ValueError("chain state: the output stage's state has another size")
        stages = [(name, stage) for name, stage in (("conditioner", self.conditioner),
                                                    ("estimator", self.estimator)) if stage]
        backup = {name: stage.state_dict() for name, stage in stages}
        try:
            for name, stage in stages:
                stage.load_state(parts[name])
        except ValueError:
            for name, stage in stages:
                stage.load_state(backup[name])
            raise
        self.z[...] = np.asarray(state["output.state"], dtype=float)
