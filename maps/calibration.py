"""Calibration of rig parameters to measured (pin position, first frequency) pairs.

Real rigs differ from their drawings: clamps are compliant, rollers are not rigid, masses are not
weighed, and a position transducer's scale and offset may be unknown. `calibrate` fits any chosen
subset of

    tip_mass [kg], thickness [m], youngs_modulus [Pa] (E I scale), pin_stiffness [N/m],
    clamp_stiffness [N m/rad], position_scale, position_offset [m]

by bounded nonlinear least squares on the relative frequency residuals
``(f_model(a_i) - f_i) / f_i`` with ``a_i = position_offset + position_scale * reading_i``.
Readings are either metres (scale starts at 1, offset at 0) or volts from a position transducer
(scale in m/V and offset start from the rig's `[instrumentation]`). Stiffnesses are fitted in
log10 so that the search spans decades. Standard errors come from the Jacobian at the optimum,
``cov = s^2 (J^T J)^-1`` with ``s^2 = sum r^2 / (n - p)`` (Gauss-Newton approximation).
"""

from __future__ import annotations

import csv
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from fem import Rig, RigError, assemble_beam
from fem.rig import InstrumentationSpec
from maps.errors import MapError
from maps.sweep import sweep_first_mode


@dataclass(frozen=True)
class Measurements:
    """Measured first-mode frequencies against position readings.

    Attributes
    ----------
    reading
        Position readings: metres (``unit == "m"``) or transducer volts (``unit == "V"``).
    frequency_hz
        Measured first natural frequency at each reading.
    source
        Where they came from (for messages and reports).
    """

    reading: np.ndarray
    frequency_hz: np.ndarray
    unit: str
    source: str = "<memory>"

    def __post_init__(self) -> None:
        if self.unit not in ("m", "V"):
            raise MapError(f"{self.source}: reading unit must be 'm' or 'V', got {self.unit!r}")
        r, f = np.asarray(self.reading, float), np.asarray(self.frequency_hz, float)
        if r.shape != f.shape or r.ndim != 1 or r.size < 1:
            raise MapError(f"{self.source}: readings and frequencies must be 1-D, same length")
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(f)) and np.all(f > 0)):
            raise MapError(f"{self.source}: readings and frequencies must be finite, f > 0")
        object.__setattr__(self, "reading", r)
        object.__setattr__(self, "frequency_hz", f)


def read_measurements(path: str | Path) -> Measurements:
    """Read a CSV with a header row: ``frequency_hz`` and ``position_m`` (or ``pinloc_v``).

    Other columns (trial names, dwell times...) are ignored. Errors name the file, line and column.
    """
    path = Path(path)
    try:
        handle = path.open(newline="", encoding="utf-8")
    except OSError as exc:
        raise MapError(f"{path}: cannot read measurements: {exc.strerror}") from None
    with handle:
        try:
            rows = list(csv.reader(line for line in handle if not line.lstrip().startswith("#")))
        except UnicodeDecodeError:
            raise MapError(f"{path}: not a text (UTF-8) CSV file") from None
    if not rows:
        raise MapError(f"{path}: empty measurements file")
    header = [h.strip() for h in rows[0]]
    if "frequency_hz" not in header:
        raise MapError(f"{path}: no 'frequency_hz' column (columns: {', '.join(header)})")
    if "position_m" in header:
        reading_column, unit = "position_m", "m"
    elif "pinloc_v" in header:
        reading_column, unit = "pinloc_v", "V"
    else:
        raise MapError(
            f"{path}: needs a 'position_m' or a 'pinloc_v' column (columns: {', '.join(header)})"
        )
    ri, fi = header.index(reading_column), header.index("frequency_hz")
    readings, freqs = [], []
    for line_no, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        try:
            readings.append(float(row[ri]))
            freqs.append(float(row[fi]))
        except (IndexError, ValueError):
            raise MapError(
                f"{path}: line {line_no}: cannot read '{reading_column}' and "
                f"'frequency_hz' as numbers"
            ) from None
    if not readings:
        raise MapError(f"{path}: no data rows")
    return Measurements(np.array(readings), np.array(freqs), unit, str(path))


