"""Building a position map of a rig by sweeping the pin."""

from __future__ import annotations

import math
from collections.abc import Callable
from datetime import UTC, datetime

import numpy as np

from fem import BeamModel, Rig, assemble_beam
from maps.errors import MapError
from maps.lookup import PositionMap, damping_ratio, monotone_prefix
from maps.store import SCHEMA_VERSION
from maps.sweep import sweep_first_mode

#: Most pin positions one map may sweep (a million would take hours and gigabytes).
MAX_MAP_COUNT = 20_000

def software_version() -> str:
    """Installed version of the highrate distribution (the maps package ships inside it).

    The same value as ``highrate.__version__``, without importing the application package.
    """
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("highrate")
    except PackageNotFoundError:  # a checkout that was not installed
        return "0.0.0+local"


def rising_branch_end(rig: Rig, model: BeamModel | None = None, samples: int = 400) -> float:
    """Pin position where f_1(a) stops rising (its maximum), from a coarse sweep over (0, L].

    The sweep starts at the first node: a rigid pin inside the first element is not modelled
    (`fem.check_rigid_pin_element`), and f_1 only rises there.
    """
    model = model or assemble_beam(rig)
    length = rig.beam.length_m
    a = np.linspace(max(length / samples, model.first_node_m), length, samples)
    f = sweep_first_mode(model, a).frequency_hz
    n = monotone_prefix(f)
    return float(a[n - 1])


def default_range(rig: Rig, model: BeamModel | None = None) -> tuple[float, float]:
    """Default map range: the rig's `[pin] range_m`, else 5 % of L to before the peak of f_1."""
    if rig.pin.range_m is not None:
        return rig.pin.range_m
    length = rig.beam.length_m
    peak = rising_branch_end(rig, model)
    return 0.05 * length, max(0.05 * length + 1e-6, peak - 0.01 * length)


def build_position_map(
    rig: Rig,
    start_m: float | None = None,
    stop_m: float | None = None,
    count: int = 201,
    model: BeamModel | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> PositionMap:
    """Sweep the pin over [start, stop] and tabulate f_1, k, m, c at the sensor.

    Parameters
    ----------
    rig
        The rig (beam, tip, pin stiffness, sensor, damping, mesh).
    start_m, stop_m
        Pin range in metres; defaults from `default_range` (the rig's roller travel, else 5 %
        of L to the peak of f_1).
    count
        Number of pin positions (>= 2), evenly spaced.
    model
        The rig's assembled beam, when the caller has it already (default: assembled here).
    progress
        Optional callback ``(done, total, label)`` for the sweep's iterations.

    Raises
    ------
    MapError
        A range outside the beam or reversed, or one over which f_1 is not strictly monotone
        (the message says where it turns).
    """
    if not isinstance(count, (int, np.integer)) or count < 2:
        raise MapError(f"map count must be a whole number >= 2, got {count!r}")
    if count > MAX_MAP_COUNT:
        # each position is one eigen-solve; PCHIP between a few hundred is already far finer
        # than the transducer (docs/theory/maps.md)
        raise MapError(f"map count {count} is more than {MAX_MAP_COUNT} pin positions")
    model = model or assemble_beam(rig)
    # where a bad range came from, for the message: the caller's start/stop or the rig file's key
    origin = None
    if start_m is None and stop_m is None and rig.pin.range_m is not None:
        origin = f"{rig.source}: 'pin.range_m' = {list(rig.pin.range_m)}"
    defaulted = [end for end, value in (("start", start_m), ("stop", stop_m)) if value is None]
    if defaulted:
        default_start, default_stop = default_range(rig, model)
        start_m = default_start if start_m is None else start_m
        stop_m = default_stop if stop_m is None else stop_m
    length = rig.beam.length_m
    if not (0.0 < start_m < stop_m <= length) or not math.isfinite(start_m + stop_m):
        raise MapError(
            f"map range must satisfy 0 < start < stop <= L = {length} m, "
            f"got start = {start_m}, stop = {stop_m}"
        )
    positions = np.linspace(start_m, stop_m, int(count))
    sweep = sweep_first_mode(model, positions, progress=progress)
    provenance = {
        "schema_version": str(SCHEMA_VERSION),
        "software_version": software_version(),
        "created_utc": datetime.now(UTC).isoformat(timespec="seconds"),
        "rig_name": rig.name,
        "rig_source": rig.source,
        "rig_toml": rig.toml_text,
        "elements": int(model.basis.mesh.t.shape[1]),
        "sensor_position_m": float(rig.sensor.position_m),
    }
    zeta = damping_ratio(sweep.k_n_m, sweep.m_kg, sweep.c_ns_m)
    if np.any(zeta >= 1.0):
        # the rig's own damping, not its range: say which key
        worst = int(np.nanargmax(zeta))
        raise MapError(
            f"{rig.source}: '[damping] stiffness_proportional_s' = "
            f"{rig.damping.stiffness_proportional_s:g} s gives the first mode a damping ratio of "
            f"{zeta[worst]:.3g} with the pin at {positions[worst]:g} m: it does not ring, and "
            "has no frequency to track (zeta = pi f1 alpha; below 1 / (pi f1) it rings)"
        )
    try:
        return PositionMap(
            pin_position_m=positions,
            frequency_hz=sweep.frequency_hz,
            k_n_m=sweep.k_n_m,
            m_kg=sweep.m_kg,
            c_ns_m=sweep.c_ns_m,
            provenance=provenance,
        )
    except MapError as exc:
        source = "the rig's pin.range_m" if rig.pin.range_m is not None else "the default range"
        note = f" ({' and '.join(defaulted)} from {source})" if defaulted else ""
        origin = origin or f"map from {start_m:g} to {stop_m:g} m{note}"
        raise MapError(f"{origin}: {exc}") from None
