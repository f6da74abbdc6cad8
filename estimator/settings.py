"""Estimator settings: what a user may set in ``[estimator]``, grouped, validated by their fields.

The contract (``docs/reference/settings.md``, generated from these fields)::

    [estimator]
    preset = "rig"                  # or "paper" (the paper's numerical case)
    unknown = ["stiffness"]
    [estimator.history]             # the memory concurrent learning (and RLS) fits over
    memory_s = 0.5
    [estimator.mras]                # the paper's observer and adaptive law
    cl_gain = 100.0

Values left out come from the preset (`estimator.presets`); memories left unset are derived
from the rig's lowest first-mode frequency (`EstimatorSettings.resolved`). Every problem is a
`SettingsError` naming the key and the file.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from estimator.errors import SettingsError
from highrate_common import settings_schema as schema
from highrate_common.settings_schema import group, knob
from reduction.model import ReducedModel

#: Parameters that can be estimated; each multiplies one term of the reduced model.
PARAMETERS = ("stiffness", "damping")
#: History kinds (see `estimator.stacks`): ``exponential`` keeps no columns, only G and c with
#: exponential forgetting over a memory that shortens while the roller moves; ``svmax`` is the
#: paper's Algorithm 1 (corrected); ``fifo`` replaces the oldest stored point by each new novel
#: point, so it forgets; ``svmax-reset`` is ``svmax`` emptied when new data stop fitting it.
STACKS = ("exponential", "fifo", "svmax", "svmax-reset")
#: Default learning rate per parameter (the paper's Section 4.2 values).
PAPER_LEARNING_RATE = {"stiffness": 100.0, "damping": 1.0e4}
#: The forgetting history's memory grows by this many samples per sample once a move flag
#: drops: the memory is then half the time since the roller stopped (tail averaging).
MEMORY_GROWTH = 0.5
#: Memory while the roller moves, in periods of the lowest first-mode frequency: the
#: frequency changes all the while, so the fit's lag (about its memory) costs more than its
#: scatter, and the rolling roller drives the beam hard. At the move's end the memory restarts
#: from twice this (`estimator.kernels.MOVE_END_FACTOR`), half a period.
MOVE_MEMORY_PERIODS = 0.25
#: Longest memory, in periods of the lowest first-mode frequency.
MEMORY_PERIODS = 12.5
#: The longest memory a history holds (s): a minute of samples.
MAX_MEMORY_S = 60.0
#: The move change without a map: a 2.5 % change of the frequency.
DEFAULT_MOVE_CHANGE = 0.025


@dataclass(frozen=True)
class HistorySettings:
    """The data concurrent learning fits over (Hong et al. 2021, Sec. 3.1), and RLS's memory."""

    kind: str = knob("exponential", "History of past equations: exponential forgetting "
                     "(follows a moving roller), or a stack of points (the paper's Algorithm 1: "
                     "svmax; fifo; svmax-reset). The method (--method) may fix it.",
                     choices=STACKS)
    memory_s: float | None = knob(None, "Longest memory of the exponential history and of RLS, "
                                  "reached in a long dwell (derived: 12.5 periods of the lowest "
                                  "f1); longer averages more, but lags a drift.", unit="s",
                                  above=0.0, maximum=MAX_MEMORY_S)
    move_memory_s: float | None = knob(None, "Memory while a roller move is flagged (derived: "
                                       "a quarter period of the lowest f1; at the move's end "
                                       "the memory restarts from twice it); longer is steadier "
                                       "but lags the moving roller.", unit="s", above=0.0,
                                       maximum=60.0)
    move_change: float | None = knob(None, "Relative frequency change that counts as a move "
                                     "where none is flagged (a roller that does not jolt the "
                                     "beam): the memory then shortens as at a flagged move "
                                     "(derived: the change over 5 % of the roller's travel "
                                     "where the map is flattest; 0: off).", minimum=0.0,
                                     maximum=1.0)
    size: int = knob(30, "Stack kinds: J, the number of stored points.", minimum=1,
                     maximum=100_000)
    novelty: float = knob(0.05, "Stack kinds: eps of Algorithm 1, the relative change a point "
                          "needs to enter.", minimum=0.0)
    reset_threshold: float = knob(0.1, "svmax-reset: relative prediction error of a new point "
                                  "that counts as inconsistent with the stack.", above=0.0)
    reset_samples: int = knob(64, "svmax-reset: consecutive inconsistent points that empty "
                              "the stack (more than one: an impulse alone does not).", minimum=1)

    def __post_init__(self) -> None:
        schema.check(self, section="estimator.history", error=SettingsError)


