"""A recording's signature: the figures that compare a simulated recording with a real one.

The same function measures both, from the acceleration and the true roller position alone:

* **moves and dwells**: the position is low-passed (30 Hz, zero phase) and differentiated; the
  roller moves where its speed exceeds 0.02 m/s (the DROPBEAR PinLoc's noise reads as about
  1 mm/s there, its moves peak at 0.15-0.5 m/s). A dwell is a still run of at least 0.3 s,
  measured from 0.1 s after the stop (`highrate.evaluation.SCORE_SKIP_S`) to its end;
* **band ratio**: power in 140-340 Hz (mode 2 over the ds8 travel) over power in 20-55 Hz
  (mode 1), from zero-phase fourth-order band-passes, over all moving samples and per dwell;
* **damping**: per dwell, the decay of mode 1's envelope (band-pass 0.7-1.4 f1 about the
  dwell's FFT peak, Hilbert envelope, straight line through its logarithm), zeta = -slope /
  (2 pi f1);
* **move peak**: the largest |a| from a move's start to 50 ms after its end, in g;
* **dwell level**: the RMS acceleration (mean removed) over each dwell;
* **high band**: RMS in 1-2.4 kHz (rolling noise far above the modes that matter) while moving
  and in dwells (NaN below 5 kS/s).

The band edges are those of the ds8 rig; for another rig the figures are still computed but mean
what their bands hold there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal as ss

from highrate.evaluation import SCORE_SKIP_S, dwell_reference_frequency_hz, runs_of_true
from highrate.io.units import G_N

MOVING_SPEED_M_S = 0.02
MIN_DWELL_S = 0.3
MODE1_BAND_HZ = (20.0, 55.0)
MODE2_BAND_HZ = (140.0, 340.0)
HIGH_BAND_HZ = (1000.0, 2400.0)


@dataclass(frozen=True)
class RecordingSignature:
    """Figures of one recording (see the module docstring for how each is measured)."""

    moves: int
    dwells: int
    band_ratio_moving: float
    band_ratio_dwell: np.ndarray
    damping_ratio: np.ndarray
    move_peak_g: np.ndarray
    dwell_rms_m_s2: np.ndarray
    high_band_rms_moving_m_s2: float
    high_band_rms_dwell_m_s2: float

    def summary(self) -> dict[str, float]:
        """Medians and extremes, by name (NaN where a recording has none)."""

        def q(values: np.ndarray, p: float) -> float:
            v = values[np.isfinite(values)]
            return float(np.percentile(v, p)) if v.size else float("nan")

        return {
            "moves": self.moves,
            "dwells": self.dwells,
            "band_ratio_moving": self.band_ratio_moving,
            "band_ratio_dwell_median": q(self.band_ratio_dwell, 50),
            "band_ratio_dwell_p10": q(self.band_ratio_dwell, 10),
            "band_ratio_dwell_p90": q(self.band_ratio_dwell, 90),
            "damping_ratio_median": q(self.damping_ratio, 50),
            "damping_ratio_p10": q(self.damping_ratio, 10),
            "damping_ratio_p90": q(self.damping_ratio, 90),
            "move_peak_g_median": q(self.move_peak_g, 50),
            "move_peak_g_max": q(self.move_peak_g, 100),
            "dwell_rms_median_m_s2": q(self.dwell_rms_m_s2, 50),
            "high_band_rms_moving_m_s2": self.high_band_rms_moving_m_s2,
            "high_band_rms_dwell_m_s2": self.high_band_rms_dwell_m_s2,
        }


def _band_power(a: np.ndarray, fs_hz: float, band: tuple[float, float]) -> np.ndarray | None:
    lo, hi = band
    if hi >= 0.49 * fs_hz:
        return None
    sos = ss.butter(4, [lo, hi], btype="band", fs=fs_hz, output="sos")
    return ss.sosfiltfilt(sos, a) ** 2


def moving_mask(position_m: np.ndarray, fs_hz: float) -> np.ndarray:
    """Where the roller moves faster than `MOVING_SPEED_M_S` (30 Hz zero-phase low-pass)."""
    sos = ss.butter(4, 30.0, fs=fs_hz, output="sos")
    speed = np.abs(np.gradient(ss.sosfiltfilt(sos, position_m)) * fs_hz)
    return speed > MOVING_SPEED_M_S


def _decay_damping(a: np.ndarray, fs_hz: float, start: int, stop: int) -> float:
    """Mode 1's damping ratio from its envelope's decay over a[start:stop] (NaN if unfit)."""
    try:
        f1 = dwell_reference_frequency_hz(a[start:stop], fs_hz)
    except ValueError:
        return float("nan")
    pad = int(0.2 * fs_hz)
    lo, hi = max(start - pad, 0), min(stop + pad, a.size)
    sos = ss.butter(2, [0.7 * f1, min(1.4 * f1, 0.45 * fs_hz)], btype="band", fs=fs_hz,
                    output="sos")
    ring = ss.sosfiltfilt(sos, a[lo:hi])[start - lo : stop - lo]
    envelope = np.abs(ss.hilbert(ring))
    edge = int(0.05 * fs_hz)  # the filter's and the transform's edge effects
    if envelope.size - 2 * edge < int(0.15 * fs_hz) or np.any(envelope[edge:-edge] <= 0.0):
        return float("nan")
    t = np.arange(envelope.size) / fs_hz
    slope = np.polyfit(t[edge:-edge], np.log(envelope[edge:-edge]), 1)[0]
    return float(-slope / (2.0 * np.pi * f1))


def recording_signature(acceleration_m_s2: np.ndarray, position_m: np.ndarray,
                        fs_hz: float) -> RecordingSignature:
    """The figures of a recording from its acceleration and true roller position."""
    a = np.asarray(acceleration_m_s2, dtype=float)
    moving = moving_mask(np.asarray(position_m, dtype=float), fs_hz)
    move_runs = [(s, e) for s, e in runs_of_true(moving) if e - s >= int(0.02 * fs_hz)]
    skip = int(SCORE_SKIP_S * fs_hz)
    dwells = [(s + skip, e) for s, e in runs_of_true(~moving)
              if e - s >= int(MIN_DWELL_S * fs_hz) and s > 0]
    mode1 = _band_power(a, fs_hz, MODE1_BAND_HZ)
    mode2 = _band_power(a, fs_hz, MODE2_BAND_HZ)
    high = _band_power(a, fs_hz, HIGH_BAND_HZ)
    nan = float("nan")
    ratio_moving = (float(mode2[moving].sum() / mode1[moving].sum())
                    if mode1 is not None and mode2 is not None and moving.any() else nan)
    ratio_dwell = np.array([mode2[s:e].sum() / mode1[s:e].sum() for s, e in dwells]
                           if mode1 is not None and mode2 is not None else [])
    still = np.zeros(a.size, dtype=bool)
    for s, e in dwells:
        still[s:e] = True
    tail = int(0.05 * fs_hz)
    peaks = np.array([np.max(np.abs(a[s : min(e + tail, a.size)])) for s, e in move_runs])
    return RecordingSignature(
        moves=len(move_runs),
        dwells=len(dwells),
        band_ratio_moving=ratio_moving,
        band_ratio_dwell=ratio_dwell,
        damping_ratio=np.array([_decay_damping(a, fs_hz, s, e) for s, e in dwells]),
        move_peak_g=peaks / G_N,
        dwell_rms_m_s2=np.array([np.std(a[s:e]) for s, e in dwells]),
        high_band_rms_moving_m_s2=(float(np.sqrt(high[moving].mean()))
                                   if high is not None and moving.any() else nan),
        high_band_rms_dwell_m_s2=(float(np.sqrt(high[still].mean()))
                                  if high is not None and still.any() else nan),
    )
