"""Conditioning settings: the few knobs a user may set, and every number they resolve to.

`ConditioningSettings` holds what a rig file's ``[conditioning]`` table may say. Everything else
follows from the physics of the rig and the recording: `conditioning_parameters` derives the
band, the centre, the detectors' corners and time constants from the rig's first- and
second-mode frequency ranges (`ModalRange`, from its position map and finite-element model) and
the sample rate, and returns `ConditioningParameters`, which is what runs and what a result
file records.

The rules, each in periods or multiples of a frequency the rig has:

* band-pass: high-pass (order 2) at f1_min / 1.5 and low-pass (order 4) at 1.1 f1_max, but at
  most f2_min / 2.5 when mode 2 is known: the roller's whole first-mode range passes with a
  margin, mode 2 is attenuated by (f2 / f_lp)^4 (at least 39 times, 32 dB), and the orders
  keep the group delay small (it is the lag of the estimate behind a moving roller);
* where no fixed corner can do both (f2_min / 2.5 below 1.05 f1_max: a travel so long that
  mode 2 at one end lies close above mode 1 at the other), the low-pass corner is 1.05 f1_max
  and, where the range leaves room below it, follows the estimate: `LOWPASS_FOLLOW_RATIO`
  times the present first-mode frequency, between that ratio times f1_min and 1.05 f1_max.
  Where the first mode is low, mode 2 lies far above it (f2 / f1 is largest at the roller's
  home end) and the followed corner keeps it out by (f2 / 2 f1)^4; where f1 is near f1_max
  the corner is the fixed one;
* centre f_c = sqrt(f1_min f1_max), the geometric middle (the weights' oscillator, the tilt);
* drift-control corner: the high-pass corner / 5 (its transient after a jolt dies within a
  period of f1_min, an offset cannot pile up in v and x);
* normalisation over 8 periods of f1_min, with a floor at 1e-4 (-80 dB) of the recording's own
  running peak level (10 s memory), so that the chain is invariant to the signal's scale;
* move detection: the acceleration above 2 x f2_max (the rolling contact's broadband noise,
  above the modes that ring for long; 2 x the low-pass corner where the sample rate leaves no
  room) against its own quiet level, which follows the recording down at once and up at most
  twofold per `QUIET_DOUBLING_S`, never below the quantisation noise of the input's smallest
  step (q^2 / 12 of white noise above the corner); a move starts at `threshold` times the
  quiet level (RMS) and goes on down to half of that; the mean square over half a period of
  2 x the low-pass corner; the quiet level starts from the mean square once that has settled
  (ten of its time constants).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from estimator.errors import SettingsError
from highrate_common import settings_schema as schema
from highrate_common.settings_schema import group, knob

#: The input limit when the instrumentation gives no range: a million times the largest shock
#: accelerometers' range, only to keep the arithmetic safe.
DEFAULT_INPUT_LIMIT_M_S2 = 1.0e12

#: Where the low-pass corner follows the estimate, it sits at this many times the present
#: first-mode frequency: about the geometric middle (1.94) between the margin the first mode
#: needs while the roller moves and the estimate lags (1.5, the high-pass's margin below
#: f1_min) and the least ratio of mode 2 to mode 1 the fixed corner is designed for (2.5).
LOWPASS_FOLLOW_RATIO = 2.0

#: The move detector's quiet level rises at most twofold in this time (s): far slower than a
#: roller's noise sets in (milliseconds), so a move stands out for its whole length, and fast
#: enough that a background that grows (ambient vibration, a warming sensor) is followed
#: within a dwell.
QUIET_DOUBLING_S = 0.5


@dataclass(frozen=True)
class MotionSettings:
    """Detection of roller moves, where the estimator's memory shortens to follow the roller."""

    enabled: bool = knob(True, "Flag roller moves (a rolling contact shakes the beam far above "
                         "mode 1, a free ringing does not) and shorten the memory there.")
    threshold: float = knob(8.0, "A move is flagged while the acceleration above the long-"
                            "ringing modes carries more than this many times its own quiet "
                            "level between moves (RMS); lower it for a roller that rolls more "
                            "quietly, raise it for a background that comes in bursts.",
                            above=1.0)

    def __post_init__(self) -> None:
        schema.check(self, section="conditioning.motion", error=SettingsError)


