"""What a run knows about the rig: the nominal model, the position map, the modes' ranges, the
instrumentation, the calibration's uncertainty and the roller's speed limit."""

from __future__ import annotations

import functools
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from estimator.conditioning import ModalRange
from estimator.settings import DEFAULT_MOVE_CHANGE
from fem import Rig
from fem.rig import CalibrationSpec, InstrumentationSpec, rig_from_toml
from maps import PositionMap
from reduction.model import ReducedModel

#: Without a stated speed limit the roller may cross its whole travel in this time (generous: a
#: DROPBEAR roller needs about 0.3 s).
DEFAULT_TRAVEL_TIME_S = 0.15
#: Pin positions at which mode 2 is solved to find its range over the travel.
MODE2_SAMPLES = 9
#: A move is a change of position of at least this fraction of the roller's travel.
MOVE_TRAVEL_FRACTION = 0.05


@dataclass(frozen=True)
class ModelSetup:
    """Everything a run knows about the rig besides the recording.

    Attributes
    ----------
    nominal
        The single-DOF model the regression is built on.
    position_map
        The frequency <-> position lookup (None: a nominal model only, no position).
    modes
        The first and second modes' frequency ranges over the roller's travel.
    instrumentation
        How volts become SI units; the accelerometer's range.
    calibration
        The position uncertainty the rig's calibration leaves.
    max_speed_m_s
        The roller's speed limit (inf without a map).
    beam_length_m
        The beam's length (NaN when the model does not say: a map without its rig text, a
        nominal model), which bounds a true position.
    move_change
        The relative frequency change that counts as a move (`move_change`).
    sections
        The rig's ``[estimator]``, ``[conditioning]``, ``[nominal]`` tables, as written.
    description
        One line: where the model comes from.
    inverse_pieces
        The map's inverse as (knots, coefficients), `maps.PositionMap.inverse_pieces`, when
        known already (from the per-user cache); else `map_inverse_pieces` asks the map.
    """

    nominal: ReducedModel
    position_map: PositionMap | None
    modes: ModalRange
    instrumentation: InstrumentationSpec = field(default_factory=InstrumentationSpec)
    calibration: CalibrationSpec = field(default_factory=CalibrationSpec)
    max_speed_m_s: float = math.inf
    beam_length_m: float = math.nan
    move_change: float = DEFAULT_MOVE_CHANGE
    sections: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    description: str = ""
    inverse_pieces: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False,
                                                                 compare=False)

    def map_inverse_pieces(self) -> tuple[np.ndarray, np.ndarray]:
        """The map's inverse PCHIP pieces (knots, coefficients): `inverse_pieces` when given,
        else the map's own; empty arrays without a map."""
        if self.inverse_pieces is not None:
            return self.inverse_pieces
        if self.position_map is None:
            return np.zeros(0), np.zeros((0, 4))
        return self.position_map.inverse_pieces()

    def calibration_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(positions, 1-sigma uncertainties) of the calibration, empty arrays without one."""
        pairs = self.calibration.position_std_m
        if not pairs:
            return np.zeros(0), np.zeros(0)
        table = np.asarray(pairs, dtype=float)
        return table[:, 0].copy(), table[:, 1].copy()


def reference_model(position_map: PositionMap) -> ReducedModel:
    """Nominal single-DOF model at the map's reference pin position.

    The reference is where f_1 is the geometric middle of the map's frequency range, so the
    estimator's theta_1 = (f / f_ref)^2 stays within about [0.5, 2] over the whole map.
    """
    f_ref = math.sqrt(np.prod(position_map.frequency_range_hz))
    a_ref = float(position_map.position_at(f_ref).position_m)
    return position_map.model_at(a_ref)


def second_mode_range_hz(rig: Rig, position_map: PositionMap) -> tuple[float, float]:
    """Lowest and highest second natural frequency over the map's pin positions (FE model,
    `solve_second_mode_range_hz`), from the per-user cache when solved before for this rig and
    range."""
    from highrate_common.cache import cached

    lo, hi = position_map.position_range_m
    key = _fe_key("second mode range", rig,
                  f"positions {float(lo).hex()} {float(hi).hex()} samples {MODE2_SAMPLES}")
    data = cached(key, lambda: np.array(solve_second_mode_range_hz(rig, lo, hi),
                                        dtype="<f8").tobytes())
    f2 = np.frombuffer(data, dtype="<f8")
    if f2.size != 2:  # an entry of another layout: solve again
        return solve_second_mode_range_hz(rig, lo, hi)
    return float(f2[0]), float(f2[1])


def solve_second_mode_range_hz(rig: Rig, lo_m: float, hi_m: float) -> tuple[float, float]:
    """Lowest and highest second natural frequency at `MODE2_SAMPLES` pin positions over
    [lo, hi] (the FE model, scikit-fem; no cache).

    Rounded to 9 significant digits: the eigen-solver's last bits of the second mode vary from
    call to call (about 1e-15 relative), and the frequencies derived from this range must be the
    same in every run of a rig, so that runs are bit-identical; the model knows the mode far
    less well than 1e-9 anyway.
    """
    from fem import apply_pin, assemble_beam, solve_modes

    model = assemble_beam(rig)
    f2 = []
    for a in np.linspace(lo_m, hi_m, MODE2_SAMPLES):
        f2.append(solve_modes(apply_pin(model, float(a)), 2).frequencies_hz[1])
    return float(f"{min(f2):.9g}"), float(f"{max(f2):.9g}")


def default_position_map(rig: Rig) -> PositionMap:
    """The rig's default map (`maps.build_position_map`: its pin range, 201 positions), from
    the per-user cache when built before for this rig (the same arrays and provenance)."""
    from highrate_common.cache import cached

    def build() -> bytes:
        from maps import build_position_map

        return _map_bytes(build_position_map(rig))

    data = cached(_fe_key("default position map", rig, ""), build)
    try:
        return _map_from_bytes(data)
    except (ValueError, KeyError, OSError):  # an entry of another layout: build again
        from maps import build_position_map

        return build_position_map(rig)


_MAP_COLUMNS = ("pin_position_m", "frequency_hz", "k_n_m", "m_kg", "c_ns_m")


def _map_bytes(position_map: PositionMap) -> bytes:
    """A map as bytes: its columns (float64) and its provenance (JSON), in an npz."""
    import json

    provenance = np.frombuffer(json.dumps(position_map.provenance).encode("utf-8"),
                               dtype=np.uint8)
    return _npz_bytes(provenance=provenance,
                      **{name: getattr(position_map, name) for name in _MAP_COLUMNS})


def _map_from_bytes(data: bytes) -> PositionMap:
    """The map `_map_bytes` wrote."""
    import io
    import json

    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        provenance = json.loads(npz["provenance"].tobytes().decode("utf-8"))
        return PositionMap(provenance=provenance, **{name: npz[name] for name in _MAP_COLUMNS})


def _fe_key(kind: str, rig: Rig, detail: str) -> str:
    """The cache key of a value the FE model gives for `rig`: the rig to the last digit (its
    repr), the libraries, and a digest of the source that computes it (fem, reduction, maps
    and this file)."""
    from highrate_common.cache import distribution_versions

    return "\n".join([f"highrate.runtime.setup {kind} 1", f"rig {rig!r}", detail,
                       distribution_versions("highrate", "scikit-fem", "scipy", "numpy"),
                       f"source {_fe_source_digest()}"])


@functools.cache
def _fe_source_digest() -> str:
    """Digest of the source files behind the FE values (read once per process)."""
    import fem
    import maps
    import reduction
    from highrate_common.cache import source_digest

    files = [Path(__file__)]
    for package in (fem, maps, reduction):
        files += sorted(Path(package.__file__).parent.glob("*.py"))
    return source_digest(files)


def move_change(position_map: PositionMap) -> float:
    """The relative frequency change of a move of `MOVE_TRAVEL_FRACTION` of the travel, where
    the map is flattest (the smallest change a move gives anywhere on it)."""
    x, f = position_map.pin_position_m, position_map.frequency_hz
    relative_slope = np.abs(np.gradient(f, x)) / f
    travel = float(x[-1] - x[0])
    return float(MOVE_TRAVEL_FRACTION * travel * relative_slope.min())


def max_speed(rig: Rig | None, position_map: PositionMap | None) -> float:
    """The rig's stated roller speed limit, else its travel over `DEFAULT_TRAVEL_TIME_S`."""
    if rig is not None and rig.pin.max_speed_m_s is not None:
        return rig.pin.max_speed_m_s
    if position_map is None:
        return math.inf
    lo, hi = position_map.position_range_m
    return (hi - lo) / DEFAULT_TRAVEL_TIME_S


