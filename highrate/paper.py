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

import numpy as np
from scipy.linalg import expm

from estimator import EstimatorSettings, estimate
from estimator.core import EstimationResult
from reduction.model import ReducedModel

G_N = 9.80665  # standard gravity, m/s^2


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


def simulate(segments: Sequence[Segment], impulses: Sequence[tuple[float, float]],
             fs_hz: float, duration_s: float) -> Simulation:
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
                out[rows, i] = (seg.k_n_m / seg.m_kg / k0m0 if name == "stiffness"
                                else seg.c_ns_m / seg.m_kg / c0m0)
        return out


def case_4_1(novelty: float = 0.05, stack: str = "svmax", stack_size: int = 30) -> PaperCase:
    """Section 4.1: one unknown (stiffness), true k = 400 N/m against nominal 500 N/m."""
    settings = EstimatorSettings(
        unknown=("stiffness",), observer_gain=(500.0, 1.0), lyapunov_q=(1.0, 1.0),
        learning_rate=(100.0,), cl_gain=0.5, stack=stack, stack_size=stack_size,
        novelty=novelty, initial_theta=(0.0,),
    )
    return PaperCase(
        name="4.1", segments=(Segment(0.0, 400.0, 1.0, 1.0),), impulses=((0.05, 100 * G_N),),
        nominal=ReducedModel(500.0, 1.0, 1.0, provenance={"paper": "Section 4.1"}),
        settings=settings, windows=(Window(0.05, 1.0, (0.8,), (59.0,)),), figure="5",
    )


def case_4_2(novelty: float = 0.05, stack: str = "fifo", stack_size: int = 30) -> PaperCase:
    """Section 4.2: stiffness and damping terms; k, m = 750, 1 -> 500, 0.5 at 300 ms -> back
    at 550 ms; impulses of 100, 150, 150 g_n at 50, 300, 600 ms."""
    settings = EstimatorSettings(
        unknown=("stiffness", "damping"), observer_gain=(100.0, 5.0), lyapunov_q=(1.0, 1.0),
        learning_rate=(1.0e2, 1.0e4), cl_gain=0.5, stack=stack, stack_size=stack_size,
        novelty=novelty, initial_theta=(0.0, 0.0),
        # RLS baseline: forgetting time constant 1 / (1 - lambda) = 200 samples (7.8 ms); the
        # default 0.999 (39 ms) also converges in every window here, but only after 340 ms.
        rls_forgetting=0.995,
    )
    return PaperCase(
        name="4.2",
        segments=(Segment(0.0, 750.0, 1.0, 1.0), Segment(0.3, 500.0, 0.5, 1.0),
                  Segment(0.55, 750.0, 1.0, 1.0)),
        impulses=((0.05, 100 * G_N), (0.3, 150 * G_N), (0.6, 150 * G_N)),
        nominal=ReducedModel(500.0, 1.0, 1.0, provenance={"paper": "Section 4.2"}),
        settings=settings,
        windows=(Window(0.05, 0.3, (1.5, 1.0), (65.0, 85.0)),
                 Window(0.3, 0.55, (2.0, 2.0), (138.0, 82.0)),
                 Window(0.6, 1.0, (1.5, 1.0), (60.0, 129.0))),
        figure="8",
    )


def convergence_time_s(time_s: np.ndarray, estimate_: np.ndarray, true_value: float,
                       start_s: float, end_s: float, tolerance: float = 0.05) -> float | None:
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
            rows.append({
                "case": case.name, "window": w_index + 1, "parameter": f"theta_{i + 1}",
                "unknown": name, "impulse_s": w.impulse_s, "true": w.theta_true[i],
                "converged_ms": None if tc is None else 1e3 * tc,
                "paper_ms": w.paper_ms[i],
            })
    return rows


def run_case(case: PaperCase, method: str = "cl", simulation: Simulation | None = None
             ) -> EstimationResult:
    """Simulate (unless given) and run one estimator method on a case."""
    sim = simulation or case.simulate()
    return estimate(sim.a, sim.v, sim.x, sim.dt, case.settings, case.nominal, method=method)
