"""A synthetic recording of a rig: schedule -> modes -> forcing -> response -> sensor reading."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fem import Rig, assemble_beam
from highrate.errors import UserError
from highrate.simulation.excitation import (
    Excitation,
    carriage_noise_m_s2,
    ground_acceleration_m_s2,
    roller_moment_n_m,
    sensor_reading_m_s2,
)
from highrate.simulation.modal import MAX_MODES, ModalTable, pin_free_modes, tabulate_modes
from highrate.simulation.response import ZETA_FLOOR, modal_response
from highrate.simulation.schedule import (
    MotionLimits,
    RollerSchedule,
    random_schedule,
    sample_motion,
    staircase_schedule,
)

#: Highest mode kept: below this fraction of the sample rate over the whole travel (an ideal
#: anti-alias filter would pass it), so no mode aliases.
NYQUIST_FRACTION = 0.45
#: Grid spacing of the modal table (m): the shapes of modes 1-4 of the ds8 rig change by less
#: than 1 % of their size between grid points (mass overlap >= 0.996 with 40 modes).
GRID_STEP_M = 5e-4
#: Finest and coarsest modal grid (points).
GRID_POINTS = (65, 2001)
#: Default length of a random schedule (s).
DEFAULT_DURATION_S = 12.0
#: Schedules built from a name.
NAMED_SCHEDULES = ("random", "steps")
#: Longest recording (samples): about 120 bytes per sample are held while it is made.
MAX_SAMPLES = 10_000_000


@dataclass(frozen=True)
class SimulatedRecording:
    """A synthetic recording and what it was made from.

    Attributes
    ----------
    acceleration_m_s2
        The accelerometer's reading at the sensor (noise and ADC included).
    pin_position_m
        The roller's true position at each sample.
    fs_hz
        Sample rate.
    mode1_frequency_hz
        Mode 1's natural frequency at each sample (the roller's position), a diagnostic.
    schedule
        The roller's schedule.
    modal_frequencies_hz
        Every simulated mode's frequency at the lowest and the highest position of the travel,
        ``(2, modes)``.
    seed
        The seed of the random streams.
    excitation
        The forcing and noise levels used.
    clipped
        Samples at the ADC's full scale.
    modes_capped
        True when more modes lie below the Nyquist limit than the `MAX_MODES` simulated.
    """

    acceleration_m_s2: np.ndarray
    pin_position_m: np.ndarray
    fs_hz: float
    mode1_frequency_hz: np.ndarray
    schedule: RollerSchedule
    modal_frequencies_hz: np.ndarray
    seed: int
    excitation: Excitation = field(default_factory=Excitation)
    clipped: int = 0
    modes_capped: bool = False

    def __repr__(self) -> str:
        x = self.pin_position_m
        return (f"SimulatedRecording({self.samples} samples at {self.fs_hz:g} Hz "
                f"({self.duration_s:.3g} s), {self.moves} moves over {x.min():.4g}-"
                f"{x.max():.4g} m, {self.mode_count} modes, seed {self.seed})")

    @property
    def samples(self) -> int:
        """Number of samples."""
        return int(self.acceleration_m_s2.size)

    @property
    def duration_s(self) -> float:
        """Length of the recording (s)."""
        return self.samples / self.fs_hz

    @property
    def mode_count(self) -> int:
        """How many modes were simulated."""
        return int(self.modal_frequencies_hz.shape[1])

    @property
    def moves(self) -> int:
        """Moves that start within the recording."""
        return sum(1 for m in self.schedule.moves if m.start_s < self.duration_s)


def random_streams(seed: int) -> dict[str, np.random.Generator]:
    """Independent generators for the schedule, rolling noise, ground, sensor and carriage noise.

    Spawned from one `numpy.random.SeedSequence`, so a change to one source (a longer schedule)
    leaves the other streams as they were; a child's draws depend on its place in the list
    only, so a source added at its end leaves the others' draws as they were.
    """
    names = ("schedule", "rolling", "ground", "sensor", "carriage")
    children = np.random.SeedSequence(int(seed)).spawn(len(names))
    return {n: np.random.default_rng(c) for n, c in zip(names, children, strict=True)}


def travel_range_m(rig: Rig) -> tuple[float, float]:
    """The roller's travel: the rig's `[pin] range_m`, else the position map's default range."""
    if rig.pin.range_m is not None:
        return rig.pin.range_m
    from maps import default_range

    return default_range(rig)


