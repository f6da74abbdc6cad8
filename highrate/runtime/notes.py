"""What a user should know about a run, as one-line notes.

Each check is a function of its own that returns a note or None and changes nothing: the
recording's quality (samples beyond the input limit, a constant or clipped channel), where the
beam gave no usable signal, the estimate's own course (never informed, never converged), the
settings against the map, a sensor the first mode barely moves at some roller positions, and
what the position channel shows against the run (moves the
conditioner missed, a stop that cannot be scored, a steady position offset).

The notes that need the true position read the run through `highrate.evaluation.columns.Columns`
a slice at a time (``*_columns``), in memory that does not grow with the recording; their
array forms wrap them.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from highrate.evaluation.columns import (
    MOVE_FLAG,
    POSITION,
    SLICE,
    TRUE_POSITION,
    ArrayColumns,
    Columns,
    slices,
)
from highrate.evaluation.references import (
    SCORE_SKIP_S,
    Dwell,
    detect_dwells_columns,
)
from highrate.evaluation.streaming import median
from highrate.runtime.watch import InputWatch, OutputWatch

#: A steady position error larger than this (and than 3 times its own spread) is a note's.
POSITION_BIAS_NOTE_M = 0.005
#: Silent stretches shorter than this are not worth a note (a quiet moment of a ringing).
SILENCE_NOTE_S = 0.2
#: Where the first mode's amplitude at the sensor is below this fraction of its largest over the
#: travel (20 dB down), the sensor is at or near a node of it (docs/validation.md measures what
#: that costs).
WEAK_SENSOR_AMPLITUDE = 0.1


def present(*notes: str | None) -> list[str]:
    """The notes that are not None, in order."""
    return [n for n in notes if n]


def beyond_limit_note(watch: InputWatch) -> str | None:
    """A note naming the samples beyond the input limit (treated as missing)."""
    if not watch.beyond or watch.first_beyond is None:
        return None
    first, value = watch.first_beyond
    return (f"{watch.beyond} sample(s) beyond +-{watch.limit_m_s2:g} m/s^2 (twice the "
            f"accelerometer's range, [instrumentation] accelerometer_range_m_s2) treated as "
            f"missing, the first at sample {first} (t = {first / watch.fs_hz:.4f} s, "
            f"{value:.4g} m/s^2): a corrupt value, or a range set below the channel's")


def constant_signal_note(watch: InputWatch) -> str | None:
    """A note when the acceleration never changes (not for a channel of zeros: the silence
    note says that)."""
    if watch.finite < 2 or watch.varies or watch.first_finite == 0.0:
        return None
    return (f"the acceleration is constant ({watch.first_finite:.6g} m/s^2 in every sample): "
            "no vibration to estimate from, so the frequency and position are not measurements")


def clipped_channel_note(watch: InputWatch) -> str | None:
    """A note when the acceleration holds its largest or its smallest value for 1 ms or more.

    A ringing beam passes its crests: one sample off a 26 Hz crest at 5 kS/s the signal has
    fallen by A (1 - cos(2 pi 26 / 5000)) = 5.3e-4 A, several ADC steps of a 14-bit channel
    near full scale. A run of 1 ms at the record's extreme is a channel that clips at its range
    or sticks at a rail; its samples are still read as accelerations, so the estimate and the
    dwell references over them are not measurements.
    """
    hi, lo = watch.high.extreme, watch.low.extreme
    if watch.finite < 2 or hi == lo:
        return None  # constant: constant_signal_note says it
    count = watch.high.count + watch.low.count
    if not count:
        return None
    (length, start), value = max((watch.high.longest, hi), (watch.low.longest, lo))
    return (f"the acceleration holds its extreme values ({lo:.4g} / {hi:.4g} m/s^2) in "
            f"{count} run(s) of 1 ms or more, the longest {length} samples "
            f"({1e3 * length / watch.fs_hz:.3g} ms) at {value:.4g} m/s^2 from t = "
            f"{start / watch.fs_hz:.4f} s: the channel clips at its range or is stuck; the "
            "estimate and the dwell references there are not measurements")


#: Without a usable signal over this share of a run, the rig or the sample rate may not be the
#: recording's: `silence_note` says what to check.
MOSTLY_SILENT = 0.5


def silence_note(watch: OutputWatch) -> str | None:
    """A note naming the stretches where the beam gave no usable signal.

    There the output holds the last usable estimate, its uncertainty grows at the roller's
    speed limit (up to the travel's spread), and it is not converged.
    """
    if not watch.silent_count:
        return None
    fs = watch.fs_hz
    total = watch.silent_samples / fs
    shown = ", ".join(f"{s / fs:.2f}-{e / fs:.2f} s" for s, e in watch.silent_runs)
    extra = watch.silent_count - len(watch.silent_runs)
    more = f" and {extra} more" if extra > 0 else ""
    text = (f"no usable signal for {total:.2f} s ({shown}{more}): the beam did not ring above "
            "its noise (or the channel read zeros); the output holds the last estimate there, "
            "its uncertainty grows at the roller's speed limit (up to the whole travel's), "
            "and it is not converged")
    if watch.silent_samples >= MOSTLY_SILENT * watch.samples:
        text += ("; if the beam did ring, its ringing lies outside the first-mode band the rig "
                 "gives: check the rig (a tip mass in grams read as kilograms?) and the sample "
                 "rate against the recording")
    return text


#: Converged estimates outside the map's range (beyond their 2-sigma) on more than this share
#: of the converged samples: more than the scatter past the map's ends where the roller stands
#: at an end of its travel, so the rig or the sample rate may not be the recording's.
MOSTLY_OUTSIDE = 0.1


def outside_map_note(watch: OutputWatch) -> str | None:
    """A note when many converged estimates lie outside the map's frequency range."""
    if watch.map_range_hz is None or not watch.converged_samples:
        return None
    share = watch.outside_samples / watch.converged_samples
    if share <= MOSTLY_OUTSIDE:
        return None
    lo, hi = watch.map_range_hz
    low, high = watch.outside_extremes_hz
    return (f"on {100 * share:.0f} % of its converged samples the estimate lay outside the "
            f"map's {lo:.4g}-{hi:.4g} Hz by more than its 2-sigma ({low:.4g} to {high:.4g} Hz): "
            "the position there is the map's end; check the rig and the sample rate against "
            "the recording")


def signal_notes(inputs: InputWatch, outputs: OutputWatch) -> list[str]:
    """The notes a run without a recording's context can tell (`highrate stream`).

    Parameters
    ----------
    inputs : InputWatch
        What the acceleration showed (closed).
    outputs : OutputWatch
        What the tracker's outputs showed (closed).

    Returns
    -------
    list of str
        In the order `highrate estimate` gives them: samples beyond the input limit, a
        constant or clipped channel, stretches without a usable signal, converged estimates
        outside the map, then the estimate's course (never informed, never converged).
    """
    return present(beyond_limit_note(inputs), constant_signal_note(inputs),
                   clipped_channel_note(inputs), silence_note(outputs),
                   outside_map_note(outputs)) + course_notes(outputs)


def course_notes(watch: OutputWatch) -> list[str]:
    """Notes on the estimate's own course: never informed, never converged."""
    if not watch.samples:
        return []
    if not watch.informed:
        return ["no excitation: the estimator never had information, so theta is still its "
                "initial value and the frequency and position are the nominal ones"]
    if not watch.converged:
        return ["the estimate never converged (its uncertainty never fell to 1 %): treat the "
                "frequency and position as unreliable"]
    return []


def band_note(band_hz: tuple[float, float], map_range_hz: tuple[float, float] | None
              ) -> str | None:
    """A note when the band-pass does not cover the map's frequency range."""
    if map_range_hz is None:
        return None
    lo, hi = band_hz
    f_lo, f_hi = map_range_hz
    if f_lo >= lo and f_hi <= hi:
        return None
    return (f"the band {lo:.1f}-{hi:.1f} Hz ([conditioning] band_hz) does not cover the map's "
            f"{f_lo:.1f}-{f_hi:.1f} Hz: frequencies near the ends are attenuated by the "
            "band-pass")


def sensor_node_note(pin_position_m: np.ndarray, reduced_mass_kg: np.ndarray) -> str | None:
    """A note when, at some roller positions, the first mode barely moves the sensor.

    The map's reduced mass at the sensor is m = 1 / phi_s^2 for the mass-normalised first mode
    (SEREP to the sensor's degree of freedom), so the mode's amplitude at the sensor goes as
    1 / sqrt(m); a NaN mass is a sensor on a node (over the roller). Other masses that are not
    finite and positive say nothing of the amplitude and are left out.

    Parameters
    ----------
    pin_position_m, reduced_mass_kg
        The map's roller positions and reduced masses at the sensor.

    Returns
    -------
    str or None
        The note, naming the roller positions where the amplitude is below
        `WEAK_SENSOR_AMPLITUDE` of its largest; None where there are none.
    """
    x = np.asarray(pin_position_m, dtype=float)
    m = np.asarray(reduced_mass_kg, dtype=float)
    good = np.isfinite(m) & (m > 0.0)
    node = np.isnan(m)
    if not good.any():
        return None
    amplitude = np.full(m.shape, np.nan)
    amplitude[good] = 1.0 / np.sqrt(m[good])
    amplitude[node] = 0.0
    weak = amplitude < WEAK_SENSOR_AMPLITUDE * np.max(amplitude[good])
    if not weak.any():
        return None
    return (f"with the roller at {1e3 * x[weak].min():.0f}-{1e3 * x[weak].max():.0f} mm the "
            "sensor is at or near a node of the first mode (its amplitude there is below a "
            "tenth of its largest over the travel): positions there are less reliable; a "
            "sensor beyond the travel, towards the tip, avoids this")


def calibration_note(calibrated: bool, has_map: bool) -> str | None:
    """A note when the rig has no calibration: the position's uncertainty then has no part for
    the model's own error."""
    if calibrated or not has_map:
        return None
    return ("the rig has no [calibration]: the position uncertainty covers the estimate's "
            "statistics and lag, not the finite-element model's own error (highrate calibrate "
            "measures it)")


def unflagged_moves_note_columns(columns: Columns, dwells: Sequence[Dwell] | None,
                                 motion_enabled: bool, *, slice_size: int = SLICE) -> str | None:
    """A note when the position channel shows moves that the conditioner did not flag.

    Each scored dwell follows a move (the roller was seen to arrive). Where no move was flagged
    (column ``move_flag``) between the previous dwell's end and 100 ms into this one, the
    estimator's memory did not shorten there; it follows the move only as fast as its longest
    memory allows.

    Parameters
    ----------
    columns
        The run (column ``move_flag``).
    dwells
        The scored dwells.
    motion_enabled
        Whether the conditioner flags moves at all (no note otherwise).
    slice_size
        Samples read at once.
    """
    if not dwells or not motion_enabled:
        return None
    fs = dwells[0].fs_hz
    missed, previous_stop = [], 0
    for d in dwells:
        stop = min(d.start + round(SCORE_SKIP_S * fs), columns.samples)
        if not any(columns.read(MOVE_FLAG, a, b).any()
                   for a, b in slices(columns.samples, previous_stop, stop, slice_size)):
            missed.append(d)
        previous_stop = d.stop
    if not missed:
        return None
    return (f"the conditioner flagged no roller move before {len(missed)} of the {len(dwells)} "
            f"dwells the position channel shows (the first at {missed[0].start_s:.2f} s): the "
            "estimator's memory did not shorten there; for a roller that rolls more quietly "
            "than its background above the modes, lower [conditioning.motion] threshold")


def unflagged_moves_note(motion: np.ndarray, dwells: Sequence[Dwell] | None,
                         motion_enabled: bool) -> str | None:
    """`unflagged_moves_note_columns` over the per-sample move flags `motion`."""
    if not dwells or not motion_enabled:
        return None
    return unflagged_moves_note_columns(ArrayColumns({MOVE_FLAG: motion}, dwells[0].fs_hz),
                                        dwells, motion_enabled)


def _finite_offsets(columns: Columns, start: int, stop: int,
                    slice_size: int) -> Iterator[np.ndarray]:
    """x - x_true over samples ``start <= n < stop`` where both are finite, a slice at a time."""
    for a, b in slices(columns.samples, start, stop, slice_size):
        diff = columns.read(POSITION, a, b) - columns.read(TRUE_POSITION, a, b)
        yield diff[np.isfinite(diff)]


def position_offset_note_columns(columns: Columns, dwells: Sequence[Dwell] | None, *,
                                 slice_size: int = SLICE) -> str | None:
    """A note when the estimated position sits on one side of the measured one in every dwell.

    A steady offset of several millimetres, in every dwell, is a position channel whose
    calibration (or the map under it) is off: a PinLoc offset of 0.3 V reads as 17 mm. Each
    dwell's signed error is the exact median (`streaming.median`) of x - x_true from 100 ms
    after its start.

    Parameters
    ----------
    columns
        The run (``pin_position_m``, ``true_pin_position_m``).
    dwells
        The scored dwells.
    slice_size
        Samples read at once.
    """
    if not dwells:
        return None
    signed = []
    for d in dwells:
        lo = min(d.start + round(SCORE_SKIP_S * d.fs_hz), d.stop - 1)
        offset = median(lambda lo=lo, d=d: _finite_offsets(columns, lo, d.stop, slice_size))
        if not np.isnan(offset):  # NaN: no sample with both positions
            signed.append(offset)
    if len(signed) < 3:
        return None
    errors = np.array(signed)
    bias = float(np.median(errors))
    same_side = np.all(np.sign(errors) == np.sign(bias))
    spread = float(np.std(errors))
    if not same_side or abs(bias) <= max(POSITION_BIAS_NOTE_M, 3.0 * spread):
        return None
    return (f"the estimated position lies on the same side of the position channel's in all "
            f"{errors.size} dwells, by {1e3 * bias:+.1f} mm (median over dwells; spread "
            f"{1e3 * spread:.1f} mm): a steady offset points at the position channel's zero "
            "(for a transducer in volts the rig's [instrumentation] position_m_per_v and "
            "position_offset_m, else the recording's own; highrate calibrate fits it) or at the "
            "map, not at the estimate")


def position_offset_note(position_m: np.ndarray, true_position_m: np.ndarray,
                         dwells: Sequence[Dwell] | None) -> str | None:
    """`position_offset_note_columns` over arrays (float64, as given)."""
    if not dwells:
        return None
    columns = ArrayColumns({POSITION: position_m, TRUE_POSITION: true_position_m},
                           dwells[0].fs_hz, stored_precision=False)
    return position_offset_note_columns(columns, dwells)


def initial_stop_note_columns(columns: Columns, *, slice_size: int = SLICE) -> str | None:
    """A note when the record begins with the roller standing still: that stop is not scored.

    The stop comes from the dwell detector on the thinned true position
    (`detect_dwells_columns`), as the scored dwells do.

    Parameters
    ----------
    columns
        The run (``true_pin_position_m``).
    slice_size
        Samples read at once.
    """
    first = detect_dwells_columns(columns, slice_size=slice_size).still[:1]
    if not first or first[0].start != 0:
        return None
    return (f"the stop the record begins with (0-{first[0].stop_s:.2f} s) has no accuracy "
            "figures: no move was seen before it, so the beam was not jolted into ringing")


def initial_stop_note(true_position_m: np.ndarray, fs_hz: float) -> str | None:
    """`initial_stop_note_columns` over the true position (float64, as given)."""
    columns = ArrayColumns({TRUE_POSITION: true_position_m}, fs_hz, stored_precision=False)
    return initial_stop_note_columns(columns)