def setup_from_rig(rig: Rig, position_map: PositionMap | None = None) -> ModelSetup:
    """Nominal model, map (the rig's default map when not given: `default_position_map`) and
    modes of a rig."""
    pieces = None
    if position_map is None:
        position_map = default_position_map(rig)
        nominal, pieces = _default_map_values(rig, position_map)
    else:
        nominal = reference_model(position_map)
    f1_lo, f1_hi = position_map.frequency_range_hz
    f2_lo, f2_hi = second_mode_range_hz(rig, position_map)
    return ModelSetup(
        nominal=nominal,
        position_map=position_map,
        modes=ModalRange(f1_lo, f1_hi, f2_lo, f2_hi),
        instrumentation=rig.instrumentation,
        calibration=rig.calibration,
        max_speed_m_s=max_speed(rig, position_map),
        beam_length_m=rig.beam.length_m,
        move_change=move_change(position_map),
        sections=dict(rig.extra),
        description=f"rig {rig.name} ({rig.source}), reference pin at "
        f"{nominal.pin_position_m * 1e3:.1f} mm",
        inverse_pieces=pieces,
    )


def _default_map_values(rig: Rig, position_map: PositionMap
                        ) -> tuple[ReducedModel, tuple[np.ndarray, np.ndarray]]:
    """`reference_model` and the inverse pieces of the rig's default map, from the per-user
    cache when computed before (both come from scipy's PCHIP, whose import costs about a
    quarter of a second: a warm run needs none)."""
    from highrate_common.cache import cached

    def compute() -> bytes:
        model = reference_model(position_map)
        knots, coefficients = position_map.inverse_pieces()
        return _npz_bytes(model=np.array([model.k_n_m, model.m_kg, model.c_ns_m,
                                          model.pin_position_m], dtype="<f8"),
                          knots=knots, coefficients=coefficients)

    data = cached(_fe_key("default map's reference model and inverse", rig, ""), compute)
    try:
        import io

        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            k, m, c, a = (float(v) for v in npz["model"])
            pieces = (np.array(npz["knots"], dtype=float),
                      np.ascontiguousarray(npz["coefficients"], dtype=float))
    except (ValueError, KeyError, OSError):  # an entry of another layout: compute again
        return reference_model(position_map), position_map.inverse_pieces()
    return position_map.model_of(k, m, c, a), pieces


