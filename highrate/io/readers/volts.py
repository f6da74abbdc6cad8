"""Volts -> SI: the rig's ``[instrumentation]`` numbers applied to a recording's channels.

The helpers take plain floats, not a rig object, so that the readers do not depend on how rigs
are parsed.
"""

from __future__ import annotations

import numpy as np

from highrate.errors import UserError


def acceleration_from_volts(volts: np.ndarray, accelerometer_v_per_m_s2: float) -> np.ndarray:
    """Acceleration in m/s^2 from accelerometer volts; sensitivity in V per m/s^2.

    DROPBEAR's accelerometers are conditioned to 2 V/g, i.e. ``2 / 9.80665 = 0.20394`` V per m/s^2.
    """
    if not np.isfinite(accelerometer_v_per_m_s2) or accelerometer_v_per_m_s2 == 0:
        raise UserError(
            f"accelerometer_v_per_m_s2 must be a non-zero number, got {accelerometer_v_per_m_s2!r}"
        )
    return np.asarray(volts, dtype=float) / accelerometer_v_per_m_s2


def position_from_volts(
    volts: np.ndarray, position_m_per_v: float, position_offset_m: float = 0.0
) -> np.ndarray:
    """Roller position in metres from transducer volts: ``offset + scale * volts``."""
    if not np.isfinite(position_m_per_v) or position_m_per_v == 0:
        raise UserError(f"position_m_per_v must be a non-zero number, got {position_m_per_v!r}")
    if not np.isfinite(position_offset_m):
        raise UserError(f"position_offset_m must be a number, got {position_offset_m!r}")
    return position_offset_m + position_m_per_v * np.asarray(volts, dtype=float)
