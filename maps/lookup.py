"""The frequency <-> pin-position lookup table and its monotone (invertible) branch.

f_1(a) rises from the pin-free cantilever value as the pin moves away from the clamp, peaks (near
0.78 L for a bare beam; nearer the tip with a tip mass), then falls to the propped-cantilever value
at a = L. Only a strictly monotone branch can be inverted, so a map covers one such branch.
Both directions use monotone cubic (PCHIP) interpolation (Fritsch & Carlson 1980), which never
overshoots between the samples, so the inverse of a monotone table stays monotone.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from maps.errors import MapError
from reduction.model import ReducedModel

if TYPE_CHECKING:
    from scipy.interpolate import PchipInterpolator


def monotone_prefix(values: np.ndarray) -> int:
    """Length of the longest prefix of `values` that is strictly monotone (at least 1)."""
    v = np.asarray(values, dtype=float)
    if v.size < 2:
        return v.size
    steps = np.sign(np.diff(v))
    if steps[0] == 0:
        return 1
    broken = np.flatnonzero(steps != steps[0])
    return v.size if broken.size == 0 else int(broken[0]) + 1


def damping_ratio(k_n_m: np.ndarray, m_kg: np.ndarray, c_ns_m: np.ndarray) -> np.ndarray:
    """The single-DOF models' damping ratios c / (2 sqrt(k m)); NaN where any of the three is."""
    with np.errstate(invalid="ignore"):
        return np.asarray(c_ns_m, float) / (2.0 * np.sqrt(np.asarray(k_n_m, float)
                                                          * np.asarray(m_kg, float)))


@dataclass(frozen=True)
class PositionLookup:
    """Estimated positions with a flag for frequencies outside the table (clamped to its ends)."""

    position_m: np.ndarray
    in_range: np.ndarray