@dataclass(frozen=True)
class Parameter:
    """One calibratable parameter: how to read it from a rig, write it back, and its bounds."""

    name: str
    unit: str
    log10: bool
    default_bounds: tuple[float, float]
    physical_minimum: float = -math.inf
    strictly_above_minimum: bool = False

    def check_bounds(self, low: float, high: float) -> None:
        """Bounds must be ordered and physical (a negative mass, a zero stiffness in log10...)."""
        if not (math.isfinite(low) or math.isinf(low)) or not low < high:
            raise MapError(f"bounds of {self.name} must satisfy low < high, got ({low}, {high})")
        too_low = (
            low <= self.physical_minimum
            if self.strictly_above_minimum
            else (low < self.physical_minimum)
        )
        if too_low:
            sign = ">" if self.strictly_above_minimum else ">="
            raise MapError(
                f"lower bound of {self.name} must be {sign} {self.physical_minimum:g} "
                f"{self.unit}, got {low:g}"
            )


PARAMETERS: dict[str, Parameter] = {
    p.name: p
    for p in (
        Parameter("tip_mass", "kg", False, (0.0, 5.0), 0.0),
        Parameter("thickness", "m", False, (1e-4, 0.1), 0.0, True),
        Parameter("youngs_modulus", "Pa", False, (1e9, 1e12), 0.0, True),
        Parameter("pin_stiffness", "N/m", True, (1e2, 1e10), 0.0, True),
        Parameter("clamp_stiffness", "N m/rad", True, (1e0, 1e8), 0.0, True),
        Parameter("position_scale", "m per reading unit", False, (-math.inf, math.inf)),
        Parameter("position_offset", "m", False, (-math.inf, math.inf)),
    )
}


@dataclass(frozen=True)
class PositionAxis:
    """Pin position from a reading: a = offset + scale * reading."""

    scale: float
    offset_m: float

    def __call__(self, reading: np.ndarray) -> np.ndarray:
        return self.offset_m + self.scale * np.asarray(reading)


def initial_axis(rig: Rig, unit: str) -> PositionAxis:
    """Starting position axis: identity for metres, the rig's instrumentation for volts."""
    if unit == "m":
        return PositionAxis(1.0, 0.0)
    inst = rig.instrumentation
    if inst.position_m_per_v is None:
        raise MapError(
            f"{rig.source}: readings are in volts but the rig has no "
            "'instrumentation.position_m_per_v' to start from"
        )
    return PositionAxis(inst.position_m_per_v, inst.position_offset_m)


def _get(rig: Rig, axis: PositionAxis, name: str) -> float:
    return {
        "tip_mass": lambda: rig.tip.mass_kg,
        "thickness": lambda: rig.beam.thickness_m,
        "youngs_modulus": lambda: rig.beam.youngs_modulus_pa,
        "pin_stiffness": lambda: rig.pin.stiffness_n_m,
        "clamp_stiffness": lambda: rig.clamp.rotational_stiffness_n_m_per_rad,
        "position_scale": lambda: axis.scale,
        "position_offset": lambda: axis.offset_m,
    }[name]()


def apply_parameters(
    rig: Rig, axis: PositionAxis, values: dict[str, float]
) -> tuple[Rig, PositionAxis]:
    """A rig and position axis with the given parameter values set."""
    beam, tip, pin, clamp = rig.beam, rig.tip, rig.pin, rig.clamp
    if "thickness" in values:
        beam = dataclasses.replace(beam, thickness_m=values["thickness"])
    if "youngs_modulus" in values:
        beam = dataclasses.replace(beam, youngs_modulus_pa=values["youngs_modulus"])
    if "tip_mass" in values:
        tip = dataclasses.replace(tip, mass_kg=values["tip_mass"])
    if "pin_stiffness" in values:
        pin = dataclasses.replace(pin, stiffness_n_m=values["pin_stiffness"])
    if "clamp_stiffness" in values:
        clamp = dataclasses.replace(
            clamp, rotational_stiffness_n_m_per_rad=values["clamp_stiffness"]
        )
    axis = PositionAxis(
        values.get("position_scale", axis.scale), values.get("position_offset", axis.offset_m)
    )
    new = dataclasses.replace(rig, beam=beam, tip=tip, pin=pin, clamp=clamp, toml_text="")
    return new, axis


def model_frequencies(rig: Rig, positions_m: np.ndarray) -> np.ndarray:
    """First natural frequency of the rig at each pin position (fast sweep)."""
    model = assemble_beam(rig)
    unique, inverse = np.unique(np.asarray(positions_m, float), return_inverse=True)
    return sweep_first_mode(model, unique).frequency_hz[inverse]


