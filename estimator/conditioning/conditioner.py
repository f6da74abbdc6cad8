"""Causal signal conditioning: raw acceleration -> consistent (a, v, x) for the regression.

The estimator fits ``a = -(k/m) x - (c/m) v`` sample by sample. On a real recording only the
acceleration is measured; velocity and displacement come from integrating it, and the
acceleration carries things the single-DOF model does not: the second mode (about 6 f1 on a
cantilever), a DC offset and drift (the sensor is AC coupled), ADC noise. The conditioner

1. band-passes the acceleration around the first mode, ``y = H a`` (Butterworth high-pass of
   order 2 and low-pass of order 4; the corners follow from the rig, see
   `estimator.conditioning.settings`; on a rig whose mode 2 at one end of the travel lies
   close above mode 1 at the other, the low-pass corner follows the first-mode estimate,
   which `estimator.chain.Chain` feeds back sample by sample: a conditioner on its own runs
   the fixed, highest corner);
2. optionally tilts it with a first-order high-pass far above the band, scaled to unit gain at
   the centre f_c: across the band a differentiator, so that the regression is that of the
   differentiated equation and each component weighs in by its velocity power;
3. integrates it twice with the trapezoidal rule (Newmark average acceleration),
   ``I(z) = (dt/2) (1 + z^-1) / (1 - z^-1)``, with a first-order high-pass ``D`` after each
   integration, so that offsets and random-walk drift decay instead of growing;
4. applies the *same* total linear filtering to all three outputs::

       a' = D D y,   v' = D I D y = I (D D y),   x' = D I D I y = I I (D D y)

   D and I are linear and time-invariant, so they commute: v' is exactly the trapezoidal
   integral of a', and x' of v'. For a free response of the single-DOF model every filter
   multiplies each term ``exp(s t)`` by the same complex number, so ``a' = -w^2 x' - 2 zeta w
   v'`` still holds (up to the trapezoidal rule's frequency warping, removed by
   `unwarp_frequency_hz`). Filtering a, v and x differently would break this and bias theta;
5. divides a', v', x' by one common running scale (RMS of a'): the regression is homogeneous
   in (a, v, x), so a common factor leaves theta unchanged, while the estimator's adaptation
   speed does not depend on the response amplitude, which varies 30-fold within a trial.
   The scale never falls below 1e-4 of the recording's own running peak level, so quiet
   stretches are not blown up to unit size, and the whole chain is invariant to the signal's
   scale (volts or m/s^2, a sensitivity off by 1e-9: the same estimate);
6. gives every sample a least-squares weight ``w_n = s_n^2 / (w_c^2 (w_c^2 x_n^2 + v_n^2) /
   2)``: one over the instantaneous energy of the centre-frequency oscillator through the
   state (about 1 for a single mode at w_c), so that every phase of every cycle weighs alike.
   A single mode satisfies the equation at every sample, so no weighting can bias it; the
   weights choose what a fit returns when a second, weaker component shares the band (the
   phase-uniform fit follows the dominant component). While a move is flagged the weights
   are 1: the forced response then has no oscillator phase to even out;
7. flags roller moves: a rolling contact shakes the beam with broadband content far above
   mode 1, which a free ring-down does not have, and it lasts as long as the roller rolls. The
   detector looks above the long-ringing modes (2 f2_max; twice the band's upper corner where
   the sample rate leaves no room), where a jolt's ringing dies within milliseconds, and
   compares the mean square there with its own quiet level: the level it falls to between
   moves, followed down at once and up by at most a factor 2 per `QUIET_DOUBLING_S`. A move
   starts when the ratio exceeds ``threshold^2`` and goes on while it stays above a quarter
   of that (half the threshold in RMS), so that rolling noise wavering near the threshold is
   one move, not many: a constant false-alarm rate against the recording's own background,
   with no assumption about how hard the roller jolts the beam compared with its first mode,
   which differs from rig to rig. Until the quiet level exists (ten time constants of the
   mean square) a move is flagged: the roller may be moving, and a run starts as a move ends.

All of it is causal (sample n uses samples 0..n only) and keeps its state between calls, so
processing a signal in blocks gives bit-identical results to one call on the whole signal.
The per-sample step is compiled with numba (`estimator.conditioning.kernel`).

A missing input sample (NaN or +-inf: a dropped reading; or a value beyond the input limit,
which the channel cannot give) gives NaN for a', v', x', the scale and the weight at that
sample, and the estimator skips it (and counts it). The filters, integrators and detectors run
on through the gap on a prediction of the missing input (a sinusoid at the band centre that
fades over ten of its periods), so time goes on; closing a gap up instead (filtering the next
good sample as if it followed the last one) compresses time: a fraction p of scattered missing
samples raised every frequency by about p.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from estimator.conditioning import kernel as CK
from estimator.conditioning.settings import (
    ConditioningParameters,
    ConditioningSettings,
    ModalRange,
    conditioning_parameters,
)
from estimator.errors import SettingsError


@dataclass(frozen=True)
class ConditionedSignals:
    """Output of the conditioner for a block of N samples.

    ``acceleration`` (m/s^2), ``velocity`` (m/s), ``displacement`` (m) are divided by ``scale``
    (m/s^2 per unit); multiply by ``scale`` to get SI units back (of the band-passed signals).
    A missing input sample gives NaN in all four at that sample. ``motion`` flags the samples
    of a roller move; ``weight`` is each sample's least-squares weight (NaN where missing), to
    pass to `estimator.Estimator.update`.
    """

    acceleration: np.ndarray
    velocity: np.ndarray
    displacement: np.ndarray
    scale: np.ndarray
    motion: np.ndarray
    weight: np.ndarray


def parameter_array(p: ConditioningParameters) -> np.ndarray:
    """The kernel's parameter array (layout ``C_*`` of `estimator.conditioning.kernel`)."""
    fs = p.fs_hz
    c = np.zeros(CK.N_PARAMS)
    q_lp = CK.butterworth_q(4)
    q_m = CK.butterworth_q(4)
    c[CK.C_DT] = 1.0 / fs
    c[CK.C_G_HP] = math.tan(math.pi * p.highpass_hz / fs)
    c[CK.C_K_HP] = 1.0 / CK.butterworth_q(2)[0]
    c[CK.C_G_LP] = math.tan(math.pi * p.lowpass_hz / fs)
    c[CK.C_K_LP1], c[CK.C_K_LP2] = 1.0 / q_lp[0], 1.0 / q_lp[1]
    c[CK.C_G_TILT], c[CK.C_TILT_GAIN] = CK.tilt_coefficients(p.tilt_hz, p.centre_hz, fs)
    c[CK.C_G_DRIFT] = math.tan(math.pi * p.drift_hz / fs)
    # an infinite time constant: no normalisation (the scale stays 1)
    c[CK.C_POW_ALPHA] = 1.0 - math.exp(-1.0 / (p.normalise_time_s * fs))
    c[CK.C_FLOOR_REL] = p.floor_relative
    c[CK.C_PEAK_DECAY] = math.exp(-1.0 / (p.peak_memory_s * fs))
    c[CK.C_WC] = 2.0 * math.pi * p.centre_hz
    c[CK.C_RHO] = math.exp(-p.centre_hz / fs / CK.PREDICTION_FADE_PERIODS)
    c[CK.C_COS_WDT] = math.cos(2.0 * math.pi * p.centre_hz / fs)
    c[CK.C_LIMIT] = p.input_limit_m_s2
    c[CK.C_MOTION] = 1.0 if p.motion else 0.0
    c[CK.C_G_HF] = math.tan(math.pi * p.motion_hf_hz / fs)
    # the share of white noise above the detector's corner, over the 12 of a quantum's variance
    c[CK.C_STEP_NOISE] = max(0.0, 1.0 - 2.0 * p.motion_hf_hz / fs) / 12.0
    c[CK.C_K_M1], c[CK.C_K_M2] = 1.0 / q_m[0], 1.0 / q_m[1]
    c[CK.C_A_HF] = 1.0 - math.exp(-1.0 / (p.motion_hf_time_s * fs))
    c[CK.C_THRESHOLD] = p.motion_threshold
    c[CK.C_QUIET_RISE] = 2.0 ** (1.0 / (p.motion_quiet_doubling_s * fs))
    c[CK.C_WARMUP] = round(p.motion_warmup_s * fs)
    c[CK.C_RELEASE] = p.motion_release
    c[CK.C_WEIGHTS] = 1.0 if p.phase_weights else 0.0
    if p.follows_estimate:
        c[CK.C_LP_RATIO] = p.lowpass_follow_ratio
        c[CK.C_G_LP_MIN] = math.tan(math.pi * p.lowpass_min_hz / fs)
        c[CK.C_CORRELATION] = p.residual_correlation_samples()  # until there is a corner
    return c


