"""Timing for the bench scripts: the median of several runs, per sample (a shared machine)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable


def median_us(fn: Callable[[], object], samples: int, repeat: int) -> float:
    """Median wall time of `repeat` calls of `fn`, in microseconds per sample."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e6 * statistics.median(times) / samples