def named_schedule(name: str, rig: Rig, duration_s: float | None,
                   rng: np.random.Generator,
                   limits: MotionLimits | None = None) -> RollerSchedule:
    """``random`` (stops uniform over the travel, 0-0.5 s dwells; `DEFAULT_DURATION_S` unless
    `duration_s`) or ``steps`` (the 10steps staircase) over the rig's travel."""
    travel = travel_range_m(rig)
    if name == "random":
        return random_schedule(travel, duration_s or DEFAULT_DURATION_S, rng, limits)
    if name == "steps":
        return staircase_schedule(travel, limits)
    raise UserError(f"unknown schedule {name!r} (known: {', '.join(NAMED_SCHEDULES)}, or a CSV "
                    "file of waypoints)")


def modal_grid(low_m: float, high_m: float) -> np.ndarray:
    """Uniform pin positions over [low, high], at most `GRID_STEP_M` apart (one if equal)."""
    if high_m <= low_m:
        return np.array([low_m])
    count = int(np.clip(math.ceil((high_m - low_m) / GRID_STEP_M) + 1, *GRID_POINTS))
    return np.linspace(low_m, high_m, count)


def simulated_modes(rig: Rig, travel_m: tuple[float, float], fs_hz: float,
                    mode_count: int | None = None) -> tuple[ModalTable, bool]:
    """The rig's modes over the travel: `mode_count`, or every mode that stays below
    `NYQUIST_FRACTION` fs over the whole travel (at most `MAX_MODES`).

    Returns
    -------
    table, capped
        The modes, and whether more than those held lie below the limit.

    Raises
    ------
    UserError
        Not even mode 1 stays below that limit (the sample rate is too low for the rig).
    """
    model = assemble_beam(rig)
    grid = modal_grid(*travel_m)
    pin_free = pin_free_modes(model)
    if mode_count is not None:
        return tabulate_modes(model, grid, int(mode_count), pin_free=pin_free), False
    # a pin raises every frequency, but not beyond the next pin-free one (the two interlace):
    # so no more modes than the pin-free beam has below the limit can stay below it
    limit = NYQUIST_FRACTION * fs_hz
    free_hz = 1.0 / np.sqrt(pin_free[0]) / (2.0 * np.pi)
    bound = int(np.count_nonzero(free_hz < limit))
    wanted = min(max(bound, 1), MAX_MODES, model.dof_count - 2)
    table = tabulate_modes(model, grid, wanted, pin_free=pin_free)
    highest = table.frequencies_hz.max(axis=0)
    keep = int(np.count_nonzero(highest < limit))
    if keep == 0:
        raise UserError(
            f"a sample rate of {fs_hz:g} Hz is too low for {rig.name}: mode 1 reaches "
            f"{highest[0]:.4g} Hz "
            f"over the travel, above {NYQUIST_FRACTION:g} fs = {limit:.4g} Hz "
            f"(give at least {highest[0] / NYQUIST_FRACTION:.4g} Hz)"
        )
    return table.truncated(keep), keep == MAX_MODES and bound > MAX_MODES


def _check_samples(duration_s: float, fs_hz: float, given: bool = True) -> int:
    """The number of samples of a recording, refused outside [2, `MAX_SAMPLES`]; `given`:
    the duration was asked for (else it is the schedule's own length)."""
    samples = int(round(duration_s * fs_hz))
    what = (f"a duration of {duration_s:g} s" if given else
            f"the schedule's own length, {duration_s:g} s (its last waypoint's time),")
    if samples < 2:
        hint = "" if given else ": give waypoints over a longer time, or a duration"
        raise UserError(f"{what} at {fs_hz:g} Hz gives fewer than 2 samples{hint}")
    if samples > MAX_SAMPLES:
        raise UserError(f"{what} at {fs_hz:g} Hz is {samples:,} samples, more than the "
                        f"{MAX_SAMPLES:,} one recording may hold")
    return samples