@dataclass(frozen=True)
class CalibrationResult:
    """Outcome of `calibrate`.

    Attributes
    ----------
    rig
        The rig with the fitted values (for volt readings, `[instrumentation]` carries the axis).
    axis
        Fitted position axis a = offset + scale * reading.
    names, values, standard_errors
        Fitted parameters, in the units of `PARAMETERS`, with 1-sigma standard errors.
    positions_m, measured_hz, model_hz
        Per point: model pin position, measured and fitted frequency.
    at_bound
        Per parameter: the optimum sits on a bound (its standard error then means little).
    """

    rig: Rig
    axis: PositionAxis
    names: tuple[str, ...]
    values: np.ndarray
    standard_errors: np.ndarray
    positions_m: np.ndarray
    measured_hz: np.ndarray
    model_hz: np.ndarray
    unit: str
    at_bound: tuple[bool, ...] = ()

    #: An rms residual above this (percent) means the model does not describe the data.
    POOR_FIT_PERCENT = 2.0

    @property
    def relative_residuals(self) -> np.ndarray:
        """Model over measured frequency, minus 1, per measurement (what the fit minimises)."""
        return self.model_hz / self.measured_hz - 1.0

    @property
    def rms_percent(self) -> float:
        """Root mean square of the relative residuals, in percent."""
        return float(100.0 * np.sqrt(np.mean(self.relative_residuals**2)))

    def report_lines(self) -> list[str]:
        """Human-readable report: fitted values with uncertainties, then residuals per point."""
        lines = [
            f"fit of {len(self.names)} parameter(s) to {self.measured_hz.size} points, "
            f"rms residual {self.rms_percent:.3f} %"
        ]
        flags = self.at_bound or (False,) * len(self.names)
        for name, value, err, bound in zip(
            self.names, self.values, self.standard_errors, flags, strict=True
        ):
            note = "   (at its bound: the uncertainty is not meaningful)" if bound else ""
            lines.append(f"  {name:16s} = {value:.6g} +- {err:.2g} {PARAMETERS[name].unit}{note}")
        if self.rms_percent > self.POOR_FIT_PERCENT:
            lines.append(
                f"  warning: rms residual above {self.POOR_FIT_PERCENT} %: the model "
                "does not describe these data; check the points and the fitted names"
            )
        lines.append("  position_m  measured_hz  model_hz  residual_%")
        for a, fm, fc in zip(self.positions_m, self.measured_hz, self.model_hz, strict=True):
            lines.append(f"  {a:10.5f}  {fm:11.4f}  {fc:8.4f}  {100 * (fc / fm - 1):+10.3f}")
        return lines


