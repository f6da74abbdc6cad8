"""Causal signal conditioning: raw acceleration -> consistent (a, v, x) for the regression.

The estimator fits ``a = -(k/m) x - (c/m) v`` sample by sample. On a real recording only the
acceleration is measured; velocity and displacement come from integrating it, and the
acceleration carries things the single-DOF model does not: the second mode (about 6 f1 on a
cantilever), a DC offset and drift (the sensor is AC coupled), ADC noise. The conditioner

1. band-passes the acceleration around the first mode, ``y = H a`` (Butterworth high-pass and
   low-pass cascades, corners as ratios of a centre frequency ``f_c``);
2. integrates it twice with the trapezoidal rule (Newmark average acceleration),
   ``I(z) = (dt/2) (1 + z^-1) / (1 - z^-1)``, with a first-order high-pass ``D`` (corner
   ``drift_ratio * f_c``) after each integration, so that offsets and random-walk drift decay
   instead of growing;
3. applies the *same* total linear filtering to all three outputs::

       a' = D D y,   v' = D I D y = I (D D y),   x' = D I D I y = I I (D D y)

   D and I are linear and time-invariant, so they commute: v' is exactly the trapezoidal
   integral of a', and x' of v'. For a free response ``y`` of the single-DOF model (a sum of
   ``exp(s t)`` terms with s a root of ``s^2 + 2 zeta w s + w^2``), every filter multiplies each
   term by the same complex number H(s) D(s)^2, so ``a' = -w^2 x' - 2 zeta w v'`` still holds
   (up to the trapezoidal rule's frequency warping, ``tan(w dt/2)/(w dt/2) - 1``: 2e-4 at
   40 Hz and 5 kS/s). Filtering a, v and x differently would break this and bias theta;
4. optionally divides a', v', x' by one common running scale (RMS of a' over
   ``normalise_time_s``): the regression is homogeneous in (a, v, x), so a common factor leaves
   theta unchanged, while the estimator's adaptation speed no longer depends on the response
   amplitude, which varies 30-fold within a trial;
5. with ``normalise_mode = "energy"``, also gives every sample a least-squares weight
   ``w_n = s_n^2 / (w_c^2 (w_c^2 x_n^2 + v_n^2) / 2)`` (s_n the common scale, w_c = 2 pi f_c):
   one over the instantaneous energy of the centre-frequency oscillator through the state
   (as a mean square: half its squared acceleration amplitude), about 1 for a single mode at
   w_c. The estimator's history and RLS weigh the equation of sample n by
   w_n; its observer does not see the weights, so the kinematic relations stay exact. A single
   mode satisfies ``a = -w^2 x - 2 zeta w v`` at every sample, so no weighting can bias it;
   the weights choose what a fit returns when a second, weaker component shares the band. The
   energy-weighted fit ("rms") returns the energy-weighted mean of the two w^2; the
   phase-uniform one follows the dominant component, whose phasor the weaker one only wobbles
   around and never encircles (the mean rotation rate of the state in the phase plane is the
   dominant frequency). On DROPBEAR a roller-coupled component at 24-25 Hz shares the band near
   home; see docs/data-and-conditioning.md, section 5c.

   Scale and energy never fall below ``normalise_floor_m_s2``, so noise in a quiet stretch is
   not blown up.

The band can follow the current frequency estimate (``track = True``): the caller passes the
centre frequency with every block (or every sample). Only H varies; D and I stay fixed, so the
kinematic relations between a', v', x' stay exact.

All of it is causal (sample n uses samples 0..n only) and keeps its state between calls, so
processing a signal in blocks gives bit-identical results to one call on the whole signal.
The per-sample loop is compiled with numba.

A missing input sample (NaN or +-inf: a dropped or missing reading; or a value beyond
``input_limit_m_s2``, which no accelerometer gives) gives NaN for a', v', x', the scale and the
weight at that sample, and the estimator skips it (and counts it). The filters, integrators and
detectors run on through the gap on a prediction of the missing input (`_predicted_input`: a
sinusoid at the band centre that fades over ten of its periods), so time goes on; the first real
sample after a gap corrects the last prediction (`_correct_prediction`), so gaps in quick
succession cannot build its error up. Closing a gap up instead (filtering the next good sample
as if it followed the last one) compresses time: a fraction p of scattered missing samples
raised every frequency by about p.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numba import njit

from estimator.errors import SettingsError

__all__ = [
    "CONDITIONING_KEYS",
    "ConditioningSettings",
    "ConditionedSignals",
    "Conditioner",
    "condition",
    "butterworth_q",
    "unwarp_frequency_hz",
]


@dataclass(frozen=True)
class ConditioningSettings:
    """Settings of the causal conditioner (a rig's or a config's ``[conditioning]`` section).

    All corners are ratios of the centre frequency f_c, the first-mode frequency the band is
    built around (the nominal model's frequency, or the current estimate when tracking), so
    one setting carries over to another beam.

    Why the defaults (measured on four DROPBEAR recordings, docs/data-and-conditioning.md):

    * band 0.7-1.5 f_c, Butterworth order 4 each side, with f_c the geometric middle of the
      rig's first-mode range (sqrt(f_min f_max)): the roller moves f1 over 0.77-1.23 f_c
      (26.2-42 Hz on DROPBEAR, f_c = 34.2 Hz from the map's 25.3-46.3 Hz), which the band
      passes with margins of about 9 % and 22 %; mode
      2 sits at >= 6 f_min >= 4.7 f_c, where the low-pass skirt gives (1.5 / 4.7)^4 = 1/96
      (-40 dB). Gain and phase inside the band do not matter (a, v, x see the same filter),
      but a narrower band rings longer after every jolt and a wider one lets mode 2 in.
    * drift corner 0.1 f_c: a decade below the mode, so D's own transient after a jolt
      (time constant 1 / (2 pi 0.1 f_c), about 50 ms at 30 Hz) dies within the 100 ms the
      evaluation skips, while an offset after the jolt cannot pile up in v and x.
    * normalise over 0.3 s: long against one period and against a 67 ms estimator memory (the
      scale must look constant to the observer), short against the ringing decay time
      1 / (zeta w) of 1-5 s, so the 30-fold amplitude changes between moves are evened out.
      ``normalise_mode = "energy"`` (phase-uniform weights, see the module docstring) is the
      choice when a second component shares the band; the library default stays ``"rms"``.
    * floor 0.02 m/s^2: about three ADC steps of a 2 V/g channel (1.22 mV = 0.006 m/s^2), so
      quiet stretches are not blown up to unit size.

    Parameters
    ----------
    center_hz
        Fixed centre frequency f_c. ``None``: the caller gives it (normally the nominal reduced
        model's first-mode frequency).
    band_low_ratio, band_high_ratio
        High-pass and low-pass corners of H as ratios of f_c (low < 1 < high).
    band_order
        Butterworth order of each side of H (1-8). Mode 2 at about 6 f1 is attenuated by about
        ``(6 / band_high_ratio) ** band_order`` relative to mode 1.
    drift_ratio
        Corner of the drift-control high-pass D as a ratio of f_c (well below band_low_ratio).
    track
        Let H follow a centre frequency given with every call (the current estimate).
    track_min_hz, track_max_hz
        Bounds on a tracked centre frequency (a wild estimate must not drag the band away).
    normalise
        Divide a', v', x' by a common running RMS of a'.
    normalise_mode
        ``"rms"``: that alone (samples keep their energy weighting within a few periods).
        ``"energy"``: also output phase-uniform least-squares weights, one over the energy of
        the centre-frequency oscillator through (x', v') (see the module docstring). Needs
        ``normalise``.
    normalise_time_s
        Time constant of the running mean square.
    normalise_floor_m_s2
        Smallest scale (m/s^2): in quiet stretches the signals are not blown up to unit size.
    motion_reset
        Flag the samples where the roller moves (``ConditionedSignals.motion``), so that the
        estimator restarts its memory there. A move is a rolling contact: it shakes the beam
        with broadband content far above the first mode, which a free ring-down does not have.
        Flagged while e_hf > motion_threshold * (e_band + normalise_floor_m_s2), with e_hf the
        RMS over motion_hf_time_s of the raw acceleration high-passed (Butterworth, order 4)
        at motion_hf_ratio * f_c, and e_band the RMS over motion_band_time_s of the band-passed
        acceleration H a. Ratios, so one setting fits any amplitude and beam.
    motion_hf_ratio, motion_threshold, motion_hf_time_s, motion_band_time_s
        See motion_reset. Defaults 3 f_c (above the band, below mode 2 at >= 4.7 f_c), 5, 5 ms
        and 50 ms (measured on DS8: e_hf / e_band stays below 1-4 while the beam rings freely
        and rises to 7-90 during a move).
    motion_end_ratio, motion_end_threshold
        When a move ends (0 = off: when the flag above drops; used with motion_reset only, and
        the ratio must lie above the band). e_hf above includes mode 2, whose ring-down after
        the jolt decides when that flag drops, not the roller: on DS8 it drops up to 60 ms
        before a slowing roller stops, or 100 ms after it stopped. With
        motion_end_ratio > 0 a flagged move goes on while e_end > motion_end_threshold *
        (e_band + normalise_floor_m_s2), e_end the RMS over motion_hf_time_s of the raw
        acceleration high-passed (Butterworth, order 4) at motion_end_ratio * f_c: above the
        modes that ring for long (stiffness-proportional damping: zeta_n = beta w_n / 2), so
        e_end is the rolling contact's broadband noise, which stops with the roller. It only
        prolongs a move; it never starts one (rolling noise alone would flag the beam's own
        quiet bursts). The `dropbear-ds8` rig uses 20 f_c (685 Hz, between mode 2 at <= 310 Hz
        and mode 4; mode 2's top, 310 Hz, is 29 dB down, its 160-200 Hz 45-53 dB) and 0.3
        (measured on the 10steps trials: e_end / e_band has median 0.6-0.8, 10-90 % 0.1-3, while
        the roller rolls faster than 5 cm/s, and median 0.02, 90 % 0.07-0.1, once it stands).
    motion_end_max_s
        The longest the move-end detector holds a move after the move flag dropped (0.1 s, the
        memory; on DS8 it holds for up to 100 ms, the longest while the move flag dips in the
        middle of a roll, and bounds 0.1-0.3 s give the same figures). A bound, so that an
        accelerometer whose noise above the cut is large against a quiet beam cannot hold the
        flag, and the estimator's memory, for good (measured with 0.1 m/s^2 of added white
        noise: without the bound two random dwells never settle, with it one, as without the
        detector).
    tilt_ratio
        0 (default): off. Else the corner, as a ratio of the fixed centre f_c, of a first-order
        high-pass that follows H on the estimation path only (the move detectors see H a),
        scaled to unit gain at f_c: well below its corner it is a differentiator, (f / f_c) to
        within (1 - (f / f_c)^2) / (2 tilt_ratio^2) (0.6 % at 1.5 f_c for tilt_ratio = 10), so
        the regression on (a', v', x') is that of the differentiated equation,
        d(a)/dt = -w^2 v - 2 zeta w a, and weighs each component by its velocity power instead
        of its displacement power. One mode alone comes out as before (every filter is the same
        on a', v' and x'). A component below mode 1 (DROPBEAR's roller-coupled one) then pulls
        the fit (f2 / f1)^2 less, and one *above* mode 1 as much more: use it where the
        contamination lies below the mode. Must lie above band_high_ratio; the `dropbear-ds8`
        rig uses 10 (docs/data-and-conditioning.md, section 5k).
    input_limit_m_s2
        An input sample beyond +-this (m/s^2) is treated as missing, as NaN and inf are: it is
        a corrupt value, and one sample of 1e38 would hold the running scale up for a minute
        (its mean square forgets over ``normalise_time_s``), one of 1e160 would overflow the
        filters. The default, 1e12 m/s^2, only keeps the arithmetic safe: it is a million times
        the largest shock accelerometers' range (about 100,000 g), and above what a simulated
        unit displacement gives at 100 kHz. A rig sets its channel's own range (the
        `dropbear-ds8` rig: 100 m/s^2, twice the +-5 g its 2 V/g channel can record), so that
        a corrupt value cannot disturb the estimate either.
    """

    center_hz: float | None = None
    band_low_ratio: float = 0.7
    band_high_ratio: float = 1.5
    band_order: int = 4
    drift_ratio: float = 0.1
    track: bool = False
    track_min_hz: float = 1.0
    track_max_hz: float = 1.0e4
    normalise: bool = True
    normalise_mode: str = "rms"
    normalise_time_s: float = 0.3
    normalise_floor_m_s2: float = 0.02
    motion_reset: bool = False
    motion_hf_ratio: float = 3.0
    motion_threshold: float = 5.0
    motion_hf_time_s: float = 0.005
    motion_band_time_s: float = 0.05
    motion_end_ratio: float = 0.0
    motion_end_threshold: float = 0.3
    motion_end_max_s: float = 0.1
    tilt_ratio: float = 0.0
    input_limit_m_s2: float = 1.0e12
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        _validate(self)

    @classmethod
    def from_mapping(
        cls, mapping: Mapping[str, Any], source: str | None = None
    ) -> ConditioningSettings:
        """Settings from the keys of a ``[conditioning]`` section.

        Raises
        ------
        SettingsError
            Unknown key, wrong type or value out of range; the message names the key and the
            source.
        """
        where = f" ({source})" if source else ""
        if not isinstance(mapping, Mapping):
            raise SettingsError(f"conditioning settings{where}: [conditioning] must be a table")
        types = {f.name: f.type for f in fields(cls) if f.name != "source"}
        kwargs: dict[str, Any] = {}
        for key, value in mapping.items():
            if key not in types:
                raise SettingsError(
                    f"conditioning settings{where}: unknown key [conditioning] {key!r} "
                    f"(known: {', '.join(sorted(types))})"
                )
            kwargs[key] = _convert(key, value, where)
        return cls(**kwargs, source=source)

    def centre_hz(self, default_hz: float) -> float:
        """The fixed band's centre: ``center_hz`` when set, else `default_hz` (the nominal f1)."""
        return self.center_hz if self.center_hz is not None else float(default_hz)

    def band_hz(self, default_centre_hz: float) -> tuple[float, float]:
        """The fixed band-pass corners (low, high) in Hz around `centre_hz`."""
        fc = self.centre_hz(default_centre_hz)
        return self.band_low_ratio * fc, self.band_high_ratio * fc

    def to_dict(self) -> dict[str, object]:
        """The ``[conditioning]`` keys and values (``center_hz`` omitted when None)."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "source"}
        if out["center_hz"] is None:
            del out["center_hz"]
        return out


#: The keys of a ``[conditioning]`` section. They may also sit in the ``[estimator]`` section
#: (architecture contract); pass them as ``ignore_keys`` to the estimator settings there.
CONDITIONING_KEYS: frozenset[str] = frozenset(
    f.name for f in fields(ConditioningSettings) if f.name != "source"
)

_BOOL_KEYS = ("track", "normalise", "motion_reset")
_INT_KEYS = ("band_order",)
#: Choices of the string keys (checked in `_validate`).
_CHOICE_KEYS: dict[str, tuple[str, ...]] = {"normalise_mode": ("rms", "energy")}
# The kernel's normalisation switch.
_NORMALISE_OFF, _NORMALISE_RMS, _NORMALISE_ENERGY = 0, 1, 2
_NORMALISE_CODES = {"rms": _NORMALISE_RMS, "energy": _NORMALISE_ENERGY}


def _convert(key: str, value: Any, where: str) -> Any:
    def bad(expected: str) -> SettingsError:
        return SettingsError(
            f"conditioning settings{where}: [conditioning] {key} must be {expected}, "
            f"got {value!r}"
        )

    if key in _BOOL_KEYS:
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if key in _INT_KEYS:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("an integer")
        return value
    if key in _CHOICE_KEYS:
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise bad("a number")
    return float(value)


def _validate(s: ConditioningSettings) -> None:
    where = f" ({s.source})" if s.source else ""

    def fail(key: str, message: str) -> None:
        raise SettingsError(f"conditioning settings{where}: [conditioning] {key} {message}")

    for name in (
        "band_low_ratio",
        "band_high_ratio",
        "drift_ratio",
        "track_min_hz",
        "track_max_hz",
        "normalise_time_s",
        "motion_hf_ratio",
        "motion_threshold",
        "motion_hf_time_s",
        "motion_band_time_s",
        "motion_end_threshold",
        "motion_end_max_s",
        "input_limit_m_s2",
    ):
        value = getattr(s, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            fail(name, f"must be a finite number > 0, got {value!r}")
    if not (math.isfinite(s.motion_end_ratio) and s.motion_end_ratio >= 0):
        fail("motion_end_ratio", f"must be a finite number >= 0 (0 = off), got "
             f"{s.motion_end_ratio!r}")
    if 0 < s.motion_end_ratio <= s.band_high_ratio:
        fail("motion_end_ratio", f"must lie above the band (band_high_ratio = "
             f"{s.band_high_ratio}), got {s.motion_end_ratio}: there it would measure mode 1 "
             "itself and hold every move to motion_end_max_s")
    if not (math.isfinite(s.tilt_ratio) and s.tilt_ratio >= 0):
        fail("tilt_ratio", f"must be a finite number >= 0 (0 = off), got {s.tilt_ratio!r}")
    if 0 < s.tilt_ratio <= s.band_high_ratio:
        fail("tilt_ratio", f"must lie above the band (band_high_ratio = {s.band_high_ratio}), "
             f"got {s.tilt_ratio}: only well below its corner is the high-pass a "
             "differentiator")
    if s.center_hz is not None and not (math.isfinite(s.center_hz) and s.center_hz > 0):
        fail("center_hz", f"must be a finite number > 0, got {s.center_hz!r}")
    if not s.band_low_ratio < 1.0 < s.band_high_ratio:
        fail(
            "band_low_ratio",
            f"and band_high_ratio must bracket 1 (the band holds its centre), got "
            f"{s.band_low_ratio} and {s.band_high_ratio}",
        )
    if not s.drift_ratio < s.band_low_ratio:
        fail("drift_ratio", f"must be below band_low_ratio ({s.band_low_ratio}), got "
             f"{s.drift_ratio}")
    if isinstance(s.band_order, bool) or not isinstance(s.band_order, int):
        fail("band_order", f"must be an integer, got {s.band_order!r}")
    if not 1 <= s.band_order <= 8:
        fail("band_order", f"must be between 1 and 8, got {s.band_order}")
    if not s.track_min_hz < s.track_max_hz:
        fail("track_min_hz", f"must be below track_max_hz, got {s.track_min_hz}")
    for key, choices in _CHOICE_KEYS.items():
        if getattr(s, key) not in choices:
            quoted = " or ".join(f'"{c}"' for c in choices)
            fail(key, f"must be {quoted}, got {getattr(s, key)!r}")
    if s.normalise_mode == "energy" and not s.normalise:
        fail("normalise_mode", '= "energy" needs normalise = true (its weights are relative to '
             "the common scale)")
    if not (math.isfinite(s.normalise_floor_m_s2) and s.normalise_floor_m_s2 > 0):
        fail("normalise_floor_m_s2", f"must be a finite number > 0, got "
             f"{s.normalise_floor_m_s2!r}")


def butterworth_q(order: int) -> np.ndarray:
    """Q factors of the second-order sections of a Butterworth filter of ``order``.

    An odd order adds a first-order section, marked by Q = 0 (the caller runs it as one pole).
    """
    qs = [
        1.0 / (2.0 * math.cos((2 * k - 1) * math.pi / (2 * order)))
        for k in range(1, order // 2 + 1)
    ]
    if order % 2:
        qs.append(0.0)
    return np.array(qs, dtype=float)


@dataclass(frozen=True)
class ConditionedSignals:
    """Output of the conditioner for a block of N samples.

    ``acceleration`` (m/s^2), ``velocity`` (m/s), ``displacement`` (m) are divided by ``scale``
    (m/s^2 per unit) when normalising; ``scale`` is all ones otherwise. Multiply by ``scale``
    to get SI units back (of the band-passed signals; with ``tilt_ratio`` they are also
    shaped by about f / f_c). A missing input sample gives NaN in all four at that sample (the
    filters run on its prediction), and ``motion`` as the detector saw that prediction.
    ``weight`` (``normalise_mode = "energy"`` only) is the least-squares weight of each sample,
    to pass to `estimator.Estimator.update`; it is 1 for a single mode at f_c and NaN at
    missing samples.
    """

    acceleration: np.ndarray
    velocity: np.ndarray
    displacement: np.ndarray
    scale: np.ndarray
    motion: np.ndarray | None = None  # bool per sample (all False without motion_reset)
    weight: np.ndarray | None = None  # least-squares weight per sample ("energy" mode; else None)


# State layout (float array): filter sections first, then the fixed chain.
# Each H section holds 2 states (TPT state-variable filter); then:
(_S_I1_IN, _S_I1_OUT, _S_D1, _S_I2_IN, _S_I2_OUT, _S_D2, _S_D3, _S_D4, _S_D5, _S_POW) = range(10)
# the move detector: two TPT sections of the order-4 high-pass, then the two mean squares
(_S_M0, _S_M1, _S_M2, _S_M3, _S_PHF, _S_PBAND) = range(10, 16)
# the move-end detector: its high-pass sections, its mean square, samples held so far + 1
(_S_E0, _S_E1, _S_E2, _S_E3, _S_PEND, _S_HELD) = range(16, 22)
# the missing-sample predictor: the last two inputs fed to the filters, how many were fed, and
# the slow level of the fed input
(_S_RAW1, _S_RAW2, _S_FED, _S_LEVEL) = range(22, 26)
_S_TILT = 26  # the tilt high-pass
_S_PREDICTED = 27  # how many inputs in a row, up to the last, were predictions
_N_FIXED = 28
# Slots that states saved by earlier versions lack (they are last, newest last): without the
# prediction flag; also without the tilt; also without the missing-sample predictor; also
# without the move-end detector.
_N_PREDICTED = 1
_N_TILT = 1
_N_PREDICTOR = 4
_N_MOVE_END = 6
#: A missing sample is predicted as a sinusoid at the band centre that fades with a time
#: constant of this many of its periods (see `_predicted_input`).
PREDICTION_FADE_PERIODS = 10.0


@njit(cache=True)
def _svf(x, g, k, s, i, highpass):
    """One sample through a TPT (Zavalishin) state-variable filter; states s[i], s[i+1].

    This topology stays stable and free of clicks when g changes from sample to sample, which
    a direct-form biquad does not guarantee (needed for the tracking band).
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


@njit(cache=True)
def _one_pole(x, g, s, i, highpass):
    """One sample through a TPT first-order filter (bilinear, exact corner); state s[i]."""
    v = (x - s[i]) * g / (1.0 + g)
    low = v + s[i]
    s[i] = low + v
    if highpass:
        return x - low
    return low


@njit(cache=True)
def _predicted_input(state, base, rho, cos_wdt):
    """The input assumed for a missing sample: the last two continued as a fading sinusoid at f.

    y[n] = m + rho (2 cos(w dt) (y[n-1] - m) - rho (y[n-2] - m)), w = 2 pi f, rho = exp(-f dt /
    P), P = `PREDICTION_FADE_PERIODS`, about the input's slow level m (its one-pole mean over P
    periods, `_fed`); the caller passes rho and cos(w dt), which change only with the centre.
    With rho = 1 this is the exact recursion of any sinusoid at w about m, so one missing sample
    of a mode at w1 near the band centre is predicted to |w1^2 - w^2| dt^2 of its amplitude
    (6.5e-4 at 5 kS/s for 26.2 against 33.2 Hz) instead of closing the gap up, which shifts the
    rest of the signal by a sample and compresses time. rho < 1 lets a long gap fade to the
    level over P periods instead of ringing on; predicting about the level keeps an offset (a
    DC-coupled sensor reads 9.81 m/s^2 at rest) a constant through a gap, not a tone at w.
    """
    fed = state[base + _S_FED]
    if fed < 0.5:
        return 0.0
    y1 = state[base + _S_RAW1]
    if fed < 1.5:
        return y1
    level = state[base + _S_LEVEL]
    return level + rho * (2.0 * cos_wdt * (y1 - level) - rho * (state[base + _S_RAW2] - level))


@njit(cache=True)
def _correct_prediction(state, base, y, rho, cos_wdt):
    """A real sample y after k predictions: correct the last one by k / (k + 1) of the error.

    Left as it is, the pair (y, last prediction) carries the prediction's error e = y -
    y_predicted as a slope, which the recursion of `_predicted_input` turns into a sinusoid of
    amplitude about e / sin(w dt) (24 e at 33 Hz and 5 kS/s): after every gap of k >= 2 samples
    that a single real sample follows, the error grows about k-fold, without bound. The error
    of a prediction j samples into a gap grows from 0 about linearly in j (a slope or phase
    error carried in, the fade); taking it as linear, the last prediction was wrong by
    k / (k + 1) e. That correction removes the linear part exactly, so what a run of short gaps
    carries from one to the next is only the curvature of the error (a frequency away from the
    centre), k |w^2 - w_c^2| dt^2 / 2 of the amplitude, which does not build up. Two real
    samples in a row replace the pair anyway.
    """
    k = state[base + _S_PREDICTED]
    error = y - _predicted_input(state, base, rho, cos_wdt)
    state[base + _S_RAW1] += k / (k + 1.0) * error


@njit(cache=True)
def _fed(state, base, y, rho):
    """Record y as the input fed to the filters (real or predicted) in the predictor's slots."""
    state[base + _S_RAW2] = state[base + _S_RAW1]
    state[base + _S_RAW1] = y
    fed = state[base + _S_FED] + 1.0
    # the mean of all inputs so far until that is older than the one-pole's memory, then the
    # one-pole: no start from zero (a DC-coupled sensor) nor from a first sample at a peak
    gain = max(1.0 / fed, 1.0 - rho)
    state[base + _S_LEVEL] += gain * (y - state[base + _S_LEVEL])
    state[base + _S_FED] = min(fed, 1e15)


@njit(cache=True)
def _condition_kernel(
    a, fc, q_hp, q_lp, ratios, tilt, fs, dt, g_drift, pow_alpha, floor2, normalise, state,
    out_a, out_v, out_x, out_s, motion, mparams, out_m, out_w, limit,
):  # fmt: skip
    n_hp = q_hp.shape[0]
    n_lp = q_lp.shape[0]
    base = 2 * (n_hp + n_lp)
    g_hp = 0.0
    g_lp = 0.0
    g_tilt, tilt_gain = tilt[0], tilt[1]  # 0, 1: no tilt
    rho = 1.0  # the missing-sample predictor's fade and cos(w dt), at the centre
    cos_wdt = 1.0
    last_fc = -1.0
    for n in range(a.shape[0]):
        f = fc[n]
        if f != last_fc:  # tan() only when the centre moves
            g_hp = math.tan(math.pi * min(f * ratios[0], 0.49 * fs) / fs)
            g_lp = math.tan(math.pi * min(f * ratios[1], 0.49 * fs) / fs)
            rho = math.exp(-f * dt / PREDICTION_FADE_PERIODS)
            cos_wdt = math.cos(2.0 * math.pi * f * dt)
            last_fc = f
        y = a[n]
        # NaN/inf from the reader or the ADC, or a value no accelerometer gives (a corrupt row)
        missing = not abs(y) <= limit
        if missing:
            # A missing sample: the filters, integrators and detectors run on its prediction,
            # so time goes on without a step; the outputs are NaN, so the estimator skips it.
            y = _predicted_input(state, base, rho, cos_wdt)
        elif state[base + _S_PREDICTED] > 0.5:
            _correct_prediction(state, base, y, rho, cos_wdt)
        state[base + _S_PREDICTED] = min(state[base + _S_PREDICTED] + 1.0, 1e15) if missing else 0.0
        _fed(state, base, y, rho)
        raw = y
        for j in range(n_lp):
            if q_lp[j] == 0.0:
                y = _one_pole(y, g_lp, state, 2 * j, False)
            else:
                y = _svf(y, g_lp, 1.0 / q_lp[j], state, 2 * j, False)
        for j in range(n_hp):
            i = 2 * (n_lp + j)
            if q_hp[j] == 0.0:
                y = _one_pole(y, g_hp, state, i, True)
            else:
                y = _svf(y, g_hp, 1.0 / q_hp[j], state, i, True)
        band = y  # H a, the move detector's reference level
        if g_tilt > 0.0:
            y = tilt_gain * _one_pole(y, g_tilt, state, base + _S_TILT, True)
        # first integration, then drift control D1
        u1 = state[base + _S_I1_OUT] + 0.5 * dt * (y + state[base + _S_I1_IN])
        state[base + _S_I1_IN] = y
        state[base + _S_I1_OUT] = u1
        y1 = _one_pole(u1, g_drift, state, base + _S_D1, True)
        # second integration, then D2
        u2 = state[base + _S_I2_OUT] + 0.5 * dt * (y1 + state[base + _S_I2_IN])
        state[base + _S_I2_IN] = y1
        state[base + _S_I2_OUT] = u2
        xs = _one_pole(u2, g_drift, state, base + _S_D2, True)
        # the same two D's on velocity (one more) and acceleration (two more)
        vs = _one_pole(y1, g_drift, state, base + _S_D3, True)
        acc = _one_pole(_one_pole(y, g_drift, state, base + _S_D4, True), g_drift, state,
                        base + _S_D5, True)  # fmt: skip
        scale = 1.0
        weight = 1.0
        if normalise != _NORMALISE_OFF:
            p = state[base + _S_POW] + pow_alpha * (acc * acc - state[base + _S_POW])
            state[base + _S_POW] = p
            scale = math.sqrt(p + floor2)
            if normalise == _NORMALISE_ENERGY:
                # one over the mean square (half the squared amplitude) of the centre-frequency
                # oscillator through (x, v), relative to the common scale's mean square
                w2 = (2.0 * math.pi * f) ** 2
                weight = (p + floor2) / (0.5 * w2 * (w2 * xs * xs + vs * vs) + floor2)
        out_a[n] = acc / scale
        out_v[n] = vs / scale
        out_x[n] = xs / scale
        out_s[n] = scale
        out_w[n] = weight
        if motion:
            # mparams: g of the high-pass corner, 1/Q of its two sections, alpha_hf, alpha_band,
            # threshold, floor
            h = _svf(raw, mparams[0], mparams[1], state, base + _S_M0, True)
            h = _svf(h, mparams[0], mparams[2], state, base + _S_M2, True)
            ph = state[base + _S_PHF] + mparams[3] * (h * h - state[base + _S_PHF])
            state[base + _S_PHF] = ph
            pb = state[base + _S_PBAND] + mparams[4] * (band * band - state[base + _S_PBAND])
            state[base + _S_PBAND] = pb
            lim = mparams[5] * (math.sqrt(pb) + mparams[6])
            flag = ph > lim * lim
            if mparams[7] > 0.0:
                # the move-end detector (mparams[7:10]: g of its high-pass, threshold, most
                # samples held) runs on every sample, so its filters have settled when needed
                e = _svf(raw, mparams[7], mparams[1], state, base + _S_E0, True)
                e = _svf(e, mparams[7], mparams[2], state, base + _S_E2, True)
                pe = state[base + _S_PEND] + mparams[3] * (e * e - state[base + _S_PEND])
                state[base + _S_PEND] = pe
                held = state[base + _S_HELD]  # samples the move has been held by it, + 1
                if flag:
                    state[base + _S_HELD] = 1.0
                elif held > 0.5 and held <= mparams[9]:  # it prolongs, never starts
                    lim = mparams[8] * (math.sqrt(pb) + mparams[6])
                    flag = pe > lim * lim
                    state[base + _S_HELD] = held + 1.0 if flag else 0.0
                else:
                    state[base + _S_HELD] = 0.0
            out_m[n] = 1.0 if flag else 0.0
        else:
            out_m[n] = 0.0
        if missing:
            out_a[n] = math.nan
            out_v[n] = math.nan
            out_x[n] = math.nan
            out_s[n] = math.nan
            out_w[n] = math.nan


def _tilt_coefficients(tilt_ratio: float, centre_hz: float, fs_hz: float) -> np.ndarray:
    """(g, gain) of the tilt's one-pole high-pass: corner tilt_ratio x the *fixed* centre.

    The corner stays at the fixed centre even when the band tracks the estimate: a
    differentiator needs no tuning, and a corner that moved would turn a jittery centre into
    amplitude modulation. ``gain`` makes the digital (bilinear, prewarped) filter's gain exactly
    1 at the centre, at any sample rate: |H(f)| = t_f / hypot(t_f, g) with t_f = tan(pi f / fs).
    ``(0, 1)`` when the tilt is off.
    """
    if tilt_ratio <= 0.0:
        return np.array([0.0, 1.0])
    g = math.tan(math.pi * min(tilt_ratio * centre_hz, 0.49 * fs_hz) / fs_hz)
    t_c = math.tan(math.pi * centre_hz / fs_hz)
    return np.array([g, math.hypot(t_c, g) / t_c])


def _check_below_nyquist(key: str, corner_hz: float, fs_hz: float, alternative: str) -> None:
    """A detector's corner (``key`` x centre) must lie below the Nyquist frequency."""
    if corner_hz >= 0.49 * fs_hz:
        raise SettingsError(
            f"conditioning: [conditioning] {key} x centre = {corner_hz:g} Hz is not below the "
            f"Nyquist frequency {fs_hz / 2:g} Hz: lower {key}, {alternative}"
        )


class Conditioner:
    """Causal conditioner with state: feed blocks of raw acceleration, get (a, v, x).

    Parameters
    ----------
    settings
        Conditioning settings.
    fs_hz
        Sample rate of the acceleration.
    center_hz
        Centre frequency f_c of the band when ``settings.center_hz`` is None (the nominal
        first-mode frequency); also the initial centre when tracking. The drift-control corner
        is fixed at ``drift_ratio * center_hz``.

    Examples
    --------
    >>> cond = Conditioner(ConditioningSettings(), fs_hz=5000.0, center_hz=30.0)
    >>> out = cond.process(np.zeros(100))
    >>> out.displacement.shape
    (100,)
    """

    def __init__(
        self, settings: ConditioningSettings, fs_hz: float, center_hz: float | None = None
    ) -> None:
        if not (math.isfinite(fs_hz) and fs_hz > 0):
            raise SettingsError(f"conditioning: sample rate must be > 0 Hz, got {fs_hz!r}")
        fc = settings.center_hz if settings.center_hz is not None else center_hz
        if fc is None or not (math.isfinite(fc) and fc > 0):
            raise SettingsError(
                "conditioning: no centre frequency: set [conditioning] center_hz or pass "
                f"center_hz (the nominal first-mode frequency), got {fc!r}"
            )
        if settings.band_high_ratio * fc >= 0.49 * fs_hz:
            raise SettingsError(
                f"conditioning: [conditioning] band_high_ratio x centre = "
                f"{settings.band_high_ratio:g} x {fc:g} = {settings.band_high_ratio * fc:g} Hz "
                f"is not below the Nyquist frequency {fs_hz / 2:g} Hz of a {fs_hz:g} Hz "
                "recording: sample faster or lower band_high_ratio"
            )
        self.settings = settings
        self.fs_hz = float(fs_hz)
        self.center_hz = float(fc)
        self._q_hp = butterworth_q(settings.band_order)
        self._q_lp = butterworth_q(settings.band_order)
        self._ratios = np.array([settings.band_low_ratio, settings.band_high_ratio])
        self._tilt = _tilt_coefficients(settings.tilt_ratio, self.center_hz, fs_hz)
        self._g_drift = math.tan(math.pi * settings.drift_ratio * fc / fs_hz)
        self._pow_alpha = 1.0 - math.exp(-1.0 / (settings.normalise_time_s * fs_hz))
        self._floor2 = settings.normalise_floor_m_s2**2
        self._normalise_code = (
            _NORMALISE_CODES[settings.normalise_mode] if settings.normalise else _NORMALISE_OFF
        )
        self._n_state = 2 * (self._q_hp.size + self._q_lp.size) + _N_FIXED
        hf = settings.motion_hf_ratio * fc
        end = settings.motion_end_ratio * fc
        if settings.motion_reset:
            _check_below_nyquist("motion_hf_ratio", hf, fs_hz, "or set motion_reset = false")
            _check_below_nyquist("motion_end_ratio", end, fs_hz,
                                 "or set it to 0 (a move then ends when the move flag drops)")
        if settings.tilt_ratio > 0:
            _check_below_nyquist("tilt_ratio", settings.tilt_ratio * fc, fs_hz,
                                 "keeping it above band_high_ratio, or set it to 0")
        if settings.motion_reset and end > 0 and round(settings.motion_end_max_s * fs_hz) < 1:
            raise SettingsError(
                f"conditioning: [conditioning] motion_end_max_s = {settings.motion_end_max_s:g} s "
                f"is shorter than one sample at {fs_hz:g} Hz (the move-end detector could never "
                "hold a move): make it longer, or set motion_end_ratio = 0"
            )
        q_m = butterworth_q(4)
        self._mparams = np.array([
            math.tan(math.pi * min(hf, 0.49 * fs_hz) / fs_hz), 1.0 / q_m[0], 1.0 / q_m[1],
            1.0 - math.exp(-1.0 / (settings.motion_hf_time_s * fs_hz)),
            1.0 - math.exp(-1.0 / (settings.motion_band_time_s * fs_hz)),
            settings.motion_threshold, settings.normalise_floor_m_s2,
            math.tan(math.pi * end / fs_hz) if end > 0 else 0.0,  # 0: no move-end detector
            settings.motion_end_threshold,
            round(settings.motion_end_max_s * fs_hz),
        ])
        self.reset()

        # One-sample buffers for `step`, so that a call allocates nothing but its result.
        self._in1 = np.zeros(1)
        self._fc1 = np.full(1, self.center_hz)
        self._out1 = [np.zeros(1) for _ in range(6)]

    def reset(self) -> None:
        """Back to rest (all filter and integrator states zero)."""
        self._state = np.zeros(self._n_state)

    def state_dict(self) -> dict[str, np.ndarray]:
        """A copy of the state (to save and restore an online run).

        Keys: conditioner (the filter, integrator and detector states) and config_fs_hz (the
        sample rate they belong to, checked by `load_state`).
        """
        return {"conditioner": self._state.copy(), "config_fs_hz": np.array([self.fs_hz])}

    def load_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore a state from `state_dict` (also one saved by an earlier version).

        A state saved before the prediction flag, or also before the tilt, or also before the
        missing-sample predictor, or also before the move-end detector, lacks their slots,
        which are last: they start at rest (the last input real, no tilt history, no input
        history, the detector holding no move).
        """
        if "conditioner" not in state:
            raise ValueError("conditioner state: missing array 'conditioner'")
        if "config_fs_hz" in state:  # states saved before it was recorded have none
            fs_saved = float(np.asarray(state["config_fs_hz"]).reshape(-1)[0])
            if fs_saved != self.fs_hz:
                raise ValueError(
                    f"conditioner state: saved at {fs_saved:g} Hz, this conditioner runs at "
                    f"{self.fs_hz:g} Hz (its filter states would mean other frequencies here)"
                )
        value = np.asarray(state["conditioner"], dtype=float)
        older = np.cumsum([_N_PREDICTED, _N_TILT, _N_PREDICTOR, _N_MOVE_END])
        for lacking in older.tolist():
            if value.ndim == 1 and value.size == self._state.size - lacking:
                value = np.concatenate([value, np.zeros(lacking)])
                break
        if value.shape != self._state.shape:
            raise ValueError(
                f"conditioner state has shape {value.shape}, expected {self._state.shape}"
            )
        self._state = value.copy()

    def step(
        self, acceleration: float, center_hz: float | None = None
    ) -> tuple[float, float, float]:
        """Condition one sample; return (a', v', x') (normalised when ``normalise``).

        The same computation as `process` on a block of one, without its per-call allocations
        (for sample-by-sample use in a real-time loop).
        """
        self._in1[0] = acceleration
        if center_hz is None:
            self._fc1[0] = self.center_hz
        else:
            if not self.settings.track:
                raise ValueError("center_hz given but [conditioning] track is false")
            s = self.settings
            fc = float(center_hz)
            if math.isfinite(fc):
                self._fc1[0] = min(max(fc, s.track_min_hz), s.track_max_hz)
            else:
                self._fc1[0] = self.center_hz
        self._run(self._in1, self._fc1, self._out1)
        self.last_motion = bool(self._out1[4][0] > 0.5)  # the move flag of this sample
        self.last_weight = float(self._out1[5][0])  # its least-squares weight (1 unless energy)
        return float(self._out1[0][0]), float(self._out1[1][0]), float(self._out1[2][0])

    def _run(self, a: np.ndarray, fc: np.ndarray, out: list[np.ndarray]) -> None:
        _condition_kernel(
            a, fc, self._q_hp, self._q_lp, self._ratios, self._tilt, self.fs_hz, 1.0 / self.fs_hz,
            self._g_drift, self._pow_alpha, self._floor2, self._normalise_code, self._state,
            out[0], out[1], out[2], out[3], self.settings.motion_reset, self._mparams, out[4],
            out[5], self.settings.input_limit_m_s2,
        )  # fmt: skip

    def process(
        self, acceleration: np.ndarray, center_hz: float | np.ndarray | None = None
    ) -> ConditionedSignals:
        """Condition the next block of raw acceleration (m/s^2).

        Parameters
        ----------
        acceleration
            Raw acceleration samples, continuing the previous block. A missing sample (NaN,
            inf, or beyond ``input_limit_m_s2``) gives NaN outputs (and scale) for that sample;
            the filters run on its prediction (`_predicted_input`), so time goes on without a
            step.
        center_hz
            With ``track``: the band centre for this block (scalar) or per sample (array of
            the block's length), normally the estimate available before each sample; clipped
            to ``[track_min_hz, track_max_hz]``; NaN keeps the fixed centre. Ignored (must be
            None) without ``track``.
        """
        a = np.ascontiguousarray(np.asarray(acceleration, dtype=np.float64).reshape(-1))
        n = a.shape[0]
        s = self.settings
        if center_hz is None:
            fc = np.full(n, self.center_hz)
        else:
            if not s.track:
                raise ValueError("center_hz given but [conditioning] track is false")
            fc = np.broadcast_to(np.asarray(center_hz, dtype=np.float64), (n,)).copy()
            clipped = np.clip(fc, s.track_min_hz, s.track_max_hz)
            fc = np.where(np.isfinite(fc), clipped, self.center_hz)
        out = [np.empty(n) for _ in range(6)]
        self._run(a, fc, out)
        weight = out[5] if self._normalise_code == _NORMALISE_ENERGY else None
        return ConditionedSignals(out[0], out[1], out[2], out[3], out[4] > 0.5, weight)


def unwarp_frequency_hz_scalar(frequency_hz: float, fs_hz: float) -> float:
    """`unwarp_frequency_hz` for one frequency, with plain floats (a per-sample loop)."""
    return fs_hz / math.pi * math.atan(math.pi * frequency_hz / fs_hz)


def unwarp_frequency_hz(frequency_hz: np.ndarray | float, fs_hz: float) -> np.ndarray:
    """Remove the trapezoidal rule's frequency warping from an estimated frequency.

    The trapezoidal integrator is the bilinear map: a sinusoid at f integrates to an amplitude
    ``(w dt/2) / tan(w dt/2)`` times the exact one, so the regression on (a', v', x') returns
    ``f_est = (fs / pi) tan(pi f / fs)`` (0.02 % high at 40 Hz and 5 kS/s). This inverts it.
    """
    f = np.asarray(frequency_hz, dtype=float)
    return fs_hz / math.pi * np.arctan(math.pi * f / fs_hz)


def condition(
    acceleration: np.ndarray,
    fs_hz: float,
    settings: ConditioningSettings | None = None,
    center_hz: float | None = None,
) -> ConditionedSignals:
    """Condition a whole signal in one call (a fresh `Conditioner`, fixed centre)."""
    return Conditioner(settings or ConditioningSettings(), fs_hz, center_hz).process(acceleration)
