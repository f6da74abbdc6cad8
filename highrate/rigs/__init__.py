"""Built-in rig files, addressed by name (``dropbear``, ...)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING

from fem import Rig, RigError, load_rig_file, rig_from_toml

if TYPE_CHECKING:
    from importlib.resources.abc import Traversable


#: Dwell tables shipped beside built-in rigs (`highrate dwells` on the rig's own recordings),
#: by the rig's name: ``highrate calibrate --measurements NAME`` takes them.
BUILTIN_MEASUREMENTS = {"dropbear-ds8": "ds8_dwell_measurements.csv"}


def builtin_measurements(name: str) -> Traversable | None:
    """The dwell table shipped with the built-in rig `name` (None: no such table)."""
    file = BUILTIN_MEASUREMENTS.get(name)
    return None if file is None else resources.files(__name__) / file


def builtin_rig_names() -> list[str]:
    """Names of the rig files shipped with the package."""
    folder = resources.files(__name__)
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


def builtin_rig_text(name: str) -> str:
    """TOML text of a built-in rig. Raises `RigError` for an unknown name."""
    path = resources.files(__name__) / f"{name}.toml"
    if not path.is_file():
        raise RigError(
            f"no rig file '{name}' and no built-in rig of that name "
            f"(built-in: {', '.join(builtin_rig_names())})"
        )
    return path.read_text(encoding="utf-8")


def resolve_rig(spec: str | Path) -> Rig:
    """A rig from a file path, or from a built-in rig's name when no such file exists.

    The rig's ``[estimator]``, ``[conditioning]`` and ``[nominal]`` sections are validated here
    too, so that a typo fails at once, whatever the command, and never travels into a map file.
    """
    if not str(spec).strip():
        raise RigError("rig: the name or path is empty: give a built-in rig's name or a rig "
                       "file")
    path = Path(spec)
    if path.is_dir():
        raise RigError(f"{path}: is a folder, not a rig file")
    if path.suffix == ".toml" or path.exists() or "/" in str(spec):
        rig = load_rig_file(path)
    else:
        rig = rig_from_toml(builtin_rig_text(str(spec)), source=f"builtin:{spec}")
    _validate_settings_sections(rig)
    return rig


def _validate_settings_sections(rig: Rig) -> None:
    from highrate.runtime.settings import layered_settings

    if {"estimator", "conditioning"} & set(rig.extra):
        layered_settings(rig.extra, base_source=rig.source)
    if "nominal" in rig.extra:
        from estimator import nominal_from_mapping

        nominal_from_mapping(rig.extra["nominal"], rig.source)
