"""Figures for reports. matplotlib is imported here only, when a figure is drawn."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:  # annotations only: importing these here would pull in matplotlib's users
    from matplotlib.figure import Figure

    from highrate.runtime.traces import PlotTraces
    from maps import PositionMap


class PlottedRun(Protocol):
    """What `plot_estimate` draws of a run (`highrate.runtime.result.EstimateResult` is one)."""

    fs_hz: float
    samples: int
    has_position: bool
    frequency_range_hz: tuple[float, float] | None
    dwells: Sequence[Any]
    references_hz: np.ndarray | None
    split_references: tuple[bool, ...]
    traces: PlotTraces | None
    outputs: Any
    true_position_m: np.ndarray | None


def new_figure(**kwargs: Any) -> Figure:
    """A matplotlib Figure that draws off-screen, without pyplot's global state or backend switch.

    Safe to call from a notebook or a GUI program: nothing is registered with pyplot.
    """
    from matplotlib.figure import Figure

    return Figure(**kwargs)


def save_figure(fig: Figure, path: str | Path, atomic: bool = True,
                image_format: str | None = None) -> Path:
    """Save a figure (format by extension, PNG at 150 dpi), complete or not at all.

    ``atomic`` (default): written to a temporary file beside `path` and renamed into place,
    so a full disk leaves no truncated figure; False: `path` is itself a staged temporary
    file of the caller's, and `image_format` (the final name's extension) gives the format.

    Raises
    ------
    highrate_common.files.OutputError
        Naming the path and the reason (a full disk, no permission).
    """
    from highrate_common.files import write_atomically

    path = Path(path)
    fmt = (image_format or path.suffix).lower().lstrip(".") or None

    def write(target: str | Path) -> None:
        fig.savefig(target, format=fmt, dpi=150, bbox_inches="tight")

    if not atomic:
        write(path)
        return path
    return write_atomically(path, write)


def plot_position_map(position_map: PositionMap, path: str | Path, title: str = "") -> Path:
    """f_1(a) and df_1/da of a position map, two stacked panels sharing the position axis."""
    a_mm = position_map.pin_position_m * 1e3
    fine = np.linspace(*position_map.position_range_m, 1000)
    f_fine = position_map.frequency_at(fine)
    slope = np.gradient(f_fine, fine * 1e3)  # Hz per mm
    fig = new_figure(figsize=(6.4, 5.6))
    (ax1, ax2) = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    ax1.plot(
        a_mm,
        position_map.frequency_hz,
        "o",
        ms=3.5,
        color="0.55",
        mfc="white",
        label=f"FE sweep ({a_mm.size} positions)",
        zorder=2,
    )
    ax1.plot(fine * 1e3, f_fine, color="C0", lw=1.2, label="PCHIP lookup", zorder=3)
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


def plot_estimate(path: str | Path, result: PlottedRun, title: str = "",
                  atomic: bool = True, image_format: str | None = None) -> Path:
    """The estimated frequency against the dwell references, and the estimated position against
    the measured one, over time, each with its 2-sigma band.

    Long traces are drawn as their min/max envelopes (`highrate.runtime.traces`), gathered as
    the run went. Estimates outside the frequency axis (which always shows the map's range) are
    counted in a note; positions outside the map are drawn in grey; a dwell reference whose
    spectrum has two peaks is drawn dashed, in red.
    """
    traces = result.traces
    if traces is None:
        traces = _traces_of(result)
    fs = result.fs_hz
    has_position = result.has_position
    fig = new_figure(figsize=(9.0, 6.0 if has_position else 3.6))
    axes = fig.subplots(2 if has_position else 1, 1, sharex=True, squeeze=False)
    ax = axes[0, 0]
    ax.fill_between(*traces.frequency_band.points(fs), color="C0", alpha=0.18, lw=0,
                    label="2-sigma band")
    t_f, f = traces.frequency.points(fs)
    ax.plot(t_f, f, color="C0", lw=1.4, label="online estimate")
    ax.plot(*traces.frequency_raw.points(fs), color="C1", lw=0.7, alpha=0.9, zorder=2.5,
            label="estimator, sample by sample")
    if result.dwells and result.references_hz is not None:
        split = result.split_references or (False,) * len(result.dwells)
        labelled: set[bool] = set()
        for d, ref, two in zip(result.dwells, result.references_hz, split, strict=True):
            label = None
            if two not in labelled:
                labelled.add(two)
                label = ("dwell reference with two spectral peaks (uncertain)" if two
                         else "dwell reference (offline FFT)")
            ax.hlines(ref, d.start_s, d.stop_s, color="C3" if two else "k", lw=1.6,
                      linestyles="--" if two else "-", label=label)
    finite = f[np.isfinite(f)]
    if finite.size:
        lo, hi = np.percentile(finite, [1, 99])
        if result.frequency_range_hz is not None:  # what the pin can give: always in view
            f_lo, f_hi = result.frequency_range_hz
            lo, hi = min(lo, f_lo), max(hi, f_hi)
        pad = 0.15 * (hi - lo) + 0.5
        ax.set_ylim(lo - pad, hi + pad)
        outside = np.mean((finite < lo - pad) | (finite > hi + pad))
        if outside >= 0.001:
            ax.text(0.01, 0.02, f"{100 * outside:.1f} % of the estimates lie outside this axis",
                    transform=ax.transAxes, fontsize=7, color="0.4")
    ax.set_ylabel("first-mode frequency (Hz)")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title(title or "Online estimate", fontsize=10)
    if has_position:
        ax2 = axes[1, 0]
        ax2.fill_between(*traces.position_band.points(fs), color="C0", alpha=0.18, lw=0,
                         label="2-sigma band")
        t_x, x_mm = traces.position_inside.points(fs)
        ax2.plot(t_x, x_mm, color="C0", lw=0.9, label="estimated")
        if traces.outside_samples:
            ax2.plot(*traces.position_outside.points(fs), color="0.6", lw=0.9,
                     label="estimate outside the map (its end)")
        if traces.has_truth:
            ax2.plot(*traces.true_position.points(fs), color="k", lw=1.0, label="measured")
        _, x_out = traces.position_outside.points(fs)
        finite_x = np.concatenate([x_mm[np.isfinite(x_mm)], x_out[np.isfinite(x_out)]])
        if finite_x.size:
            lo, hi = np.percentile(finite_x, [0.5, 99.5])
            pad = 0.1 * (hi - lo) + 2.0
            ax2.set_ylim(lo - pad, hi + pad)
        ax2.set_ylabel("roller position (mm)")
        ax2.grid(True, alpha=0.3)
        ax2.legend(loc="upper right", fontsize=7)
    axes[-1, 0].set_xlabel("time (s)")
    return save_figure(fig, path, atomic=atomic, image_format=image_format)


def _traces_of(result: PlottedRun) -> PlotTraces:
    """The figure's traces from a result's per-sample outputs."""
    from highrate.io.recording import SignalBlock
    from highrate.runtime.traces import PlotTraces

    traces = PlotTraces(result.fs_hz)
    acceleration = np.zeros(result.samples)
    traces.add(0, SignalBlock(acceleration, true_position_m=result.true_position_m),
               result.outputs)
    return traces
