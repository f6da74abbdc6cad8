"""The reduced single-DOF model: the contract between `reduction`, `maps` and `estimator`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class ReducedModel:
    """Single-DOF model ``m x'' + c x' + k x = r`` at the sensor's translational DOF.

    Parameters
    ----------
    k_n_m, m_kg, c_ns_m
        Reduced stiffness (N/m), mass (kg) and damping (N s/m).
    sensor_position_m
        Position of the master DOF (the accelerometer), from the clamp, in metres.
        ``None`` when the model was given directly rather than reduced from a beam.
    pin_position_m
        Pin (roller) position the model was reduced at, or ``None`` for no pin.
    provenance
        Free-form description of where the numbers come from (rig name, mesh, modes used...).
    """

    k_n_m: float
    m_kg: float
    c_ns_m: float
    sensor_position_m: float | None = None
    pin_position_m: float | None = None
    provenance: dict[str, object] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        for name in ("k_n_m", "m_kg"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"reduced model: {name} must be finite and > 0, got {value!r}")
        if not (math.isfinite(self.c_ns_m) and self.c_ns_m >= 0.0):
            raise ValueError(f"reduced model: c_ns_m must be finite and >= 0, got {self.c_ns_m!r}")

    @property
    def omega_rad_s(self) -> float:
        """Undamped natural circular frequency sqrt(k/m) in rad/s."""
        return math.sqrt(self.k_n_m / self.m_kg)

    @property
    def frequency_hz(self) -> float:
        """Undamped natural frequency sqrt(k/m) / (2 pi) in Hz."""
        return self.omega_rad_s / (2.0 * math.pi)

    @property
    def damping_ratio(self) -> float:
        """Viscous damping ratio c / (2 sqrt(k m))."""
        return self.c_ns_m / (2.0 * math.sqrt(self.k_n_m * self.m_kg))

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dictionary (the `highrate reduce --json` contract)."""
        return {
            "k_n_m": self.k_n_m,
            "m_kg": self.m_kg,
            "c_ns_m": self.c_ns_m,
            "frequency_hz": self.frequency_hz,
            "damping_ratio": self.damping_ratio,
            "sensor_position_m": self.sensor_position_m,
            "pin_position_m": self.pin_position_m,
            "provenance": dict(self.provenance),
        }
