"""From a recorded time series to the estimator's inputs in SI units, and the ground truth."""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from fem.rig import InstrumentationSpec, millimetres_on_beam
from highrate.errors import UserError
from highrate.io.readers import TimeSeries, acceleration_from_volts, position_from_volts
from highrate.io.units import SI_UNIT, si_factor, volt_factor

#: Channels tried, in order, when none is named: the HDF5 contract, then DROPBEAR's clean one.
ACCELERATION_CHANNELS = ("acceleration", "Low G Accel")
#: Ground-truth position channels: metres (HDF5 contract), or transducer volts (DROPBEAR).
POSITION_CHANNELS = ("pin_position", "PinLoc")
#: Position channels that are a transducer's output: without a unit they are volts, not metres.
TRANSDUCER_CHANNELS = ("PinLoc",)
#: How far off the beam a true position may lie, in beam lengths: a transducer's calibration
#: may put the roller's ends a little past the clamp or the tip; a position in millimetres read
#: as metres lies hundreds of lengths off.
TRUTH_MARGIN = 0.1


@dataclass(frozen=True)
class SignalBlock:
    """One block of a recording in SI units: acceleration, and what else the file has."""

    acceleration_m_s2: np.ndarray
    velocity_m_s: np.ndarray | None = None
    displacement_m: np.ndarray | None = None
    true_position_m: np.ndarray | None = None

    @property
    def samples(self) -> int:
        """Samples in the block."""
        return int(self.acceleration_m_s2.size)


@dataclass(frozen=True)
class RecordingInfo:
    """What a run records about its recording, besides the samples."""

    source: str
    channel: str
    fs_hz: float
    t0_s: float = 0.0
    notes: tuple[str, ...] = ()
    measured_states: bool = False
    has_truth: bool = False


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
    t0_s: float = 0.0  # the file's own time of the first sample (its Time column), if any

    def __repr__(self) -> str:
        truth = "with" if self.true_position_m is not None else "without"
        return (f"MeasuredSignals({self.acceleration_m_s2.size} samples at {self.fs_hz:g} Hz of "
                f"{self.source!r} channel {self.channel!r}, {truth} a true position, "
                f"{len(self.notes)} note{'' if len(self.notes) == 1 else 's'})")

    @property
    def samples(self) -> int:
        """Number of samples."""
        return int(self.acceleration_m_s2.size)

    @property
    def info(self) -> RecordingInfo:
        """What a run records about the recording."""
        return RecordingInfo(self.source, self.channel, self.fs_hz, self.t0_s, self.notes,
                             self.velocity_m_s is not None, self.true_position_m is not None)


def _folded(name: str) -> str:
    return " ".join(name.split()).casefold()


def _unit(series: RecordingHeader, name: str) -> str:
    """Unit of channel `name` (empty when the file gives none); a missing channel is a
    one-line error naming the file and its channels."""
    if name not in series.channels:
        raise UserError(f"{series.source}: no channel '{name}'; its channels: "
                        + ", ".join(f"'{c}'" for c in series.channels))
    return series.units.get(name, "")


def default_channel(series: RecordingHeader, candidates: tuple[str, ...]) -> str | None:
    """The first of `candidates` the file has: by its exact name, else (so that a file writing
    ``Low g accel`` or ``PinLoc `` still reads) by the one channel whose name differs from it
    only in case and spacing. None when there is neither."""
    for name in candidates:
        if name in series.channels:
            return name
    for name in candidates:
        loose = [c for c in series.channels if _folded(c) == _folded(name)]
        if len(loose) == 1:
            return loose[0]
    return None


def pick_channel(series: RecordingHeader, wanted: str | None, candidates: tuple[str, ...],
                 what: str, option: str) -> str:
    """`wanted` if the file has it, else the default of `candidates` (`default_channel`);
    one-line errors."""
    if wanted is not None:
        _unit(series, wanted)  # names the file and its channels when missing
        return wanted
    found = default_channel(series, candidates)
    if found is not None:
        return found
    raise UserError(
        f"{series.source}: no {what} channel (looked for "
        f"{', '.join(repr(c) for c in candidates)}); name one with {option} "
        f"(channels: {', '.join(repr(c) for c in series.channels)})"
    )


def transducer_reading(series: RecordingHeader, name: str) -> tuple[str, float]:
    """How a position channel reads: ``("pinloc_v", factor to V)`` or ``("position_m", to m)``.

    Volts (V, mV) are a transducer's output; so is a unitless `TRANSDUCER_CHANNELS` channel.
    """
    unit = _unit(series, name)
    volts = volt_factor(unit)
    transducer = _folded(name) in {_folded(c) for c in TRANSDUCER_CHANNELS}
    if volts is not None or (transducer and not unit.strip()):
        return "pinloc_v", volts or 1.0
    return "position_m", si_factor(unit, "length", f"{series.source}: channel '{name}'")


