"""Dwell averaging: the estimate averaged over the second half of the time since the last move.

Within a dwell the pin is still and the first-mode frequency is constant, but the online
estimate is not: the beam also rings in components the single-DOF model does not have (on the
DROPBEAR rig a roller-coupled component a few hertz from mode 1), and a least-squares fit over a
memory shorter than their beat period follows the *instantaneous* frequency of the sum. For two
components ``A1 exp(i w1 t) + A2 exp(i w2 t)`` with ``A2 < A1`` the instantaneous frequency is

    w(t) = w1 + (w2 - w1) (r^2 + r cos(D t)) / (1 + r^2 + 2 r cos(D t)),   r = A2 / A1, D = w2 - w1,

whose mean over a beat period is exactly ``w1`` (the phasor of the sum winds once per period of
the dominant component) but whose median lies towards ``w2``. Averaging the estimate over a window
that grows with the dwell removes the beat; averaging only the second half of the time since the
move (tail averaging, Polyak & Juditsky 1992; Ruppert 1988) forgets the transient of the move
itself at the same rate as the window grows, so the estimate neither lags a new dwell by more
than half its age nor keeps the move's transient.

Window at sample n, with t0 the last sample flagged as a move (t0 = -1, the sample before the
run, until the first one): the samples m with

    m > t0 + skip,        m >= n - floor((n - t0) / 2),        m > n - max_samples,

where skip is the estimator's memory (samples before it has refilled after a move are estimates
from a growing window, i.e. already an average), and max_samples bounds the lag for a slow drift.
An empty window passes the estimate through unchanged; non-finite estimates are left out of the
mean (and passed through when the window has no finite value).

References
----------
Polyak, B. T., Juditsky, A. B. (1992), Acceleration of stochastic approximation by averaging,
SIAM J. Control and Optimization 30(4), 838-855.
Ruppert, D. (1988), Efficient estimations from a slowly convergent Robbins-Monro process,
Technical Report 781, Cornell University.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numba import njit

# State of the kernel (int64 array): absolute index of the next sample, of the last move, and of
# the window's first sample; count of finite values in the window.
_N, _T0, _LO, _COUNT = 0, 1, 2, 3
_N_INTS = 4


@njit(cache=True)
def window_first(n: int, t0: int, skip: int, max_samples: int) -> int:
    """First sample of the averaging window at sample n (the rule of the module notes)."""
    return max(t0 + skip + 1, n - (n - t0) // 2, n - max_samples + 1)


@njit(cache=True)
def _dwell_average_kernel(values, reset, skip, max_samples, ints, total, ring, out):
    n = ints[_N]
    t0 = ints[_T0]
    lo = ints[_LO]
    count = ints[_COUNT]
    s = total[0]
    for i in range(values.size):
        v = values[i]
        if reset[i]:
            t0 = n
            lo = n + skip + 1  # the window's first possible sample: O(1) even on runs of moves
            count = 0
            s = 0.0
        # Move the window's start to its bound first: the value leaving may share the ring slot
        # that sample n is about to take. Every m > t0 + skip before n is in the sum.
        bound = window_first(n, t0, skip, max_samples)
        while lo < bound:
            if t0 + skip < lo < n:
                old = ring[lo % max_samples]
                if np.isfinite(old):
                    s -= old
                    count -= 1
                    if count == 0:
                        s = 0.0  # no rounding residue carried into the next values
            lo += 1
        ring[n % max_samples] = v
        if n > t0 + skip and np.isfinite(v):
            s += v
            count += 1
        if count > 0:
            out[i] = s / count
        else:
            out[i] = v
        n += 1
    ints[_N] = n
    ints[_T0] = t0
    ints[_LO] = lo
    ints[_COUNT] = count
    total[0] = s


def dwell_window_bounds(n: int, t0: int, skip: int, max_samples: int) -> tuple[int, int]:
    """First and last sample index (inclusive) of the averaging window at sample n.

    ``first > last`` means the window is empty (`window_first` is the one statement of the rule,
    shared with the compiled kernel).
    """
    return int(window_first(n, t0, skip, max_samples)), n


def dwell_average_reference(
    values: np.ndarray, reset: np.ndarray, skip: int, max_samples: int
) -> np.ndarray:
    """The dwell average computed directly, window by window (slow; for tests and checks).

    Parameters
    ----------
    values
        Estimates, one per sample.
    reset
        True on the samples flagged as a move.
    skip, max_samples
        See `DwellAverager`.
    """
    values = np.asarray(values, dtype=float)
    out = np.empty_like(values)
    t0 = -1  # the sample before the run starts counts as the last move
    for n in range(values.size):
        if reset[n]:
            t0 = n
        first, last = dwell_window_bounds(n, t0, skip, max_samples)
        window = values[max(first, 0) : last + 1]
        window = window[np.isfinite(window)]
        out[n] = window.mean() if window.size else values[n]
    return out


class DwellAverager:
    """Causal dwell averaging of a per-sample estimate, block by block (see the module notes).

    Parameters
    ----------
    skip_samples
        Samples after a move that never enter the window (the estimator's memory, >= 0).
    max_samples
        Longest window (>= 1): bounds the lag for a frequency that drifts within a dwell.

    Notes
    -----
    The state (window, sum, time since the last move) is kept between calls, so calling `process`
    on consecutive blocks gives the same numbers as one call on the whole signal. The cost is
    O(1) per sample (amortised: each sample enters and leaves the running sum once); the memory
    is one ring buffer of max_samples values.
    """

    def __init__(self, skip_samples: int, max_samples: int) -> None:
        if skip_samples < 0:
            raise ValueError(f"skip_samples must be >= 0, got {skip_samples}")
        if max_samples < 1:
            raise ValueError(f"max_samples must be >= 1, got {max_samples}")
        self.skip_samples = int(skip_samples)
        self.max_samples = int(max_samples)
        self._ints = np.zeros(_N_INTS, dtype=np.int64)
        self._ints[_T0] = -1
        self._ints[_LO] = self.skip_samples  # t0 + skip + 1 with t0 = -1
        self._total = np.zeros(1)
        self._ring = np.full(self.max_samples, np.nan)
        self._value1 = np.zeros(1)
        self._reset1 = np.zeros(1, dtype=np.bool_)
        self._out1 = np.zeros(1)

    @classmethod
    def from_times(cls, skip_s: float, max_s: float, fs_hz: float) -> DwellAverager:
        """An averager with skip and window length given in seconds at sample rate fs_hz."""
        return cls(int(round(skip_s * fs_hz)), max(1, int(round(max_s * fs_hz))))

    def process(self, values: np.ndarray, reset: np.ndarray | None = None) -> np.ndarray:
        """Dwell-averaged values of one block (``reset`` True where a move is flagged)."""
        values = np.ascontiguousarray(values, dtype=float)
        if values.ndim != 1:
            raise ValueError(f"values must be one-dimensional, got shape {values.shape}")
        if reset is None:
            flags = np.zeros(values.size, dtype=np.bool_)
        else:
            flags = np.ascontiguousarray(reset, dtype=np.bool_)
            if flags.shape != values.shape:
                raise ValueError(
                    f"reset has shape {flags.shape}, values have shape {values.shape}"
                )
        out = np.empty_like(values)
        _dwell_average_kernel(values, flags, self.skip_samples, self.max_samples,
                              self._ints, self._total, self._ring, out)
        return out

    def step(self, value: float, reset: bool = False) -> float:
        """One sample (no allocation): the same number `process` gives for it."""
        self._value1[0] = value
        self._reset1[0] = reset
        _dwell_average_kernel(self._value1, self._reset1, self.skip_samples, self.max_samples,
                              self._ints, self._total, self._ring, self._out1)
        return float(self._out1[0])

    def state_dict(self) -> dict[str, np.ndarray]:
        """A copy of the state as a dict of arrays (HDF5/npz ready).

        Keys: ints (next sample, last move, window start, count), total (the window's sum),
        ring (the last max_samples values) and config (skip_samples, max_samples: what gives the
        state its meaning, checked by `load_state`).
        """
        return {"ints": self._ints.copy(), "total": self._total.copy(),
                "ring": self._ring.copy(),
                "config": np.array([self.skip_samples, self.max_samples], dtype=np.int64)}

    def load_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore a state saved by `state_dict` of an averager with the same skip and window.

        Raises
        ------
        ValueError
            A missing array, or a state of an averager with another skip or window length (its
            ring and counters would mean other samples here).
        """
        for key in ("ints", "total", "ring", "config"):
            if key not in state:
                raise ValueError(f"dwell averager state: missing array {key!r}")
        config = np.asarray(state["config"]).reshape(-1).tolist()
        if config != [self.skip_samples, self.max_samples]:
            raise ValueError(
                f"dwell averager state: saved with skip {config[0]} and window {config[-1]} "
                f"samples, this averager has {self.skip_samples} and {self.max_samples} (another "
                "memory, dwell_average_max_s or sample rate)"
            )
        ints = np.asarray(state["ints"], dtype=np.int64)
        total = np.asarray(state["total"], dtype=float)
        ring = np.asarray(state["ring"], dtype=float)
        shapes = ((ints, self._ints), (total, self._total), (ring, self._ring))
        if any(new.shape != mine.shape for new, mine in shapes):
            raise ValueError("dwell averager state: an array has the wrong shape")
        self._ints, self._total, self._ring = ints.copy(), total.copy(), ring.copy()
