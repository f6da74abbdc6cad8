"""The paper's numerical cases (Hong et al. 2021, Section 4): exact simulation, runs, figures.

Section 4.1 (one unknown, stiffness) and Section 4.2 (two unknowns, stiffness and damping terms,
with k and m stepping at 300 ms and back at 550 ms) are simulated exactly: the single-DOF system
is discretised with the matrix exponential for a force held constant over each sample (an
impulse of "100 g_n" is a force of 100 x 9.80665 N during one sample), so the exact x, v and a
are fed to the estimator, as in the paper.

matplotlib is imported only inside `draw_figure_5` / `draw_figure_8`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.linalg import expm

from estimator import EstimatorSettings, estimate, settings_from_layers
from estimator.core import EstimationResult
from highrate.io.units import G_N
from reduction.model import ReducedModel


@dataclass(frozen=True)
class Segment:
    """From ``start_s`` on, the true system is m x'' + c x' + k x = r."""

    start_s: float
    k_n_m: float
    m_kg: float
    c_ns_m: float


@dataclass(frozen=True)
class Simulation:
    """Exact response sampled at fs: time, displacement, velocity, acceleration, force."""

    time_s: np.ndarray
    x: np.ndarray
    v: np.ndarray
    a: np.ndarray
    force_n: np.ndarray
    fs_hz: float

    @property
    def dt(self) -> float:
        """Sample period (s)."""
        return 1.0 / self.fs_hz


def simulate(
    segments: Sequence[Segment],
    impulses: Sequence[tuple[float, float]],
    fs_hz: float,
    duration_s: float,
) -> Simulation:
    """Exact sampled response of a piecewise-constant single-DOF system from rest.

    Parameters
    ----------
    segments
        Piecewise-constant parameters, by increasing start time (the first starts at 0).
    impulses
        (time_s, force_n) pairs; each force is held for the one sample at that time.
    fs_hz, duration_s
        Sampling rate and length.

    Returns
    -------
    Simulation
        z_{n+1} = Phi z_n + Gamma r_n with the zero-order-hold discretisation of each segment
        (exact for a force constant over the sample); a_n = (r_n - c v_n - k x_n) / m is the
        acceleration at t_n, the force included.
    """
    n = int(round(duration_s * fs_hz))
    dt = 1.0 / fs_hz
    t = np.arange(n) * dt
    force = np.zeros(n)
    for t_imp, f in impulses:
        force[int(round(t_imp * fs_hz))] += f
    seg_index = np.zeros(n, dtype=int)
    for i, seg in enumerate(segments):
        seg_index[np.arange(n) >= int(round(seg.start_s * fs_hz))] = i
    phis = []
    for seg in segments:
        aug = np.zeros((3, 3))
        aug[0, 1] = 1.0
        aug[1, 0] = -seg.k_n_m / seg.m_kg
        aug[1, 1] = -seg.c_ns_m / seg.m_kg
        aug[1, 2] = 1.0 / seg.m_kg
        phis.append(expm(aug * dt))
    x = np.zeros(n)
    v = np.zeros(n)
    a = np.zeros(n)
    z = np.zeros(2)
    for i in range(n):
        seg = segments[seg_index[i]]
        x[i], v[i] = z
        a[i] = (force[i] - seg.c_ns_m * z[1] - seg.k_n_m * z[0]) / seg.m_kg
        e = phis[seg_index[i]]
        z = e[:2, :2] @ z + e[:2, 2] * force[i]
    return Simulation(t, x, v, a, force, fs_hz)


@dataclass(frozen=True)
class Window:
    """Where convergence is measured: from the impulse at ``impulse_s`` to ``end_s``."""

    impulse_s: float
    end_s: float
    theta_true: tuple[float, ...]
    paper_ms: tuple[float | None, ...]