@dataclass(frozen=True)
class Conversion:
    """How one channel's samples in the file's unit become SI: an affine map.

    ``volts * scale`` then, for a transducer, ``offset + per_volt * v`` (position) or
    ``v / per_volt`` (an accelerometer's sensitivity); otherwise ``x * scale``. The same
    operations in the same order for a block or the whole channel, so any blocking gives the
    same numbers.
    """

    name: str
    scale: float = 1.0
    kind: str = "si"  # "si", "accelerometer_v", "position_v"
    per_volt: float = 1.0
    offset: float = 0.0

    def apply(self, values: np.ndarray) -> np.ndarray:
        """The samples in SI units (a new float64 array)."""
        if self.kind == "accelerometer_v":
            return acceleration_from_volts(values * self.scale, self.per_volt)
        if self.kind == "position_v":
            return position_from_volts(values * self.scale, self.per_volt, self.offset)
        return np.asarray(values, dtype=float) * self.scale


class RecordingHeader(Protocol):
    """What a recording says about itself before its samples are read."""

    source: str
    fs_hz: float
    t0_s: float
    units: Mapping[str, str]

    @property
    def channels(self) -> Any: ...


@dataclass(frozen=True)
class SignalPlan:
    """Which channels of a recording feed the run, and how each becomes SI units.

    Built from the recording's header only (`plan_signals`), so that a long recording is
    converted block by block as it is read (`SignalPlan.block`).
    """

    source: str
    fs_hz: float
    t0_s: float
    acceleration: Conversion
    velocity: Conversion | None = None
    displacement: Conversion | None = None
    truth: Conversion | None = None
    notes: tuple[str, ...] = ()

    @property
    def channel(self) -> str:
        """The acceleration channel's name."""
        return self.acceleration.name

    @property
    def names(self) -> list[str]:
        """The file's channels the run reads, each once."""
        used = (self.acceleration, self.velocity, self.displacement, self.truth)
        return list(dict.fromkeys(c.name for c in used if c is not None))

    @property
    def info(self) -> RecordingInfo:
        """What a run records about the recording."""
        return RecordingInfo(self.source, self.channel, self.fs_hz, self.t0_s, self.notes,
                             self.velocity is not None, self.truth is not None)

    def block(self, raw: Mapping[str, np.ndarray]) -> SignalBlock:
        """One block of the file's channels (its units) as a `SignalBlock` in SI units."""
        def converted(c: Conversion | None) -> np.ndarray | None:
            return None if c is None else c.apply(raw[c.name])

        return SignalBlock(converted(self.acceleration), converted(self.velocity),
                           converted(self.displacement), converted(self.truth))


def _si(series: RecordingHeader, name: str, quantity: str, notes: list[str]) -> Conversion:
    """Channel `name` read as `quantity` in SI units; a note when it had no unit or is scaled."""
    unit = _unit(series, name)
    factor = si_factor(unit, quantity, f"{series.source}: channel '{name}'")
    if not unit.strip():
        notes.append(f"'{name}' has no unit: read as {SI_UNIT[quantity]}")
    elif factor != 1.0:
        notes.append(f"'{name}' {unit} -> {SI_UNIT[quantity]} (x {factor:g})")
    return Conversion(name, factor)


