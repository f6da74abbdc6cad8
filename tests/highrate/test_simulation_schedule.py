"""Roller schedules: S-curve moves within their limits, random and staircase schedules, CSV."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as ss

from highrate.errors import UserError
from highrate.simulation import (
    MotionLimits,
    parse_waypoints_csv,
    random_schedule,
    staircase_schedule,
    waypoint_schedule,
)
from highrate.simulation.schedule import (
    RANDOM_DWELL_S,
    STAIRCASE_DWELL_S,
    _Builder,
    move_duration_s,
    sample_motion,
)

RANGE = (0.05, 0.2)


def _dense(schedule, fs=20_000.0):
    n = int(schedule.end_s * fs)
    return sample_motion(schedule, fs, n), fs


@pytest.mark.parametrize("distance", [0.002, 0.03, -0.07, 0.15])
def test_s_curve_reaches_its_target_within_the_limits(distance):
    limits = MotionLimits()
    builder = _Builder(0.05 if distance > 0 else 0.2)
    builder.hold(0.1)
    start = builder.x
    builder.s_curve(start + distance, limits)
    builder.hold(0.1)
    schedule = builder.build()
    motion, fs = _dense(schedule)
    assert motion.position_m[-1] == pytest.approx(start + distance, abs=1e-12)
    assert np.max(motion.speed_m_s) <= limits.max_speed_m_s * (1 + 1e-9)
    assert np.max(np.abs(motion.mean_acceleration_m_s2)) <= limits.max_acceleration_m_s2 * (
        1 + 1e-6)
    # smooth: the acceleration never jumps by more than J dt
    jumps = np.abs(np.diff(motion.mean_acceleration_m_s2))
    assert np.max(jumps) <= limits.max_jerk_m_s3 / fs * 1.01
    move = schedule.moves[0]
    assert move.duration_s == pytest.approx(move_duration_s(distance, limits))
    # monotone: a move never overshoots
    inside = motion.position_m[int(0.1 * fs):int((0.1 + move.duration_s) * fs)]
    assert np.all(np.diff(inside) * np.sign(distance) >= -1e-15)


@pytest.mark.parametrize("distance", [5e-4, 0.15])
def test_s_curve_duration_and_peak_speed_are_the_closed_forms(distance):
    """Rest to rest under jerk J, acceleration A and speed V limits (Biagiotti and
    Melchiorri 2008): a long move reaches all three and takes d / V + V / A + A / J;
    a move too short for J to build up A (d < 2 A^3 / J^2) reaches neither and takes four
    jerk phases of (d / 2J)^(1/3), peaking at J (d / 2J)^(2/3)."""
    limits = MotionLimits()
    v, a, j = limits.max_speed_m_s, limits.max_acceleration_m_s2, limits.max_jerk_m_s3
    if distance > v * (v / a + a / j):
        duration, peak = distance / v + v / a + a / j, v
    else:
        assert distance < 2 * a**3 / j**2
        phase = (distance / (2 * j)) ** (1 / 3)
        duration, peak = 4 * phase, j * phase**2
    builder = _Builder(0.05)
    builder.s_curve(0.05 + distance, limits)
    schedule = builder.build()
    assert schedule.moves[0].duration_s == pytest.approx(duration, rel=1e-12)
    t = np.linspace(0.0, duration, 20_001)
    assert np.max(np.abs(schedule.velocity_m_s(t))) == pytest.approx(peak, rel=1e-6)


def test_dropbear_peak_speeds_are_reproduced():
    """Peak speeds measured on Dataset-8's PinLoc (30 Hz low-pass, then differentiated), and on
    the simulated moves the same way: 0.15 m/s over 10 mm ... 0.50 m/s over 91 mm."""
    limits = MotionLimits()
    fs = 5_000.0
    sos = ss.butter(4, 30.0, fs=fs, output="sos")
    for distance, measured in ((0.0104, 0.146), (0.0229, 0.226), (0.038, 0.32), (0.069, 0.43),
                               (0.091, 0.50)):
        builder = _Builder(0.05)
        builder.hold(0.2)
        builder.s_curve(0.05 + distance, limits)
        builder.hold(0.2)
        motion, _ = _dense(builder.build(), fs)
        speed = np.gradient(ss.sosfiltfilt(sos, motion.position_m)) * fs
        assert np.max(speed) == pytest.approx(measured, rel=0.11)


def test_random_schedule_stays_in_range_and_is_reproducible():
    a = random_schedule(RANGE, 12.0, np.random.default_rng(3))
    b = random_schedule(RANGE, 12.0, np.random.default_rng(3))
    c = random_schedule(RANGE, 12.0, np.random.default_rng(4))
    assert a.moves == b.moves and a.moves != c.moves
    lo, hi = a.range_m
    assert RANGE[0] <= lo < hi <= RANGE[1]
    assert a.end_s == 12.0 and a.moves[-1].stop_s <= 12.0
    assert 15 <= len(a.moves) <= 40
    dwells = np.array([n.start_s - m.stop_s for m, n in zip(a.moves, a.moves[1:], strict=False)])
    assert np.all((dwells >= RANDOM_DWELL_S[0]) & (dwells <= RANDOM_DWELL_S[1] + 1e-12))
    motion, _ = _dense(a, 5_000.0)
    assert RANGE[0] <= motion.position_m.min() and motion.position_m.max() <= RANGE[1]


def test_random_schedule_over_a_travel_too_short_to_move_holds():
    schedule = random_schedule((0.1, 0.1015), 3.0, np.random.default_rng(0))
    assert schedule.moves == () and schedule.range_m == (0.1, 0.1)


def test_staircase_is_five_steps_up_and_five_down():
    schedule = staircase_schedule(RANGE)
    stops = [m.stop_m for m in schedule.moves]
    np.testing.assert_allclose(stops, [0.08, 0.11, 0.14, 0.17, 0.2, 0.17, 0.14, 0.11, 0.08, 0.05])
    dwells = [n.start_s - m.stop_s for m, n in zip(schedule.moves, schedule.moves[1:],
                                                   strict=False)]
    np.testing.assert_allclose(dwells, STAIRCASE_DWELL_S)
    assert schedule.end_s == pytest.approx(schedule.moves[-1].stop_s + STAIRCASE_DWELL_S)


def test_waypoints_interpolate_linearly_and_carry_the_impulse():
    schedule = waypoint_schedule(np.array([0.5, 1.0, 2.0]), np.array([0.06, 0.1, 0.1]))
    fs = 1_000.0
    motion = sample_motion(schedule, fs, 3_000)
    assert motion.position_m[0] == 0.06 and motion.position_m[750] == pytest.approx(0.08)
    assert motion.position_m[-1] == pytest.approx(0.1)
    # the velocity jumps by +-0.08 m/s at 0.5 s and 1.0 s: the held accelerations add up to it
    a = motion.mean_acceleration_m_s2
    assert a[:600].sum() / fs == pytest.approx(0.08) and a[600:].sum() / fs == pytest.approx(-0.08)
    assert len(schedule.moves) == 1


def test_waypoint_csv_is_read_and_checked():
    t, x = parse_waypoints_csv("# a comment\ntime_s,position_m\n0,0.06\n\n1.5,0.12\n", "w.csv",
                               RANGE)
    np.testing.assert_allclose(t, [0.0, 1.5])
    np.testing.assert_allclose(x, [0.06, 0.12])


@pytest.mark.parametrize(
    "text, message",
    [
        ("", r"w\.csv: empty"),
        ("t,x\n0,0.1\n", r"w\.csv: line 1: expected the header"),
        ("time_s,position_m\n", r"w\.csv: no waypoints"),
        ("time_s,position_m\n0,0.1\n1,abc\n", r"w\.csv: line 3: not a number"),
        ("time_s,position_m\n0,0.1,3\n", r"w\.csv: line 2: expected 2 values"),
        ("time_s,position_m\n0,0.1\n0,0.12\n", r"w\.csv: line 3: time 0 s does not follow"),
        ("time_s,position_m\n0,0.1\n1,0.3\n", r"w\.csv: line 3: position 0\.3 m is outside"),
        ("time_s,position_m\n-1,0.1\n", r"w\.csv: line 2: time -1 s is negative"),
        ("time_s,position_m\n0,nan\n", r"w\.csv: line 2: values must be finite"),
    ],
)
def test_bad_waypoint_csv_names_file_and_line(text, message):
    with pytest.raises(UserError, match=message):
        parse_waypoints_csv(text, "w.csv", RANGE)