@dataclass(frozen=True)
class PositionMap:
    """First-mode frequency and single-DOF SEREP model versus pin position, on a monotone branch.

    Attributes
    ----------
    pin_position_m, frequency_hz, k_n_m, m_kg, c_ns_m
        Same-length arrays; positions strictly increasing, frequencies strictly monotone.
        k, m, c are NaN where the pin sits on the sensor (mode 1 has no deflection there).
    provenance
        What the map was built from (rig text, versions, time); stored as HDF5 attributes.
    """

    pin_position_m: np.ndarray
    frequency_hz: np.ndarray
    k_n_m: np.ndarray
    m_kg: np.ndarray
    c_ns_m: np.ndarray
    provenance: dict[str, str] = field(default_factory=dict, compare=False)

    def __repr__(self) -> str:
        x, f = self.pin_position_m, self.frequency_hz
        rig = self.provenance.get("rig_name", "")
        named = f", rig {rig!r}" if rig else ""
        return (f"PositionMap({x.size} positions {x[0]:.4g}-{x[-1]:.4g} m, "
                f"{min(f[0], f[-1]):.4g}-{max(f[0], f[-1]):.4g} Hz{named})")

    def __post_init__(self) -> None:
        arrays = [np.array(getattr(self, n), dtype=float) for n in _COLUMNS]  # own copies
        sizes = {a.shape for a in arrays}
        if len(sizes) != 1 or arrays[0].ndim != 1:
            raise MapError(f"map columns must be 1-D arrays of one length, got shapes {sizes}")
        if arrays[0].size < 2:
            raise MapError("a map needs at least 2 pin positions")
        for name, a in zip(_COLUMNS, arrays, strict=True):
            # k, m, c do not exist where the pin sits on the sensor (NaN there); f and a always do.
            finite = np.isfinite(a) if name in ("pin_position_m", "frequency_hz") else ~np.isinf(a)
            if not np.all(finite):
                raise MapError(f"map column '{name}' has non-finite values")
            a.flags.writeable = False  # the cached inverse must not go stale
            object.__setattr__(self, name, a)
        if np.any(np.diff(self.pin_position_m) <= 0):
            raise MapError("map pin positions must be strictly increasing")
        if np.any(self.frequency_hz <= 0.0):
            raise MapError("map column 'frequency_hz' must be positive")
        for name in ("k_n_m", "m_kg"):
            values = getattr(self, name)
            if np.any(values[np.isfinite(values)] <= 0.0):
                raise MapError(f"map column '{name}' must be positive where it is defined")
        if np.any(self.c_ns_m[np.isfinite(self.c_ns_m)] < 0.0):
            raise MapError("map column 'c_ns_m' must not be negative")
        zeta = damping_ratio(self.k_n_m, self.m_kg, self.c_ns_m)
        if np.count_nonzero(np.isfinite(zeta)) < 2:
            raise MapError("map columns 'k_n_m', 'm_kg', 'c_ns_m' must be defined at two pin "
                           "positions at least (NaN only where the pin sits on the sensor)")
        if np.nanmax(zeta) >= 1.0:
            raise MapError(f"map damping ratio c / (2 sqrt(k m)) reaches {np.nanmax(zeta):.3g}: "
                           "a first mode that rings has one below 1")
        n = monotone_prefix(self.frequency_hz)
        if n < self.frequency_hz.size:
            raise MapError(
                "f1 is not monotone over the map's range: it turns at "
                f"a = {self.pin_position_m[n - 1]:.4f} m ({self.frequency_hz[n - 1]:.3f} Hz), so "
                "frequency cannot be mapped back to one position; end the range there"
            )

    @property
    def increasing(self) -> bool:
        """True when frequency rises with pin position on this branch."""
        return bool(self.frequency_hz[-1] > self.frequency_hz[0])

    @property
    def frequency_range_hz(self) -> tuple[float, float]:
        """Lowest and highest first-mode frequency of the map (Hz)."""
        return float(self.frequency_hz.min()), float(self.frequency_hz.max())

    @property
    def position_range_m(self) -> tuple[float, float]:
        """First and last pin position of the map (m)."""
        return float(self.pin_position_m[0]), float(self.pin_position_m[-1])

    def frequency_at(self, position_m: np.ndarray | float) -> np.ndarray:
        """f_1 at pin positions (PCHIP); NaN outside the map's positions.

        Never clamped: on a map of 0.05-0.20 m, 0.3 m has no frequency from the map (the end's
        31 Hz where the beam has 53 Hz would be a wrong number with nothing to say so).
        """
        a = np.asarray(position_m, dtype=float)
        lo, hi = self.position_range_m
        inside = (a >= lo) & (a <= hi)
        return np.where(inside, self._forward(np.clip(a, lo, hi)), np.nan)

    @cached_property
    def _forward(self) -> PchipInterpolator:
        from scipy.interpolate import PchipInterpolator  # on first use: scipy.interpolate

        return PchipInterpolator(self.pin_position_m, self.frequency_hz)

    def position_at(self, frequency_hz: np.ndarray | float) -> PositionLookup:
        """Pin position for given first-mode frequencies (PCHIP on the inverse table).

        Frequencies outside the map's range map to the nearest end and are flagged
        (``in_range`` False), never extrapolated; NaN frequencies give NaN positions.
        """
        f = np.asarray(frequency_hz, dtype=float)
        lo, hi = self.frequency_range_hz
        in_range = (f >= lo) & (f <= hi)
        position = self._inverse(np.clip(f, lo, hi))
        return PositionLookup(
            position_m=np.where(np.isfinite(f), position, np.nan), in_range=in_range
        )

    def position_at_scalar(self, frequency_hz: float) -> tuple[float, bool]:
        """`position_at` for one frequency, in about 1 us: (position, in range).

        The same piecewise cubic as `position_at` (its coefficients, evaluated in Horner form);
        for a per-sample real-time loop, where a NumPy call per sample costs more than the work.
        """
        f = float(frequency_hz)
        if not math.isfinite(f):  # as position_at: no position for a non-finite frequency
            return math.nan, False
        knots, coefficients = self._inverse_pieces
        lo, hi = knots[0], knots[-1]
        inside = lo <= f <= hi
        f = min(max(f, lo), hi)
        i = min(max(bisect.bisect_right(knots, f) - 1, 0), len(knots) - 2)
        c3, c2, c1, c0 = coefficients[i]
        d = f - knots[i]
        return ((c3 * d + c2) * d + c1) * d + c0, inside

    @cached_property
    def _inverse(self) -> PchipInterpolator:
        from scipy.interpolate import PchipInterpolator

        # Built once per map (about 0.2 ms), not on every lookup.
        order = slice(None) if self.increasing else slice(None, None, -1)
        return PchipInterpolator(self.frequency_hz[order], self.pin_position_m[order])

    @cached_property
    def _inverse_pieces(self) -> tuple[list[float], list[tuple[float, float, float, float]]]:
        pp = self._inverse
        return pp.x.tolist(), [tuple(col) for col in pp.c.T.tolist()]

    def inverse_pieces(self) -> tuple[np.ndarray, np.ndarray]:
        """The inverse lookup as plain arrays, for compiled code.

        Returns
        -------
        (knots, coefficients)
            Frequency knots, ascending (n), and per interval i the coefficients (c3, c2, c1, c0)
            of the cubic in (f - knots[i]) that gives the position ((n - 1) x 4): the same
            pieces as `position_at`.
        """
        pp = self._inverse
        return np.array(pp.x, dtype=float), np.ascontiguousarray(pp.c.T, dtype=float)

    def model_at(self, position_m: float) -> ReducedModel:
        """Single-DOF model at a pin position, interpolated between the map's knots.

        k, m and c themselves grow without bound as the pin nears the sensor (m = 1 / phi_s^2
        with phi_s the mass-normalised mode at the sensor, which the pin holds at zero), and
        PCHIP through them is 18 % off in the knot interval next to the sensor. So the
        interpolated quantities are the smooth ones: w^2 = k / m, ``|phi_s| = 1 / sqrt(m)`` (which
        goes to zero linearly) and c / m (= 2 zeta w); then ``m = 1 / |phi_s|^2``, k = w^2 m,
        c = (c / m) m.

        Raises
        ------
        MapError
            The position is too close to the sensor for a single-DOF model (the pin on it).
        """
        a = float(np.clip(position_m, *self.position_range_m))
        ok = np.isfinite(self.m_kg)
        nearest = np.argmin(np.abs(self.pin_position_m - a))
        if not ok[nearest]:
            raise MapError(f"no single-DOF model with the pin at {a} m: it is on the sensor")
        from scipy.interpolate import PchipInterpolator

        knots = self.pin_position_m[ok]
        w2, phi, c_per_m = (
            float(PchipInterpolator(knots, col)(a))
            for col in (self.k_n_m[ok] / self.m_kg[ok], 1.0 / np.sqrt(self.m_kg[ok]),
                        self.c_ns_m[ok] / self.m_kg[ok])
        )
        m = 1.0 / phi**2
        return self.model_of(w2 * m, m, c_per_m * m, a)

    def model_of(self, k_n_m: float, m_kg: float, c_ns_m: float,
                 pin_position_m: float) -> ReducedModel:
        """The single-DOF model (k, m, c) with the pin at `pin_position_m`, with this map's
        sensor position and provenance (what `model_at` returns for the values it
        interpolates)."""
        sensor = self.provenance.get("sensor_position_m")
        return ReducedModel(
            k_n_m=k_n_m,
            m_kg=m_kg,
            c_ns_m=c_ns_m,
            sensor_position_m=float(sensor) if sensor not in (None, "") else None,
            pin_position_m=pin_position_m,
            provenance={
                "source": "position map",
                **{k: v for k, v in self.provenance.items() if k != "rig_toml"},
            },
        )


_COLUMNS = ("pin_position_m", "frequency_hz", "k_n_m", "m_kg", "c_ns_m")