@dataclass(frozen=True)
class ConditioningSettings:
    """What a ``[conditioning]`` table may set (see the module notes for what is derived)."""

    band_hz: tuple[float, ...] | None = knob(None, "Band-pass corners (high-pass, low-pass) "
                                             "around the first mode (derived from the map's "
                                             "range and mode 2).", unit="Hz", above=0.0,
                                             length=2)
    tilt: bool = knob(False, "Fit the differentiated equation (a high-pass at 10 f_c, unit "
                      "gain at f_c): a component at f_s below mode 1 pulls the fit (f1/f_s)^2 "
                      "less, one above it more; for rigs whose contamination lies below the "
                      "mode.")
    motion: MotionSettings = group(MotionSettings, "Roller moves.")
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if isinstance(self.band_hz, list):
            object.__setattr__(self, "band_hz", tuple(float(v) for v in self.band_hz))
        schema.check(self, section="conditioning", source=self.source, error=SettingsError)
        if self.band_hz is not None and not self.band_hz[0] < self.band_hz[1]:
            where = f" ({self.source})" if self.source else ""
            raise SettingsError(f"settings{where}: [conditioning] band_hz must be [low, high] "
                                f"with low < high, got {list(self.band_hz)}")

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], source: str | None = None
                     ) -> ConditioningSettings:
        """Settings from a ``[conditioning]`` table; `SettingsError` naming the key and file."""
        return schema.from_mapping(cls, mapping, section="conditioning", source=source,
                                   error=SettingsError)

    def to_dict(self) -> dict[str, Any]:
        """The knobs as a nested mapping (derived ones left out)."""
        return schema.to_dict(self)


@dataclass(frozen=True)
class ModalRange:
    """What the rig's model says about the frequencies the roller gives (Hz).

    ``f1_min``, ``f1_max``: the first mode over the roller's travel (the position map's range);
    ``f2_min``, ``f2_max``: the second mode over it (NaN when not known, e.g. a nominal model).
    """

    f1_min: float
    f1_max: float
    f2_min: float = math.nan
    f2_max: float = math.nan

    @classmethod
    def around(cls, frequency_hz: float) -> ModalRange:
        """A range for a single nominal frequency (no map): mode 2 at the cantilever's 6.27 x."""
        return cls(frequency_hz, frequency_hz, 6.27 * frequency_hz, 6.27 * frequency_hz)


@dataclass(frozen=True)
class ConditioningParameters:
    """Every number the conditioner runs with (Hz, s, m/s^2, ratios); derived or given.

    Besides what `conditioning_parameters` derives, two switches exist for analysis and tests
    (no user knob sets them): ``normalise_time_s = inf`` leaves the signals unscaled, and
    ``phase_weights = False`` gives every sample the weight 1.

    ``lowpass_follow_ratio`` > 0 makes the low-pass corner follow the estimate (the module
    notes): ``clip(ratio f, lowpass_min_hz, lowpass_hz)`` at the present first-mode estimate f
    (fed back by `estimator.chain.Chain`); ``lowpass_hz`` is then the highest corner, and the
    one a conditioner runs alone, without an estimate.
    """

    fs_hz: float
    highpass_hz: float
    lowpass_hz: float
    centre_hz: float
    tilt_hz: float
    drift_hz: float
    normalise_time_s: float
    floor_relative: float
    peak_memory_s: float
    motion: bool
    motion_hf_hz: float
    motion_hf_time_s: float
    motion_threshold: float
    motion_release: float
    motion_quiet_doubling_s: float
    motion_warmup_s: float
    input_limit_m_s2: float
    phase_weights: bool = True
    lowpass_follow_ratio: float = 0.0
    lowpass_min_hz: float = 0.0

    @property
    def follows_estimate(self) -> bool:
        """Whether the low-pass corner follows the first-mode estimate."""
        return self.lowpass_follow_ratio > 0.0

    def lowpass_at_hz(self, frequency_hz: np.ndarray | float) -> np.ndarray:
        """The low-pass corner while the first-mode estimate is `frequency_hz`.

        Parameters
        ----------
        frequency_hz
            First-mode estimates (Hz), one value or an array.

        Returns
        -------
        numpy.ndarray
            The corner (Hz) for each: ``clip(ratio f, lowpass_min_hz, lowpass_hz)`` where the
            corner follows the estimate, else ``lowpass_hz``.
        """
        f = np.asarray(frequency_hz, dtype=float)
        if not self.follows_estimate:
            return np.full(f.shape, self.lowpass_hz)
        return np.clip(self.lowpass_follow_ratio * f, self.lowpass_min_hz, self.lowpass_hz)

    def residual_correlation_samples(self, lowpass_hz: float | None = None) -> float:
        """Samples per independent residual of the band-limited signals: fs / (2 x band width)
        (residuals of signals band-limited to a width B are correlated over about 1 / (2 B)),
        for the band up to `lowpass_hz` (default: the fixed, highest corner)."""
        top = self.lowpass_hz if lowpass_hz is None else lowpass_hz
        return self.fs_hz / (2.0 * (top - self.highpass_hz))

    def to_dict(self) -> dict[str, Any]:
        """All parameters as a flat mapping (what a result file records as what ran)."""
        return asdict(self)


