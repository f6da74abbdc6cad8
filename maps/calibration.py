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
``cov = s^2 (J^T J)^-1`` with ``s^2 = sum r^2 / (n - p)`` (Gauss-Newton approximation), over the
parameters that are neither at a bound nor undetermined (a relative standard error above 100 %,
or a decade in log10); those are reported as such and held at their values.

Replicates: points within `REPLICATE_TOLERANCE` of the beam's length of each other (with the
starting position axis) are one stop of the roller. Residuals shared by the points of a stop
are the model's error there, not independent noise; when the scatter between stops exceeds the
scatter within them (the lack-of-fit F test, p < `LACK_OF_FIT_P`; Draper & Smith, *Applied
Regression Analysis*, 3rd ed., section 2.1, "lack of fit and pure error"), the standard errors
come from the stops instead: one error per stop, through the fit that weighs a stop by its
points (`_spread`). Treating 20 points at 6 stops as 20 independent ones made the uncertainties
2.2x too small.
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
from scipy.stats import f as f_distribution
from scipy.stats import t as t_distribution

from fem import Rig, RigError, assemble_beam
from maps.build import default_range
from maps.errors import MapError
from maps.sweep import sweep_first_mode

#: Points within this fraction of the beam's length (0.5 mm on a 0.5 m beam, with the starting
#: position axis) are one stop of the roller: repeats of one measurement (DS8: within 0.34 mm;
#: its distinct stops are at least 1.1 mm apart).
REPLICATE_TOLERANCE = 1e-3
#: Below this p-value of the lack-of-fit F test, the standard errors come from the stops.
LACK_OF_FIT_P = 0.05
#: A parameter within this fraction of its typical size of a bound sits on that bound.
AT_BOUND_TOLERANCE = 1e-6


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


