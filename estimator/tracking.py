"""From theta to what a user reads: frequency and roller position, each with its uncertainty.

Per sample, causal (`tracking_step`, compiled), after the estimator:

* frequency: f = sqrt(theta_k k0 / m0) / (2 pi), the trapezoidal rule's warping removed;
* its uncertainty (1 sigma), from two parts in quadrature: the fit's statistics
  (sigma_f / f = sigma_theta / (2 theta), `estimator.kernels._fit_statistics` and
  `_score_correlation`), and the lag: the
  estimate describes the signal as it was a lag L ago (the mean age of the data behind the fit
  plus the band-pass's group delay), so while the roller moves (a move flagged within the last
  L) the present frequency differs by about the change over L, |f(t) - f(t - L)|; elsewhere
  (a move no flag saw, a dwell) the change holds the lag's part and the fit's scatter between
  the two times, which add in quadrature, and an allowance of (2 sigma_f)^2 for the scatter
  comes off its square: the lag's part is sqrt(max(0, change^2 - (2 sigma_f)^2)). In a dwell
  the frequency does not change and the estimate's own settling is no lag; and the 2-sigma
  band covers every change c (2 sigma_f >= c below 2 sigma_f, 2 sqrt(c^2 - 3 sigma_f^2) >= c
  above);
* a usable signal: the fit explains at least half of its targets' energy (relative residual
  <= 0.5; a clean ringing leaves well under 1 %, band-passed noise 70-97 %). Without one (exact
  zeros, a dead channel, a ringing that has died into the sensor's noise) the output holds the
  last usable estimate, its position uncertainty grows at the roller's speed limit
  (sqrt(sigma_0^2 + (v_max t)^2): in a time t the roller can have moved at most v_max t), and
  the estimate is not converged;
* position: the map's inverse (the same PCHIP pieces as `maps.PositionMap.position_at`), then
  limited to the roller's speed: the output moves at most v_max dt per sample (v_max times the
  time since the last output change after a hold), so a fit of a few samples cannot make it
  jump; its uncertainty adds, in quadrature, the frequency's through the map's slope, the
  calibration's at that position (the rig's fitted parameters and the model error the fit
  leaves) and what the speed limit held back; it is never larger than the RMS distance from the
  position to a point anywhere on the travel (`_spread_on`), what knowing only that the roller
  is on its travel gives (the map's pin range), and twice that reaches the travel's farther
  end, so the 2-sigma band still holds every position on the map's range (a long hold, no
  usable fit yet);
* converged: a usable signal and a frequency uncertainty of at most 1 % (1 sigma).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from estimator.compiled import KERNEL

# Parameters (float array): scalars, then tables at the offsets they give.
(T_FS, T_W0SQ, T_FIXED_F, T_REL_MAX, T_CONVERGED_REL, T_VMAX, T_HAS_MAP,
 T_GD_F0, T_GD_DF, T_GD_N, T_GD_AT, T_MAP_N, T_MAP_AT, T_CAL_N, T_CAL_AT, T_RING,
 T_TRAVEL_LO, T_TRAVEL_HI) = range(18)
N_SCALARS = 18
# State (float array): last outputs, hold counter, ring buffer of raw frequencies after.
(Z_F, Z_SF, Z_X, Z_SX, Z_HELD, Z_HAS, Z_POS, Z_SINCE_UPDATE, Z_SINCE_MOVE) = range(9)
N_STATE_SCALARS = 9
# Outputs of one sample.
(R_F, R_F_RAW, R_SF, R_X, R_SX, R_IN, R_CONVERGED, R_USABLE) = range(8)
N_RESULTS = 8

#: Largest relative residual of a usable fit (see the module notes).
USABLE_RELATIVE_RESIDUAL = 0.5
#: Largest relative frequency uncertainty (1 sigma) of a converged estimate.
CONVERGED_RELATIVE_STD = 0.01


@njit(**KERNEL, inline="always")
def _interval(o, at, n, x):
    """Index i of the interval [o[at + i], o[at + i + 1]] that holds x, for n >= 2 ascending
    knots at o[at:] (0 below the first knot, n - 2 above the last)."""
    lo = 0
    hi = n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if o[at + mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


@njit(**KERNEL, inline="always")
def _table(o, at, n, x):
    """Linear interpolation in a table of n (x, y) pairs stored as x's then y's at o[at:]."""
    if n < 1:
        return 0.0
    if n == 1 or x <= o[at]:
        return o[at + n]
    if x >= o[at + n - 1]:
        return o[at + 2 * n - 1]
    lo = _interval(o, at, n, x)
    hi = lo + 1
    x0 = o[at + lo]
    x1 = o[at + hi]
    return o[at + n + lo] + (o[at + n + hi] - o[at + n + lo]) * (x - x0) / (x1 - x0)


@njit(**KERNEL, inline="always")
def _spread_on(v, lo, hi):
    """RMS distance from v (clipped to [lo, hi]) to a point uniform on [lo, hi].

    sqrt((a^3 + b^3) / (3 (a + b))) with a, b the distances to the two ends: span / sqrt(12)
    at the middle, span / sqrt(3) at an end; twice it is at least max(a, b), the farther end.
    """
    span = hi - lo
    if not span > 0.0:
        return 0.0
    a = min(max(v - lo, 0.0), span)
    b = span - a
    return math.sqrt((a * a * a + b * b * b) / (3.0 * span))


@njit(**KERNEL, inline="always")
def _inverse_map(o, f):
    """(position, d position / d f, inside) of the map's PCHIP inverse at frequency f.

    Outside the map the position is its end, the slope the end's, inside False.
    """
    n = int(o[T_MAP_N])
    at = int(o[T_MAP_AT])
    lo = o[at]
    hi = o[at + n - 1]
    inside = lo <= f <= hi
    fc = min(max(f, lo), hi)
    a = _interval(o, at, n, fc)
    c = at + n + 4 * a
    d = fc - o[at + a]
    c3 = o[c]
    c2 = o[c + 1]
    c1 = o[c + 2]
    c0 = o[c + 3]
    return ((c3 * d + c2) * d + c1) * d + c0, (3.0 * c3 * d + 2.0 * c2) * d + c1, inside


@njit(**KERNEL)
def tracking_step(theta_k, var_k, rel, age, moving, o, z, res):
    """One sample from the estimator's theta_k and fit statistics to the outputs (module notes).

    res gets (layout ``R_*``): frequency, raw frequency, frequency sigma, position, position
    sigma, inside the map (1/0), converged (1/0), usable signal (1/0); NaN where not defined.
    """
    fs = o[T_FS]
    if o[T_W0SQ] > 0.0:
        w2 = theta_k * o[T_W0SQ]
        f_est = math.sqrt(w2) / (2.0 * math.pi) if w2 > 0.0 else math.nan
        f_raw = fs / math.pi * math.atan(math.pi * f_est / fs)
        rel_std = 0.5 * math.sqrt(var_k) / theta_k if var_k >= 0.0 and theta_k > 0.0 \
            else math.nan
    else:
        f_raw = o[T_FIXED_F]
        rel_std = 0.0
    usable = math.isfinite(f_raw) and math.isfinite(rel_std) and rel <= o[T_REL_MAX]
    # the ring buffer of raw frequencies gives f(t - L)
    ring = int(o[T_RING])
    pos = int(z[Z_POS])
    z[N_STATE_SCALARS + pos] = f_raw
    lag = age if math.isfinite(age) else 0.0
    if math.isfinite(f_raw) and o[T_GD_N] > 0:
        gd_n = int(o[T_GD_N])
        k = (f_raw - o[T_GD_F0]) / o[T_GD_DF]
        k = min(max(k, 0.0), gd_n - 1.0)
        i = min(int(k), gd_n - 2) if gd_n > 1 else 0
        at = int(o[T_GD_AT])
        gd = o[at + i] + (o[at + i + 1] - o[at + i]) * (k - i) if gd_n > 1 else o[at]
        lag += gd * fs
    back = min(int(lag + 0.5), ring - 1)
    past = z[N_STATE_SCALARS + (pos - back) % ring]
    z[Z_POS] = (pos + 1) % ring
    z[Z_SINCE_MOVE] = 0.0 if moving else z[Z_SINCE_MOVE] + 1.0
    lag_std = 0.0
    if math.isfinite(past) and math.isfinite(f_raw):
        # the estimate describes the signal as it was a lag ago: as far as the estimate moved
        # over that lag, the signal has moved since. Right after a flagged move all of it
        # counts; elsewhere (a move no flag saw, a dwell) what the fit's own scatter explains
        # (an allowance of two of its standard deviations, off the square) does not
        change = abs(f_raw - past)
        if z[Z_SINCE_MOVE] <= back:
            lag_std = change
        elif math.isfinite(rel_std):
            lag_std = math.sqrt(max(0.0, change * change - (2.0 * rel_std * f_raw) ** 2))
    has = z[Z_HAS] > 0.5
    if usable:
        f_out = f_raw
        sf = math.sqrt((rel_std * f_raw) ** 2 + lag_std * lag_std)
        z[Z_HELD] = 0.0
    elif has:
        f_out = z[Z_F]
        sf = z[Z_SF]
        z[Z_HELD] += 1.0
    else:
        f_out = f_raw
        sf = math.inf
    x = math.nan
    sx = math.nan
    inside = False
    if o[T_HAS_MAP] > 0.5 and math.isfinite(f_out):
        xz, slope, inside = _inverse_map(o, f_out)
        vmax = o[T_VMAX]
        if usable:
            if has and math.isfinite(z[Z_X]):
                budget = vmax * (1.0 + z[Z_SINCE_UPDATE]) / fs
                x = min(max(xz, z[Z_X] - budget), z[Z_X] + budget)
            else:
                x = xz
            cal = _table(o, int(o[T_CAL_AT]), int(o[T_CAL_N]), x)
            outside = 0.0
            if not inside:
                n = int(o[T_MAP_N])
                at = int(o[T_MAP_AT])
                end = min(max(f_out, o[at]), o[at + n - 1])
                outside = abs(f_out - end) * abs(slope)
            sx = math.sqrt((slope * sf) ** 2 + cal * cal + (x - xz) ** 2 + outside * outside)
            z[Z_SINCE_UPDATE] = 0.0
        elif has:
            x = z[Z_X]
            grown = vmax * z[Z_HELD] / fs
            sx = math.sqrt(z[Z_SX] ** 2 + grown * grown)
            if abs(slope) > 0.0:
                sf = math.sqrt(z[Z_SF] ** 2 + (grown / slope) ** 2)
            z[Z_SINCE_UPDATE] += 1.0
        else:
            x = xz
            sx = math.inf
        sx = min(sx, _spread_on(x, o[T_TRAVEL_LO], o[T_TRAVEL_HI]))
    if usable:
        z[Z_F] = f_out
        z[Z_SF] = sf
        z[Z_X] = x
        z[Z_SX] = sx
        z[Z_HAS] = 1.0
    res[R_F] = f_out
    res[R_F_RAW] = f_raw
    res[R_SF] = sf
    res[R_X] = x
    res[R_SX] = sx
    res[R_IN] = 1.0 if inside else 0.0
    converged = usable and sf <= o[T_CONVERGED_REL] * f_out
    res[R_CONVERGED] = 1.0 if converged else 0.0
    res[R_USABLE] = 1.0 if usable else 0.0


def parameter_difference(saved: np.ndarray, own: np.ndarray) -> str:
    """What two output stages' parameter arrays (`TrackingTables.parameter_array`) differ in,
    in words: the first of the sample rate, the speed limit, the nominal model, the band (its
    group delay), the map and the calibration that differs (for arrays that differ)."""
    saved = np.asarray(saved, dtype=float).reshape(-1)
    if saved.size < N_SCALARS:
        return "parameters of another layout"
    if saved[T_FS] != own[T_FS]:
        return f"a sample rate of {saved[T_FS]:.9g} Hz (here {own[T_FS]:.9g} Hz)"
    if saved[T_VMAX] != own[T_VMAX]:
        return f"a roller speed limit of {saved[T_VMAX]:.6g} m/s (here {own[T_VMAX]:.6g} m/s)"
    if saved[T_W0SQ] != own[T_W0SQ] or saved[T_FIXED_F] != own[T_FIXED_F]:
        return "another nominal model"

    def part(o: np.ndarray, start: int, stop: int | None) -> np.ndarray:
        return o[int(o[start]):int(o[stop]) if stop is not None else o.size]

    for name, start, stop, scalars in (
            ("another band (its group delay)", T_GD_AT, T_MAP_AT, (T_GD_F0, T_GD_DF, T_GD_N)),
            ("another map", T_MAP_AT, T_CAL_AT, (T_MAP_N, T_HAS_MAP, T_TRAVEL_LO, T_TRAVEL_HI)),
            ("another calibration", T_CAL_AT, None, (T_CAL_N,))):
        if (any(saved[i] != own[i] for i in scalars)
                or not np.array_equal(part(saved, start, stop), part(own, start, stop))):
            return name
    return "other output settings"


@dataclass(frozen=True)
class TrackingTables:
    """What the output stage knows besides the estimate, as plain arrays (no map object).

    Attributes
    ----------
    fs_hz
        Sample rate.
    w0_squared
        k0 / m0 of the nominal model ((rad/s)^2); 0 when stiffness is not estimated.
    fixed_frequency_hz
        The nominal frequency (used when stiffness is not estimated).
    group_delay_f0_hz, group_delay_df_hz, group_delay_s
        The estimation path's group delay on a uniform frequency grid (empty: none).
    map_knots_hz, map_coefficients
        The map's inverse PCHIP: frequency knots (ascending) and per interval (c3, c2, c1, c0)
        in powers of (f - knot); empty without a map.
    calibration_position_m, calibration_std_m
        The calibration's position uncertainty (1 sigma) by position (empty: none).
    max_speed_m_s
        The roller's speed limit.
    ring_samples
        Longest lag (samples) the ring buffer of raw frequencies holds.
    """

    fs_hz: float
    w0_squared: float
    fixed_frequency_hz: float
    group_delay_f0_hz: float = 0.0
    group_delay_df_hz: float = 1.0
    group_delay_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    map_knots_hz: np.ndarray = field(default_factory=lambda: np.zeros(0))
    map_coefficients: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    calibration_position_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    calibration_std_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    max_speed_m_s: float = math.inf
    ring_samples: int = 2

    def parameter_array(self) -> np.ndarray:
        """The kernel's parameter array (layout ``T_*``, tables after the scalars)."""
        gd = np.asarray(self.group_delay_s, dtype=float).reshape(-1)
        knots = np.asarray(self.map_knots_hz, dtype=float).reshape(-1)
        coef = np.asarray(self.map_coefficients, dtype=float).reshape(-1)
        cal_x = np.asarray(self.calibration_position_m, dtype=float).reshape(-1)
        cal_s = np.asarray(self.calibration_std_m, dtype=float).reshape(-1)
        head = np.zeros(N_SCALARS)
        head[T_FS] = self.fs_hz
        head[T_W0SQ] = self.w0_squared
        head[T_FIXED_F] = self.fixed_frequency_hz
        head[T_REL_MAX] = USABLE_RELATIVE_RESIDUAL
        head[T_CONVERGED_REL] = CONVERGED_RELATIVE_STD
        head[T_VMAX] = self.max_speed_m_s
        head[T_HAS_MAP] = 1.0 if knots.size >= 2 else 0.0
        head[T_GD_F0] = self.group_delay_f0_hz
        head[T_GD_DF] = self.group_delay_df_hz
        head[T_GD_N] = gd.size
        head[T_GD_AT] = N_SCALARS
        head[T_MAP_N] = knots.size
        head[T_MAP_AT] = N_SCALARS + gd.size
        head[T_CAL_N] = cal_x.size
        head[T_CAL_AT] = N_SCALARS + gd.size + knots.size + coef.size
        head[T_RING] = max(int(self.ring_samples), 2)
        o = np.concatenate([head, gd, knots, coef, cal_x, cal_s])
        if knots.size >= 2:
            # the travel: the map's inverse at its lowest and highest frequencies
            ends = (_inverse_map(o, knots[0])[0], _inverse_map(o, knots[-1])[0])
            o[T_TRAVEL_LO], o[T_TRAVEL_HI] = min(ends), max(ends)
        return o

    def initial_state(self) -> np.ndarray:
        """The kernel's state at the start: nothing known yet, an empty ring buffer."""
        state = np.zeros(N_STATE_SCALARS + max(int(self.ring_samples), 2))
        state[Z_F] = state[Z_SF] = state[Z_X] = state[Z_SX] = math.nan
        state[N_STATE_SCALARS:] = math.nan
        state[Z_SINCE_MOVE] = 1e15  # no move seen yet
        return state
