"""Figures for reports. matplotlib is imported here only, when a figure is drawn."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | Path) -> Path:
    """Save a figure (PNG by extension) and close it."""
    path = Path(path)
    fig.savefig(path, dpi=150, bbox_inches="tight")
    _pyplot().close(fig)
    return path


def plot_position_map(position_map, path: str | Path, title: str = "") -> Path:
    """f_1(a) and df_1/da of a position map, two stacked panels sharing the position axis."""
    plt = _pyplot()
    a_mm = position_map.pin_position_m * 1e3
    fine = np.linspace(*position_map.position_range_m, 1000)
    f_fine = position_map.frequency_at(fine)
    slope = np.gradient(f_fine, fine * 1e3)  # Hz per mm
    fig, (ax1, ax2) = plt.subplots(
        2, 1, figsize=(6.4, 5.6), sharex=True, gridspec_kw={"height_ratios": [2, 1]}
    )
    ax1.plot(fine * 1e3, f_fine, color="C0", lw=1.5, label="PCHIP lookup")
    ax1.plot(
        a_mm,
        position_map.frequency_hz,
        "o",
        ms=2.5,
        color="C0",
        mfc="white",
        label=f"FE sweep ({a_mm.size} positions)",
    )
    ax1.set_ylabel("first natural frequency $f_1$ (Hz)")
    ax1.grid(True, alpha=0.3)
    ax1.legend(loc="best", fontsize=8)
    ax1.set_title(title or "Frequency versus pin position")
    ax2.plot(fine * 1e3, slope, color="C1", lw=1.5)
    ax2.set_xlabel("pin position from the clamp $a$ (mm)")
    ax2.set_ylabel("$df_1/da$ (Hz/mm)")
    ax2.grid(True, alpha=0.3)
    fig.align_ylabels()
    return save_figure(fig, path)
