"""Built-in rig files, addressed by name (``dropbear``, ...)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from fem import Rig, RigError, load_rig_file, rig_from_toml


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
    """A rig from a file path, or from a built-in rig's name when no such file exists."""
    path = Path(spec)
    if path.suffix == ".toml" or path.exists() or "/" in str(spec):
        return load_rig_file(path)
    return rig_from_toml(builtin_rig_text(str(spec)), source=f"builtin:{spec}")
