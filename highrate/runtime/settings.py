"""The settings of a run: a preset, the rig's tables over it, a ``--config`` file over those, and
every value the rig and the recording determine derived from them."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from estimator import (
    DEFAULT_METHOD,
    EstimatorSettings,
    SettingsError,
    method_spec,
    settings_from_layers,
)
from estimator.conditioning import (
    ConditioningParameters,
    ConditioningSettings,
    conditioning_parameters,
)
from estimator.presets import merge_tables, refuse_keys_of_other_kinds
from highrate.errors import UserError
from highrate.runtime.setup import ModelSetup
from highrate_common.settings_schema import check_table

#: Conditioning knobs that may also stand in ``[estimator]`` (the architecture's contract).
CONDITIONING_KEYS = frozenset({"band_hz", "tilt", "motion"})


@dataclass(frozen=True)
class RunSettings:
    """Estimator method and settings (memories derived) and the conditioning knobs."""

    method: str
    estimator: EstimatorSettings
    conditioning: ConditioningSettings

    def conditioning_parameters(self, setup: ModelSetup, fs_hz: float) -> ConditioningParameters:
        """Every number the conditioner runs with for this rig and sample rate."""
        return conditioning_parameters(self.conditioning, setup.modes, fs_hz,
                                       setup.instrumentation.accelerometer_range_m_s2)

    def to_dict(self) -> dict[str, Any]:
        """What a result file and ``--json`` record as the settings that ran."""
        return {"method": self.method, "estimator": self.estimator.to_dict(),
                "conditioning": self.conditioning.to_dict()}


def resolve_settings(
    setup: ModelSetup,
    override_document: Mapping[str, Any] | None = None,
    method: str | None = None,
    base_source: str | None = None,
    override_source: str | None = None,
) -> RunSettings:
    """`layered_settings` of the rig's tables and a ``--config``, memories derived for the rig.

    The estimator's preset (``[estimator] preset``, default ``"rig"``) gives every knob a
    value; the rig's ``[estimator]`` and ``[conditioning]`` tables, then the ``--config``'s,
    change single keys; the memories left unset are derived from the rig's lowest first-mode
    frequency.
    """
    run = layered_settings(setup.sections, override_document, method, base_source,
                           override_source)
    try:
        estimator = run.estimator.resolved(setup.modes.f1_min, setup.move_change)
    except SettingsError as exc:
        raise SettingsError(f"{base_source}: {exc}" if base_source else str(exc)) from None
    return RunSettings(method=run.method, estimator=estimator, conditioning=run.conditioning)


def layered_settings(
    sections: Mapping[str, Any],
    override_document: Mapping[str, Any] | None = None,
    method: str | None = None,
    base_source: str | None = None,
    override_source: str | None = None,
) -> RunSettings:
    """Settings from a rig's tables, key by key overridden by a ``--config`` document.

    The memories stay unset (derived later for a rig). The method is named on the command line
    (default `estimator.DEFAULT_METHOD`).

    Raises
    ------
    SettingsError
        An unknown preset, method, key or value (naming the file and the key).
    """
    layers = ((sections, base_source), (override_document or {}, override_source))
    estimator_layers = []
    conditioning: dict[str, Any] = {}
    sources = []
    for document, source in layers:
        if not document:
            continue
        for section in ("estimator", "conditioning"):
            if not isinstance(document.get(section, {}), Mapping):
                raise UserError(f"{source or 'settings'}: [{section}] must be a table of keys")
        table = dict(document.get("estimator", {}))
        moved = {k: table.pop(k) for k in list(table) if k in CONDITIONING_KEYS}
        # each layer's keys checked on its own, so that an error names the file it is in
        check_table(EstimatorSettings, {k: v for k, v in table.items() if k != "preset"},
                    section="estimator", source=source, error=SettingsError)
        check_table(ConditioningSettings, {**moved, **document.get("conditioning", {})},
                    section="conditioning", source=source, error=SettingsError)
        estimator_layers.append((table, source))
        conditioning = merge_tables(conditioning, moved)
        conditioning = merge_tables(conditioning, document.get("conditioning", {}))
        if document.get("conditioning") or moved:
            sources.append(source or "")
    estimator = settings_from_layers(estimator_layers)
    where = " + ".join(s for s in sources if s) or None
    cond = ConditioningSettings.from_mapping(conditioning, where)
    name = method or DEFAULT_METHOD
    spec = method_spec(name)  # unknown names fail here, naming the known ones
    refuse_keys_of_other_kinds(spec.stack or estimator.history.kind, estimator_layers,
                               reader=f"method {name!r}" if spec.rls else None)
    return RunSettings(method=name, estimator=estimator, conditioning=cond)
