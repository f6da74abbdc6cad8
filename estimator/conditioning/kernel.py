"""The conditioner's per-sample step (numba): band-pass, tilt, trapezoidal integration with drift
control, scale and weights, move detection, and the prediction of missing samples.

`estimator.conditioning.Conditioner` designs the filters into a parameter array (layout
``C_*``), owns the state array (layout ``S_*``) and calls `condition_block`; the fused online
chain calls `condition_step` per sample. The equations are in
`estimator.conditioning.conditioner`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from estimator.compiled import KERNEL

# Parameters (float array).
(C_DT, C_G_HP, C_K_HP, C_G_LP, C_K_LP1, C_K_LP2, C_G_TILT, C_TILT_GAIN, C_G_DRIFT,
 C_POW_ALPHA, C_FLOOR_REL, C_PEAK_DECAY, C_WC, C_RHO, C_COS_WDT, C_LIMIT,
 C_MOTION, C_G_HF, C_K_M1, C_K_M2, C_A_HF, C_THRESHOLD, C_QUIET_RISE, C_WARMUP,
 C_WEIGHTS, C_RELEASE, C_LP_RATIO, C_G_LP_MIN, C_CORRELATION, C_STEP_NOISE) = range(30)
N_PARAMS = 30

# State (float array): filter sections, integrators and drift control, scale, detectors,
# missing-sample predictor; a followed low-pass corner: the first-mode estimate it is set from,
# the estimate it was last set at, its g, and the samples per independent residual of its band;
# the input's smallest step so far (0: none yet) and its last real sample (and whether one was).
(S_HP0, S_HP1, S_LP0, S_LP1, S_LP2, S_LP3, S_TILT,
 S_I1_IN, S_I1_OUT, S_D1, S_I2_IN, S_I2_OUT, S_D2, S_D3, S_D4, S_D5,
 S_POW, S_PEAK,
 S_M0, S_M1, S_M2, S_M3, S_PHF, S_QUIET, S_SEEN,
 S_RAW1, S_RAW2, S_FED, S_LEVEL, S_PREDICTED, S_MOVING,
 S_F_ESTIMATE, S_F_CORNER, S_G_CORNER, S_CORRELATION,
 S_STEP, S_LAST, S_HAS_LAST) = range(38)
N_STATE = 38

#: A followed low-pass corner is set anew once the estimate has moved by this fraction since it
#: was last set: a corner 1e-4 off changes nothing the fit sees.
CORNER_UPDATE = 1.0e-4

# Outputs of one sample (float array).
O_A, O_V, O_X, O_SCALE, O_MOTION, O_WEIGHT = range(6)
N_OUT = 6

#: A missing sample is predicted as a sinusoid at the band centre that fades with a time
#: constant of this many of its periods (see `_predicted_input`).
PREDICTION_FADE_PERIODS = 10.0


def butterworth_q(order: int) -> np.ndarray:
    """Q factors of the second-order sections of a Butterworth filter of ``order``.

    An odd order adds a first-order section, marked by Q = 0 (the caller runs it as one pole).

    Examples
    --------
    >>> butterworth_q(4).round(4).tolist()
    [0.5412, 1.3066]
    """
    qs = [
        1.0 / (2.0 * math.cos((2 * k - 1) * math.pi / (2 * order)))
        for k in range(1, order // 2 + 1)
    ]
    if order % 2:
        qs.append(0.0)
    return np.array(qs, dtype=float)


@njit(**KERNEL, inline="always")
def _svf(x, g, k, s, i, highpass):
    """One sample through a TPT (Zavalishin) state-variable filter; states s[i], s[i+1].

    This topology is stable and free of clicks when g changes, and exact in its corner
    (bilinear, prewarped through g = tan(pi f / fs)).
    """
    a1 = 1.0 / (1.0 + g * (g + k))
    a2 = g * a1
    a3 = g * a2
    v3 = x - s[i + 1]
    v1 = a1 * s[i] + a2 * v3
    v2 = s[i + 1] + a2 * s[i] + a3 * v3
    s[i] = 2.0 * v1 - s[i]
    s[i + 1] = 2.0 * v2 - s[i + 1]
    if highpass:
        return x - k * v1 - v2
    return v2


@njit(**KERNEL, inline="always")
def _one_pole(x, g, s, i, highpass):
    """One sample through a TPT first-order filter (bilinear, exact corner); state s[i]."""
    v = (x - s[i]) * g / (1.0 + g)
    low = v + s[i]
    s[i] = low + v
    if highpass:
        return x - low
    return low


@njit(**KERNEL, inline="always")
def _predicted_input(state, rho, cos_wdt):
    """The input assumed for a missing sample: the last two continued as a fading sinusoid.

    y[n] = m + rho (2 cos(w dt) (y[n-1] - m) - rho (y[n-2] - m)), w = 2 pi f_c,
    rho = exp(-f_c dt / P), P = `PREDICTION_FADE_PERIODS`, about the input's slow level m (its
    one-pole mean over P periods, `_fed`). With rho = 1 this is the exact recursion of any
    sinusoid at w about m, so one missing sample of a mode near the band centre is predicted to
    |w1^2 - w^2| dt^2 of its amplitude instead of closing the gap up (which shifts the rest of
    the signal by a sample and compresses time). rho < 1 lets a long gap fade to the level
    instead of ringing on; predicting about the level keeps an offset (a DC-coupled sensor
    reads 9.81 m/s^2 at rest) a constant through a gap.
    """
    fed = state[S_FED]
    if fed < 0.5:
        return 0.0
    y1 = state[S_RAW1]
    if fed < 1.5:
        return y1
    level = state[S_LEVEL]
    return level + rho * (2.0 * cos_wdt * (y1 - level) - rho * (state[S_RAW2] - level))


@njit(**KERNEL, inline="always")
def _correct_prediction(state, y, rho, cos_wdt):
    """A real sample y after k predictions: correct the last one by k / (k + 1) of the error.

    Left as it is, the pair (y, last prediction) carries the prediction's error e as a slope,
    which the recursion of `_predicted_input` turns into a sinusoid of amplitude about
    e / sin(w dt): after every gap that one real sample follows the error would grow. The
    error of a prediction j samples into a gap grows about linearly in j; taking it as linear,
    the last prediction was wrong by k / (k + 1) e, and correcting it removes the linear part,
    so what a run of short gaps carries from one to the next does not build up.
    """
    k = state[S_PREDICTED]
    error = y - _predicted_input(state, rho, cos_wdt)
    state[S_RAW1] += k / (k + 1.0) * error


@njit(**KERNEL, inline="always")
def _fed(state, y, rho):
    """Record y as the input fed to the filters (real or predicted)."""
    state[S_RAW2] = state[S_RAW1]
    state[S_RAW1] = y
    fed = state[S_FED] + 1.0
    # the mean of all inputs so far until that is older than the one-pole's memory, then the
    # one-pole: no start from zero (a DC-coupled sensor) nor from a first sample at a peak
    gain = max(1.0 / fed, 1.0 - rho)
    state[S_LEVEL] += gain * (y - state[S_LEVEL])
    state[S_FED] = min(fed, 1e15)


@njit(**KERNEL)
def condition_step(y, c, state, out):
    """One raw acceleration sample through the conditioner; out gets (a, v, x, scale, motion,
    weight) of the sample (layout ``O_*``), NaN in a, v, x, scale and weight when it is missing.

    The chain (see `estimator.conditioning.conditioner`): a missing input (NaN, inf or beyond
    the input limit) is replaced by its prediction; the band-pass H (high-pass order 2, low-pass
    order 4, its corner set from state[S_F_ESTIMATE] where it follows the estimate) gives the
    band signal; the move detector looks at the raw input above the
    long-ringing modes (`estimator.conditioning.conditioner`, point 7); the optional tilt follows;
    two trapezoidal integrations with a drift high-pass D after each give v and x, and the same
    two D's on a; a', v', x' are divided by the running RMS of a' (never below a floor relative
    to the recording's own running peak level, so the chain is invariant to the signal's scale);
    the least-squares weight is one over the energy of the centre-frequency oscillator through
    (x', v'), or 1 while a move is flagged.
    """
    rho = c[C_RHO]
    cos_wdt = c[C_COS_WDT]
    missing = not abs(y) <= c[C_LIMIT]
    if not missing:
        # the smallest step between two real samples: an ADC's quantum, whose noise the move
        # detector's quiet level cannot go below
        if state[S_HAS_LAST] > 0.5:
            step = abs(y - state[S_LAST])
            if step > 0.0 and (state[S_STEP] == 0.0 or step < state[S_STEP]):
                state[S_STEP] = step
        state[S_LAST] = y
        state[S_HAS_LAST] = 1.0
    if missing:
        y = _predicted_input(state, rho, cos_wdt)
    elif state[S_PREDICTED] > 0.5:
        _correct_prediction(state, y, rho, cos_wdt)
    state[S_PREDICTED] = min(state[S_PREDICTED] + 1.0, 1e15) if missing else 0.0
    _fed(state, y, rho)
    raw = y
    g_lp = c[C_G_LP]
    f_est = state[S_F_ESTIMATE]
    if c[C_LP_RATIO] > 0.0 and f_est > 0.0:
        # the corner follows the estimate, between its lowest and the fixed one
        if not abs(f_est - state[S_F_CORNER]) <= CORNER_UPDATE * f_est:
            # below 0.45 fs, where the tangent cannot wrap
            g = math.tan(math.pi * c[C_DT] * min(c[C_LP_RATIO] * f_est, 0.45 / c[C_DT]))
            g = min(max(g, c[C_G_LP_MIN]), g_lp)
            state[S_F_CORNER] = f_est
            state[S_G_CORNER] = g
            width = (math.atan(g) - math.atan(c[C_G_HP])) / (math.pi * c[C_DT])
            state[S_CORRELATION] = 0.5 / (c[C_DT] * width)  # fs / (2 x band width)
        g_lp = state[S_G_CORNER]
    y = _svf(y, g_lp, c[C_K_LP1], state, S_LP0, False)
    y = _svf(y, g_lp, c[C_K_LP2], state, S_LP2, False)
    y = _svf(y, c[C_G_HP], c[C_K_HP], state, S_HP0, True)
    flag = False
    if c[C_MOTION] > 0.5:
        # rolling noise above the long-ringing modes against its own quiet level
        h = _svf(raw, c[C_G_HF], c[C_K_M1], state, S_M0, True)
        h = _svf(h, c[C_G_HF], c[C_K_M2], state, S_M2, True)
        power = state[S_PHF] + c[C_A_HF] * (h * h - state[S_PHF])
        state[S_PHF] = power
        seen = state[S_SEEN] + 1.0
        state[S_SEEN] = min(seen, 1e15)
        quiet = state[S_QUIET] * c[C_QUIET_RISE]
        if seen <= c[C_WARMUP] or not quiet > 0.0 or power < quiet:
            quiet = power  # down at once; up at most by the rise factor per sample
        # never below the quantisation noise above the detector's corner: a quantum q rounds
        # white noise of variance q^2 / 12 into the input
        quantum = state[S_STEP]
        quiet = max(quiet, quantum * quantum * c[C_STEP_NOISE])
        state[S_QUIET] = quiet
        # a move starts above the threshold and goes on above the release ratio (hysteresis);
        # until the quiet level exists the roller may be moving: the run starts as a move ends
        lim = c[C_RELEASE] if state[S_MOVING] > 0.5 else c[C_THRESHOLD]
        flag = power > lim * lim * quiet or seen <= c[C_WARMUP]
        state[S_MOVING] = 1.0 if flag else 0.0
    if c[C_G_TILT] > 0.0:
        y = c[C_TILT_GAIN] * _one_pole(y, c[C_G_TILT], state, S_TILT, True)
    dt = c[C_DT]
    gd = c[C_G_DRIFT]
    u1 = state[S_I1_OUT] + 0.5 * dt * (y + state[S_I1_IN])
    state[S_I1_IN] = y
    state[S_I1_OUT] = u1
    y1 = _one_pole(u1, gd, state, S_D1, True)
    u2 = state[S_I2_OUT] + 0.5 * dt * (y1 + state[S_I2_IN])
    state[S_I2_IN] = y1
    state[S_I2_OUT] = u2
    xs = _one_pole(u2, gd, state, S_D2, True)
    vs = _one_pole(y1, gd, state, S_D3, True)
    acc = _one_pole(_one_pole(y, gd, state, S_D4, True), gd, state, S_D5, True)
    p = state[S_POW] + c[C_POW_ALPHA] * (acc * acc - state[S_POW])
    state[S_POW] = p
    rms = math.sqrt(p)
    peak = state[S_PEAK] * c[C_PEAK_DECAY]
    state[S_PEAK] = rms if rms > peak else peak
    floor = c[C_FLOOR_REL] * state[S_PEAK]
    scale2 = p + floor * floor
    if not scale2 > 0.0:
        scale2 = 1.0  # nothing but zeros so far: the outputs are zeros at any scale
    scale = math.sqrt(scale2)
    weight = 1.0
    if not flag and c[C_WEIGHTS] > 0.5:
        wc2 = c[C_WC] * c[C_WC]
        energy = 0.5 * wc2 * (wc2 * xs * xs + vs * vs) + floor * floor
        weight = scale2 / energy if energy > 0.0 else 1.0
    out[O_MOTION] = 1.0 if flag else 0.0
    if missing:
        out[O_A] = math.nan
        out[O_V] = math.nan
        out[O_X] = math.nan
        out[O_SCALE] = math.nan
        out[O_WEIGHT] = math.nan
    else:
        out[O_A] = acc / scale
        out[O_V] = vs / scale
        out[O_X] = xs / scale
        out[O_SCALE] = scale
        out[O_WEIGHT] = weight


@njit(**KERNEL, nogil=True)
def condition_block(a, c, state, out):
    """`condition_step` over a block: out[n] gets the outputs of sample n (N x `N_OUT`). The
    GIL is released (the conditioner may run on its own thread, a block ahead of the
    estimator)."""
    for n in range(a.shape[0]):
        condition_step(a[n], c, state, out[n])


def tilt_coefficients(tilt_hz: float, centre_hz: float, fs_hz: float) -> tuple[float, float]:
    """(g, gain) of the tilt's one-pole high-pass at `tilt_hz`, unit gain at `centre_hz`.

    Well below its corner the high-pass is a differentiator, (f / f_c) across the band; `gain`
    makes the digital (bilinear, prewarped) filter's gain exactly 1 at the centre, at any sample
    rate: |H(f)| = t_f / hypot(t_f, g) with t_f = tan(pi f / fs). ``(0, 1)`` when the tilt is
    off (`tilt_hz` = 0).
    """
    if tilt_hz <= 0.0:
        return 0.0, 1.0
    g = math.tan(math.pi * min(tilt_hz, 0.49 * fs_hz) / fs_hz)
    t_c = math.tan(math.pi * centre_hz / fs_hz)
    return g, math.hypot(t_c, g) / t_c
