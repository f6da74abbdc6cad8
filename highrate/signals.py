"""From a recorded time series to the estimator's inputs in SI units, and the ground truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fem.rig import InstrumentationSpec
from highrate.errors import UserError
from highrate.readers import TimeSeries, acceleration_from_volts, position_from_volts
from highrate.units import SI_UNIT, si_factor, volt_factor

#: Channels tried, in order, when none is named: the HDF5 contract, then DROPBEAR's clean one.
ACCELERATION_CHANNELS = ("acceleration", "Low G Accel")
#: Ground-truth position channels: metres (HDF5 contract), or transducer volts (DROPBEAR).
POSITION_CHANNELS = ("pin_position", "PinLoc")
#: Position channels that are a transducer's output: without a unit they are volts, not metres.
TRANSDUCER_CHANNELS = ("PinLoc",)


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
    return volt_factor(unit) is not None


def _in_si(series: TimeSeries, name: str, quantity: str, notes: list[str]) -> np.ndarray:
    """Channel `name` in SI units; a note when it had no unit or was converted."""
    unit = series.unit(name)
    factor = si_factor(unit, quantity, f"{series.source}: channel '{name}'")
    if not unit.strip():
        notes.append(f"'{name}' has no unit: read as {SI_UNIT[quantity]}")
    elif factor != 1.0:
        notes.append(f"'{name}' {unit} -> {SI_UNIT[quantity]} (x {factor:g})")
    return np.asarray(series.channel(name), dtype=float) * factor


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
        volts = raw * volt_factor(series.unit(channel))
        acceleration = acceleration_from_volts(volts, instrumentation.accelerometer_v_per_m_s2)
        notes.append(
            f"'{channel}' V -> m/s^2 at {instrumentation.accelerometer_v_per_m_s2:g} V per m/s^2"
        )
    else:
        acceleration = _in_si(series, channel, "acceleration", notes)
    velocity = displacement = None
    if "velocity" in series.channels:
        velocity = _in_si(series, "velocity", "velocity", notes)
    if "displacement" in series.channels:
        displacement = _in_si(series, "displacement", "length", notes)
    if (velocity is None) != (displacement is None):
        raise UserError(f"{series.source}: give both 'velocity' and 'displacement' or neither")
    truth = None
    for name in POSITION_CHANNELS:
        if name not in series.channels:
            continue
        values = series.channel(name)
        unitless_transducer = name in TRANSDUCER_CHANNELS and not series.unit(name).strip()
        if unitless_transducer:
            notes.append(f"'{name}' has no unit: read as transducer volts")
        if unitless_transducer or _is_volts(series.unit(name)):
            if instrumentation.position_m_per_v is None:
                notes.append(
                    f"'{name}' in volts but no [instrumentation] position_m_per_v: "
                    "no position ground truth"
                )
                continue
            volts = values * (volt_factor(series.unit(name)) or 1.0)  # 1: unitless transducer
            truth = position_from_volts(
                volts, instrumentation.position_m_per_v, instrumentation.position_offset_m
            )
        else:
            truth = _in_si(series, name, "length", notes)
        break
    return MeasuredSignals(
        acceleration_m_s2=acceleration,
        fs_hz=series.fs_hz,
        source=series.source,
        channel=channel,
        velocity_m_s=velocity,
        displacement_m=displacement,
        true_position_m=truth,
        notes=tuple(notes),
    )