def plan_signals(
    series: RecordingHeader, instrumentation: InstrumentationSpec, channel: str | None = None,
    position_channel: str | None = None,
) -> SignalPlan:
    """Pick the acceleration (and optional states and truth) of a recording, and their units.

    ``position_channel`` names the ground-truth position channel; by default the first of
    `POSITION_CHANNELS` the file has, and a note when it has none (no accuracy figures then).

    Raises
    ------
    UserError
        A named channel is missing, or the acceleration is in volts and no accelerometer
        sensitivity is known.
    """
    channel = pick_channel(series, channel, ACCELERATION_CHANNELS, "acceleration",
                           "--channel (channel from Python)")
    notes: list[str] = []
    to_volts = volt_factor(_unit(series, channel))
    if to_volts is not None:
        sensitivity = instrumentation.accelerometer_v_per_m_s2
        if sensitivity is None:
            raise UserError(
                f"{series.source}: channel '{channel}' is in volts, but the rig has no "
                "[instrumentation] accelerometer_v_per_m_s2"
            )
        acceleration = Conversion(channel, to_volts, "accelerometer_v", sensitivity)
        unit = _unit(series, channel).strip()
        notes.append(f"'{channel}' {unit} -> m/s^2 at {sensitivity:g} V per m/s^2")
    else:
        acceleration = _si(series, channel, "acceleration", notes)
    velocity = displacement = None
    if "velocity" in series.channels:
        velocity = _si(series, "velocity", "velocity", notes)
    if "displacement" in series.channels:
        displacement = _si(series, "displacement", "length", notes)
    if (velocity is None) != (displacement is None):
        raise UserError(f"{series.source}: give both 'velocity' and 'displacement' or neither")
    truth = None
    if position_channel is not None:
        _unit(series, position_channel)  # names the file and its channels when missing
        candidates: tuple[str, ...] = (position_channel,)
    else:
        found = default_channel(series, POSITION_CHANNELS)
        candidates = POSITION_CHANNELS if found is None else (found,)
        if found is None:
            notes.append(
                f"no position channel ({' or '.join(repr(c) for c in candidates)}): no ground "
                "truth, so no accuracy figures (name one with --position-channel; "
                "position_channel from Python)"
            )
    for name in candidates:
        if name not in series.channels:
            continue
        kind, factor = transducer_reading(series, name)
        if not _unit(series, name).strip() and kind == "pinloc_v":
            notes.append(f"'{name}' has no unit: read as transducer volts")
        if kind == "pinloc_v":
            if instrumentation.position_m_per_v is None:
                notes.append(
                    f"'{name}' in volts but no [instrumentation] position_m_per_v: "
                    "no position ground truth"
                )
                continue
            truth = Conversion(name, factor, "position_v", instrumentation.position_m_per_v,
                               instrumentation.position_offset_m)
        else:
            truth = _si(series, name, "length", notes)
        break
    return SignalPlan(series.source, series.fs_hz, series.t0_s, acceleration, velocity,
                      displacement, truth, tuple(notes))


def signals_from_series(
    series: TimeSeries, instrumentation: InstrumentationSpec, channel: str | None = None,
    position_channel: str | None = None,
) -> MeasuredSignals:
    """A whole time series as the run's inputs in SI units (`plan_signals`, then converted).

    Raises
    ------
    UserError
        As `plan_signals`.
    """
    plan = plan_signals(series, instrumentation, channel, position_channel)
    whole = plan.block(series.channels)
    return MeasuredSignals(
        acceleration_m_s2=whole.acceleration_m_s2,
        fs_hz=series.fs_hz,
        source=series.source,
        channel=plan.channel,
        velocity_m_s=whole.velocity_m_s,
        displacement_m=whole.displacement_m,
        true_position_m=whole.true_position_m,
        notes=plan.notes,
        t0_s=series.t0_s,
    )


def off_beam_sample(true_position_m: np.ndarray, beam_length_m: float) -> int | None:
    """The index of the first true position more than `TRUTH_MARGIN` beam lengths off the
    beam [0, L]; None when every one is on it (NaN, a position not known, is) or the beam's
    length is not known (NaN)."""
    if not math.isfinite(beam_length_m):
        return None
    margin = TRUTH_MARGIN * beam_length_m
    truth = np.asarray(true_position_m, dtype=float)
    off = np.flatnonzero((truth < -margin) | (truth > beam_length_m + margin))
    return int(off[0]) if off.size else None


def off_beam_message(where: str, index: int, value: float, beam_length_m: float,
                     unit_hint: str = "") -> str:
    """The one-line error for a true position off the beam (`off_beam_sample`); where it lies
    ten lengths or more off and a thousandth of it on the beam, it asks whether millimetres
    were read as metres."""
    text = (f"{where}: sample {index} is {value:g} m, off the {beam_length_m:g} m beam: "
            "positions are metres from the clamp")
    if millimetres_on_beam(value, beam_length_m, TRUTH_MARGIN):
        text += f" (millimetres given as metres?{unit_hint})"
    return text


def checked_truth(blocks: Iterable[SignalBlock], beam_length_m: float, where: str,
                  truth: Conversion) -> Iterator[SignalBlock]:
    """The blocks as they are, or a `UserError` at the first true position off the beam,
    naming `where` (the file and channel), the sample and what to check: the channel's unit,
    or for a transducer in volts the rig's conversion."""
    start = 0
    for block in blocks:
        if block.true_position_m is not None:
            index = off_beam_sample(block.true_position_m, beam_length_m)
            if index is not None:
                value = float(block.true_position_m[index])
                if truth.kind == "position_v":
                    raise UserError(
                        f"{where}: sample {index + start} is {value:g} m from the clamp, off "
                        f"the {beam_length_m:g} m beam: check the rig's [instrumentation] "
                        "position_m_per_v and position_offset_m")
                raise UserError(off_beam_message(
                    where, start + index, value, beam_length_m,
                    f" A channel's unit goes in the file: a CSV header '{truth.name} [mm]', an "
                    "HDF5 channel's unit_str 'mm'"))
        start += block.samples
        yield block
