"""The simulator against physics: the FE model's and closed-form frequencies, the damping, the
exact oscillator step, the modal table against `fem.solve_modes`."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.signal as ss
from scipy.linalg import expm
from scipy.optimize import brentq

from fem import TipSpec, apply_pin, assemble_beam, rig_from_toml, solve_modes
from highrate.evaluation import dwell_reference_frequency_hz
from highrate.rigs import resolve_rig
from highrate.simulation import Excitation, simulate_recording, tabulate_modes, waypoint_schedule
from highrate.simulation.recording import simulated_modes
from highrate.simulation.response import ZETA_FLOOR, _step_matrix, damping_ratios, modal_response
from tests.conftest import STEEL_BEAM_TOML

QUIET = Excitation(rolling_m_s2_per_sqrt_hz=0.0, carriage_m_s2_per_sqrt_hz=0.0,
                   ground_m_s2_per_sqrt_hz=0.0,
                   sensor_noise_m_s2_per_sqrt_hz=0.0, quantise=False)


@pytest.fixture(scope="module")
def ds8():
    return resolve_rig("dropbear-ds8")


def _ring(table, fs_hz, seconds, alpha, moment=1.0, ground=0.0, position=None):
    """Sensor acceleration after a one-sample kick (a moment at the roller or a ground step)."""
    n = int(seconds * fs_hz)
    x = np.full(n, table.positions_m[0] if position is None else position)
    m = np.zeros(n)
    g = np.zeros(n)
    m[1], g[1] = moment, ground
    return modal_response(table, x, x, m, g, fs_hz, alpha)


def _decay_ratio(a, fs_hz, f_hz):
    """Damping ratio from the envelope of the band around f (Hilbert, straight-line fit)."""
    sos = ss.butter(2, [0.8 * f_hz, 1.25 * f_hz], btype="band", fs=fs_hz, output="sos")
    env = np.abs(ss.hilbert(ss.sosfiltfilt(sos, a)))
    t = np.arange(a.size) / fs_hz
    keep = slice(int(0.15 * a.size), int(0.85 * a.size))
    slope = np.polyfit(t[keep], np.log(env[keep]), 1)[0]
    return -slope / (2 * math.pi * f_hz)


def test_modal_table_equals_fem_solve_modes(ds8):
    model = assemble_beam(ds8)
    grid = np.linspace(0.05, 0.2, 31)
    table = tabulate_modes(model, grid, 6)
    for i in (0, 13, 30):
        modes = solve_modes(apply_pin(model, grid[i]), 6)
        np.testing.assert_allclose(table.frequencies_hz[i], modes.frequencies_hz, rtol=1e-8)
        sensor = modes.deflection_at(ds8.sensor.position_m)[0]
        np.testing.assert_allclose(np.abs(table.sensor_deflection[i]), np.abs(sensor),
                                   atol=1e-8)
    # a continuous sign along the grid: neighbouring shapes overlap, no mode flips
    assert table.min_overlap > 0.95
    # (a flip would be a step of twice the value, 1-2.5 here)
    assert np.all(np.abs(np.diff(table.sensor_deflection[:, :3], axis=0)) < 0.15)


def test_production_grid_follows_every_mode(ds8):
    table, _ = simulated_modes(ds8, (0.05, 0.2), 51_200.0)
    assert table.mode_count >= 15 and table.min_overlap > 0.98
    assert np.all(np.abs(np.diff(table.sensor_deflection, axis=0)) < 0.1)


def test_spring_pin_table_equals_fem(steel_rig):
    model = assemble_beam(steel_rig)
    table = tabulate_modes(model, np.array([0.2, 0.4]), 4, pin_stiffness_n_m=5e4)
    modes = solve_modes(apply_pin(model, 0.4, stiffness_n_m=5e4), 4)
    np.testing.assert_allclose(table.frequencies_hz[1], modes.frequencies_hz, rtol=1e-8)


@pytest.mark.parametrize("fs_hz", [2_500.0, 51_200.0])
def test_pin_free_cantilever_with_tip_mass_rings_at_closed_form(fs_hz):
    rig = rig_from_toml(STEEL_BEAM_TOML.replace("length_m = 1.0", "length_m = 0.3"), "strip")
    beam = rig.beam
    ratio = 0.8
    rig = dataclasses.replace(
        rig, tip=TipSpec(mass_kg=ratio * beam.mass_per_length_kg_m * beam.length_m))
    beta_l = brentq(lambda b: 1 + np.cos(b) * np.cosh(b)
                    + ratio * b * (np.cos(b) * np.sinh(b) - np.sin(b) * np.cosh(b)), 0.5, 1.87)
    exact = beta_l**2 * math.sqrt(beam.bending_stiffness_n_m2 / (
        beam.mass_per_length_kg_m * beam.length_m**4)) / (2 * math.pi)  # 21.9 Hz
    table = tabulate_modes(assemble_beam(rig), None, 3)
    a = _ring(table, fs_hz, 5.0, alpha=0.0, moment=0.0, ground=1.0)
    f = dwell_reference_frequency_hz(a, fs_hz, band_hz=(0.8 * exact, 1.2 * exact))
    assert f == pytest.approx(exact, rel=5e-4)
    # no damping given: the floor still makes it decay, at exactly the floor's rate
    assert _decay_ratio(a, fs_hz, exact) == pytest.approx(ZETA_FLOOR, rel=0.03)


@pytest.mark.parametrize("position", [0.00501, 0.0777, 0.13, 0.2])
def test_ringing_at_fixed_pin_has_the_fe_frequency_and_damping(ds8, position):
    """5.01 mm is the first node, the clamp end of where a rigid pin is modelled.

    (docs/theory/fem.md)
    """
    model = assemble_beam(ds8)
    f_fe = solve_modes(apply_pin(model, position), 1).frequencies_hz[0]
    table = tabulate_modes(model, np.array([position]), 4)
    fs = 5_000.0
    a = _ring(table, fs, 12.0, alpha=ds8.damping.stiffness_proportional_s)
    f = dwell_reference_frequency_hz(a, fs, band_hz=(0.8 * f_fe, 1.2 * f_fe))
    assert f == pytest.approx(f_fe, rel=5e-4)
    zeta = damping_ratios(f_fe, ds8.damping.stiffness_proportional_s)
    assert zeta == pytest.approx(max(ds8.damping.stiffness_proportional_s * math.pi * f_fe,
                                     ZETA_FLOOR))
    assert _decay_ratio(a, fs, f_fe) == pytest.approx(zeta, rel=0.03)


def test_recording_dwell_rings_at_the_fe_frequency_of_its_position(ds8):
    """End to end (schedule, interpolated table, jolt): after one move the beam rings at f1(x)."""
    stop = 0.1234
    schedule = waypoint_schedule(np.array([0.0, 0.2, 0.3, 4.0]),
                                 np.array([0.06, 0.06, stop, stop]))
    rec = simulate_recording(ds8, schedule, None, 5_000.0, 0, QUIET)
    f_fe = solve_modes(apply_pin(assemble_beam(ds8), stop), 1).frequencies_hz[0]
    dwell = rec.acceleration_m_s2[int(0.5 * rec.fs_hz):]
    f = dwell_reference_frequency_hz(dwell, rec.fs_hz, band_hz=(0.8 * f_fe, 1.2 * f_fe))
    assert f == pytest.approx(f_fe, rel=5e-4)
    assert rec.mode1_frequency_hz[-1] == pytest.approx(f_fe, rel=1e-6)


def test_frequency_follows_the_roller_sample_by_sample(ds8):
    """A slow sweep: the ringing's instantaneous frequency is f1(x(t)) (the adiabatic limit)."""
    fs = 2_500.0
    schedule = waypoint_schedule(np.array([0.0, 0.1, 6.0]), np.array([0.08, 0.08, 0.16]))
    rec = simulate_recording(ds8, schedule, None, fs, 0, QUIET, mode_count=1)
    sos = ss.butter(2, [20.0, 55.0], btype="band", fs=fs, output="sos")
    phase = np.unwrap(np.angle(ss.hilbert(ss.sosfiltfilt(sos, rec.acceleration_m_s2))))
    inst = np.gradient(phase) * fs / (2 * math.pi)
    inner = slice(int(1.0 * fs), int(5.5 * fs))
    err = inst[inner] / rec.mode1_frequency_hz[inner] - 1.0
    assert rec.mode1_frequency_hz[inner][-1] / rec.mode1_frequency_hz[inner][0] > 1.2
    assert abs(np.median(err)) < 2e-3


