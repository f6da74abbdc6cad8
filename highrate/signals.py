"""From a recorded time series to the estimator's inputs in SI units, and the ground truth."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fem.rig import InstrumentationSpec
from highrate.errors import UserError
from highrate.readers import TimeSeries, acceleration_from_volts, position_from_volts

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