def read_measurements(path: str | Path, trials: Sequence[str] | None = None) -> Measurements:
    """Read a CSV with a header row: ``frequency_hz`` and ``position_m`` (or ``pinloc_v``).

    Other columns (dwell times...) are ignored, except ``trial`` when ``trials`` is given: then
    only the rows of those trials are read (each must have at least one). Errors name the file,
    line and column.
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
        except csv.Error as exc:  # a cell beyond the csv module's field limit (128 kB)
            raise MapError(f"{path}: not a measurements CSV file ({exc})") from None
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
    wanted = None if trials is None else {t.strip() for t in trials if t.strip()}
    if wanted is not None and "trial" not in header:
        raise MapError(f"{path}: no 'trial' column to select trials from (columns: "
                       f"{', '.join(header)})")
    ti = header.index("trial") if wanted is not None else -1
    readings, freqs, seen, present = [], [], set(), set()
    for line_no, row in enumerate(rows[1:], start=2):
        if not any(cell.strip() for cell in row):
            continue
        if wanted is not None:
            trial = row[ti].strip() if ti < len(row) else ""
            present.add(trial)
            if trial not in wanted:
                continue
            seen.add(trial)
        try:
            readings.append(float(row[ri]))
            freqs.append(float(row[fi]))
        except (IndexError, ValueError):
            raise MapError(
                f"{path}: line {line_no}: cannot read '{reading_column}' and "
                f"'frequency_hz' as numbers"
            ) from None
    if wanted is not None and wanted - seen:
        shown = ", ".join(sorted(present)[:10]) + (", ..." if len(present) > 10 else "")
        raise MapError(f"{path}: no rows of trial(s) {', '.join(sorted(wanted - seen))} (its "
                       f"trials: {shown or 'none'})")
    if not readings:
        raise MapError(f"{path}: no data rows")
    source = str(path) if wanted is None else f"{path} (trials {', '.join(sorted(wanted))})"
    return Measurements(np.array(readings), np.array(freqs), unit, source)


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


def initial_axis(rig: Rig, measurements: Measurements,
                 fitted: Sequence[str] = ()) -> PositionAxis:
    """Starting position axis: identity for metres, the rig's instrumentation for volts.

    For volts on a rig without ``[instrumentation] position_m_per_v``, when both
    ``position_scale`` and ``position_offset`` are fitted, the start maps the readings' span
    onto the map's default range (``[pin] range_m``, else `maps.build.default_range`): the
    fit then finds the axis from the frequencies alone.
    """
    if measurements.unit == "m":
        return PositionAxis(1.0, 0.0)
    inst = rig.instrumentation
    if inst.position_m_per_v is not None:
        return PositionAxis(inst.position_m_per_v, inst.position_offset_m)
    if {"position_scale", "position_offset"} <= set(fitted):
        lo_v, hi_v = float(np.min(measurements.reading)), float(np.max(measurements.reading))
        if not hi_v > lo_v:
            raise MapError(f"{measurements.source}: every reading is {lo_v:g} V: an axis needs "
                           "readings at two positions at least")
        travel = default_range(rig)
        scale = (travel[1] - travel[0]) / (hi_v - lo_v)
        return PositionAxis(scale, travel[0] - scale * lo_v)
    raise MapError(
        f"{rig.source}: the readings are in volts but the rig has no "
        "[instrumentation] position_m_per_v to turn them into positions: add it (and "
        "position_offset_m) to the rig file, or fit the axis too "
        "(--fit ...,position_scale,position_offset)"
    )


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
        Fitted parameters, in the units of `PARAMETERS`, with 1-sigma standard errors (NaN for
        a parameter at a bound or undetermined).
    positions_m, measured_hz, model_hz
        Per point: model pin position, measured and fitted frequency.
    at_bound
        Per parameter: the optimum sits on a bound; it is held there for the uncertainties.
    undetermined
        Per parameter: the data hardly constrain it (a relative standard error above 100 %, or
        a decade in log10); it is held at its value for the other parameters' uncertainties.
    degrees_of_freedom
        Of the residual variance behind the standard errors (n - p, or G - p from the stops).
    uncertainty_basis
        ``"points"`` (independent residuals) or ``"stops"`` (residuals shared within a stop).
    stops
        Number of distinct positions (`replicate_stops`: points within `REPLICATE_TOLERANCE` of
        the beam's length of a stop's first point share it).
    lack_of_fit_p
        p-value of the lack-of-fit F test (None without replicates, or with no more stops than
        fitted parameters: then lack of fit cannot be told from noise).
    repeatability_percent
        RMS scatter of the residuals within the stops, percent (None without replicates).
    correlations
        Correlation matrix of the parameters with a standard error (NaN elsewhere).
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
    undetermined: tuple[bool, ...] = ()
    degrees_of_freedom: int = 0
    uncertainty_basis: str = "points"
    stops: int = 0
    lack_of_fit_p: float | None = None
    repeatability_percent: float | None = None
    correlations: np.ndarray | None = None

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

    @property
    def t_factor_95(self) -> float:
        """Student's t for a two-sided 95 % interval with `degrees_of_freedom` (NaN without)."""
        dof = self.degrees_of_freedom
        return float(t_distribution.ppf(0.975, dof)) if dof > 0 else math.nan

    @property
    def fitted_count(self) -> int:
        """Parameters the fit moved (all but those at a bound)."""
        return len(self.names) - sum(self.at_bound)

    def report_lines(self) -> list[str]:
        """Human-readable report: fitted values with uncertainties, then residuals per point."""
        n = self.measured_hz.size
        lines = [
            f"fit of {len(self.names)} parameter(s) to {n} points at {self.stops} distinct "
            f"positions, rms residual {self.rms_percent:.3f} %"
        ]
        bound = self.at_bound or (False,) * len(self.names)
        loose = self.undetermined or (False,) * len(self.names)
        for name, value, err, at, free in zip(
            self.names, self.values, self.standard_errors, bound, loose, strict=True
        ):
            unit = PARAMETERS[name].unit
            if at:
                lines.append(f"  {name:16s} = {value:.6g} {unit}   (at its bound: held there)")
            elif free:
                lines.append(f"  {name:16s} = {value:.6g} {unit}   (not determined by these data: "
                             "fit without it, or bound it)")
            else:
                lines.append(f"  {name:16s} = {value:.6g} +- {err:.2g} {unit}")
        if self.degrees_of_freedom > 0 and np.any(np.isfinite(self.standard_errors)):
            basis = (f"from the scatter between the {self.stops} positions" if
                     self.uncertainty_basis == "stops" else "from the residuals")
            lines.append(f"  (1-sigma, {basis}, {self.degrees_of_freedom} degrees of freedom: "
                         f"a 95 % interval is +- {self.t_factor_95:.2f} sigma)")
        if self.lack_of_fit_p is not None:
            verdict = ("the residuals are model error shared by the points at a position, not "
                       "independent noise, so each position counts once" if
                       self.uncertainty_basis == "stops" else "no significant lack of fit")
            lines.append(f"  repeatability within a position {self.repeatability_percent:.3f} %; "
                         f"lack-of-fit p = {self.lack_of_fit_p:.2g}: {verdict}")
        if self.stops < n and self.lack_of_fit_p is None:
            lines.append(f"  warning: {self.stops} positions for {self.fitted_count} fitted "
                         "parameter(s): the errors come from the repeats' scatter alone, which "
                         "cannot show the model's error; measure at more positions")
        if self.correlations is not None:
            for i in range(len(self.names)):
                for j in range(i + 1, len(self.names)):
                    rho = self.correlations[i, j]
                    if np.isfinite(rho):
                        lines.append(f"  correlation {self.names[i]} / {self.names[j]}: "
                                     f"{rho:+.3f}")
        if self.rms_percent > self.POOR_FIT_PERCENT:
            lines.append(
                f"  warning: rms residual above {self.POOR_FIT_PERCENT} %: the model "
                "does not describe these data; check the points and the fitted names"
            )
        lines.append("  position_m  measured_hz  model_hz  residual_%")
        for a, fm, fc in zip(self.positions_m, self.measured_hz, self.model_hz, strict=True):
            lines.append(f"  {a:10.5f}  {fm:11.4f}  {fc:8.4f}  {100 * (fc / fm - 1):+10.3f}")
        return lines


