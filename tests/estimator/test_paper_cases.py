"""Physics: the paper's Section 4 cases, simulated exactly, must converge as the paper reports.

Convergence time: from the impulse, until theta enters and stays within 5 % of the true value
until the end of the window (the paper's definition, Sec. 4.1).
"""

from __future__ import annotations

import numpy as np
import pytest

from estimator import estimate
from highrate.paper import case_4_1, case_4_2, convergence_table, run_case


@pytest.fixture(scope="module")
def sim_4_1():
    return case_4_1().simulate()


@pytest.fixture(scope="module")
def sim_4_2():
    return case_4_2().simulate()


def _times(case, result):
    return [row["converged_ms"] for row in convergence_table(case, result)]


def test_simulation_is_the_true_sdof(sim_4_2):
    # Exact discretisation: between impulses the sampled states are the closed-form damped free
    # response of m x'' + c x' + k x = 0 from any earlier sample (to rounding, over 5600
    # samples), and the acceleration is the equation of motion's (force included).
    s = sim_4_2
    t = s.time_s
    k = np.where((t >= 0.3 - 1e-9) & (t < 0.55 - 1e-9), 500.0, 750.0)
    m = np.where((t >= 0.3 - 1e-9) & (t < 0.55 - 1e-9), 0.5, 1.0)
    assert np.allclose(m * s.a + s.v + k * s.x, s.force_n, atol=1e-9)
    # first segment (k 750, m 1, c 1), after the impulse at 50 ms and before the change at 0.3 s
    n0, n1 = 1400, 7000
    wn = np.sqrt(750.0)
    zeta = 1.0 / (2.0 * wn)
    wd = wn * np.sqrt(1 - zeta**2)
    tau = t[n0:n1] - t[n0]
    x0, v0 = s.x[n0], s.v[n0]
    envelope = np.exp(-zeta * wn * tau)
    x = envelope * (x0 * np.cos(wd * tau) + (v0 + zeta * wn * x0) / wd * np.sin(wd * tau))
    v = envelope * (v0 * np.cos(wd * tau) - (wn * x0 + zeta * v0) / np.sqrt(1 - zeta**2)
                    * np.sin(wd * tau))
    amplitude = np.abs(s.x[n0:n1]).max()
    np.testing.assert_allclose(s.x[n0:n1], x, rtol=0, atol=1e-9 * amplitude)
    np.testing.assert_allclose(s.v[n0:n1], v, rtol=0, atol=1e-9 * wn * amplitude)
    assert s.v[1280] == 0.0 and s.v[1281] > 0.03  # the 100 g_n impulse at 50 ms, one sample


@pytest.mark.parametrize("stack", ["svmax", "fifo"])
def test_section_4_1_converges_with_cl_within_80_ms(sim_4_1, stack):
    case = case_4_1(stack=stack)
    res = run_case(case, "cl", sim_4_1)
    (tc,) = _times(case, res)
    assert tc is not None and tc <= 80.0  # paper: 59 ms
    assert abs(res.theta[-1, 0] - 0.8) < 1e-3
    f_true = np.sqrt(400.0) / (2 * np.pi)
    assert abs(res.frequency_hz[-1] - f_true) < 1e-3 * f_true


def test_section_4_1_without_cl_does_not_converge(sim_4_1):
    case = case_4_1()
    res = run_case(case, "no-cl", sim_4_1)
    assert _times(case, res) == [None]
    assert abs(res.theta[-1, 0] - 0.8) > 0.1


def test_section_4_1_stack_min_singular_value_grows(sim_4_1):
    case = case_4_1()
    res = run_case(case, "cl-svmax", sim_4_1)
    sv = res.svmin
    assert np.all(sv[:1280] == 0.0)  # no excitation before the impulse: nothing enters
    assert sv[4000] > 0.0 and np.all(np.diff(sv) >= 0.0)  # svmax: can only grow


def test_section_4_2_forgetting_stack_tracks_all_three_segments(sim_4_2):
    case = case_4_2(stack="fifo")
    res = run_case(case, "cl-forget", sim_4_2)
    times = _times(case, res)
    # theta_1, theta_2 in each segment, each within 150 ms of its impulse.
    # Measured (fs 25.6 kHz, eps 0.05): 82/116, 22/30, 39/92 ms; paper: 65/85, 138/82, 60/129.
    assert all(t is not None and t <= 150.0 for t in times), times
    assert np.allclose(res.theta[-1], [1.5, 1.0], rtol=1e-3)


def test_section_4_2_resetting_svmax_stack_tracks_all_three_segments(sim_4_2):
    # SV-max stack emptied when 64 consecutive new points miss the stack's own fit by more
    # than 10 % of the stored targets' RMS: it keeps SV-max's fast first convergence and forgets
    # at the changes (measured 63/82, 24/33 ms; segment 3 has converged before its impulse).
    case = case_4_2(stack="svmax-reset")
    res = run_case(case, "cl-reset", sim_4_2)
    times = _times(case, res)
    assert all(t is not None and t <= 150.0 for t in times), times
    assert times[0] <= 70.0 and times[4:] == [0.0, 0.0]
    from estimator import Estimator

    est = Estimator(case.settings, case.nominal, sim_4_2.dt, "cl-reset")
    est.update(sim_4_2.a, sim_4_2.v, sim_4_2.x)
    assert est.stack_resets == 2  # one per parameter change, none at the impulses