def conditioning_parameters(settings: ConditioningSettings, modes: ModalRange, fs_hz: float,
                            input_range_m_s2: float | None = None) -> ConditioningParameters:
    """The conditioner's parameters for a rig and a sample rate (the rules of the module notes).

    Parameters
    ----------
    settings
        The user's knobs.
    modes
        The rig's first- and second-mode ranges.
    fs_hz
        Sample rate of the recording.
    input_range_m_s2
        Full scale of the accelerometer channel, when the rig's instrumentation gives it: a
        sample beyond twice it cannot come from the channel and is treated as missing.

    Raises
    ------
    SettingsError
        A band that does not lie below the Nyquist frequency, or a range that is not positive.

    Examples
    --------
    >>> p = conditioning_parameters(ConditioningSettings(), ModalRange(25.0, 46.0, 150.0, 300.0),
    ...                             5000.0)
    >>> round(p.highpass_hz, 2), round(p.lowpass_hz, 1), round(p.motion_hf_hz)
    (16.67, 50.6, 600)
    """
    if not (math.isfinite(fs_hz) and fs_hz > 0):
        raise SettingsError(f"conditioning: sample rate must be > 0 Hz, got {fs_hz!r}")
    f1_min, f1_max = modes.f1_min, modes.f1_max
    if not (math.isfinite(f1_min) and 0.0 < f1_min <= f1_max and math.isfinite(f1_max)):
        raise SettingsError(f"conditioning: first-mode range must be 0 < min <= max, got "
                            f"{f1_min!r}-{f1_max!r} Hz")
    follow_ratio, lp_min = 0.0, 0.0
    if settings.band_hz is not None:
        hp, lp = settings.band_hz
    else:
        hp = f1_min / 1.5
        lp = 1.1 * f1_max
        if math.isfinite(modes.f2_min):
            lp = min(lp, modes.f2_min / 2.5)
        if lp < 1.05 * f1_max:
            # mode 2 too close for one corner: f1_max still passes, and where the range leaves
            # room below it, lower first modes take the corner down with them
            lp = 1.05 * f1_max
            if LOWPASS_FOLLOW_RATIO * f1_min < lp:
                follow_ratio = LOWPASS_FOLLOW_RATIO
                lp_min = follow_ratio * f1_min
    where = f" ({settings.source})" if settings.source else ""
    if lp >= 0.45 * fs_hz:
        raise SettingsError(
            f"conditioning{where}: the band's low-pass corner {lp:g} Hz is not below 0.45 x the "
            f"sample rate ({0.45 * fs_hz:g} Hz at {fs_hz:g} Hz): sample faster, or set "
            "[conditioning] band_hz")
    centre = math.sqrt(f1_min * f1_max)
    tilt = 10.0 * centre if settings.tilt else 0.0
    if tilt >= 0.45 * fs_hz:
        raise SettingsError(f"conditioning{where}: [conditioning] tilt needs a corner at 10 x "
                            f"{centre:.3g} Hz below 0.45 x the sample rate: sample faster or "
                            "set tilt = false")
    m = settings.motion
    f2_top = modes.f2_max if math.isfinite(modes.f2_max) else 6.27 * f1_max
    above_band = min(2.0 * lp, 0.45 * fs_hz)
    # the detector's band: above the long-ringing modes where the sample rate leaves room
    hf = 2.0 * f2_top if 2.0 * f2_top < 0.45 * fs_hz else above_band
    hf_time = 0.5 / above_band  # half a period of twice the band's corner
    limit = (2.0 * input_range_m_s2 if input_range_m_s2 is not None
             else DEFAULT_INPUT_LIMIT_M_S2)
    return ConditioningParameters(
        fs_hz=float(fs_hz), highpass_hz=float(hp), lowpass_hz=float(lp), centre_hz=centre,
        tilt_hz=tilt, drift_hz=hp / 5.0, normalise_time_s=8.0 / f1_min, floor_relative=1e-4,
        peak_memory_s=10.0, motion=m.enabled, motion_hf_hz=hf,
        motion_hf_time_s=hf_time, motion_threshold=m.threshold,
        motion_release=m.threshold / 2.0,
        motion_quiet_doubling_s=QUIET_DOUBLING_S, motion_warmup_s=10.0 * hf_time,
        input_limit_m_s2=limit, lowpass_follow_ratio=follow_ratio, lowpass_min_hz=lp_min,
    )
