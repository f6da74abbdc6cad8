"""Settings described by their own fields: one reader, one validator, one reference page.

A settings class is a frozen dataclass whose fields are made with `knob` (a value a user may set)
or `group` (a nested table of knobs). Each field's metadata says what it means, its unit and its
range; from that alone

* `from_mapping` reads a TOML table into the class (unknown keys, wrong types and values out of
  range are one-line errors naming the table, the key and the file),
* `check` validates an instance (the class calls it from ``__post_init__``),
* `to_dict` writes it back as a nested mapping (what a result file records),
* `reference_rows` lists every knob for the generated settings reference.

Only the types settings need are supported: ``bool``, ``int``, ``float``, ``str`` (with
choices), tuples of floats or strings, and ``None`` for "derived from the rig and the
recording".
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Callable, Mapping
from typing import Any

from highrate_common.errors import HighrateError

_MISSING = dataclasses.MISSING


def knob(default: Any = _MISSING, doc: str = "", *, unit: str = "", minimum: float | None = None,
         maximum: float | None = None, above: float | None = None, choices: tuple = (),
         length: int | str | None = None, finite: bool = True,
         default_factory: Any = _MISSING) -> Any:
    """A settable field with its meaning, unit and range.

    Parameters
    ----------
    default, default_factory
        As for `dataclasses.field`; ``None`` means the value is derived when not given.
    doc
        One sentence for the reference: what the knob does and why a user would change it.
    unit
        SI unit ("s", "Hz", "m/s^2"), or "" for a ratio or a count.
    minimum, maximum
        Inclusive bounds of a number (each entry of a tuple).
    above
        Exclusive lower bound (the value must be greater).
    choices
        The allowed strings (or entries of a tuple of strings).
    length
        Entries of a tuple: a number, or the name of the class property that gives it
        (e.g. ``"n_parameters"``), checked by the class.
    finite
        Whether the value must be finite (False: +-inf allowed, e.g. an open bound).

    Examples
    --------
    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class Demo:
    ...     gain: float = knob(1.0, "How strong.", above=0.0)
    >>> from_mapping(Demo, {"gain": 2}, section="demo").gain
    2.0
    """
    metadata = {"doc": doc, "unit": unit, "minimum": minimum, "maximum": maximum,
                "above": above, "choices": tuple(choices), "length": length, "finite": finite,
                "kind": "knob"}
    if default_factory is not _MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def group(factory: type, doc: str = "") -> Any:
    """A nested table of knobs (a settings dataclass of its own), e.g. ``[conditioning.motion]``."""
    return dataclasses.field(default_factory=factory, metadata={"doc": doc, "kind": "group"})


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _base_type(hint: Any) -> tuple[Any, bool]:
    """(the type without ``| None``, whether None is allowed)."""
    args = typing.get_args(hint)
    if args and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return rest[0], True
    return hint, False


def _fail(error: type[Exception], section: str, key: str, source: str | None,
          message: str) -> Exception:
    where = f" ({source})" if source else ""
    return error(f"settings{where}: [{section}] {key} {message}")


def _convert(value: Any, hint: Any, key: str, section: str, source: str | None,
             error: type[Exception]) -> Any:
    """A TOML value as the field's type; a one-line error when it is not of that type."""
    base, optional = _base_type(hint)
    if value is None and optional:
        return None

    def bad(expected: str) -> Exception:
        return _fail(error, section, key, source, f"must be {expected}, got {value!r}")

    if base is bool:
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if base is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("a whole number")
        return value
    if base is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad("a number")
        return _as_float(value, bad, "a number of a float's size")
    if base is str:
        if not isinstance(value, str):
            raise bad("a string")
        return value
    origin = typing.get_origin(base)
    if origin is tuple:
        entry = typing.get_args(base)[0]
        items = value if isinstance(value, list | tuple) else [value]
        if entry is float:
            if any(isinstance(v, bool) or not isinstance(v, int | float) for v in items):
                raise bad("a list of numbers")
            return tuple(_as_float(v, bad, "a list of numbers") for v in items)
        if any(not isinstance(v, str) for v in items):
            raise bad("a list of names")
        return tuple(items)
    raise TypeError(f"settings field {key}: unsupported type {hint!r}")  # a defect of the class


def from_mapping(cls: type, mapping: Any, *, section: str, source: str | None = None,
                 error: type[Exception] = HighrateError, **fixed: Any) -> Any:
    """An instance of settings class `cls` from a TOML table (nested tables for its groups).

    Parameters
    ----------
    cls
        A dataclass made of `knob` and `group` fields.
    mapping
        The table's keys and values.
    section
        Its name for messages (``"estimator"``, ``"conditioning.motion"``).
    source
        Where the table comes from (a file), for messages.
    error
        The error class to raise (a `HighrateError` subclass of the caller's room).
    **fixed
        Values the caller sets itself (not read from the table). A class with a ``source``
        field gets `source`.

    Raises
    ------
    error
        A key the class does not have (the known ones listed), a value of the wrong type or
        out of range; the message names the table, the key and the file.
    """
    if not isinstance(mapping, Mapping):
        raise error(f"settings ({source or 'given'}): [{section}] must be a table of keys")
    every = {f.name for f in dataclasses.fields(cls)}
    fields = {f.name: f for f in dataclasses.fields(cls) if f.metadata.get("kind")}
    hints = _hints(cls)
    kwargs: dict[str, Any] = dict(fixed)
    if "source" in every and "source" not in fields:
        kwargs.setdefault("source", source)  # the class names its file in its own checks
    for key, value in mapping.items():
        f = fields.get(key)
        if f is None:
            known = ", ".join(sorted(fields))
            raise _fail(error, section, repr(key), source, f"is not a setting (known: {known})")
        if f.metadata["kind"] == "group":
            kwargs[key] = from_mapping(hints[key], value, section=f"{section}.{key}",
                                       source=source, error=error)
        else:
            kwargs[key] = _convert(value, hints[key], key, section, source, error)
    try:
        return cls(**kwargs)
    except error as exc:
        text = str(exc)
        if source and text.startswith("settings: "):  # a group's own check: name the file
            raise error(f"settings ({source}): {text[len('settings: '):]}") from None
        raise
    except (TypeError, ValueError) as exc:  # a cross-field check of the class
        raise error(f"settings ({source or 'given'}): [{section}] {exc}") from None