def test_section_4_2_exponential_history_tracks_with_a_short_memory(sim_4_2):
    # G and c forget with T = 10 ms: 35/64, 35/77, 90/110 ms. With a memory of 67 ms the old
    # segment's data bias theta_2 for longer than segment 2 lasts.
    case = case_4_2(stack="exponential")
    short = case.settings.with_history(memory_s=0.01, move_memory_s=0.01)
    res = estimate(sim_4_2.a, sim_4_2.v, sim_4_2.x, sim_4_2.dt, short, case.nominal, "cl-exp")
    times = _times(case, res)
    assert all(t is not None and t <= 150.0 for t in times), times
    long = case.settings.with_history(memory_s=0.067, move_memory_s=0.067)
    res = estimate(sim_4_2.a, sim_4_2.v, sim_4_2.x, sim_4_2.dt, long, case.nominal, "cl-exp")
    assert _times(case, res)[3] is None


def test_section_4_2_svmax_stack_never_reconverges_in_segment_3(sim_4_2):
    # The paper's stack only accepts points that raise its minimum singular value, so the data of
    # segment 2 (theta = 2, 2) are never replaced: after the change back at 550 ms the estimate
    # stays near the old values. Segments 1 and 2 do converge (63/82 and 21/89 ms measured).
    case = case_4_2(stack="svmax")
    res = run_case(case, "cl-svmax", sim_4_2)
    times = _times(case, res)
    assert all(t is not None and t <= 150.0 for t in times[:4]), times
    assert times[4:] == [None, None]
    assert np.abs(res.theta[-1] - [1.5, 1.0]).max() > 0.1


def test_section_4_2_without_cl_does_not_converge(sim_4_2):
    case = case_4_2()
    res = run_case(case, "no-cl", sim_4_2)
    assert _times(case, res) == [None] * 6


def test_rls_baseline_converges_on_noise_free_signals(sim_4_1, sim_4_2):
    case = case_4_1()
    res = run_case(case, "rls", sim_4_1)
    assert _times(case, res)[0] <= 10.0
    case = case_4_2()
    res = run_case(case, "rls", sim_4_2)
    times = _times(case, res)
    assert all(t is not None and t <= 150.0 for t in times), times


def test_semi_implicit_cl_step_is_stable_where_explicit_euler_is_not(sim_4_1):
    # With gamma = 500, dt gamma lambda_max(Gamma G) exceeds 2 once the stack is filled: an
    # explicit Euler step of the CL term would oscillate and diverge. The semi-implicit step
    # converges (monotonically in the CL term) to the true value.
    from estimator import Estimator

    case = case_4_1()
    strong = case.settings.with_mras(cl_gain=500.0)
    est = Estimator(strong, case.nominal, sim_4_1.dt, "cl-svmax")
    theta, _ = est.update(sim_4_1.a, sim_4_1.v, sim_4_1.x)
    gram = est.state_dict()["gram"]
    stiff = sim_4_1.dt * 500.0 * np.max(np.linalg.eigvals(np.diag([100.0]) @ gram).real)
    assert stiff > 2.0
    assert np.all(np.isfinite(theta))
    assert abs(theta[-1, 0] - 0.8) < 1e-3
    assert np.all(theta[:, 0] < 0.8 * 1.05)  # no overshoot from the CL term


def test_convergence_time_on_curves_with_known_entry_times():
    from highrate.paper import convergence_time_s

    fs = 1000.0
    t = np.arange(1000) / fs
    # 1 + 0.2 exp(-(t - 0.1)/0.02) from the impulse at 0.1 s: inside 5 % from 0.02 ln 4 after it
    theta = np.where(t < 0.1, 1.2, 1.0 + 0.2 * np.exp(-(t - 0.1) / 0.02))
    tc = convergence_time_s(t, theta, 1.0, 0.1, 0.9)
    assert tc == pytest.approx(0.02 * np.log(4.0), abs=1 / fs)
    assert convergence_time_s(t, theta, 1.0, 0.1, 0.9, tolerance=0.10) == pytest.approx(
        0.02 * np.log(2.0), abs=1 / fs)
    # a later excursion out of the band moves the time to its end; one at the window's end: None
    bumped = theta.copy()
    bumped[400:410] = 1.07
    assert convergence_time_s(t, bumped, 1.0, 0.1, 0.9) == pytest.approx(0.41 - 0.1, abs=1e-12)
    bumped[895:900] = 1.07
    assert convergence_time_s(t, bumped, 1.0, 0.1, 0.9) is None
    # samples after end_s do not count; inside from the start is 0
    assert convergence_time_s(t, bumped, 1.0, 0.1, 0.895) == pytest.approx(0.31, abs=1e-12)
    assert convergence_time_s(t, np.ones_like(t), 1.0, 0.1, 0.9) == 0.0
