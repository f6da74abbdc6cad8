"""The rig: a beam with clamp, optional tip mass, a movable pin and a sensor, read from TOML.

The file format is the contract of ``shared/design/architecture.md`` (section "Rig file"). Sections
that belong to other packages (``[estimator]``, ``[conditioning]``, ``[nominal]``) are kept as raw
mappings in `Rig.extra` and validated by their owners.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from fem.errors import RigError
from highrate_common.toml_text import TomlProblem, parse_toml, read_toml_text

RIGID = math.inf
"""Stiffness value that stands for a rigid support (pin or clamp)."""

PASSTHROUGH_SECTIONS = ("estimator", "conditioning", "nominal")


@dataclass(frozen=True)
class BeamSpec:
    """Uniform prismatic Euler-Bernoulli beam (SI units)."""

    length_m: float
    width_m: float
    thickness_m: float
    youngs_modulus_pa: float
    density_kg_m3: float

    @property
    def bending_stiffness_n_m2(self) -> float:
        """E I with I = b t^3 / 12 for a rectangular section."""
        return self.youngs_modulus_pa * self.width_m * self.thickness_m**3 / 12.0

    @property
    def mass_per_length_kg_m(self) -> float:
        """rho A with A = b t."""
        return self.density_kg_m3 * self.width_m * self.thickness_m


@dataclass(frozen=True)
class TipSpec:
    """Point mass (and rotary inertia about the beam's neutral axis) at the free end x = L."""

    mass_kg: float = 0.0
    rotary_inertia_kg_m2: float = 0.0


@dataclass(frozen=True)
class ClampSpec:
    """The support at x = 0: always w = 0; the rotation is fixed or held by a rotational spring."""

    rotational_stiffness_n_m_per_rad: float = RIGID


@dataclass(frozen=True)
class PinSpec:
    """The roller: a rigid support (w(a) = 0) or a translational spring of stiffness k_pin.

    `range_m` is the roller's travel (start, stop) from the clamp, when known: the default range
    of position maps and the band the estimator is centred on. `max_speed_m_s` is the fastest the
    roller's drive moves it: the estimate's position never moves faster, and its uncertainty
    grows at this speed while the beam is silent (default: the whole travel in 0.15 s).
    """

    stiffness_n_m: float = RIGID
    range_m: tuple[float, float] | None = None
    max_speed_m_s: float | None = None

    @property
    def rigid(self) -> bool:
        """True for a rigid pin (stiffness "rigid", infinite): a constraint, not a spring."""
        return math.isinf(self.stiffness_n_m)


@dataclass(frozen=True)
class SensorSpec:
    """The accelerometer: position from the clamp, measured along the beam."""

    position_m: float


@dataclass(frozen=True)
class DampingSpec:
    """Stiffness-proportional (Rayleigh) damping C = alpha K."""

    stiffness_proportional_s: float = 0.0


@dataclass(frozen=True)
class MeshSpec:
    """Uniform mesh of cubic Hermite beam elements."""

    elements: int = 100


@dataclass(frozen=True)
class InstrumentationSpec:
    """How recorded volts become SI units, and the accelerometer channel's full scale.

    A sample beyond twice `accelerometer_range_m_s2` cannot come from the channel and is treated
    as missing.
    """

    accelerometer_v_per_m_s2: float | None = None
    accelerometer_range_m_s2: float | None = None
    position_m_per_v: float | None = None
    position_offset_m: float = 0.0


@dataclass(frozen=True)
class CalibrationSpec:
    """What a calibration of the rig against measured frequencies leaves uncertain.

    `position_std_m` holds (position, 1-sigma uncertainty) pairs, positions increasing: the
    uncertainty of a position read from the map at that position, from the fitted parameters'
    covariance and the model error the fit leaves (`highrate calibrate` writes it). Between the
    pairs it is interpolated linearly; empty: a rig that was not calibrated.
    """

    position_std_m: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class Rig:
    """Everything needed to build the finite-element model of a test rig.

    `source` says where the description came from (a path or ``builtin:NAME``); `toml_text` is the
    file's text, kept for provenance in map files.
    """

    name: str
    beam: BeamSpec
    sensor: SensorSpec
    tip: TipSpec = field(default_factory=TipSpec)
    clamp: ClampSpec = field(default_factory=ClampSpec)
    pin: PinSpec = field(default_factory=PinSpec)
    damping: DampingSpec = field(default_factory=DampingSpec)
    mesh: MeshSpec = field(default_factory=MeshSpec)
    instrumentation: InstrumentationSpec = field(default_factory=InstrumentationSpec)
    calibration: CalibrationSpec = field(default_factory=CalibrationSpec)
    extra: Mapping[str, Mapping[str, Any]] = field(default_factory=dict, compare=False)
    source: str = "<memory>"
    toml_text: str = field(default="", compare=False, repr=False)

    def __post_init__(self) -> None:
        check_rig(self)

    def with_changes(self, **sections: Any) -> Rig:
        """A copy with some sections replaced (the TOML text is no longer the source)."""
        return replace(self, toml_text="", **sections)


# --- validation --------------------------------------------------------------------------------


#: What a length too large to be metres, whose thousandth would be, probably is.
MILLIMETRES_HINT = " (millimetres given as metres?)"


def millimetres_on_beam(value: float, length: float, margin: float = 0.0) -> bool:
    """Whether a position that lies ten beam lengths or more off reads as millimetres on the
    beam: its thousandth within [-margin L, (1 + margin) L]."""
    return (abs(value) >= 10.0 * length
            and -margin * length <= value / 1e3 <= (1.0 + margin) * length)


def _between(low: float, high: float, unit: str) -> Callable[[float], str | None]:
    """A check that a value lies in [low, high] (in `unit`, named in the message); a length
    that fits in millimetres says so."""

    def check(value: float) -> str | None:
        if low <= value <= high:
            return None
        hint = MILLIMETRES_HINT if unit == "m" and low <= value / 1e3 <= high else ""
        return f"must be between {low:g} and {high:g} {unit}".rstrip() + hint

    return check


def _stiffness_between(low: float, high: float, unit: str) -> Callable[[float], str | None]:
    """As `_between`, for a stiffness that may also be "rigid" (infinite)."""
    within = _between(low, high, unit)

    def check(value: float) -> str | None:
        if math.isinf(value) and value > 0:
            return None
        problem = within(value)
        return f'{problem}, or "rigid"' if problem else None

    return check


def _magnitude_between(low: float, high: float, unit: str) -> Callable[[float], str | None]:
    """A check that |value| lies in [low, high]: a scale factor of either sign."""

    def check(value: float) -> str | None:
        if low <= abs(value) <= high:
            return None
        return f"must be between {low:g} and {high:g} {unit} in size (of either sign)"

    return check


# key -> (parser, required, check). Parsers turn TOML values into Python values or raise ValueError.
def _float(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"must be a number, got {value!r}")
    try:
        result = float(value)
    except OverflowError:  # an integer beyond any float
        result = math.inf
    if not math.isfinite(result):
        raise ValueError(f"must be finite, got {value!r:.40}")
    return result


def _stiffness_value(value: Any) -> float:
    if isinstance(value, str):
        if value.strip().lower() == "rigid":
            return RIGID
        raise ValueError(f'must be a number or "rigid", got {value!r}')
    return _float(value)


def _range(value: Any) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ValueError(f"must be a list [start, stop] of two numbers, got {value!r}")
    start, stop = (_float(v) for v in value)
    return (start, stop)


def _std_table(value: Any) -> tuple[tuple[float, float], ...]:
    if not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"must be a list of [position_m, std_m] pairs, got {value!r}")
    pairs = []
    for item in value:
        if not isinstance(item, (list, tuple)) or len(item) != 2:
            raise ValueError(f"must be a list of [position_m, std_m] pairs, got {item!r}")
        pairs.append((_float(item[0]), _float(item[1])))
    return tuple(pairs)