def check_table(cls: type, mapping: Any, *, section: str, source: str | None = None,
                error: type[Exception] = HighrateError) -> None:
    """Check one layer of settings on its own: every key known, every value of its type.

    For tables that are laid over each other before they are read (a rig's, then a
    ``--config``'s): an error then names the file that holds the key. Ranges and cross-field
    rules are checked on the merged settings.
    """
    if not isinstance(mapping, Mapping):
        raise error(f"settings ({source or 'given'}): [{section}] must be a table of keys")
    fields = {f.name: f for f in dataclasses.fields(cls) if f.metadata.get("kind")}
    hints = _hints(cls)
    for key, value in mapping.items():
        f = fields.get(key)
        if f is None:
            known = ", ".join(sorted(fields))
            raise _fail(error, section, repr(key), source, f"is not a setting (known: {known})")
        if f.metadata["kind"] == "group":
            check_table(hints[key], value, section=f"{section}.{key}", source=source,
                        error=error)
        else:
            _convert(value, hints[key], key, section, source, error)


def check(instance: Any, *, section: str, source: str | None = None,
          error: type[Exception] = HighrateError) -> None:
    """Validate every knob of `instance` against its metadata (groups are checked by their own
    class). Raises `error` naming the table and the key."""
    hints = _hints(type(instance))
    for f in dataclasses.fields(instance):
        meta = f.metadata
        if meta.get("kind") != "knob":
            continue
        value = getattr(instance, f.name)
        if value is None:
            continue
        base, _ = _base_type(hints[f.name])
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            if isinstance(v, str):
                if meta["choices"] and v not in meta["choices"]:
                    allowed = " or ".join(f'"{c}"' for c in meta["choices"])
                    raise _fail(error, section, f.name, source, f"must be {allowed}, got {v!r}")
                continue
            if isinstance(v, bool):
                continue
            if not isinstance(v, int | float) or math.isnan(v) or (
                    meta["finite"] and not math.isfinite(v)):
                raise _fail(error, section, f.name, source, f"must be finite, got {value!r}")
            problem = _range_problem(v, meta)
            if problem:
                shown = list(value) if isinstance(value, tuple) else value
                raise _fail(error, section, f.name, source, f"{problem}, got {shown!r}")
        if base is not None and typing.get_origin(base) is tuple and isinstance(meta["length"],
                                                                                int):
            if len(value) != meta["length"]:
                raise _fail(error, section, f.name, source,
                            f"needs {meta['length']} values, got {len(value)}")


def _range_problem(v: float, meta: Mapping[str, Any]) -> str | None:
    if meta["above"] is not None and not v > meta["above"]:
        return f"must be > {meta['above']:g}"
    if meta["minimum"] is not None and v < meta["minimum"]:
        return f"must be >= {meta['minimum']:g}"
    if meta["maximum"] is not None and v > meta["maximum"]:
        return f"must be <= {meta['maximum']:g}"
    return None


def to_dict(instance: Any) -> dict[str, Any]:
    """The knobs of `instance` as a nested mapping (``None``, "derived", left out)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(instance):
        kind = f.metadata.get("kind")
        if kind is None:
            continue
        value = getattr(instance, f.name)
        if kind == "group":
            out[f.name] = to_dict(value)
        elif value is not None:
            out[f.name] = list(value) if isinstance(value, tuple) else value
    return out


def range_text(meta: Mapping[str, Any]) -> str:
    """The allowed values of a knob in words (for the reference)."""
    if meta["choices"]:
        return ", ".join(f'"{c}"' for c in meta["choices"])
    parts = []
    if meta["above"] is not None:
        parts.append(f"> {meta['above']:g}")
    if meta["minimum"] is not None:
        parts.append(f">= {meta['minimum']:g}")
    if meta["maximum"] is not None:
        parts.append(f"<= {meta['maximum']:g}")
    return ", ".join(parts)


def reference_rows(cls: type, section: str) -> list[tuple[str, str, str, str, str]]:
    """(key, default, unit, allowed values, meaning) of every knob, groups as ``[section.name]``."""
    rows = []
    for f in dataclasses.fields(cls):
        kind = f.metadata.get("kind")
        if kind == "group":
            rows += reference_rows(_hints(cls)[f.name], f"{section}.{f.name}")
        elif kind == "knob":
            if f.default is not _MISSING:
                default = "derived" if f.default is None else repr(f.default)
            else:
                default = "derived"
            default = default.replace("'", '"').replace("(", "[").replace(")", "]")
            rows.append((f"[{section}] {f.name}", default, f.metadata["unit"],
                         range_text(f.metadata), f.metadata["doc"]))
    return rows


def _as_float(value: int | float, bad: Callable[[str], Exception], expected: str) -> float:
    """``float(value)``; an integer beyond any float raises ``bad(expected)``."""
    try:
        return float(value)
    except OverflowError:
        raise bad(expected) from None