def _npz_bytes(**arrays: np.ndarray) -> bytes:
    """Arrays as the bytes of an npz file."""
    import io

    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    return buffer.getvalue()


def setup_from_nominal(nominal: ReducedModel, description: str) -> ModelSetup:
    """A nominal model alone: no map, no position; modes around its frequency."""
    return ModelSetup(nominal=nominal, position_map=None,
                      modes=ModalRange.around(nominal.frequency_hz), description=description)


def _version_key(version: str) -> tuple[int, ...] | None:
    """A version string as a sortable key; None when it is not a release number.

    Release numbers pad to three (0.2 = 0.2.0); a pre-release (0.2rc1, 0.2.dev0) sorts before
    its release and a post-release after it; a local label (+local) is ignored.
    """
    match = re.match(r"\s*v?(\d+(?:\.\d+)*)(.*)", version.split("+")[0])
    if not match:
        return None
    numbers = [int(part) for part in match.group(1).split(".")][:3]
    suffix = match.group(2).strip().lower()
    stage = 1 if not suffix else 2 if "post" in suffix else 0
    return (*numbers, *[0] * (3 - len(numbers)), stage)


def newer_file_hint(provenance: Mapping[str, str], source: str) -> str | None:
    """What to do when a file written by a newer highrate is refused here (None if it is not).

    A newer version may write settings keys this one does not know; the strict validation that
    catches typos in a user's own files then refuses the file, and the message should say why.
    """
    from maps.build import software_version

    theirs, ours = provenance.get("software_version", ""), software_version()
    theirs_key, ours_key = _version_key(theirs), _version_key(ours)
    if "+local" in ours or theirs_key is None or ours_key is None:
        return None  # an uninstalled checkout, or a version that says nothing about order
    if theirs_key > ours_key:
        return (f"{source} was written by highrate {theirs}, newer than this {ours}: upgrade "
                "highrate, or rebuild the map here with `highrate map`")
    return None


def setup_from_map(position_map: PositionMap, source: str) -> ModelSetup:
    """Nominal model from a map file; the rest from the rig text it carries (when it does)."""
    rig_text = position_map.provenance.get("rig_toml", "")
    try:
        rig = rig_from_toml(rig_text, source=f"{source} (rig_toml)") if rig_text.strip() else None
    except ValueError as exc:  # RigError: name the version when that is the reason
        hint = newer_file_hint(position_map.provenance, source)
        if hint is None:
            raise
        raise type(exc)(f"{exc}; {hint}") from None
    nominal = reference_model(position_map)
    f1_lo, f1_hi = position_map.frequency_range_hz
    if rig is not None:
        f2_lo, f2_hi = second_mode_range_hz(rig, position_map)
    else:
        f2_lo = f2_hi = math.nan
    return ModelSetup(
        nominal=nominal,
        position_map=position_map,
        modes=ModalRange(f1_lo, f1_hi, f2_lo, f2_hi),
        instrumentation=rig.instrumentation if rig else InstrumentationSpec(),
        calibration=rig.calibration if rig else CalibrationSpec(),
        max_speed_m_s=max_speed(rig, position_map),
        beam_length_m=rig.beam.length_m if rig else math.nan,
        move_change=move_change(position_map),
        sections=dict(rig.extra) if rig else {},
        description=f"map {source}, reference pin at {nominal.pin_position_m * 1e3:.1f} mm",
    )