@dataclass(frozen=True)
class PaperCase:
    """One of the paper's numerical cases: the true system, the excitation, the settings."""

    name: str
    segments: tuple[Segment, ...]
    impulses: tuple[tuple[float, float], ...]
    nominal: ReducedModel
    settings: EstimatorSettings
    windows: tuple[Window, ...]
    fs_hz: float = 25_600.0
    duration_s: float = 1.0
    figure: str = ""
    notes: dict[str, str] = field(default_factory=dict)

    def simulate(self) -> Simulation:
        """The exact response of this case."""
        return simulate(self.segments, self.impulses, self.fs_hz, self.duration_s)

    def theta_true(self, time_s: np.ndarray) -> np.ndarray:
        """True theta (N x P) at each time: (k/m)/(k0/m0) and (c/m)/(c0/m0) per unknown."""
        k0m0 = self.nominal.k_n_m / self.nominal.m_kg
        c0m0 = self.nominal.c_ns_m / self.nominal.m_kg
        out = np.zeros((time_s.shape[0], self.settings.n_parameters))
        for seg in self.segments:
            rows = time_s >= seg.start_s - 0.5 / self.fs_hz
            for i, name in enumerate(self.settings.unknown):
                out[rows, i] = (
                    seg.k_n_m / seg.m_kg / k0m0
                    if name == "stiffness"
                    else seg.c_ns_m / seg.m_kg / c0m0
                )
        return out


def _history(kind: str, size: int, novelty: float) -> dict[str, object]:
    """The ``[estimator.history]`` table of a paper case: a stack's size and novelty with it
    (the exponential history reads neither)."""
    if kind == "exponential":
        return {"kind": kind}
    return {"kind": kind, "size": size, "novelty": novelty}


def case_4_1(novelty: float = 0.05, stack: str = "svmax", stack_size: int = 30) -> PaperCase:
    """Section 4.1: one unknown (stiffness), true k = 400 N/m against nominal 500 N/m."""
    settings = settings_from_layers([({
        "preset": "paper", "unknown": ["stiffness"], "initial_theta": [0.0],
        "history": _history(stack, stack_size, novelty),
        "mras": {"observer_gain": [500.0, 1.0]},
    }, "Section 4.1")])
    return PaperCase(
        name="4.1",
        segments=(Segment(0.0, 400.0, 1.0, 1.0),),
        impulses=((0.05, 100 * G_N),),
        nominal=ReducedModel(500.0, 1.0, 1.0, provenance={"paper": "Section 4.1"}),
        settings=settings,
        windows=(Window(0.05, 1.0, (0.8,), (59.0,)),),
        figure="5",
    )


def case_4_2(novelty: float = 0.05, stack: str = "fifo", stack_size: int = 30) -> PaperCase:
    """Section 4.2: stiffness and damping terms; k, m = 750, 1 -> 500, 0.5 at 300 ms -> back
    at 550 ms; impulses of 100, 150, 150 g_n at 50, 300, 600 ms."""
    settings = settings_from_layers([({
        "preset": "paper", "initial_theta": [0.0, 0.0],
        "history": _history(stack, stack_size, novelty),
    }, "Section 4.2")])
    return PaperCase(
        name="4.2",
        segments=(
            Segment(0.0, 750.0, 1.0, 1.0),
            Segment(0.3, 500.0, 0.5, 1.0),
            Segment(0.55, 750.0, 1.0, 1.0),
        ),
        impulses=((0.05, 100 * G_N), (0.3, 150 * G_N), (0.6, 150 * G_N)),
        nominal=ReducedModel(500.0, 1.0, 1.0, provenance={"paper": "Section 4.2"}),
        settings=settings,
        windows=(
            Window(0.05, 0.3, (1.5, 1.0), (65.0, 85.0)),
            Window(0.3, 0.55, (2.0, 2.0), (138.0, 82.0)),
            Window(0.6, 1.0, (1.5, 1.0), (60.0, 129.0)),
        ),
        figure="8",
    )


def convergence_time_s(
    time_s: np.ndarray,
    estimate_: np.ndarray,
    true_value: float,
    start_s: float,
    end_s: float,
    tolerance: float = 0.05,
) -> float | None:
    """Time after ``start_s`` from which the estimate stays within ``tolerance`` (relative) of
    ``true_value`` until ``end_s`` (the paper's definition, Sec. 4.1); None if it is outside the
    band at the end of the window."""
    half = 0.5 * (time_s[1] - time_s[0])
    rows = (time_s >= start_s - half) & (time_s < end_s - half)
    t = time_s[rows]
    inside = np.abs(estimate_[rows] - true_value) <= tolerance * abs(true_value)
    if t.size == 0 or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    if outside.size == 0:
        return 0.0
    return float(t[outside[-1] + 1] - start_s)