def band_response(p: ConditioningParameters, frequency_hz: np.ndarray,
                  estimate_hz: np.ndarray | float | None = None) -> np.ndarray:
    """Complex frequency response of the estimation path (band-pass, tilt, D D) at f (Hz).

    The same bilinear (prewarped) sections as the kernel, evaluated on the unit circle; its
    phase slope is the group delay by which the estimate lags a frequency that changes.

    Parameters
    ----------
    p
        The conditioner's parameters.
    frequency_hz
        Where the response is evaluated (Hz).
    estimate_hz
        Where the low-pass corner follows the estimate: the first-mode estimate the corner
        belongs to, one value or one per frequency (None: the fixed, highest corner).

    Returns
    -------
    numpy.ndarray
        The complex response, the shape of `frequency_hz`.
    """
    fs = p.fs_hz
    f = np.asarray(frequency_hz, dtype=float)
    z = np.exp(2j * math.pi * f / fs)
    s = (1.0 - 1.0 / z) / (1.0 + 1.0 / z)  # bilinear s / (2 fs) ... normalised by g below

    def section(g: float, k: float, highpass: bool) -> np.ndarray:
        u = s / g
        den = u * u + k * u + 1.0
        return (u * u if highpass else 1.0) / den

    def one_pole(g: float, highpass: bool) -> np.ndarray:
        u = s / g
        return (u if highpass else 1.0) / (u + 1.0)

    c = parameter_array(p)
    g_lp = c[CK.C_G_LP]
    if estimate_hz is not None and p.follows_estimate:
        g_lp = np.tan(math.pi * np.broadcast_to(p.lowpass_at_hz(estimate_hz), f.shape) / fs)
    h = section(g_lp, c[CK.C_K_LP1], False) * section(g_lp, c[CK.C_K_LP2], False)
    h = h * section(c[CK.C_G_HP], c[CK.C_K_HP], True)
    if c[CK.C_G_TILT] > 0:
        h = h * c[CK.C_TILT_GAIN] * one_pole(c[CK.C_G_TILT], True)
    return h * one_pole(c[CK.C_G_DRIFT], True) ** 2