@dataclass(frozen=True)
class MrasSettings:
    """The model-reference adaptive estimator (Hong et al. 2021, Eqs. 21-27, corrected)."""

    observer_gain: tuple[float, ...] = knob((100.0, 5.0), "L = [L1, L2] of the observer; "
                                            "A - b L^T must be Hurwitz (both > 0).", above=0.0,
                                            length=2)
    lyapunov_q: tuple[float, ...] = knob((1.0, 1.0), "Diagonal of Q in A_L^T P + P A_L + Q = 0.",
                                         above=0.0, length=2)
    learning_rate: tuple[float, ...] | None = knob(None, "Diagonal of Gamma, one per unknown "
                                                   "(default: the preset's; 1 for each with "
                                                   "'rig', the paper's 100 for stiffness and "
                                                   "1e4 for damping with 'paper').", above=0.0,
                                                   length="n_parameters")
    cl_gain: float = knob(100.0, "gamma, the weight of concurrent learning (0: off); a large "
                          "gain makes theta follow the history's least-squares fit without "
                          "lag.", minimum=0.0)

    def __post_init__(self) -> None:
        schema.check(self, section="estimator.mras", error=SettingsError)


@dataclass(frozen=True)
class EstimatorSettings:
    """Settings of the estimator (see the module notes and `estimator.presets`).

    Parameters
    ----------
    unknown
        Parameters estimated, in the order of theta: a subset of ``("stiffness", "damping")``.
        Known terms keep their nominal value (theta = 1).
    history
        The history concurrent learning fits over, and the memory of RLS.
    mras
        The observer and the adaptive law.
    initial_theta
        theta at the start, one per unknown (default 1: the nominal model).
    theta_min, theta_max
        Box theta is projected onto after every step (default: unbounded).

    Examples
    --------
    >>> s = EstimatorSettings(unknown=("stiffness",))
    >>> s.resolved(lowest_frequency_hz=25.0).history.move_memory_s
    0.01
    """

    unknown: tuple[str, ...] = knob(("stiffness",), "Parameters estimated: stiffness, and "
                                    "damping if its nominal value is known to be off.",
                                    choices=PARAMETERS)
    history: HistorySettings = group(HistorySettings, "The history concurrent learning fits "
                                     "over.")
    mras: MrasSettings = group(MrasSettings, "The paper's observer and adaptive law.")
    initial_theta: tuple[float, ...] | None = knob(None, "theta at the start, one per unknown "
                                                   "(default 1: the nominal model).",
                                                   length="n_parameters")
    theta_min: tuple[float, ...] | None = knob(None, "Lower bound of theta, one per unknown "
                                               "(default: none).", length="n_parameters",
                                               finite=False)
    theta_max: tuple[float, ...] | None = knob(None, "Upper bound of theta, one per unknown "
                                               "(default: none).", length="n_parameters",
                                               finite=False)
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        p = len(self.unknown)
        for name in ("unknown", "initial_theta", "theta_min", "theta_max"):
            value = getattr(self, name)
            if isinstance(value, list | np.ndarray):
                object.__setattr__(self, name, tuple(np.asarray(value).tolist()))
        if self.mras.learning_rate is None and p:
            rates = tuple(PAPER_LEARNING_RATE.get(n, 100.0) for n in self.unknown)
            object.__setattr__(self, "mras", replace(self.mras, learning_rate=rates))
        if self.initial_theta is None:
            object.__setattr__(self, "initial_theta", (1.0,) * p)
        if self.theta_min is None:
            object.__setattr__(self, "theta_min", (-math.inf,) * p)
        if self.theta_max is None:
            object.__setattr__(self, "theta_max", (math.inf,) * p)
        _validate(self)

    @property
    def n_parameters(self) -> int:
        """P, the number of unknowns."""
        return len(self.unknown)

    def resolved(self, lowest_frequency_hz: float,
                 move_change: float = DEFAULT_MOVE_CHANGE) -> EstimatorSettings:
        """These settings with the unset values derived from the rig.

        The memory while moving is a quarter period of the lowest first-mode frequency
        (`MOVE_MEMORY_PERIODS`): the fit follows the roller within about that; the
        longest memory is 12.5 periods (`MEMORY_PERIODS`), long against the beat of a
        component a few hertz from mode 1 and short against the ringing's decay time
        (1 / (zeta w), seconds). `move_change` (from the map, see
        `highrate.runtime.setup.move_change`) fills an unset ``move_change``.
        """
        if not (math.isfinite(lowest_frequency_hz) and lowest_frequency_hz > 0.0):
            raise SettingsError(f"estimator: lowest first-mode frequency must be > 0 Hz, got "
                                f"{lowest_frequency_hz!r}")
        h = self.history
        period = 1.0 / lowest_frequency_hz
        memory = h.memory_s if h.memory_s is not None else MEMORY_PERIODS * period
        if h.memory_s is None and memory > MAX_MEMORY_S:
            raise SettingsError(
                f"estimator: the rig's lowest first mode, {lowest_frequency_hz:.3g} Hz, gives a "
                f"derived memory of {MEMORY_PERIODS:g} periods = {memory:.3g} s, more than the "
                f"{MAX_MEMORY_S:g} s the history holds: a beam this slow is far from the rigs "
                "the estimator is for (check the rig's masses and stiffness), or set "
                "[estimator.history] memory_s")
        move = h.move_memory_s if h.move_memory_s is not None else min(
            MOVE_MEMORY_PERIODS * period, memory)
        change = h.move_change if h.move_change is not None else move_change
        return replace(self, history=replace(h, memory_s=round_significant(memory),
                                             move_memory_s=round_significant(move),
                                             move_change=round_significant(change)))

    def with_changes(self, **changes: Any) -> EstimatorSettings:
        """A copy with some settings changed (validated again)."""
        return replace(self, **changes)

    def with_history(self, **changes: Any) -> EstimatorSettings:
        """A copy with some keys of the history changed (validated again)."""
        return replace(self, history=replace(self.history, **changes))

    def with_mras(self, **changes: Any) -> EstimatorSettings:
        """A copy with some keys of the observer and adaptive law changed (validated again)."""
        return replace(self, mras=replace(self.mras, **changes))

    def to_dict(self) -> dict[str, object]:
        """The ``[estimator]`` keys and values (TOML and HDF5-attribute ready; unset keys out,
        and the bounds when they are open: TOML writes inf, JSON has none)."""
        out = schema.to_dict(self)
        for key in ("theta_min", "theta_max"):
            if not any(math.isfinite(v) for v in out[key]):
                del out[key]
        return out

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any], source: str | None = None
                     ) -> EstimatorSettings:
        """Settings from the keys of an ``[estimator]`` table (nested tables for the groups).

        Raises
        ------
        SettingsError
            An unknown key, a wrong type or a value out of range (the message names the key
            and the source).
        """
        return schema.from_mapping(cls, mapping, section="estimator", source=source,
                                   error=SettingsError)


