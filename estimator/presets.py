"""Named sets of estimator settings: ``rig`` (the default) and ``paper``.

A preset gives every knob a value; a rig file's ``[estimator]`` table and a ``--config`` file
then change single keys (`settings_from_layers`). ``rig`` follows a moving roller on a real
beam: one unknown (stiffness), an exponentially forgetting history whose memory is derived from
the rig's lowest first-mode frequency, and a concurrent-learning gain so large that theta
follows the history's least-squares fit without lag. ``paper`` is the numerical case of Hong et
al. (2021), Section 4.2: stiffness and damping unknown, a 30-point stack, the paper's gains.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from typing import Any

from estimator.errors import SettingsError
from estimator.settings import EstimatorSettings

#: The preset used when none is named.
DEFAULT_PRESET = "rig"

#: Each preset: the ``[estimator]`` table it stands for, and the learning rate per unknown
#: (filled in for the unknowns a user names when the learning rate is not given too).
PRESETS: dict[str, dict[str, Any]] = {
    "rig": {
        "estimator": {
            "unknown": ["stiffness"],
            "history": {"kind": "exponential"},
            "mras": {"observer_gain": [100.0, 5.0], "lyapunov_q": [1.0, 1.0], "cl_gain": 100.0},
        },
        "learning_rate": {"stiffness": 1.0, "damping": 1.0},
    },
    "paper": {
        "estimator": {
            "unknown": ["stiffness", "damping"],
            # a 10 ms memory for the exponential history and RLS: the parameters change every
            # 250-300 ms, and a memory as long as a real beam's keeps one segment's data into
            # the next
            "history": {"kind": "fifo", "size": 30, "novelty": 0.05,
                        "memory_s": 0.01, "move_memory_s": 0.01, "move_change": 0.0},
            "mras": {"observer_gain": [100.0, 5.0], "lyapunov_q": [1.0, 1.0], "cl_gain": 0.5},
        },
        "learning_rate": {"stiffness": 100.0, "damping": 1.0e4},
    },
}


def preset_names() -> tuple[str, ...]:
    """The names of the presets, the default first."""
    return (DEFAULT_PRESET, *[n for n in PRESETS if n != DEFAULT_PRESET])


def merge_tables(base: Mapping[str, Any], override: Mapping[str, Any]) -> dict[str, Any]:
    """`base` with `override` laid over it key by key (nested tables merged, not replaced)."""
    out = copy.deepcopy(dict(base))
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge_tables(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def settings_from_layers(layers: Sequence[tuple[Mapping[str, Any], str | None]]
                         ) -> EstimatorSettings:
    """Estimator settings from ``[estimator]`` tables laid over each other, on a preset.

    Parameters
    ----------
    layers
        (table, source) pairs, lowest first (a rig's ``[estimator]``, then a ``--config``'s).
        The last layer that names ``preset`` chooses it (default `DEFAULT_PRESET`).

    Raises
    ------
    SettingsError
        An unknown preset, key or value (naming the file it came from).

    Examples
    --------
    >>> s = settings_from_layers([({"preset": "paper"}, "rig.toml")])
    >>> s.unknown, s.history.kind, s.mras.cl_gain
    (('stiffness', 'damping'), 'fifo', 0.5)
    """
    name, named_in = DEFAULT_PRESET, None
    for table, source in layers:
        if not isinstance(table, Mapping):
            raise SettingsError(f"settings ({source or 'given'}): [estimator] must be a table")
        if "preset" in table:
            name, named_in = table["preset"], source
    if name not in PRESETS:
        where = f" ({named_in})" if named_in else ""
        raise SettingsError(f"settings{where}: [estimator] preset must be "
                            f"{' or '.join(repr(n) for n in preset_names())}, got {name!r}")
    merged = dict(PRESETS[name]["estimator"])
    sources = []
    rate_given = False
    for table, source in layers:
        user = {k: v for k, v in table.items() if k != "preset"}
        if user and source:
            sources.append(source)
        rate_given |= isinstance(user.get("mras"), Mapping) and "learning_rate" in user["mras"]
        merged = merge_tables(merged, user)
    if not rate_given:
        unknown = merged.get("unknown", [])
        names = [unknown] if isinstance(unknown, str) else list(unknown)
        rates = PRESETS[name]["learning_rate"]
        if all(isinstance(n, str) for n in names):
            merged.setdefault("mras", {})
            merged["mras"] = {**merged["mras"], "learning_rate": [rates.get(n, 1.0)
                                                                  for n in names]}
    return EstimatorSettings.from_mapping(merged, " + ".join(sources) or None)


#: ``[estimator.history]`` keys that only a kind of history reads.
KIND_KEYS = {"size": ("fifo", "svmax", "svmax-reset"), "novelty": ("fifo", "svmax", "svmax-reset"),
             "reset_threshold": ("svmax-reset",), "reset_samples": ("svmax-reset",)}


def refuse_keys_of_other_kinds(kind: str, layers: Sequence[tuple[Mapping[str, Any], str | None]],
                               reader: str | None = None) -> None:
    """Refuse a user's ``[estimator.history]`` key that the history that runs does not read.

    Parameters
    ----------
    kind
        The history kind that runs (the method's stack, else the settings' kind).
    layers
        The user's ``[estimator]`` tables with their sources, as for `settings_from_layers`.
    reader
        What runs instead of a history with that kind, when it is not one (``"method 'rls'"``).

    Raises
    ------
    SettingsError
        Naming the key, the file and the kinds that read it (the key would be ignored).
    """
    for table, source in layers:
        history = table.get("history")
        if not isinstance(history, Mapping):
            continue
        for key, kinds in KIND_KEYS.items():
            if key in history and (reader is not None or kind not in kinds):
                where = f" ({source})" if source else ""
                runs = reader or f"kind = {kind!r}"
                raise SettingsError(
                    f"settings{where}: [estimator.history] {key} applies to kind = "
                    f"{' or '.join(repr(k) for k in kinds)}, not to {runs}: remove it or set "
                    "the kind (or the method)")