def group_delay_s(p: ConditioningParameters, frequency_hz: np.ndarray) -> np.ndarray:
    """Group delay (s) of the estimation path at f: -d(phase)/d(omega).

    Where the low-pass corner follows the estimate, the delay at f is that of the band whose
    corner belongs to an estimate of f (the band a steady first mode at f runs through).
    """
    f = np.asarray(frequency_hz, dtype=float)
    step = 1e-4 * max(p.centre_hz, 1e-6)
    phase_hi = np.angle(band_response(p, f + step, f))
    phase_lo = np.angle(band_response(p, f - step, f))
    d = np.angle(np.exp(1j * (phase_hi - phase_lo)))
    return -d / (2.0 * math.pi * 2.0 * step)


class Conditioner:
    """Causal conditioner with state: feed blocks of raw acceleration, get (a, v, x).

    Parameters
    ----------
    parameters
        Every number it runs with (`conditioning_parameters` derives them for a rig).

    Examples
    --------
    >>> from estimator.conditioning.settings import ModalRange
    >>> cond = Conditioner.for_rig(ConditioningSettings(), ModalRange(25.0, 46.0), 5000.0)
    >>> out = cond.process(np.zeros(100))
    >>> out.displacement.shape
    (100,)
    """

    def __init__(self, parameters: ConditioningParameters) -> None:
        self.parameters = parameters
        self.fs_hz = parameters.fs_hz
        self.centre_hz = parameters.centre_hz
        self.params = parameter_array(parameters)
        self.reset()
        self._in1 = np.zeros(1)
        self._out1 = np.zeros((1, CK.N_OUT))

    @classmethod
    def for_rig(cls, settings: ConditioningSettings, modes: ModalRange, fs_hz: float,
                input_range_m_s2: float | None = None) -> Conditioner:
        """A conditioner with the parameters `conditioning_parameters` derives."""
        return cls(conditioning_parameters(settings, modes, fs_hz, input_range_m_s2))

    def reset(self) -> None:
        """Back to rest (all filter, integrator and detector states zero), in place."""
        if getattr(self, "state", None) is None:
            self.state = np.zeros(CK.N_STATE)
        else:
            self.state[...] = 0.0

    def hold_arrays_in(self, params: np.ndarray, state: np.ndarray) -> None:
        """Keep the parameter and state arrays in the given ones from now on (copied there;
        `estimator.chain.Chain` passes views of one buffer)."""
        for mine, theirs in ((self.params, params), (self.state, state)):
            if theirs.shape != mine.shape or theirs.dtype != mine.dtype:
                raise ValueError(f"conditioner arrays: expected {mine.dtype} {mine.shape}, got "
                                 f"{theirs.dtype} {theirs.shape}")
            theirs[...] = mine
        self.params, self.state = params, state

    def state_dict(self) -> dict[str, np.ndarray]:
        """A copy of the state: ``conditioner`` (the state array) and ``config`` (the parameter
        array it belongs to, checked by `load_state`)."""
        return {"conditioner": self.state.copy(), "config": self.params.copy()}

    def load_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore a state saved by `state_dict` of a conditioner with the same parameters.

        Raises
        ------
        ValueError
            A missing array, another layout, or a state of a conditioner with other parameters
            (its filter states would mean other frequencies here).
        """
        for key in ("conditioner", "config"):
            if key not in state:
                raise ValueError(f"conditioner state: missing array {key!r}")
        value = np.asarray(state["conditioner"], dtype=float)
        if value.shape != self.state.shape:
            raise ValueError(f"conditioner state has shape {value.shape}, expected "
                             f"{self.state.shape}: saved by another version of highrate")
        if not np.array_equal(np.asarray(state["config"], dtype=float), self.params):
            raise ValueError("conditioner state: saved by a conditioner with other parameters "
                             "(band, sample rate or detectors): its filter states would mean "
                             "something else here")
        self.state[...] = value

    def process(self, acceleration: np.ndarray) -> ConditionedSignals:
        """Condition the next block of raw acceleration (m/s^2), continuing the previous one."""
        a = np.ascontiguousarray(np.asarray(acceleration, dtype=np.float64).reshape(-1))
        out = np.empty((a.shape[0], CK.N_OUT))
        CK.condition_block(a, self.params, self.state, out)
        return ConditionedSignals(out[:, CK.O_A].copy(), out[:, CK.O_V].copy(),
                                  out[:, CK.O_X].copy(), out[:, CK.O_SCALE].copy(),
                                  out[:, CK.O_MOTION] > 0.5, out[:, CK.O_WEIGHT].copy())

    def step(self, acceleration: float) -> tuple[float, float, float]:
        """Condition one sample; return (a', v', x'). ``last_motion`` and ``last_weight`` hold
        its move flag and weight. The same numbers as `process` on a block of one."""
        self._in1[0] = acceleration
        CK.condition_block(self._in1, self.params, self.state, self._out1)
        row = self._out1[0]
        self.last_motion = bool(row[CK.O_MOTION] > 0.5)
        self.last_weight = float(row[CK.O_WEIGHT])
        return float(row[CK.O_A]), float(row[CK.O_V]), float(row[CK.O_X])

    def residual_correlation_samples(self) -> float:
        """Samples per independent residual of the band-limited signals: fs / (2 x band width).

        The estimator's variance of theta scales with it (residuals of signals band-limited to
        a width B are correlated over about 1 / (2 B)). Where the low-pass corner follows the
        estimate this is the fixed, widest band's (the one that runs until there is an
        estimate); the conditioner's state then holds the running band's, which
        `estimator.chain.Chain` passes on to the estimator sample by sample.
        """
        return self.parameters.residual_correlation_samples()


def unwarp_frequency_hz(frequency_hz: np.ndarray | float, fs_hz: float) -> np.ndarray:
    """Remove the trapezoidal rule's frequency warping from an estimated frequency.

    The trapezoidal integrator is the bilinear map: a sinusoid at f integrates to an amplitude
    ``(w dt/2) / tan(w dt/2)`` times the exact one, so the regression on (a', v', x') returns
    ``f_est = (fs / pi) tan(pi f / fs)`` (0.02 % high at 40 Hz and 5 kS/s). This inverts it.

    Parameters
    ----------
    frequency_hz : array_like or float
        Frequencies the regression returned (Hz).
    fs_hz : float
        The sample rate (Hz).

    Returns
    -------
    numpy.ndarray
        The unwarped frequencies, ``(fs / pi) arctan(pi f / fs)``.
    """
    f = np.asarray(frequency_hz, dtype=float)
    return fs_hz / math.pi * np.arctan(math.pi * f / fs_hz)


def condition(acceleration: np.ndarray, fs_hz: float, modes: ModalRange,
              settings: ConditioningSettings | None = None) -> ConditionedSignals:
    """Condition a whole signal in one call (a fresh `Conditioner` for the rig's modes).

    Parameters
    ----------
    acceleration : numpy.ndarray
        The raw acceleration (m/s^2), one per sample; NaN is a missing sample.
    fs_hz : float
        The sample rate (Hz).
    modes : ModalRange
        The rig's first- and second-mode ranges over the travel, which set every corner.
    settings : ConditioningSettings or None, optional
        The ``[conditioning]`` settings (default: all derived).

    Returns
    -------
    ConditionedSignals
        a', v', x', the scale, the move flags and the weights, one per sample.
    """
    if settings is None:
        settings = ConditioningSettings()
    return Conditioner.for_rig(settings, modes, fs_hz).process(acceleration)


__all__ = ["ConditionedSignals", "Conditioner", "SettingsError", "band_response", "condition",
           "group_delay_s", "parameter_array", "unwarp_frequency_hz"]