def calibrate(
    rig: Rig,
    measurements: Measurements,
    fit: Sequence[str],
    bounds: dict[str, tuple[float, float]] | None = None,
) -> CalibrationResult:
    """Least-squares fit of rig parameters to measured first frequencies.

    Parameters
    ----------
    rig
        Starting rig; parameters not fitted keep its values.
    measurements
        Readings (m or V) and measured first frequencies.
    fit
        Names from `PARAMETERS`.
    bounds
        Optional ``name -> (low, high)`` in natural units, overriding the defaults.

    Raises
    ------
    MapError
        Unknown parameter names, more parameters than points, bad bounds, or a start outside them.
    """
    names = tuple(dict.fromkeys(fit))
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown or not names:
        raise MapError(
            f"unknown calibration parameter(s) {unknown or '(none given)'}; "
            f"choose from {', '.join(PARAMETERS)}"
        )
    if len(names) > measurements.frequency_hz.size:
        raise MapError(
            f"{len(names)} parameters cannot be fitted to {measurements.frequency_hz.size} points"
        )
    axis0 = initial_axis(rig, measurements.unit)
    params = [PARAMETERS[n] for n in names]
    bounds = dict(bounds or {})
    lo, hi, x0 = [], [], []
    unknown_bounds = sorted(set(bounds) - set(names))
    if unknown_bounds:
        raise MapError(f"bounds given for parameters that are not fitted: {unknown_bounds}")
    for p in params:
        low, high = bounds.get(p.name, p.default_bounds)
        p.check_bounds(low, high)
        start = _get(rig, axis0, p.name)
        if p.log10:
            if math.isinf(start):  # a rigid support: start from the stiff end of the range
                start = high / 10.0
            low, high, start = math.log10(low), math.log10(high), math.log10(start)
        lo.append(low), hi.append(high), x0.append(min(max(start, low), high))
    length = rig.beam.length_m
    _check_on_beam(axis0(measurements.reading), length, measurements, "the starting")
    # Trial positions are clipped onto the modelled beam: a rigid pin is not modelled inside the
    # first element (`fem.check_rigid_pin_element`), so the clip starts at the first node.
    floor = max(1e-4 * length, length / rig.mesh.elements)

    def unpack(x: np.ndarray) -> dict[str, float]:
        return {p.name: (10.0**v if p.log10 else float(v)) for p, v in zip(params, x, strict=True)}

    def residuals(x: np.ndarray) -> np.ndarray:
        try:
            trial, axis = apply_parameters(rig, axis0, unpack(x))
        except RigError:
            return np.full(measurements.frequency_hz.size, 10.0)
        a = np.clip(axis(measurements.reading), floor, length)
        return model_frequencies(trial, a) / measurements.frequency_hz - 1.0

    # Forward differences with a step of 1e-6 of each parameter's size, and of the beam length
    # for the offset: a relative step alone (least_squares' diff_step) vanishes when the offset
    # passes near zero, and the fit then stopped there with a zero Jacobian.
    typical = np.array([length if p.name == "position_offset" else 0.0 for p in params])

    def jacobian(x: np.ndarray) -> np.ndarray:
        f0 = residuals(x)
        columns = []
        for i in range(x.size):
            h = 1e-6 * max(abs(float(x[i])), typical[i], 1e-12)
            if x[i] + h > hi[i]:  # step inwards at an upper bound
                h = -h
            shifted = x.copy()
            shifted[i] += h
            columns.append((residuals(shifted) - f0) / h)
        return np.column_stack(columns)

    solution = least_squares(
        residuals,
        np.array(x0),
        jac=jacobian,
        bounds=(lo, hi),
        x_scale="jac",
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
    )
    rank = np.linalg.matrix_rank(solution.jac)
    if rank < len(names):
        raise MapError(
            f"the data do not determine all of {', '.join(names)} (the Jacobian has rank {rank} "
            f"< {len(names)}): measure at more distinct positions or fit fewer parameters"
        )
    values = unpack(solution.x)
    fitted_rig, axis = apply_parameters(rig, axis0, values)
    _check_on_beam(axis(measurements.reading), length, measurements, "the fitted")
    if measurements.unit == "V":
        fitted_rig = dataclasses.replace(
            fitted_rig,
            instrumentation=InstrumentationSpec(
                accelerometer_v_per_m_s2=rig.instrumentation.accelerometer_v_per_m_s2,
                position_m_per_v=axis.scale,
                position_offset_m=axis.offset_m,
            ),
        )
    errors = _standard_errors(solution.jac, solution.fun, len(names))
    natural = np.array([values[n] for n in names])
    natural_errors = np.array(
        [
            v * math.log(10.0) * e if p.log10 else e
            for p, v, e in zip(params, natural, errors, strict=True)
        ]
    )
    positions = np.clip(axis(measurements.reading), floor, length)
    return CalibrationResult(
        rig=fitted_rig,
        axis=axis,
        names=names,
        values=natural,
        standard_errors=natural_errors,
        positions_m=positions,
        measured_hz=measurements.frequency_hz,
        model_hz=model_frequencies(fitted_rig, positions),
        unit=measurements.unit,
        at_bound=tuple(bool(m != 0) for m in solution.active_mask),
    )


def _check_on_beam(
    positions: np.ndarray, length: float, measurements: Measurements, which: str
) -> None:
    off = np.flatnonzero((positions <= 0.0) | (positions > length))
    if off.size:
        i = int(off[0])
        raise MapError(
            f"{measurements.source}: point {i + 1} (reading {measurements.reading[i]:g} "
            f"{measurements.unit}) is at {positions[i]:.4g} m with {which} position axis, off "
            f"the beam (0, {length}] m; {off.size} point(s) in all"
        )


def _standard_errors(jacobian: np.ndarray, residuals: np.ndarray, p: int) -> np.ndarray:
    n = residuals.size
    if n <= p:
        return np.full(p, np.nan)
    s2 = float(residuals @ residuals) / (n - p)
    try:
        cov = s2 * np.linalg.inv(jacobian.T @ jacobian)
    except np.linalg.LinAlgError:
        return np.full(p, np.inf)
    return np.sqrt(np.maximum(np.diag(cov), 0.0))
