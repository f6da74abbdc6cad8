"""Estimator settings: frozen dataclasses and their validation from a TOML-like mapping.

The contract (``docs/estimator.md``, ``architecture.md``) is a ``[nominal]`` section (optional) and
an ``[estimator]`` section::

    [nominal]
    k_n_m = 500.0
    m_kg = 1.0
    c_ns_m = 1.0
    [estimator]
    unknown = ["stiffness", "damping"]
    observer_gain = [100.0, 5.0]
    ...

Every problem is a `SettingsError` naming the key (and the file when there is one).
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from estimator.errors import SettingsError
from reduction.model import ReducedModel

#: Parameters that can be estimated; each multiplies one term of the reduced model.
PARAMETERS = ("stiffness", "damping")
#: History stacks (see `estimator.stacks`): ``svmax`` is the paper's Algorithm 1 (corrected),
#: ``fifo`` replaces the oldest stored point by each new novel point, so it forgets;
#: ``svmax-reset`` is ``svmax`` emptied when new data stop fitting the stored data;
#: ``exponential`` keeps no columns, only G and c with exponential forgetting (memory_s).
STACKS = ("svmax", "fifo", "svmax-reset", "exponential")
#: The stack used when the settings do not name one: it tracks parameters that change back
#: (Section 4.2), which the paper's singular-value maximising stack cannot.
DEFAULT_STACK = "fifo"
# Default learning rate per parameter (the paper's Section 4.2 values).
_DEFAULT_RATE = {"stiffness": 100.0, "damping": 1.0e4}


def _where(source: str | None) -> str:
    return f" ({source})" if source else ""


@dataclass(frozen=True)
class EstimatorSettings:
    """Settings of the MRAS + concurrent-learning estimator (Hong et al. 2021, Sec. 3).

    Parameters
    ----------
    unknown
        Parameters estimated, in the order of theta: a subset of ``("stiffness", "damping")``.
        Known terms keep their nominal value (theta = 1).
    observer_gain
        L = [L1, L2]; A - b L^T must be Hurwitz (both entries > 0).
    lyapunov_q
        Diagonal of Q (> 0) in A_L^T P + P A_L + Q = 0.
    learning_rate
        Diagonal of Gamma, one entry per unknown (> 0).
    cl_gain
        gamma, the weight of the concurrent-learning term (>= 0; 0 switches CL off).
    stack
        History stack kind, one of `STACKS`.
    stack_size
        J, the number of stored points (>= number of unknowns).
    novelty
        eps of Algorithm 1: a point enters only if ||sigma - sigma_p|| / ||sigma|| >= eps,
        with sigma_p the last stored point (or if it raises the stack's rank).
    initial_theta
        theta at the start, one per unknown (1 = the nominal model).
    theta_min, theta_max
        Box theta is projected onto after every step (may be infinite).
    rls_forgetting
        Exponential forgetting factor lambda of the RLS baseline, 0 < lambda <= 1 (per sample).
    rls_memory_s
        The RLS memory as a time T instead (> 0): lambda = exp(-dt / T), so that the baseline
        keeps its memory at any sample rate. When given, ``rls_forgetting`` is not used.
    rls_initial_covariance
        Initial covariance of the RLS baseline (times the identity), > 0.
    reset_threshold
        ``svmax-reset`` only: prediction error of a new point by the stack's own
        least-squares fit, relative to the RMS of the stored targets, above which the point is
        inconsistent with the stored data (> 0).
    reset_samples
        ``svmax-reset`` only: that many consecutive inconsistent samples empty the stack (>= 1;
        more than one, so that the single sample of an impulse does not).
    memory_s
        ``exponential`` only: time constant T (s) of the exponentially forgetting history,
        lambda = exp(-dt / T) per sample (> 0). With ``dwell_average`` also the time after a
        move before estimates enter the dwell average (whatever the stack).
    dwell_average
        Average the frequency estimate over the second half of the time since the last move
        (`estimator.averaging`): removes the beat of unmodelled components within a dwell.
        Applied by the pipeline to the frequency output, after the estimator.
    dwell_average_max_s
        Longest dwell-averaging window (s, 0 < T <= 60): bounds the lag for a drift within a
        dwell (half of it on a steady drift, once a dwell is twice this old).
    """

    unknown: tuple[str, ...] = ("stiffness", "damping")
    observer_gain: tuple[float, float] = (100.0, 5.0)
    lyapunov_q: tuple[float, float] = (1.0, 1.0)
    learning_rate: tuple[float, ...] | None = None
    cl_gain: float = 0.5
    stack: str = DEFAULT_STACK
    stack_size: int = 30
    novelty: float = 0.05
    initial_theta: tuple[float, ...] | None = None
    theta_min: tuple[float, ...] | None = None
    theta_max: tuple[float, ...] | None = None
    rls_forgetting: float = 0.999
    rls_memory_s: float | None = None
    rls_initial_covariance: float = 100.0
    reset_threshold: float = 0.1
    reset_samples: int = 64
    memory_s: float = 0.067
    dwell_average: bool = False
    dwell_average_max_s: float = 0.5
    source: str | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        # Per-unknown defaults are filled in here so that the frozen object is always complete.
        p = len(self.unknown)
        if self.learning_rate is None:
            rates = tuple(_DEFAULT_RATE.get(name, 100.0) for name in self.unknown)
            object.__setattr__(self, "learning_rate", rates)
        if self.initial_theta is None:
            object.__setattr__(self, "initial_theta", (1.0,) * p)
        if self.theta_min is None:
            object.__setattr__(self, "theta_min", (-math.inf,) * p)
        if self.theta_max is None:
            object.__setattr__(self, "theta_max", (math.inf,) * p)
        for name in ("observer_gain", "lyapunov_q", "learning_rate", "initial_theta",
                     "theta_min", "theta_max", "unknown"):
            value = getattr(self, name)
            if isinstance(value, list | np.ndarray):
                object.__setattr__(self, name, tuple(value.tolist() if isinstance(
                    value, np.ndarray) else value))
        _validate(self)

    @property
    def n_parameters(self) -> int:
        """P, the number of unknowns."""
        return len(self.unknown)

    def rls_lambda(self, dt: float) -> float:
        """The RLS forgetting factor per sample at time step dt (from rls_memory_s if given)."""
        if self.rls_memory_s is None:
            return self.rls_forgetting
        return math.exp(-dt / self.rls_memory_s)

    def with_changes(self, **changes: Any) -> EstimatorSettings:
        """A copy with some settings changed (validated again)."""
        return replace(self, **changes)

    def to_dict(self) -> dict[str, object]:
        """The ``[estimator]`` keys and values (JSON/TOML/HDF5-attribute ready; unset keys out)."""
        out: dict[str, object] = {}
        for f in fields(self):
            if f.name == "source":
                continue
            value = getattr(self, f.name)
            if value is None:  # TOML has no null: an unset optional key is simply absent
                continue
            if f.name == "rls_forgetting" and self.rls_memory_s is not None:
                continue  # not in effect: the memory in seconds sets lambda
            out[f.name] = list(value) if isinstance(value, tuple) else value
        return out

    @classmethod
    def from_mapping(
        cls,
        mapping: Mapping[str, Any],
        source: str | None = None,
        ignore_keys: Collection[str] = (),
    ) -> EstimatorSettings:
        """Settings from the keys of an ``[estimator]`` section.

        Parameters
        ----------
        mapping
            The section's keys and values. ``unknown`` is required; all others have defaults.
        source
            Where the mapping came from (a file name), quoted in error messages.
        ignore_keys
            Keys that belong to someone else in the same section (signal conditioning) and
            are therefore not reported as unknown.

        Raises
        ------
        SettingsError
            On unknown or missing keys, wrong types or invalid values; the message names the key.
        """
        where = _where(source)
        if not isinstance(mapping, Mapping):
            raise SettingsError(f"estimator settings{where}: [estimator] must be a table")
        known = {f.name for f in fields(cls)} - {"source"}
        for key in mapping:
            if key not in known and key not in ignore_keys:
                raise SettingsError(
                    f"estimator settings{where}: unknown key [estimator] {key!r} "
                    f"(known: {', '.join(sorted(known))})"
                )
        if "unknown" not in mapping:
            raise SettingsError(
                f"estimator settings{where}: missing key [estimator] 'unknown' "
                f"(e.g. unknown = [\"stiffness\", \"damping\"])"
            )
        kwargs: dict[str, Any] = {}
        for key, value in mapping.items():
            if key in known:
                kwargs[key] = _convert(key, value, where)
        try:
            return cls(**kwargs, source=source)
        except SettingsError:
            raise
        except (TypeError, ValueError) as exc:  # pragma: no cover - defensive
            raise SettingsError(f"estimator settings{where}: {exc}") from exc


def _convert(key: str, value: Any, where: str) -> Any:
    """Type-check one value of the ``[estimator]`` section (ranges are checked in `_validate`)."""
    def bad(expected: str) -> SettingsError:
        return SettingsError(
            f"estimator settings{where}: [estimator] {key} must be {expected}, got {value!r}"
        )

    def number(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise bad("a number" if not isinstance(value, list) else "a list of numbers")
        return float(v)

    if key == "unknown":
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list | tuple) or not all(isinstance(v, str) for v in value):
            raise bad("a list of parameter names")
        return tuple(value)
    if key == "stack":
        if not isinstance(value, str):
            raise bad("a string")
        return value
    if key == "dwell_average":
        if not isinstance(value, bool):
            raise bad("true or false")
        return value
    if key in ("stack_size", "reset_samples"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad("an integer")
        return value
    if key == "rls_memory_s":
        return number(value)
    if key in ("cl_gain", "novelty", "rls_forgetting", "rls_initial_covariance",
               "reset_threshold", "memory_s", "dwell_average_max_s"):
        return number(value)
    # Vector keys: accept a scalar for a one-parameter vector.
    if isinstance(value, int | float) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, list | tuple):
        raise bad("a list of numbers")
    return tuple(number(v) for v in value)


def _validate(s: EstimatorSettings) -> None:
    where = _where(s.source)

    def fail(key: str, message: str) -> None:
        raise SettingsError(f"estimator settings{where}: [estimator] {key}: {message}")

    if len(s.unknown) == 0:
        fail("unknown", "at least one parameter is needed")
    for name in s.unknown:
        if name not in PARAMETERS:
            fail("unknown", f"{name!r} is not one of {list(PARAMETERS)}")
    if len(set(s.unknown)) != len(s.unknown):
        fail("unknown", f"repeated parameter in {list(s.unknown)}")
    p = len(s.unknown)
    for key, length, per in (("observer_gain", 2, "state"), ("lyapunov_q", 2, "state"),
                             ("learning_rate", p, "unknown"), ("initial_theta", p, "unknown"),
                             ("theta_min", p, "unknown"), ("theta_max", p, "unknown")):
        value = getattr(s, key)
        if len(value) != length:
            fail(key, f"needs {length} value(s), one per {per}, got {len(value)}")
    for key in ("lyapunov_q", "learning_rate"):
        for v in getattr(s, key):
            if not (math.isfinite(v) and v > 0.0):
                fail(key, f"every entry must be finite and > 0, got {list(getattr(s, key))}")
    # A_L = A - b L^T must be Hurwitz for P (Eq. 25) to exist. With A = [[0, 1], [0, 0]] that
    # means L1 > 0 and L2 > 0; the eigenvalue test states the reason in the paper's terms.
    from estimator.observer import observer_matrix

    if not all(math.isfinite(v) for v in s.observer_gain):
        fail("observer_gain", f"entries must be finite, got {list(s.observer_gain)}")
    eig = np.linalg.eigvals(observer_matrix(s.observer_gain))
    if not np.all(eig.real < 0.0):
        fail("observer_gain", f"A - b L^T is not Hurwitz for L = {list(s.observer_gain)} "
             f"(eigenvalues {np.round(eig, 6).tolist()}); both entries must be > 0")
    if not (math.isfinite(s.cl_gain) and s.cl_gain >= 0.0):
        fail("cl_gain", f"must be finite and >= 0 (0 switches CL off), got {s.cl_gain!r}")
    if s.stack not in STACKS:
        fail("stack", f"{s.stack!r} is not one of {list(STACKS)}")
    if s.stack_size < p:
        fail("stack_size", f"J = {s.stack_size} must be >= the number of unknowns ({p}): "
             "a stack with fewer columns than parameters can never be full rank")
    if s.stack_size > 100_000:
        fail("stack_size", f"J = {s.stack_size} is unreasonably large (max 100000)")
    if not (math.isfinite(s.novelty) and s.novelty >= 0.0):
        fail("novelty", f"must be finite and >= 0, got {s.novelty!r}")
    for v in s.initial_theta:
        if not math.isfinite(v):
            fail("initial_theta", f"must be finite, got {list(s.initial_theta)}")
    for lo, hi, t in zip(s.theta_min, s.theta_max, s.initial_theta, strict=True):
        if math.isnan(lo) or math.isnan(hi) or not lo < hi:
            fail("theta_min", f"need theta_min < theta_max, got {list(s.theta_min)} and "
                 f"{list(s.theta_max)}")
        if not lo <= t <= hi:
            fail("initial_theta", f"{list(s.initial_theta)} lies outside the box "
                 f"[{list(s.theta_min)}, {list(s.theta_max)}]")
    if not (0.0 < s.rls_forgetting <= 1.0):
        fail("rls_forgetting", f"must be in (0, 1], got {s.rls_forgetting!r}")
    if s.rls_memory_s is not None and not (math.isfinite(s.rls_memory_s)
                                           and s.rls_memory_s > 0.0):
        fail("rls_memory_s", f"must be finite and > 0, got {s.rls_memory_s!r}")
    if not (math.isfinite(s.rls_initial_covariance) and s.rls_initial_covariance > 0.0):
        fail("rls_initial_covariance", f"must be finite and > 0, got {s.rls_initial_covariance!r}")
    if not (math.isfinite(s.reset_threshold) and s.reset_threshold > 0.0):
        fail("reset_threshold", f"must be finite and > 0, got {s.reset_threshold!r}")
    if s.reset_samples < 1:
        fail("reset_samples", f"must be >= 1, got {s.reset_samples!r}")
    if not (math.isfinite(s.memory_s) and s.memory_s > 0.0):
        fail("memory_s", f"must be finite and > 0, got {s.memory_s!r}")
    if not (math.isfinite(s.dwell_average_max_s) and 0.0 < s.dwell_average_max_s <= 60.0):
        fail("dwell_average_max_s", f"must be > 0 and <= 60 s (a ring buffer of that many "
             f"seconds of estimates), got {s.dwell_average_max_s!r}")


def nominal_from_mapping(mapping: Mapping[str, Any], source: str | None = None) -> ReducedModel:
    """A nominal single-DOF model from a ``[nominal]`` section (k_n_m, m_kg, c_ns_m, all required).

    Raises
    ------
    SettingsError
        On a missing, unknown or invalid key.
    """
    where = _where(source)
    required = ("k_n_m", "m_kg", "c_ns_m")
    if not isinstance(mapping, Mapping):
        raise SettingsError(f"estimator settings{where}: [nominal] must be a table")
    for key in mapping:
        if key not in required:
            raise SettingsError(f"estimator settings{where}: unknown key [nominal] {key!r} "
                                f"(known: {', '.join(required)})")
    values = {}
    for key in required:
        if key not in mapping:
            raise SettingsError(f"estimator settings{where}: missing key [nominal] {key!r}")
        v = mapping[key]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise SettingsError(f"estimator settings{where}: [nominal] {key} must be a number, "
                                f"got {v!r}")
        values[key] = float(v)

    try:
        return ReducedModel(**values, provenance={"source": source or "[nominal]"})
    except ValueError as exc:
        raise SettingsError(f"estimator settings{where}: [nominal] {exc}") from exc


@dataclass(frozen=True)
class EstimatorConfig:
    """What a settings document holds: the estimator settings and, optionally, a nominal model."""

    settings: EstimatorSettings
    nominal: ReducedModel | None = None


def config_from_mapping(
    document: Mapping[str, Any],
    source: str | None = None,
    ignore_keys: Collection[str] = (),
) -> EstimatorConfig:
    """Read ``[nominal]`` (optional) and ``[estimator]`` from a parsed TOML document.

    Other top-level tables (``[beam]``, ``[conditioning]``...) belong to other readers and are
    left alone. A document without ``[estimator]`` gives the default settings.
    """
    nominal = None
    if "nominal" in document:
        nominal = nominal_from_mapping(document["nominal"], source)
    if "estimator" in document:
        settings = EstimatorSettings.from_mapping(document["estimator"], source, ignore_keys)
    else:
        settings = EstimatorSettings(source=source)
    # Caught here too (the estimator raises it again when it builds the regression) so that the
    # message names the file; only when this document itself names the unknowns, since other
    # layers (a rig) may still set them.
    names_unknown = isinstance(document.get("estimator"), Mapping) and (
        "unknown" in document["estimator"]
    )
    if nominal is not None and names_unknown:
        from estimator.regression import DAMPING_NEEDS_C0, damping_is_estimable

        if not damping_is_estimable(nominal, settings.unknown):
            raise SettingsError(f"estimator settings{_where(source)}: {DAMPING_NEEDS_C0}")
    return EstimatorConfig(settings=settings, nominal=nominal)


def load_config(path: str | Path, ignore_keys: Collection[str] = ()) -> EstimatorConfig:
    """Read an estimator settings file (TOML); errors name the file and key."""
    import tomllib

    path = Path(path)
    try:
        with path.open("rb") as fh:
            document = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise SettingsError(f"estimator settings ({path}): not valid TOML: {exc}") from exc
    return config_from_mapping(document, str(path), ignore_keys)
