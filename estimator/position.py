"""From the estimator's output to the roller's position: frequency -> position, convergence flag.

Both are causal: sample n uses the estimates of samples 0..n only.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import maximum_filter1d, minimum_filter1d

from maps.lookup import PositionLookup, PositionMap


def position_from_frequency(position_map: PositionMap, frequency_hz: np.ndarray) -> PositionLookup:
    """Roller position for each estimated first-mode frequency (PCHIP on the map's branch).

    Frequencies outside the map are clamped to its ends and flagged (``in_range`` False).
    """
    return position_map.position_at(frequency_hz)


def convergence_flag(
    frequency_hz: np.ndarray, fs_hz: float, window_s: float = 0.05, tolerance: float = 0.01
) -> np.ndarray:
    """True where the estimate has stayed within +-tolerance of its current value for window_s.

    Sample n looks at samples n - w + 1 .. n only (w = window_s fs), so the flag is causal; the
    first w - 1 samples and non-finite estimates are never flagged.
    """
    f = np.asarray(frequency_hz, dtype=float)
    w = max(1, int(round(window_s * fs_hz)))
    finite = np.isfinite(f)
    # `origin` moves the window to end at the current sample.
    high = maximum_filter1d(
        np.where(finite, f, np.inf), size=w, origin=(w - 1) // 2, mode="nearest"
    )
    low = minimum_filter1d(
        np.where(finite, f, -np.inf), size=w, origin=(w - 1) // 2, mode="nearest"
    )
    flag = (high - low) <= tolerance * np.abs(f)
    flag[: w - 1] = False
    return flag & finite
