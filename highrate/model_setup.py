"""Where the nominal single-DOF model and the position lookup of a run come from."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fem import Rig
from fem.rig import InstrumentationSpec, rig_from_toml
from maps import PositionMap, build_position_map
from reduction.model import ReducedModel


@dataclass(frozen=True)
class ModelSetup:
    """Where the nominal model and the position lookup come from."""

    nominal: ReducedModel
    position_map: PositionMap | None
    instrumentation: InstrumentationSpec
    sections: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    description: str = ""


def reference_model(position_map: PositionMap) -> ReducedModel:
    """Nominal single-DOF model at the map's reference pin position.

    The reference is where f_1 is the geometric middle of the map's frequency range, so the
    estimator's theta_1 = (f / f_ref)^2 stays within about [0.5, 2] over the whole map.
    """
    f_ref = math.sqrt(np.prod(position_map.frequency_range_hz))
    a_ref = float(position_map.position_at(f_ref).position_m)
    return position_map.model_at(a_ref)


def setup_from_rig(rig: Rig, position_map: PositionMap | None = None) -> ModelSetup:
    """Nominal model and map of a rig (the map is built when not given: ~0.1 s)."""
    position_map = position_map or build_position_map(rig)
    nominal = reference_model(position_map)
    return ModelSetup(
        nominal=nominal,
        position_map=position_map,
        instrumentation=rig.instrumentation,
        sections=dict(rig.extra),
        description=f"rig {rig.name} ({rig.source}), reference pin at "
        f"{nominal.pin_position_m * 1e3:.1f} mm",
    )


def setup_from_map(position_map: PositionMap, source: str) -> ModelSetup:
    """Nominal model from a map file; instrumentation and settings from the rig text it carries."""
    rig_text = position_map.provenance.get("rig_toml", "")
    rig = rig_from_toml(rig_text, source=f"{source} (rig_toml)") if rig_text.strip() else None
    nominal = reference_model(position_map)
    return ModelSetup(
        nominal=nominal,
        position_map=position_map,
        instrumentation=rig.instrumentation if rig else InstrumentationSpec(),
        sections=dict(rig.extra) if rig else {},
        description=f"map {source}, reference pin at {nominal.pin_position_m * 1e3:.1f} mm",
    )