def convergence_table(case: PaperCase, result: EstimationResult) -> list[dict[str, object]]:
    """Convergence time of every parameter in every window, next to the paper's."""
    rows = []
    t = result.time_s
    for w_index, w in enumerate(case.windows):
        for i, name in enumerate(case.settings.unknown):
            tc = convergence_time_s(t, result.theta[:, i], w.theta_true[i], w.impulse_s, w.end_s)
            rows.append(
                {
                    "case": case.name,
                    "window": w_index + 1,
                    "parameter": f"theta_{i + 1}",
                    "unknown": name,
                    "impulse_s": w.impulse_s,
                    "true": w.theta_true[i],
                    "converged_ms": None if tc is None else 1e3 * tc,
                    "paper_ms": w.paper_ms[i],
                }
            )
    return rows


def run_case(
    case: PaperCase, method: str = "cl", simulation: Simulation | None = None
) -> EstimationResult:
    """Simulate (unless given) and run one estimator method on a case."""
    sim = simulation or case.simulate()
    return estimate(sim.a, sim.v, sim.x, sim.dt, case.settings, case.nominal, method=method)


#: Methods compared on each case, in the order of the table columns.
COMPARED_METHODS = ("cl-forget", "cl-reset", "cl-exp", "cl-svmax", "no-cl", "rls")


@dataclass(frozen=True)
class CaseRun:
    """A case, its simulation and one result per compared method."""

    case: PaperCase
    simulation: Simulation
    results: dict[str, EstimationResult]

    def table(self) -> list[dict[str, object]]:
        """One row per (window, parameter): the paper's time and each method's, in ms."""
        rows: list[dict[str, object]] = []
        per_method = {m: convergence_table(self.case, r) for m, r in self.results.items()}
        first = next(iter(per_method.values()))
        for i, base in enumerate(first):
            row = {
                k: base[k] for k in ("case", "window", "parameter", "impulse_s", "true", "paper_ms")
            }
            row["converged_ms"] = {m: per_method[m][i]["converged_ms"] for m in per_method}
            rows.append(row)
        return rows


def reproduce(methods: Sequence[str] = COMPARED_METHODS) -> list[CaseRun]:
    """Run Sections 4.1 and 4.2 with every method (a second or two once compiled)."""
    runs = []
    for case in (case_4_1(), case_4_2()):
        sim = case.simulate()
        results = {m: run_case(case, m, sim) for m in methods}
        runs.append(CaseRun(case, sim, results))
    return runs


_STYLE = {
    "cl-forget": {"color": "tab:blue", "label": "CL, forgetting stack (fifo)"},
    "cl-svmax": {"color": "tab:orange", "label": "CL, SV-max stack (Algorithm 1)", "ls": "--"},
    "cl-reset": {"color": "tab:purple", "label": "CL, SV-max stack with reset", "ls": "-."},
    "no-cl": {"color": "tab:gray", "label": "without CL"},
    "rls": {"color": "tab:green", "label": "RLS baseline"},
}


def _impulse_lines(ax, case: PaperCase) -> None:
    for t_imp, _ in case.impulses:
        ax.axvline(1e3 * t_imp, color="0.75", lw=0.8, ls=":", zorder=0)


def _save(fig, path: str | Path) -> None:
    """Write a figure (format by extension, 150 dpi) that appears at `path` only when complete."""
    from highrate_common.files import write_atomically

    write_atomically(path, lambda tmp: fig.savefig(tmp, dpi=150))


