"""The end-to-end chain: recorded signal -> conditioning -> estimator -> frequency -> position.

Online part (causal, sample n uses samples 0..n): `estimator.conditioning.Conditioner` turns the
raw acceleration into consistent (a, v, x), the estimator turns them into theta and the first-mode
frequency, and the position map turns frequency into roller position. When the band of the
conditioner follows the estimate (``[conditioning] track = true``) both run block by block,
the band of each block centred on the estimate at the end of the previous one.

Offline part (references only): dwell detection from the position transducer and per-dwell FFT
frequencies (`highrate.evaluation`), for the accuracy figures.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from estimator import EstimatorSettings, method_spec
from estimator.conditioning import (
    CONDITIONING_KEYS,
    Conditioner,
    ConditioningSettings,
    unwarp_frequency_hz,
)
from estimator.core import EstimationResult, Estimator
from estimator.position import convergence_flag, position_from_frequency
from fem import Rig
from fem.rig import InstrumentationSpec, rig_from_toml
from highrate.errors import UserError
from highrate.readers import TimeSeries, acceleration_from_volts, position_from_volts
from maps import PositionLookup, PositionMap, build_position_map
from reduction.model import ReducedModel

#: Channels tried, in order, when none is named: the HDF5 contract, then DROPBEAR's clean one.
ACCELERATION_CHANNELS = ("acceleration", "Low G Accel")
#: Ground-truth position channels: metres (HDF5 contract), or transducer volts (DROPBEAR).
POSITION_CHANNELS = ("pin_position", "PinLoc")
_VOLT_UNITS = {"v", "volt", "volts", "voltage", "voltage (unscaled)"}


@dataclass(frozen=True)
class MeasuredSignals:
    """What the estimator is fed, in SI units, and the ground truth when the file has it."""

    acceleration_m_s2: np.ndarray
    fs_hz: float
    source: str
    channel: str
    velocity_m_s: np.ndarray | None = None
    displacement_m: np.ndarray | None = None
    true_position_m: np.ndarray | None = None
    notes: tuple[str, ...] = ()

    @property
    def samples(self) -> int:
        return int(self.acceleration_m_s2.size)


def _is_volts(unit: str) -> bool:
    return unit.strip().lower() in _VOLT_UNITS


def signals_from_series(
    series: TimeSeries, instrumentation: InstrumentationSpec, channel: str | None = None
) -> MeasuredSignals:
    """Pick the acceleration (and optional states and truth) from a time series, in SI units.

    Raises
    ------
    UserError
        The channel is missing, or it is in volts and no accelerometer sensitivity is known.
    """
    if channel is None:
        found = [c for c in ACCELERATION_CHANNELS if c in series.channels]
        if not found:
            raise UserError(
                f"{series.source}: no acceleration channel (looked for "
                f"{', '.join(repr(c) for c in ACCELERATION_CHANNELS)}); name one with --channel "
                f"(channels: {', '.join(repr(c) for c in series.channels)})"
            )
        channel = found[0]
    raw = series.channel(channel)
    notes = []
    if _is_volts(series.unit(channel)):
        if instrumentation.accelerometer_v_per_m_s2 is None:
            raise UserError(
                f"{series.source}: channel '{channel}' is in volts, but the rig has no "
                "[instrumentation] accelerometer_v_per_m_s2"
            )
        acceleration = acceleration_from_volts(raw, instrumentation.accelerometer_v_per_m_s2)
        notes.append(
            f"'{channel}' V -> m/s^2 at {instrumentation.accelerometer_v_per_m_s2:g} V per m/s^2"
        )
    else:
        acceleration = np.asarray(raw, dtype=float)
    velocity = series.channels.get("velocity")
    displacement = series.channels.get("displacement")
    if (velocity is None) != (displacement is None):
        raise UserError(f"{series.source}: give both 'velocity' and 'displacement' or neither")
    truth = None
    for name in POSITION_CHANNELS:
        if name not in series.channels:
            continue
        values = series.channel(name)
        if _is_volts(series.unit(name)):
            if instrumentation.position_m_per_v is None:
                notes.append(
                    f"'{name}' in volts but no [instrumentation] position_m_per_v: "
                    "no position ground truth"
                )
                continue
            truth = position_from_volts(
                values, instrumentation.position_m_per_v, instrumentation.position_offset_m
            )
        else:
            truth = np.asarray(values, dtype=float)
        break
    return MeasuredSignals(
        acceleration_m_s2=acceleration,
        fs_hz=series.fs_hz,
        source=series.source,
        channel=channel,
        velocity_m_s=None if velocity is None else np.asarray(velocity, float),
        displacement_m=None if displacement is None else np.asarray(displacement, float),
        true_position_m=truth,
        notes=tuple(notes),
    )


@dataclass(frozen=True)
class ModelSetup:
    """Where the nominal model and the position lookup come from."""

    nominal: ReducedModel
    position_map: PositionMap | None
    instrumentation: InstrumentationSpec
    sections: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    description: str = ""


def reference_model(position_map: PositionMap) -> ReducedModel:
    """Nominal single-DOF model at the map's reference pin position.

    The reference is where f_1 is the geometric middle of the map's frequency range, so the
    estimator's theta_1 = (f / f_ref)^2 stays within about [0.5, 2] over the whole map.
    """
    f_ref = math.sqrt(np.prod(position_map.frequency_range_hz))
    a_ref = float(position_map.position_at(f_ref).position_m)
    return position_map.model_at(a_ref)


def setup_from_rig(rig: Rig, position_map: PositionMap | None = None) -> ModelSetup:
    """Nominal model and map of a rig (the map is built when not given: ~0.1 s)."""
    position_map = position_map or build_position_map(rig)
    nominal = reference_model(position_map)
    return ModelSetup(
        nominal=nominal,
        position_map=position_map,
        instrumentation=rig.instrumentation,
        sections=dict(rig.extra),
        description=f"rig {rig.name} ({rig.source}), reference pin at "
        f"{nominal.pin_position_m * 1e3:.1f} mm",
    )


def setup_from_map(position_map: PositionMap, source: str) -> ModelSetup:
    """Nominal model from a map file; instrumentation and settings from the rig text it carries."""
    rig_text = position_map.provenance.get("rig_toml", "")
    rig = rig_from_toml(rig_text, source=f"{source} (rig_toml)") if rig_text.strip() else None
    nominal = reference_model(position_map)
    return ModelSetup(
        nominal=nominal,
        position_map=position_map,
        instrumentation=rig.instrumentation if rig else InstrumentationSpec(),
        sections=dict(rig.extra) if rig else {},
        description=f"map {source}, reference pin at {nominal.pin_position_m * 1e3:.1f} mm",
    )


@dataclass(frozen=True)
class PipelineSettings:
    """Estimator method and settings, and the conditioning settings."""

    method: str
    estimator: EstimatorSettings
    conditioning: ConditioningSettings


def resolve_settings(
    base_sections: Mapping[str, Mapping[str, Any]],
    override_document: Mapping[str, Any] | None = None,
    method: str | None = None,
    base_source: str | None = None,
    override_source: str | None = None,
) -> PipelineSettings:
    """Settings from a rig's sections, key by key overridden by a `--config` document.

    Conditioning keys may stand in ``[estimator]`` or in ``[conditioning]``. The method is
    named on the command line (default `estimator.DEFAULT_METHOD`).
    """
    estimator_keys: dict[str, Any] = {}
    conditioning_keys: dict[str, Any] = {}
    sources = []
    layers = ((base_sections, base_source), (override_document or {}, override_source))
    for document, source in layers:
        if not document:
            continue
        sources.append(source or "")
        for section in ("estimator", "conditioning"):
            if not isinstance(document.get(section, {}), Mapping):
                raise UserError(f"{source or 'settings'}: [{section}] must be a table of keys")
        for key, value in document.get("estimator", {}).items():
            (conditioning_keys if key in CONDITIONING_KEYS else estimator_keys)[key] = value
        conditioning_keys.update(document.get("conditioning", {}))
    where = " + ".join(s for s in sources if s) or None
    estimator_keys.setdefault("unknown", ["stiffness", "damping"])
    settings = EstimatorSettings.from_mapping(estimator_keys, where)
    conditioning = ConditioningSettings.from_mapping(conditioning_keys, where)
    from estimator import DEFAULT_METHOD

    name = method or DEFAULT_METHOD
    method_spec(name)  # unknown names fail here, naming the known ones
    return PipelineSettings(method=name, estimator=settings, conditioning=conditioning)


@dataclass(frozen=True)
class PipelineResult:
    """Per-sample outputs of one run, and what produced them."""

    time_s: np.ndarray
    theta: np.ndarray
    frequency_hz: np.ndarray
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


def _warm_up(settings: PipelineSettings, setup: ModelSetup, fs_hz: float, condition: bool) -> None:
    """Load (or compile) the numba kernels on throw-away instances, so the timing is the chain's."""
    zeros = np.zeros(2)
    estimator = Estimator(settings.estimator, setup.nominal, 1.0 / fs_hz, settings.method)
    estimator.update(zeros, zeros, zeros)
    if condition:
        Conditioner(settings.conditioning, fs_hz, setup.nominal.frequency_hz).process(zeros)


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
        conditioned = False
    else:
        conditioner = Conditioner(
            settings.conditioning, signals.fs_hz, center_hz=setup.nominal.frequency_hz
        )
        if settings.conditioning.track:
            theta = np.empty((n, settings.estimator.n_parameters))
            svmin = np.empty(n)
            centre = setup.nominal.frequency_hz
            for start in range(0, n, block_size):
                stop = min(start + block_size, n)
                block = conditioner.process(signals.acceleration_m_s2[start:stop], centre)
                theta[start:stop], svmin[start:stop] = est.update(
                    block.acceleration, block.velocity, block.displacement, block.motion
                )
                latest = est.frequency_hz(theta[stop - 1 : stop])[0]
                if math.isfinite(latest):
                    centre = latest
        else:
            block = conditioner.process(signals.acceleration_m_s2)
            theta, svmin = est.update(
                block.acceleration, block.velocity, block.displacement, block.motion
            )
        frequency = unwarp_frequency_hz(est.frequency_hz(theta), signals.fs_hz)
        conditioned = True
    wall = time.perf_counter() - started
    estimation = EstimationResult(
        theta=theta,
        frequency_hz=frequency,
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
        svmin=svmin,
        converged=convergence_flag(frequency, signals.fs_hz),
        position=position,
        estimation=estimation,
        conditioned=conditioned,
        wall_s=wall,
    )