def simulate_recording(
    rig: Rig,
    schedule: RollerSchedule | str = "random",
    duration_s: float | None = None,
    fs_hz: float = 25_600.0,
    seed: int = 0,
    excitation: Excitation | None = None,
    mode_count: int | None = None,
) -> SimulatedRecording:
    """Simulate the accelerometer of `rig` while its roller follows `schedule`.

    Parameters
    ----------
    rig
        The rig: its FE model gives the modes, `[damping]` their damping, `[pin] range_m` the
        travel of the named schedules, `[instrumentation]` the accelerometer's sensitivity (for
        the ADC).
    schedule
        A schedule, or ``"random"`` / ``"steps"`` built over the rig's travel from the seed.
    duration_s
        Length of the recording; default `DEFAULT_DURATION_S` for ``"random"``, else the
        schedule's own length.
    fs_hz
        Sample rate.
    seed
        Seed of every random choice (schedule, noise): the same seed gives the same arrays.
    excitation
        Forcing and noise levels (default `Excitation()`, set for DROPBEAR).
    mode_count
        Modes to simulate; default all below `NYQUIST_FRACTION` fs over the travel.

    Raises
    ------
    UserError
        A bad duration or sample rate, or a sample rate too low for the rig's mode 1.
    RigError
        A schedule that leaves the beam or, with a rigid pin, enters the first element.
    """
    excitation = excitation or Excitation()
    if not (math.isfinite(fs_hz) and fs_hz > 0.0):
        raise UserError(f"fs_hz: the sample rate must be a positive number of Hz, got {fs_hz!r}")
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0.0):
        raise UserError(f"duration_s: the duration must be a positive number of seconds, got "
                        f"{duration_s!r}")
    streams = random_streams(seed)
    if duration_s is not None:
        _check_samples(duration_s, fs_hz)
    if isinstance(schedule, str):
        schedule = named_schedule(schedule, rig, duration_s, streams["schedule"])
    duration = schedule.end_s if duration_s is None else float(duration_s)
    samples = _check_samples(duration, fs_hz, given=duration_s is not None)
    travel = schedule.range_m
    table, capped = simulated_modes(rig, travel, fs_hz, mode_count)
    motion = sample_motion(schedule, fs_hz, samples)
    moment = roller_moment_n_m(rig, motion, fs_hz, excitation, streams["rolling"])
    ground = ground_acceleration_m_s2(samples, fs_hz, excitation, streams["ground"])
    acceleration = modal_response(table, motion.position_m, motion.midpoint_m, moment, ground,
                                  fs_hz, rig.damping.stiffness_proportional_s, ZETA_FLOOR)
    acceleration += carriage_noise_m_s2(motion, fs_hz, excitation, streams["carriage"])
    reading, clipped = sensor_reading_m_s2(rig, acceleration, fs_hz, excitation,
                                           streams["sensor"])
    return SimulatedRecording(
        acceleration_m_s2=reading,
        pin_position_m=motion.position_m,
        fs_hz=float(fs_hz),
        mode1_frequency_hz=table.frequencies_at(motion.position_m, mode=0),
        schedule=schedule,
        modal_frequencies_hz=table.frequencies_at(np.array(travel)),
        seed=int(seed),
        excitation=excitation,
        clipped=clipped,
        modes_capped=capped,
    )


def schedule_from_spec(spec: str, rig: Rig) -> RollerSchedule | str:
    """A named schedule (``"random"``, ``"steps"``) as its name, else the waypoints of a CSV
    file ``time_s,position_m`` over the rig's travel.

    Raises
    ------
    UserError
        Not a named schedule and no such CSV file, or a file that is not CSV text (naming it).
    """
    from pathlib import Path

    from highrate.simulation.schedule import parse_waypoints_csv, waypoint_schedule

    if spec in NAMED_SCHEDULES:
        return spec
    path = Path(spec)
    if path.suffix.lower() != ".csv" and not path.exists():
        raise UserError(f"schedule {spec!r}: not {', '.join(NAMED_SCHEDULES)} "
                        "and no such CSV file")
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text file (expected CSV waypoints "
                        "time_s,position_m)") from None
    except FileNotFoundError:
        raise UserError(f"{path}: no such schedule file") from None
    except IsADirectoryError:
        raise UserError(f"{path}: is a folder, not a schedule file") from None
    return waypoint_schedule(*parse_waypoints_csv(text, str(path), travel_range_m(rig)))