def replicate_stops(positions_m: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Stop index per point: points within ``tolerance_m`` of a stop's first one share it.

    In increasing position, a point starts a new stop when it lies more than the tolerance
    beyond the current stop's first point, so a stop is never wider than the tolerance: a dense
    sweep is not chained into one stop, and repeats of one stop stay one however close they
    are. Stops are numbered in increasing position.
    """
    positions = np.asarray(positions_m, dtype=float)
    order = np.argsort(positions, kind="stable")
    labels = np.empty(positions.size, dtype=int)
    stop, first = -1, -math.inf
    for i in order:
        if positions[i] - first > tolerance_m:
            stop, first = stop + 1, positions[i]
        labels[i] = stop
    return labels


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
    axis0 = initial_axis(rig, measurements, names)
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

    # Forward differences with a step of 1e-6 of each parameter's size, floored at 1e-6 of its
    # typical size: a relative step alone vanishes when a parameter passes near zero (an offset
    # crossing zero stopped the fit with a zero Jacobian; a tip mass fitted to 1e-10 kg got a
    # step of 1e-16 kg, a derivative of round-off, and a standard error 1e7 times too small).
    typical = _typical_sizes(params, rig, np.array(x0))

    def jacobian(x: np.ndarray) -> np.ndarray:
        f0 = residuals(x)
        columns = []
        for i in range(x.size):
            h = 1e-6 * max(abs(float(x[i])), typical[i])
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
    x = solution.x
    tolerance = AT_BOUND_TOLERANCE * typical
    at_bound = (solution.active_mask != 0) | (x - np.array(lo) <= tolerance) | (
        np.array(hi) - x <= tolerance)
    stops = replicate_stops(axis0(measurements.reading), REPLICATE_TOLERANCE * length)
    stop_count = int(stops.max()) + 1
    jac = jacobian(x)  # at the optimum, with the step above (scipy's last one may be older)
    _check_determined(jac * typical, ~at_bound, names, stop_count)
    values = unpack(x)
    fitted_rig, axis = apply_parameters(rig, axis0, values)
    positions = axis(measurements.reading)
    _check_on_beam(positions, length, measurements, "the fitted")
    _check_outside_first_element(positions, floor, measurements)
    if measurements.unit == "V":
        fitted_rig = dataclasses.replace(
            fitted_rig,
            instrumentation=dataclasses.replace(
                rig.instrumentation, position_m_per_v=axis.scale, position_offset_m=axis.offset_m),
        )
    natural = np.array([values[n] for n in names])
    # In natural units: d(10^u) = 10^u ln(10) du for the parameters fitted in log10.
    to_natural = np.array([v * math.log(10.0) if p.log10 else 1.0
                           for p, v in zip(params, natural, strict=True)])
    # The size a standard error is judged against: one decade in log10, the beam's length for
    # an offset (which may well be zero), else the value itself.
    relative = np.array([
        1.0 if p.log10 else (max(abs(v), size) if p.name == "position_offset" else abs(v))
        for p, v, size in zip(params, natural, typical, strict=True)
    ])
    spread, undetermined = _spread_holding_undetermined(jac, solution.fun, ~at_bound, stops,
                                                        relative)
    scaled = spread.covariance * np.outer(to_natural, to_natural)
    errors = np.sqrt(np.maximum(np.diag(scaled), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        correlations = scaled / np.outer(errors, errors)
    return CalibrationResult(
        rig=fitted_rig,
        axis=axis,
        names=names,
        values=natural,
        standard_errors=errors,
        positions_m=positions,
        measured_hz=measurements.frequency_hz,
        model_hz=model_frequencies(fitted_rig, positions),
        unit=measurements.unit,
        at_bound=tuple(bool(b) for b in at_bound),
        undetermined=tuple(bool(u) for u in undetermined),
        degrees_of_freedom=spread.degrees_of_freedom,
        uncertainty_basis=spread.basis,
        stops=stop_count,
        lack_of_fit_p=spread.lack_of_fit_p,
        repeatability_percent=spread.repeatability_percent,
        correlations=correlations if len(names) > 1 else None,
    )


def _typical_sizes(params: list[Parameter], rig: Rig, x0: np.ndarray) -> np.ndarray:
    """A size per fitted coordinate that does not vanish with the parameter: one decade for
    log10, the beam's mass for the tip mass, its length for the offset, else the start."""
    beam = rig.beam
    sizes = []
    for p, start in zip(params, x0, strict=True):
        if p.log10:
            sizes.append(1.0)
        elif p.name == "tip_mass":
            sizes.append(beam.density_kg_m3 * beam.width_m * beam.thickness_m * beam.length_m)
        elif p.name == "position_offset":
            sizes.append(beam.length_m)
        else:
            sizes.append(abs(float(start)) or 1.0)
    return np.array(sizes)


def _check_determined(scaled_jac: np.ndarray, free: np.ndarray, names: tuple[str, ...],
                      stops: int) -> None:
    """Refuse what no data of this design can determine: more free parameters than distinct
    positions, or Jacobian columns that are parallel to round-off (compared as directions).

    A parameter that is merely poorly determined (a flat or a nearly parallel column: a clamp
    spring near rigid, thickness and Young's modulus without a tip mass, which f sees only as
    t sqrt(E)) is not an error: `calibrate` reports it undetermined, by its standard error.
    """
    free_names = [n for n, f in zip(names, free, strict=True) if f]
    if stops < len(free_names):
        raise MapError(
            f"the data do not determine all of {', '.join(free_names)}: {stops} distinct "
            f"position(s) cannot determine {len(free_names)} parameters: measure at more "
            "positions or fit fewer parameters")
    columns = scaled_jac[:, free]
    norms = np.linalg.norm(columns, axis=0)
    if columns.shape[1] < 2 or not np.all(norms > 0):
        return  # a column of zeros: undetermined, by its standard error
    singular = np.linalg.svd(columns / norms, compute_uv=False)
    if singular[-1] <= 1e-9 * singular[0]:
        raise MapError(
            f"the data do not determine all of {', '.join(free_names)}: their effects on the "
            "frequencies are the same (the Jacobian is singular): fit fewer parameters")


def _spread_holding_undetermined(jac: np.ndarray, res: np.ndarray, fitted: np.ndarray,
                                 stops: np.ndarray, relative: np.ndarray
                                 ) -> tuple[_Spread, np.ndarray]:
    """`_spread` of the determined parameters, and which of the ``fitted`` ones are not.

    A standard error above ``relative`` leaves a parameter undetermined: it is held at its
    value, like one at a bound, for the others' errors, but it was fitted and still costs a
    degree of freedom. One at a time, the loosest first: a flat parameter inflates the errors of
    those it correlates with.
    """
    undetermined = np.zeros(fitted.size, dtype=bool)
    while True:
        spread = _spread(jac, res, fitted, fitted & ~undetermined, stops)
        if spread.degrees_of_freedom <= 0:
            return spread, undetermined  # no residual variance: no errors to judge by
        with np.errstate(divide="ignore", invalid="ignore"):
            loose = np.where(fitted & ~undetermined, spread.errors / relative, 0.0)
        loose = np.nan_to_num(loose, nan=np.inf)
        if not np.any(loose > 1.0):
            return spread, undetermined
        undetermined[int(np.argmax(loose))] = True


@dataclass(frozen=True)
class _Spread:
    covariance: np.ndarray  # of the fitted coordinates, NaN rows for those not in it
    errors: np.ndarray
    degrees_of_freedom: int
    basis: str
    lack_of_fit_p: float | None
    repeatability_percent: float | None


def _spread(jac: np.ndarray, res: np.ndarray, fitted: np.ndarray, kept: np.ndarray,
            stops: np.ndarray) -> _Spread:
    """Gauss-Newton covariance of the ``kept`` columns, from the points or from the stops.

    ``fitted`` (a superset of ``kept``) are the parameters the fit moved: each costs a degree
    of freedom. With replicates (fewer stops G than points n) the residual sum splits into pure
    error (within stops, n - G degrees of freedom) and lack of fit (between, G - p); when the
    lack of fit is significant, the stops' errors dominate, and the covariance is that of the
    fit (which weighs a stop by its n_g points) under one error tau^2 per stop:
    tau^2 A^-1 (Jb^T W^2 Jb) A^-1 with Jb the Jacobian rows averaged per stop, W = diag(n_g),
    A = Jb^T W Jb, and tau^2 = sum rbar_g^2 / tr((I - H)^T (I - H)), H = Jb A^-1 Jb^T W, its
    unbiased estimate (G - p in the denominator when all stops have as many points).
    """
    n, total_p = jac.shape
    p = int(fitted.sum())
    covariance = np.full((total_p, total_p), np.nan)
    groups = int(stops.max()) + 1
    counts = np.bincount(stops, minlength=groups).astype(float)
    lack_p = repeat = None
    if n > groups > p:  # replicates, and more stops than parameters: lack of fit is testable
        mean_res = np.bincount(stops, res, minlength=groups) / counts
        pure = float(np.sum((res - mean_res[stops]) ** 2))
        lack = max(float(res @ res) - pure, 0.0)
        repeat = 100.0 * math.sqrt(pure / (n - groups))
        if pure > 0.0:
            ratio = (lack / (groups - p)) / (pure / (n - groups))
            lack_p = float(f_distribution.sf(ratio, groups - p, n - groups))
        else:
            lack_p = 0.0 if lack > 0.0 else 1.0
    use_stops = lack_p is not None and lack_p < LACK_OF_FIT_P
    dof = groups - p if use_stops else n - p
    basis = "stops" if use_stops else "points"
    if not kept.any() or dof <= 0:
        return _Spread(covariance, np.full(total_p, np.nan), max(dof, 0), basis, lack_p, repeat)
    if use_stops:
        mean_rows = np.stack([np.bincount(stops, jac[:, j], minlength=groups) / counts
                              for j in range(total_p)], axis=1)
        rbar = np.bincount(stops, res, minlength=groups) / counts
        with_fitted = mean_rows[:, fitted]
        hat = with_fitted @ np.linalg.pinv(with_fitted.T @ (counts[:, None] * with_fitted)) @ (
            with_fitted.T * counts)
        rest = np.eye(groups) - hat
        tau2 = float(rbar @ rbar) / float(np.trace(rest.T @ rest))
        j = mean_rows[:, kept]
        try:
            inner = np.linalg.inv(j.T @ (counts[:, None] * j))
        except np.linalg.LinAlgError:
            inner = np.full((j.shape[1], j.shape[1]), np.inf)
        block = tau2 * inner @ (j.T @ (counts[:, None] ** 2 * j)) @ inner
    else:
        j = jac[:, kept]
        try:
            block = float(res @ res) / dof * np.linalg.inv(j.T @ j)
        except np.linalg.LinAlgError:
            block = np.full((j.shape[1], j.shape[1]), np.inf)
    covariance[np.ix_(kept, kept)] = block
    return _Spread(covariance, np.sqrt(np.maximum(np.diag(covariance), 0.0)), dof, basis,
                   lack_p, repeat)


def _check_outside_first_element(positions: np.ndarray, floor: float,
                                 measurements: Measurements) -> None:
    """The fitted axis must not put a point inside the first element, where the model cannot
    hold a rigid pin (the search clips trial positions there; a result may not rely on it)."""
    inside = np.flatnonzero(positions < floor)
    if inside.size:
        i = int(inside[0])
        raise MapError(
            f"{measurements.source}: point {i + 1} (reading {measurements.reading[i]:g} "
            f"{measurements.unit}) is at {positions[i] * 1e3:.3g} mm with the fitted position "
            f"axis, inside the first element (< {floor * 1e3:.3g} mm), where the model cannot "
            "place a rigid pin: the fit is unphysical; bound position_offset (--bound "
            "position_offset=LOW:HIGH), fit other parameters, or refine [mesh] elements"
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


#: Positions over the travel at which `position_uncertainty_table` gives the uncertainty.
UNCERTAINTY_POSITIONS = 7


def position_uncertainty_table(result: CalibrationResult, travel_m: tuple[float, float],
                               count: int = UNCERTAINTY_POSITIONS
                               ) -> tuple[tuple[float, float], ...]:
    """The 1-sigma uncertainty of a position read from the calibrated rig's map, over the travel.

    Two parts, added in quadrature at each position a:

    * the fitted parameters' covariance (standard errors and correlations), through the
      position each one moves: ``da/dp = -(df/dp) / (df/da)`` for the model's parameters (a
      numerical derivative of the FE first mode), and ``1`` and ``(a - offset) / scale`` for the
      position axis' offset and scale;
    * the model error the fit leaves, the rms relative frequency residual ``r``, as a position:
      ``r f(a) / |df/da|``.

    Parameters at a bound or undetermined have no standard error and add nothing.

    Parameters
    ----------
    result
        The calibration.
    travel_m
        The roller's travel (start, stop).
    count
        Positions, evenly spaced over the travel.

    Returns
    -------
    tuple of (float, float)
        (position m, 1-sigma uncertainty m) pairs: the rig file's ``[calibration]
        position_std_m``.
    """
    rig, axis = result.rig, result.axis
    a = np.linspace(travel_m[0], travel_m[1], count)
    f = model_frequencies(rig, a)
    h = 1e-3 * (travel_m[1] - travel_m[0])
    slope = (model_frequencies(rig, a + h) - model_frequencies(rig, a - h)) / (2 * h)
    variance = (np.sqrt(np.mean(result.relative_residuals ** 2)) * f / slope) ** 2
    se = np.asarray(result.standard_errors, dtype=float)
    keep = [i for i, e in enumerate(se) if np.isfinite(e) and e > 0]
    if keep:
        columns = []
        for i in keep:
            name, value = result.names[i], float(result.values[i])
            if name == "position_offset":
                columns.append(np.ones_like(a))
            elif name == "position_scale":
                columns.append((a - axis.offset_m) / axis.scale)
            else:
                step = 0.1 * se[i]
                moved, _ = apply_parameters(rig, axis, {name: value + step})
                columns.append(-(model_frequencies(moved, a) - f) / step / slope)
        jac = np.column_stack(columns)
        corr = np.eye(len(keep)) if result.correlations is None else \
            np.asarray(result.correlations, dtype=float)[np.ix_(keep, keep)]
        corr = np.where(np.isfinite(corr), corr, np.eye(len(keep)))
        cov = corr * np.outer(se[keep], se[keep])
        variance = variance + np.einsum("ij,jk,ik->i", jac, cov, jac)
    return tuple((float(x), float(np.sqrt(v))) for x, v in zip(a, variance, strict=True))
