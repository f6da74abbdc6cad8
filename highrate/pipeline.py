"""The end-to-end chain: recorded signal -> conditioning -> estimator -> frequency -> position.

Online part (causal, sample n uses samples 0..n): `estimator.conditioning.Conditioner` turns the
raw acceleration into consistent (a, v, x), the estimator turns them into theta and the first-mode
frequency, the dwell averager (``[estimator] dwell_average``, `estimator.averaging`) removes the
beat of unmodelled components within a dwell, and the position map turns frequency into roller
position. When the band of the
conditioner follows the estimate (``[conditioning] track = true``) both run block by block,
the band of each block centred on the estimate at the end of the previous one.

Offline part (references only): dwell detection from the position transducer and per-dwell FFT
frequencies (`highrate.evaluation`), for the accuracy figures.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from estimator.averaging import DwellAverager
from estimator.conditioning import Conditioner, unwarp_frequency_hz
from estimator.core import EstimationResult, Estimator
from estimator.position import convergence_flag, position_from_frequency
from highrate.model_setup import ModelSetup
from highrate.settings_layers import PipelineSettings
from highrate.signals import MeasuredSignals
from maps import PositionLookup


@dataclass(frozen=True)
class PipelineResult:
    """Per-sample outputs of one run, and what produced them."""

    time_s: np.ndarray
    theta: np.ndarray
    frequency_hz: np.ndarray  # the output: dwell-averaged when the settings ask for it
    frequency_raw_hz: np.ndarray  # the estimator's own frequency, from theta (unwarped)
    motion: np.ndarray | None  # the conditioner's move flags (None with measured states)
    svmin: np.ndarray
    converged: np.ndarray
    position: PositionLookup | None
    estimation: EstimationResult
    conditioned: bool
    wall_s: float

    @property
    def samples(self) -> int:
        return int(self.time_s.size)

    @property
    def us_per_sample(self) -> float:
        return 1e6 * self.wall_s / max(self.samples, 1)


def _informed(theta: np.ndarray) -> np.ndarray:
    """True from the first sample at which theta has left its initial value (causal).

    Before that the estimator has had no information: a constant initial guess is steady, but
    it is not a converged estimate.
    """
    if theta.shape[0] == 0:
        return np.zeros(0, dtype=bool)
    moved = np.any(theta != theta[0], axis=1)
    return np.logical_or.accumulate(moved)


def _warm_up(settings: PipelineSettings, setup: ModelSetup, fs_hz: float, condition: bool) -> None:
    """Load (or compile) the numba kernels on throw-away instances, so the timing is the chain's."""
    zeros = np.zeros(2)
    estimator = Estimator(settings.estimator, setup.nominal, 1.0 / fs_hz, settings.method)
    estimator.update(zeros, zeros, zeros)
    if condition:
        Conditioner(settings.conditioning, fs_hz, setup.nominal.frequency_hz).process(zeros)
    if settings.estimator.dwell_average:
        DwellAverager(0, 1).process(zeros)


def run_pipeline(
    signals: MeasuredSignals,
    setup: ModelSetup,
    settings: PipelineSettings,
    block_size: int = 64,
) -> PipelineResult:
    """Run the online chain over a recorded signal.

    With measured velocity and displacement (the paper's numerical cases) they are used as the
    states directly. Otherwise the conditioner derives them from the acceleration; the frequency
    then has the trapezoidal rule's warping removed (`unwarp_frequency_hz`).
    """
    dt = 1.0 / signals.fs_hz
    est = Estimator(settings.estimator, setup.nominal, dt, settings.method)
    n = signals.samples
    _warm_up(settings, setup, signals.fs_hz, condition=signals.velocity_m_s is None)
    started = time.perf_counter()
    if signals.velocity_m_s is not None:
        theta, svmin = est.update(
            signals.acceleration_m_s2, signals.velocity_m_s, signals.displacement_m
        )
        frequency = est.frequency_hz(theta)
        motion = None  # measured states: no move detection, the average runs since the start
        conditioned = False
    else:
        conditioner = Conditioner(
            settings.conditioning, signals.fs_hz, center_hz=setup.nominal.frequency_hz
        )
        if settings.conditioning.track:
            theta = np.empty((n, settings.estimator.n_parameters))
            svmin = np.empty(n)
            motion = np.zeros(n, dtype=bool)
            centre = setup.nominal.frequency_hz
            # The band may follow the estimate, but never beyond the frequencies the pin can
            # give (the map's range): an estimate that drifts must not drag the band with it.
            lo_hz, hi_hz = (
                (float(np.nanmin(setup.position_map.frequency_hz)),
                 float(np.nanmax(setup.position_map.frequency_hz)))
                if setup.position_map is not None else (-math.inf, math.inf)
            )
            for start in range(0, n, block_size):
                stop = min(start + block_size, n)
                block = conditioner.process(signals.acceleration_m_s2[start:stop], centre)
                theta[start:stop], svmin[start:stop] = est.update(
                    block.acceleration, block.velocity, block.displacement, block.motion,
                    block.weight,
                )
                motion[start:stop] = block.motion
                latest = est.frequency_hz(theta[stop - 1 : stop])[0]
                if math.isfinite(latest):
                    centre = min(max(latest, lo_hz), hi_hz)
        else:
            block = conditioner.process(signals.acceleration_m_s2)
            theta, svmin = est.update(
                block.acceleration, block.velocity, block.displacement, block.motion,
                block.weight,
            )
            motion = block.motion
        frequency = unwarp_frequency_hz(est.frequency_hz(theta), signals.fs_hz)
        conditioned = True
    frequency_raw = frequency
    if settings.estimator.dwell_average:
        frequency = DwellAverager.from_times(
            settings.estimator.memory_s, settings.estimator.dwell_average_max_s, signals.fs_hz
        ).process(frequency_raw, motion)
    wall = time.perf_counter() - started
    estimation = EstimationResult(
        theta=theta,
        frequency_hz=frequency_raw,
        svmin=svmin,
        skipped=est.skipped,
        settings=settings.estimator,
        method=est.method,
        nominal=setup.nominal,
        dt_s=dt,
        wall_s=wall,
        parameters=tuple(settings.estimator.unknown),
    )
    position = (
        position_from_frequency(setup.position_map, frequency) if setup.position_map else None
    )
    return PipelineResult(
        time_s=np.arange(n) * dt,
        theta=theta,
        frequency_hz=frequency,
        frequency_raw_hz=frequency_raw,
        motion=motion,
        svmin=svmin,
        converged=convergence_flag(frequency, signals.fs_hz) & _informed(theta),
        position=position,
        estimation=estimation,
        conditioned=conditioned,
        wall_s=wall,
    )