def _std_table_problem(pairs: tuple[tuple[float, float], ...]) -> str | None:
    positions = [x for x, _ in pairs]
    if not all(POSITION_RANGE_M[0] <= x <= POSITION_RANGE_M[1] for x in positions):
        return f"needs positions between {POSITION_RANGE_M[0]:g} and {POSITION_RANGE_M[1]:g} m"
    if any(b <= a for a, b in zip(positions, positions[1:], strict=False)):
        return "needs increasing positions"
    if not all(0.0 <= s <= POSITION_RANGE_M[1] for _, s in pairs):
        return f"needs uncertainties between 0 and {POSITION_RANGE_M[1]:g} m"
    return None


def _int(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"must be a whole number, got {value!r}")
    return value


def _str(value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise ValueError(f"must be a non-empty string, got {value!r}")
    return value


MAX_ELEMENTS = 1000
"""Finest mesh allowed. cond(K) grows as (L/h)^4 and round-off overtakes discretisation error
near 1,000 Hermite elements: f_1 moves by 1e-7 from 500 to 1,000 elements but by 1.3e-6 from
1,000 to 2,000, and is 3 % wrong at 10,000 (measured on a 1 m strip). 1,000 is plenty."""


def _element_count_problem(n: int) -> str | None:
    if n < 2:
        return "must be >= 2"
    if n > MAX_ELEMENTS:
        return f"must be <= {MAX_ELEMENTS} (finer meshes lose accuracy to round-off)"
    return None


Field = tuple[Callable[[Any], Any], bool, Callable[[Any], str | None] | None]

# Physical ranges of the rig's values. They are generous, from the smallest lab beam to the
# largest structure this model is for, and they exist to keep the finite-element model and the
# single-DOF reduction inside floating-point range: values that pass the type checks but not
# these (a thickness of 1e308 m overflows E I = E b t^3 / 12, one of 1e-300 m makes the
# stiffness matrix singular) end in one line naming the file, the key and the range. Every
# combination of the ranges' ends gives modes and a map (or a one-line error of the model, such
# as a map range over which f1 is not monotone).
#: The beam's length: a 1 mm micro-cantilever to a 100 m girder.
LENGTH_RANGE_M = (1e-3, 100.0)
#: Positions along the beam (sensor, the pin's travel), also within (0, L]: from a tenth of a
#: millimetre from the clamp, so that a sensor or pin fits on the shortest beam too.
POSITION_RANGE_M = (1e-4, 100.0)
#: Width: a 0.1 mm wire-like strip to a 10 m deck.
WIDTH_RANGE_M = (1e-4, 10.0)
#: Thickness (in the bending plane): a 10 um foil to a 10 m deep girder.
THICKNESS_RANGE_M = (1e-5, 10.0)
#: A thickness above this fraction of the length makes no beam: Euler-Bernoulli theory holds
#: for slender beams (shear and rotary inertia grow as (h / L)^2), and a section half as deep
#: as the beam is long is a unit slip, not a rig.
MAX_THICKNESS_TO_LENGTH = 0.5
#: Young's modulus: soft rubber (1 MPa) to diamond and graphene (about 1 TPa), with room.
MODULUS_RANGE_PA = (1e6, 2e12)
#: Density: foams and aerogels (a few kg/m^3) to osmium (22,600 kg/m^3), with room.
DENSITY_RANGE_KG_M3 = (1.0, 3e4)
#: Tip mass: none to 100 t (a girder's end load).
TIP_MASS_RANGE_KG = (0.0, 1e5)
#: Tip rotary inertia: none to 100 t at a 10 m radius.
TIP_INERTIA_RANGE_KG_M2 = (0.0, 1e7)
#: Clamp spring: a nearly free hinge to far stiffer than any beam in these ranges; "rigid" too.
CLAMP_STIFFNESS_RANGE_N_M_PER_RAD = (1e-3, 1e12)
#: Pin spring: a soft foam pad to far stiffer than any beam in these ranges; "rigid" too.
PIN_STIFFNESS_RANGE_N_M = (1e-3, 1e12)
#: Rayleigh damping C = alpha K: alpha = 1 s is a damping ratio of 1 at 0.32 Hz, far more
#: than any beam rig's structural damping.
DAMPING_RANGE_S = (0.0, 1.0)
#: Accelerometer sensitivity: 1 uV/g to 1 kV/g (in V per m/s^2), every real accelerometer.
ACCELEROMETER_RANGE_V_PER_M_S2 = (1e-7, 100.0)
#: The roller's top speed: a creeping 1 um/s to a 1 km/s projectile.
SPEED_RANGE_M_S = (1e-6, 1e3)
#: The accelerometer's measuring range: 1 mm/s^2 (a seismic sensor) to 1e7 m/s^2 (shock).
ACCELERATION_RANGE_M_S2 = (1e-3, 1e7)
#: Position transducer scale, of either sign: 1 nm/V to 1 km/V.
POSITION_SCALE_RANGE_M_PER_V = (1e-9, 1e3)
#: Position transducer offset: within a beam's length of the clamp, either side.
POSITION_OFFSET_RANGE_M = (-100.0, 100.0)


def _range_within(low: float, high: float) -> Callable[[tuple[float, float]], str | None]:
    """A check of a [start, stop] pair: ordered, both ends in [low, high] m."""

    def check(pair: tuple[float, float]) -> str | None:
        if not pair[0] < pair[1]:
            return "needs start < stop"
        if not (low <= pair[0] and pair[1] <= high):
            fits = low <= pair[0] / 1e3 and pair[1] / 1e3 <= high
            return f"must lie between {low:g} and {high:g} m" + (MILLIMETRES_HINT if fits else "")
        return None

    return check


SCHEMA: dict[str, dict[str, Field]] = {
    "beam": {
        "length_m": (_float, True, _between(*LENGTH_RANGE_M, "m")),
        "width_m": (_float, True, _between(*WIDTH_RANGE_M, "m")),
        "thickness_m": (_float, True, _between(*THICKNESS_RANGE_M, "m")),
        "youngs_modulus_pa": (_float, True, _between(*MODULUS_RANGE_PA, "Pa")),
        "density_kg_m3": (_float, True, _between(*DENSITY_RANGE_KG_M3, "kg/m^3")),
    },
    "tip": {
        "mass_kg": (_float, False, _between(*TIP_MASS_RANGE_KG, "kg")),
        "rotary_inertia_kg_m2": (_float, False, _between(*TIP_INERTIA_RANGE_KG_M2, "kg m^2")),
    },
    "clamp": {"rotational_stiffness_n_m_per_rad": (
        _stiffness_value, False, _stiffness_between(*CLAMP_STIFFNESS_RANGE_N_M_PER_RAD,
                                                    "N m/rad"))},
    "pin": {
        "stiffness_n_m": (_stiffness_value, False,
                          _stiffness_between(*PIN_STIFFNESS_RANGE_N_M, "N/m")),
        "range_m": (_range, False, _range_within(*POSITION_RANGE_M)),
        "max_speed_m_s": (_float, False, _between(*SPEED_RANGE_M_S, "m/s")),
    },
    "sensor": {"position_m": (_float, True, _between(*POSITION_RANGE_M, "m"))},
    "damping": {"stiffness_proportional_s": (_float, False, _between(*DAMPING_RANGE_S, "s"))},
    "mesh": {"elements": (_int, False, lambda n: _element_count_problem(n))},
    "instrumentation": {
        "accelerometer_v_per_m_s2": (_float, False,
                                     _between(*ACCELEROMETER_RANGE_V_PER_M_S2, "V per m/s^2")),
        "accelerometer_range_m_s2": (_float, False,
                                     _between(*ACCELERATION_RANGE_M_S2, "m/s^2")),
        "position_m_per_v": (_float, False,
                             _magnitude_between(*POSITION_SCALE_RANGE_M_PER_V, "m/V")),
        "position_offset_m": (_float, False, _between(*POSITION_OFFSET_RANGE_M, "m")),
    },
    "calibration": {"position_std_m": (_std_table, False, _std_table_problem)},
}
REQUIRED_SECTIONS = ("beam", "sensor")
SECTION_TYPES: dict[str, type] = {
    "beam": BeamSpec,
    "tip": TipSpec,
    "clamp": ClampSpec,
    "pin": PinSpec,
    "sensor": SensorSpec,
    "damping": DampingSpec,
    "mesh": MeshSpec,
    "instrumentation": InstrumentationSpec,
    "calibration": CalibrationSpec,
}


def _parse_section(name: str, table: Any, source: str) -> Any:
    if not isinstance(table, Mapping):
        raise RigError(f"{source}: [{name}] must be a table")
    schema = SCHEMA[name]
    for key in table:
        if key not in schema:
            raise RigError(
                f"{source}: unknown key '{name}.{key}' (known: {', '.join(sorted(schema))})"
            )
    values: dict[str, Any] = {}
    for key, (parse, required, check) in schema.items():
        if key not in table:
            if required:
                raise RigError(f"{source}: missing required key '{name}.{key}'")
            continue
        try:
            value = parse(table[key])
        except ValueError as exc:
            raise RigError(f"{source}: '{name}.{key}' {exc}") from None
        problem = check(value) if check else None
        if problem:
            hint = MILLIMETRES_HINT if problem.endswith(MILLIMETRES_HINT) else ""
            problem = problem.removesuffix(MILLIMETRES_HINT)
            raise RigError(f"{source}: '{name}.{key}' {problem}, got {table[key]!r}{hint}")
        values[key] = value
    return SECTION_TYPES[name](**values)


def check_rig(rig: Rig) -> None:
    """Cross-field checks that the per-key schema cannot express. Raises `RigError`."""
    length = rig.beam.length_m
    if rig.pin.range_m is not None and rig.pin.range_m[1] > length:
        hint = MILLIMETRES_HINT if millimetres_on_beam(rig.pin.range_m[1], length) else ""
        raise RigError(
            f"{rig.source}: 'pin.range_m' = {list(rig.pin.range_m)} ends outside the beam "
            f"(0, {length}] m{hint}"
        )
    if not 0.0 < rig.sensor.position_m <= length:
        hint = MILLIMETRES_HINT if millimetres_on_beam(rig.sensor.position_m, length) else ""
        raise RigError(
            f"{rig.source}: 'sensor.position_m' = {rig.sensor.position_m} is outside the beam "
            f"(0, {length}] m{hint}"
        )
    if rig.beam.thickness_m > MAX_THICKNESS_TO_LENGTH * length:
        raise RigError(
            f"{rig.source}: 'beam.thickness_m' = {rig.beam.thickness_m} m is more than "
            f"{MAX_THICKNESS_TO_LENGTH:g} times the beam's length {length} m: not a beam"
            f"{MILLIMETRES_HINT}"
        )


def rig_from_toml(text: str, source: str = "<string>") -> Rig:
    """Parse and validate a rig description.

    Parameters
    ----------
    text
        TOML text in the rig-file format.
    source
        Name used in error messages (usually the file path).

    Raises
    ------
    RigError
        Malformed TOML, an unknown or missing key, or a value out of range; the message names the
        file and the key.
    """
    try:
        data = parse_toml(text)
    except TomlProblem as exc:
        raise RigError(f"{source}: {exc}") from None
    known = {"name", *SCHEMA, *PASSTHROUGH_SECTIONS}
    for key in data:
        if key not in known:
            raise RigError(f"{source}: unknown key '{key}' (known: {', '.join(sorted(known))})")
    if "name" not in data:
        raise RigError(f"{source}: missing required key 'name'")
    try:
        name = _str(data["name"])
    except ValueError as exc:
        raise RigError(f"{source}: 'name' {exc}") from None
    if not name.isprintable():  # it is printed in every summary: no line or escape of its own
        raise RigError(f"{source}: 'name' must be printable text (no line breaks, tabs or "
                       f"control characters), got {name!r:.80}")
    for section in REQUIRED_SECTIONS:
        if section not in data:
            raise RigError(f"{source}: missing required section [{section}]")
    sections = {s: _parse_section(s, data[s], source) for s in SCHEMA if s in data}
    extra = {s: dict(data[s]) for s in PASSTHROUGH_SECTIONS if s in data}
    return Rig(name=name, extra=extra, source=source, toml_text=text, **sections)


def load_rig_file(path: str | Path) -> Rig:
    """Read and validate a rig file.

    Parameters
    ----------
    path : str or Path
        A rig TOML file (``highrate init`` writes a template).

    Returns
    -------
    Rig
        The rig, every value checked.

    Raises
    ------
    RigError
        A missing or unreadable file, an HDF5 file, bad TOML or a bad value, naming the file
        and the key.
    """
    path = Path(path)
    try:
        text = read_toml_text(path)
    except TomlProblem as exc:
        raise RigError(f"{path}: {exc}") from None
    except FileNotFoundError:
        raise RigError(f"{path}: no such rig file") from None
    except UnicodeDecodeError as exc:
        if path.read_bytes()[:8] == b"\x89HDF\r\n\x1a\n":
            raise RigError(f"{path}: an HDF5 file, not a rig file (TOML text); a position map "
                           "from `highrate map` goes to --map (map from Python)") from None
        raise RigError(f"{path}: cannot read rig file: not UTF-8 text ({exc})") from None
    except OSError as exc:
        raise RigError(f"{path}: cannot read rig file: {exc}") from None
    return rig_from_toml(text, source=str(path))


def check_pin_position(rig: Rig, pin_position_m: float) -> float:
    """Validate a pin position for this rig: a finite number in (0, L]. Returns it as float."""
    length = rig.beam.length_m
    if not (math.isfinite(pin_position_m) and 0.0 < pin_position_m <= length):
        raise RigError(
            f"{rig.source}: pin position {pin_position_m} m is outside the beam (0, {length}] m"
        )
    return float(pin_position_m)


# --- writing ---------------------------------------------------------------------------------


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        if isinstance(value, float) and math.isinf(value):
            return '"rigid"'
        return repr(value)
    if isinstance(value, str):
        escaped = value.replace("\\", "\\\\").replace('"', '\\"')
        return f'"{escaped}"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} to TOML")


def rig_to_toml(rig: Rig, header: str = "") -> str:
    """TOML text of a rig in the rig-file format, with an optional comment header.

    Sections left at their defaults are still written, so the file documents every value used.
    """
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines.append(f"name = {_toml_value(rig.name)}")
    for section in SCHEMA:
        spec = getattr(rig, section)
        lines.append("")
        lines.append(f"[{section}]")
        for key in SCHEMA[section]:
            value = getattr(spec, key)
            if value is None or value == ():
                continue
            lines.append(f"{key} = {_toml_value(value)}")
    for section, table in rig.extra.items():
        _write_table(lines, section, table)
    return "\n".join(lines) + "\n"


def _write_table(lines: list[str], name: str, table: Mapping[str, Any]) -> None:
    lines.append("")
    lines.append(f"[{name}]")
    nested = {k: v for k, v in table.items() if isinstance(v, Mapping)}
    for key, value in table.items():
        if key not in nested:
            lines.append(f"{key} = {_toml_value(value)}")
    for key, value in nested.items():
        _write_table(lines, f"{name}.{key}", value)
