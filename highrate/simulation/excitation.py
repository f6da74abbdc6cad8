"""What drives the beam, as a real roller and a real lab give it, and what the sensor adds.

**Where the roller's forces go.** The roller is a rigid support: every mode of the pinned beam
has phi_i(a) = 0 there, so a vertical force at the pin point goes straight into the support and
moves nothing. What the roller does pass on is a moment about the pin:

* a vertical contact force F acting a small offset e from the constraint point (a contact patch
  has a width; a roller pair that holds the beam from both sides touches it at two points)
  drives mode i with F phi_i(a + e), which is F e phi_i'(a) to first order: a moment F e;
* a tangential (friction) force F_t at the beam's surface acts t / 2 from the neutral axis: a
  moment F_t t / 2.

A moment M at a drives mode i with the generalised force M phi_i'(a) (its virtual work on the
mode's slope at the roller), so everything the roller does enters through the slope of the mode
shapes there. Near the clamp those slopes are small, and so is what the roller does to the beam.

**The sources.**

* *Jolt*: when the cart accelerates, its inertial reaction m_c x'' acts at its centre of mass,
  a height h from the contact, and pitches the carriage; the roller passes that on as the moment
  m_c h x''(t), with x'' the schedule's acceleration. The S-curve moves make it two trapezoidal
  pulses per move, at the start and at the stop, whose edges (10 ms) kick mode 1 (period 22-40 ms
  on DROPBEAR) and barely mode 2 and above. m_c h is taken as c m_b L with m_b and L the beam's
  mass and length (`Excitation.jolt_coupling` = c): mass-normalised shapes scale as
  phi ~ 1 / sqrt(m_b) and phi' ~ 1 / (sqrt(m_b) L), so the sensor then sees the same
  accelerations on a beam of any size. c = 0.17 on ds8 is, for instance, a 3 kg cart with its
  centre of mass 38 mm from the contact.
* *Rolling noise*: the contact following the surface's roughness; the same coupling, driven by a
  random contact acceleration whose amplitude grows in proportion to the speed. Its spectrum
  rises as f^2 up to `rolling_corner_hz` (the acceleration of a roughness whose spectrum falls
  as k^-2: a first-order high-pass) and falls at 24 dB per octave above (the contact patch
  averages out short wavelengths: a fourth-order low-pass), both at the corner. It carries the
  moves' broadband content, mode 2 first (140-340 Hz on ds8).
* *Carriage noise*: what the carriage's wheels, bearings and drive pass to the accelerometer
  by another path than the beam's modes: white above `carriage_corner_hz` (a fourth-order
  high-pass), in proportion to the roller's speed. DROPBEAR's recordings carry it: while the
  roller moves their power in 1.4-2 kHz is 0.04-0.16 (m/s^2)^2, some thousand times what the
  beam's modes give there under the rolling noise above, and hundreds to ten thousand times its
  level in the dwells. It is the broadband content a move detector above the long-ringing modes
  sees.
* *Ambient*: floor vibration, white, moving the clamp and the roller's carriage together: a
  support acceleration that drives mode i with -Gamma_i u_g'' (the mode's participation).

**The sensor** adds white noise and, when the rig's `[instrumentation]` gives the
accelerometer's sensitivity, the ADC's clipping and quantisation (DROPBEAR: 14 bits over +-10 V at
2 V/g, a step of 6 mm/s^2).

All random sources are white noise held over each sample, with the variance that gives the
stated one-sided density S over [0, fs/2] (sigma^2 = S fs / 2): the beam's response below Nyquist
does not depend on the sample rate.

The default levels make the `dropbear-ds8` rig at 5 kS/s look like the Dataset-8 recordings
(docs/study/2026-12-simulator-vs-dropbear.md: the comparison, figure by figure).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal as ss

from fem import Rig
from highrate.simulation.schedule import SampledMotion


@dataclass(frozen=True)
class Excitation:
    """Levels of the forcing and of the sensor's noise (see the module docstring).

    Attributes
    ----------
    jolt_coupling
        c in m_c h = c m_b L: the moment at the roller per m/s^2 of the cart's acceleration,
        relative to the beam's mass times its length. It scales the rolling noise too.
    rolling_m_s2_per_sqrt_hz
        Rolling noise at the top speed `max_speed_m_s`: the random contact acceleration's
        one-sided amplitude density before its spectral shaping (m/s^2 per sqrt(Hz)).
    rolling_corner_hz
        Where the rolling noise's spectrum peaks: it rises as f^2 below and falls as f^-8 above.
    carriage_m_s2_per_sqrt_hz, carriage_corner_hz
        The carriage's noise at the sensor at the top speed: one-sided amplitude density above
        the corner (m/s^2 per sqrt(Hz)), and the corner of its fourth-order high-pass (Hz).
    max_speed_m_s
        The speed at which the rolling noise has its stated level (`MotionLimits`' top speed).
    ground_m_s2_per_sqrt_hz
        Ambient floor vibration: one-sided amplitude density of the support's acceleration.
    sensor_noise_m_s2_per_sqrt_hz
        The accelerometer's white noise (one-sided amplitude density).
    adc_bits, adc_full_scale_v
        The recorder's ADC (bits over +-full scale); used when the rig gives the accelerometer's
        sensitivity in V per m/s^2, and when `quantise` is on.
    quantise
        Clip and quantise the reading as the ADC does.
    """

    jolt_coupling: float = 0.17
    rolling_m_s2_per_sqrt_hz: float = 0.45
    rolling_corner_hz: float = 250.0
    carriage_m_s2_per_sqrt_hz: float = 0.03
    carriage_corner_hz: float = 1400.0
    max_speed_m_s: float = 0.5
    ground_m_s2_per_sqrt_hz: float = 1e-4
    sensor_noise_m_s2_per_sqrt_hz: float = 1e-4
    adc_bits: int = 14
    adc_full_scale_v: float = 10.0
    quantise: bool = True


def coupling_kg_m(rig: Rig, excitation: Excitation) -> float:
    """m_c h = c m_b L (kg m): the moment at the roller per m/s^2 of the cart's acceleration."""
    beam = rig.beam
    return excitation.jolt_coupling * beam.mass_per_length_kg_m * beam.length_m**2


def white_noise(samples: int, density: float, fs_hz: float,
                rng: np.random.Generator) -> np.ndarray:
    """White noise of one-sided amplitude density `density` (unit per sqrt(Hz)), held per sample."""
    return rng.standard_normal(samples) * (density * math.sqrt(0.5 * fs_hz))


def roller_moment_n_m(
    rig: Rig,
    motion: SampledMotion,
    fs_hz: float,
    excitation: Excitation,
    rng: np.random.Generator,
) -> np.ndarray:
    """The moment at the roller over each sample: the jolt plus the rolling noise (N m)."""
    noise = white_noise(motion.samples, excitation.rolling_m_s2_per_sqrt_hz, fs_hz, rng)
    for sos in rolling_filters(excitation, fs_hz):
        noise = ss.sosfilt(sos, noise)
    rolling = noise * (motion.speed_m_s / excitation.max_speed_m_s)
    return coupling_kg_m(rig, excitation) * (motion.mean_acceleration_m_s2 + rolling)


def rolling_filters(excitation: Excitation, fs_hz: float) -> list[np.ndarray]:
    """Second-order sections that shape the rolling noise: a first-order high-pass and a
    fourth-order low-pass at the corner (the low-pass left out when the corner is near Nyquist,
    where the sampling itself ends the spectrum)."""
    corner = excitation.rolling_corner_hz
    limit = 0.45 * fs_hz
    sections = [ss.butter(1, min(corner, limit), "highpass", fs=fs_hz, output="sos")]
    if corner < limit:
        sections.append(ss.butter(4, corner, fs=fs_hz, output="sos"))
    return sections


def carriage_noise_m_s2(motion: SampledMotion, fs_hz: float, excitation: Excitation,
                        rng: np.random.Generator) -> np.ndarray:
    """The carriage's own noise at the sensor over each sample: white, above
    `carriage_corner_hz` (a fourth-order high-pass), in proportion to the roller's speed.

    Parameters
    ----------
    motion
        The roller's sampled motion (its speed sets the level).
    fs_hz
        Sample rate (Hz).
    excitation
        The levels: `Excitation.carriage_m_s2_per_sqrt_hz` at `Excitation.max_speed_m_s`, and
        the corner.
    rng
        The carriage's own random stream.

    Returns
    -------
    numpy.ndarray
        The noise (m/s^2) per sample; zeros where the corner lies at or above 0.45 fs, or the
        level is 0.
    """
    out = np.zeros(motion.samples)
    if excitation.carriage_m_s2_per_sqrt_hz <= 0.0 or excitation.carriage_corner_hz >= 0.45 * fs_hz:
        return out
    noise = white_noise(motion.samples, excitation.carriage_m_s2_per_sqrt_hz, fs_hz, rng)
    sos = ss.butter(4, excitation.carriage_corner_hz, "highpass", fs=fs_hz, output="sos")
    return ss.sosfilt(sos, noise) * (motion.speed_m_s / excitation.max_speed_m_s)


def ground_acceleration_m_s2(samples: int, fs_hz: float, excitation: Excitation,
                             rng: np.random.Generator) -> np.ndarray:
    """The support's acceleration over each sample: white floor vibration (m/s^2)."""
    return white_noise(samples, excitation.ground_m_s2_per_sqrt_hz, fs_hz, rng)


def sensor_reading_m_s2(
    rig: Rig,
    acceleration_m_s2: np.ndarray,
    fs_hz: float,
    excitation: Excitation,
    rng: np.random.Generator,
) -> tuple[np.ndarray, int]:
    """The accelerometer's reading: the acceleration plus white noise, then clipped and
    quantised by the ADC when the rig gives the sensitivity (and `quantise` is on).

    Returns
    -------
    reading, clipped
        The reading (m/s^2) and how many samples the ADC clipped.
    """
    reading = acceleration_m_s2 + white_noise(
        acceleration_m_s2.size, excitation.sensor_noise_m_s2_per_sqrt_hz, fs_hz, rng)
    step = adc_step_m_s2(rig, excitation)
    if step is None:
        return reading, 0
    levels = 2 ** (excitation.adc_bits - 1)
    codes = np.round(reading / step)
    clipped = int(np.count_nonzero((codes < -levels) | (codes > levels - 1)))
    return np.clip(codes, -levels, levels - 1) * step, clipped


def adc_step_m_s2(rig: Rig, excitation: Excitation) -> float | None:
    """The ADC's quantisation step in m/s^2, or None when the reading is not quantised."""
    sensitivity = rig.instrumentation.accelerometer_v_per_m_s2
    if not excitation.quantise or sensitivity is None:
        return None
    return 2.0 * excitation.adc_full_scale_v / sensitivity / 2**excitation.adc_bits