@pytest.mark.parametrize("zeta", [0.002, 0.3, 1.0, 1.0 + 1e-9, 2.5])
def test_oscillator_step_is_the_matrix_exponential(zeta):
    omega, dt = 2 * math.pi * 40.0, 1e-3
    aug = np.array([[0.0, 1.0, 0.0], [-omega**2, -2 * zeta * omega, 1.0], [0.0, 0.0, 0.0]])
    exact = expm(aug * dt)
    p11, p12, p21, p22, g1, g2 = _step_matrix(omega, zeta, dt)
    np.testing.assert_allclose([[p11, p12, g1], [p21, p22, g2]], exact[:2], rtol=1e-7,
                               atol=1e-12)


def test_sample_rate_does_not_change_the_response(ds8):
    """The same kick (an impulse of moment) at 2.5 and 51.2 kS/s: the same mode-1 ringing."""
    table = tabulate_modes(assemble_beam(ds8), np.array([0.1]), 3)
    levels = []
    for fs in (2_500.0, 51_200.0):
        a = _ring(table, fs, 2.0, alpha=1e-5, moment=fs * 1e-3)  # 1e-3 N m s in one sample
        sos = ss.butter(2, [20.0, 45.0], btype="band", fs=fs, output="sos")
        levels.append(np.std(ss.sosfiltfilt(sos, a)[int(0.5 * fs):]))
    assert levels[1] == pytest.approx(levels[0], rel=2e-3)


def test_steel_strip_rig_simulates(tmp_path):
    """A rig without [pin] range, damping or instrumentation: default travel, floor, no ADC."""
    rig = rig_from_toml(STEEL_BEAM_TOML, "strip.toml")
    rec = simulate_recording(rig, "random", 3.0, 2_500.0, 1)
    lo, hi = rec.schedule.range_m
    assert 0.0 < lo < hi < rig.beam.length_m
    assert rec.mode_count >= 3 and rec.clipped == 0
    assert np.all(np.isfinite(rec.acceleration_m_s2))