def round_significant(value: float, digits: int = 6) -> float:
    """A derived value rounded to `digits` significant digits (what a user reads back)."""
    if value == 0.0 or not math.isfinite(value):
        return value
    return float(f"{value:.{digits}g}")


def _validate(s: EstimatorSettings) -> None:
    where = f" ({s.source})" if s.source else ""

    def fail(key: str, message: str) -> None:
        raise SettingsError(f"settings{where}: [estimator] {key} {message}")

    schema.check(s, section="estimator", source=s.source, error=SettingsError)
    if len(s.unknown) == 0:
        fail("unknown", "needs at least one parameter")
    if len(set(s.unknown)) != len(s.unknown):
        fail("unknown", f"repeats a parameter: {list(s.unknown)}")
    p = len(s.unknown)
    for key, value in (("initial_theta", s.initial_theta), ("theta_min", s.theta_min),
                       ("theta_max", s.theta_max), ("mras.learning_rate",
                                                    s.mras.learning_rate)):
        if len(value) != p:
            fail(key, f"needs {p} value(s), one per unknown {list(s.unknown)}, got {len(value)}")
    for lo, hi, t in zip(s.theta_min, s.theta_max, s.initial_theta, strict=True):
        if math.isnan(lo) or math.isnan(hi) or not lo < hi:
            fail("theta_min", f"must be below theta_max, got {list(s.theta_min)} and "
                 f"{list(s.theta_max)}")
        if not lo <= t <= hi:
            fail("initial_theta", f"{list(s.initial_theta)} lies outside "
                 f"[{list(s.theta_min)}, {list(s.theta_max)}]")
    if s.history.size < p:
        fail("history.size", f"J = {s.history.size} must be >= the number of unknowns ({p}): "
             "a stack with fewer columns than parameters can never be full rank")
    h = s.history
    if h.memory_s is not None and h.move_memory_s is not None and h.move_memory_s > h.memory_s:
        fail("history.move_memory_s", f"({h.move_memory_s:g} s) must not exceed memory_s "
             f"({h.memory_s:g} s)")


def nominal_from_mapping(mapping: Mapping[str, Any], source: str | None = None) -> ReducedModel:
    """A nominal single-DOF model from a ``[nominal]`` table (k_n_m, m_kg, c_ns_m, all required).

    Parameters
    ----------
    mapping : mapping
        The table: ``{"k_n_m": ..., "m_kg": ..., "c_ns_m": ...}`` (N/m, kg, N s/m).
    source : str or None, optional
        Where the table comes from, for the messages.

    Returns
    -------
    ReducedModel
        The model, with the table as its provenance.

    Raises
    ------
    SettingsError
        On a missing, unknown or invalid key.
    """
    where = f" ({source})" if source else ""
    required = ("k_n_m", "m_kg", "c_ns_m")
    if not isinstance(mapping, Mapping):
        raise SettingsError(f"settings{where}: [nominal] must be a table")
    for key in mapping:
        if key not in required:
            raise SettingsError(f"settings{where}: [nominal] {key!r} is not a setting "
                                f"(known: {', '.join(required)})")
    values = {}
    for key in required:
        if key not in mapping:
            raise SettingsError(f"settings{where}: [nominal] {key} is missing")
        v = mapping[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise SettingsError(f"settings{where}: [nominal] {key} must be a number, got {v!r}")
        values[key] = float(v)
    try:
        return ReducedModel(**values, provenance={"source": source or "[nominal]"})
    except ValueError as exc:
        raise SettingsError(f"settings{where}: [nominal] {exc}") from exc