def draw_figure_5(run: CaseRun, path: str | Path) -> None:
    """Fig. 5 of the paper: theta_1 with and without CL; the stack's minimum singular value."""
    from highrate.plots import new_figure

    case = run.case
    t_ms = 1e3 * run.simulation.time_s
    truth = case.theta_true(run.simulation.time_s)
    fig = new_figure(figsize=(7.5, 6.5), constrained_layout=True)
    ax_a, ax_b = fig.subplots(2, 1)
    ax_a.plot(t_ms, truth[:, 0], "k--", lw=1.2, label=r"true $\theta_1$ = 0.8")
    ax_a.fill_between(t_ms, 0.95 * truth[:, 0], 1.05 * truth[:, 0], color="0.85", label="5 % band")
    for m in ("cl-forget", "cl-svmax", "no-cl", "rls"):
        if m in run.results:
            ax_a.plot(t_ms, run.results[m].theta[:, 0], lw=1.4, **_STYLE[m])
    _impulse_lines(ax_a, case)
    tc = convergence_table(case, run.results["cl-svmax"])[0]["converged_ms"]
    ax_a.set_title(
        r"(a) Section 4.1: $\theta_1$ with and without concurrent learning"
        + (f" (CL converges {tc:.0f} ms after the impulse; paper 59 ms)" if tc else ""),
        fontsize=9.5,
    )
    ax_a.set_xlim(0, 1000)
    ax_a.set_ylim(-0.1, 1.3)
    ax_a.set_xlabel("time (ms)")
    ax_a.set_ylabel(r"$\theta_1$")
    ax_a.legend(fontsize=8, loc="lower right")
    ax_a.grid(alpha=0.3)
    window = t_ms <= 150.0
    top = 0.0
    for m in ("cl-forget", "cl-svmax"):
        if m in run.results:
            ax_b.plot(t_ms, run.results[m].svmin, lw=1.4, **_STYLE[m])
            top = max(top, float(np.nanmax(run.results[m].svmin[window])))
    ax_b.set_ylim(-0.05 * top, 1.1 * top)
    ax_c = ax_b.twinx()
    ax_c.plot(t_ms, run.results["cl-svmax"].theta[:, 0], color="tab:red", lw=0.9, alpha=0.7)
    ax_c.set_ylabel(r"$\theta_1$ (SV-max run)", color="tab:red")
    ax_c.set_ylim(-0.1, 1.3)
    _impulse_lines(ax_b, case)
    ax_b.set_xlim(0, 150)
    ax_b.set_xlabel("time (ms)")
    ax_b.set_ylabel("minimum singular value of the stack")
    ax_b.set_title(
        r"(b) minimum singular value of the history stack vs $\theta_1$, first 150 ms", fontsize=9.5
    )
    ax_b.legend(fontsize=8, loc="upper left")
    ax_b.grid(alpha=0.3)
    _save(fig, path)


def draw_figure_8(run: CaseRun, path: str | Path) -> None:
    """Fig. 8 of the paper: theta_1, theta_2 with CL (both stacks), without CL, and the stacks'
    minimum singular values."""
    from highrate.plots import new_figure

    case = run.case
    t_ms = 1e3 * run.simulation.time_s
    truth = case.theta_true(run.simulation.time_s)
    fig = new_figure(figsize=(7.5, 14.0), constrained_layout=True)
    axes = fig.subplots(5, 1, sharex=True)
    panels = (
        ("cl-forget", "(a) CL with the forgetting (oldest-first) stack"),
        ("cl-reset", "(b) CL with the SV-max stack, emptied when new data stop fitting it"),
        ("cl-svmax", "(c) CL with the SV-max stack (Algorithm 1): never re-converges after 550 ms"),
        ("no-cl", "(d) without CL, and the RLS baseline (thin)"),
    )

    def times(m: str) -> str:
        rows = convergence_table(case, run.results[m])
        ms = ["never" if r["converged_ms"] is None else f"{r['converged_ms']:.0f}" for r in rows]
        return ", ".join(f"{ms[i]}/{ms[i + 1]}" for i in range(0, len(ms), 2))

    for ax, (m, title) in zip(axes[:4], panels, strict=True):
        if m.startswith("cl"):
            title += f"\nconverged {times(m)} ms after the impulses (paper 65/85, 138/82, 60/129)"
        for i, (color, name) in enumerate((("tab:blue", r"\theta_1"), ("tab:red", r"\theta_2"))):
            ax.plot(
                t_ms,
                truth[:, i],
                color="k",
                ls="--" if i == 0 else "-.",
                lw=1.0,
                label=f"true ${name}$",
            )
            ax.plot(
                t_ms, run.results[m].theta[:, i], color=color, lw=1.2, label=f"estimated ${name}$"
            )
            if m == "no-cl" and "rls" in run.results:
                ax.plot(
                    t_ms,
                    run.results["rls"].theta[:, i],
                    color=color,
                    lw=0.6,
                    alpha=0.6,
                    label=f"RLS ${name}$",
                )
        _impulse_lines(ax, case)
        ax.set_ylim(-1.0, 4.0)
        ax.set_ylabel(r"$\theta$")
        ax.set_title(title, fontsize=9.5)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=3, loc="upper left" if m == "no-cl" else "lower right")
    ax = axes[4]
    for m in ("cl-forget", "cl-reset", "cl-svmax"):
        ax.plot(t_ms, run.results[m].svmin, lw=1.4, **_STYLE[m])
    _impulse_lines(ax, case)
    ax.set_ylabel("min singular value")
    ax.set_title("(e) minimum singular value of the history stack", fontsize=9.5)
    ax.set_xlabel("time (ms)")
    ax.set_xlim(0, 1000)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    _save(fig, path)
