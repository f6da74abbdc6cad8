"""Fast pin sweep against independent solves; the monotone lookup both ways."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fem import PinSpec, TipSpec, apply_pin, assemble_beam, natural_frequencies_hz, solve_modes
from maps import MapError, PositionMap, build_position_map, monotone_prefix, sweep_first_mode
from reduction import reduce_at_sensor


@pytest.fixture
def tipped(steel_rig):
    return dataclasses.replace(steel_rig, tip=TipSpec(mass_kg=0.25))


@pytest.mark.parametrize(
    ("pin_stiffness", "elements", "positions"),
    [
        (None, 60, np.linspace(0.02, 0.98, 37)),  # rigid pin
        (3e3, 60, np.linspace(0.05, 1.0, 20)),  # spring pin
        (None, 200, np.linspace(0.02, 0.75, 15)),  # a fine mesh: 200 elements
    ],
)
def test_sweep_equals_independent_full_solves(tipped, pin_stiffness, elements, positions):
    rig = (
        tipped
        if pin_stiffness is None
        else dataclasses.replace(tipped, pin=PinSpec(stiffness_n_m=pin_stiffness))
    )
    model = assemble_beam(rig, elements)
    sweep = sweep_first_mode(model, positions)
    reference = np.array([solve_modes(apply_pin(model, x), 1).eigenvalues[0] for x in positions])
    np.testing.assert_allclose(sweep.eigenvalue, reference, rtol=1e-8)


def test_sweep_single_dof_models_equal_serep_at_sensor(tipped):
    model = assemble_beam(tipped)
    a = np.array([0.1, 0.45, 0.8])
    sweep = sweep_first_mode(model, a)
    for i, x in enumerate(a):
        reduced = reduce_at_sensor(tipped, x, model)
        assert sweep.k_n_m[i] == pytest.approx(reduced.k_n_m, rel=1e-7)
        assert sweep.m_kg[i] == pytest.approx(reduced.m_kg, rel=1e-7)
        assert sweep.c_ns_m[i] == pytest.approx(reduced.c_ns_m, rel=1e-7)


def test_bare_beam_frequency_peaks_at_the_node_of_its_second_mode(steel_rig):
    # A cantilever with an intermediate rigid support: one constraint raises each frequency
    # at most to the next one of the free beam (Rayleigh's theorem of constraint), so f1 can
    # reach the free cantilever's f2 and no more, which it does where the support sits on
    # mode 2's node (that mode then does not see it): x/L = 0.7834 from the mode shape
    # cosh bx - cos bx - s (sinh bx - sin bx), bL = 4.694.
    import math

    from scipy.optimize import brentq

    b = brentq(lambda b: 1.0 + math.cos(b) * math.cosh(b), 4.0, 5.0)
    s = (math.cosh(b) + math.cos(b)) / (math.sinh(b) + math.sin(b))
    node = brentq(lambda x: math.cosh(b * x) - math.cos(b * x)
                  - s * (math.sinh(b * x) - math.sin(b * x)), 0.6, 0.9)
    a = np.linspace(0.5, 1.0, 501)  # 1 mm apart on the 1 m beam
    f = sweep_first_mode(assemble_beam(steel_rig), a).frequency_hz
    assert node == pytest.approx(0.78344, abs=1e-5)
    assert a[np.argmax(f)] == pytest.approx(node, abs=0.001)
    f2_free = natural_frequencies_hz(steel_rig, None, count=2)[1]
    assert f.max() == pytest.approx(f2_free, rel=1e-5)
    assert np.all(f <= f2_free * (1 + 1e-9))


def test_monotone_prefix():
    assert monotone_prefix(np.array([1, 2, 3, 2, 1])) == 3
    assert monotone_prefix(np.array([3, 2, 1])) == 3
    assert monotone_prefix(np.array([1, 1, 2])) == 1


def test_map_over_the_peak_is_refused(steel_rig):
    with pytest.raises(MapError, match="not monotone"):
        build_position_map(steel_rig, 0.3, 1.0, 41)


def test_default_range_is_invertible_and_ends_before_the_peak(steel_rig):
    m = build_position_map(steel_rig, count=51)
    assert m.increasing and m.position_range_m[1] < 0.8


def test_lookup_round_trip_and_out_of_range_flags(tipped):
    m = build_position_map(tipped, 0.05, 0.6, 61)
    a = np.linspace(0.06, 0.59, 17)
    back = m.position_at(m.frequency_at(a))
    np.testing.assert_allclose(back.position_m, a, atol=1e-6)  # 1 um
    # a position off the map has no frequency (not the end's, unflagged)
    assert np.isnan(m.frequency_at([0.04, 0.61])).all()
    assert np.isfinite(m.frequency_at(list(m.position_range_m))).all()
    assert back.in_range.all()
    lo, hi = m.frequency_range_hz
    out = m.position_at([lo * 0.9, hi * 1.1, np.nan])
    assert out.position_m[0] == m.position_range_m[0] and out.position_m[1] == m.position_range_m[1]
    assert not out.in_range[:2].any() and np.isnan(out.position_m[2])


@pytest.mark.parametrize("falling", [False, True])
def test_scalar_lookup_is_the_array_lookup(tipped, falling):
    m = build_position_map(tipped, 0.05, 0.6, 61)
    if falling:  # the other branch: frequency falling with position (a map beyond the peak)
        m = PositionMap(m.pin_position_m, m.frequency_hz[::-1].copy(), m.k_n_m, m.m_kg,
                        m.c_ns_m)
    lo, hi = m.frequency_range_hz
    f = np.r_[np.linspace(lo, hi, 200), m.frequency_hz, lo * 0.9, hi * 1.1, np.nan]
    array = m.position_at(f)
    for value, want, inside in zip(f, array.position_m, array.in_range, strict=True):
        got, got_inside = m.position_at_scalar(value)
        assert got_inside == inside
        if np.isnan(want):
            assert np.isnan(got)
        else:
            assert got == pytest.approx(want, rel=1e-13, abs=1e-15)
    # on a knot the cubic piece gives the table's own position; no position for inf
    assert m.position_at_scalar(float(m.frequency_hz[7]))[0] == pytest.approx(
        m.pin_position_m[7], abs=1e-15)
    assert np.isnan(m.position_at_scalar(np.inf)[0])
    assert np.isnan(m.position_at([np.inf]).position_m[0])


def test_pchip_lookup_between_samples_matches_fe_to_1e_4(tipped):
    coarse = build_position_map(tipped, 0.05, 0.6, 56)
    a = np.linspace(0.052, 0.598, 23)
    exact = sweep_first_mode(assemble_beam(tipped), a).frequency_hz
    assert np.max(np.abs(coarse.frequency_at(a) / exact - 1)) < 1e-4


def test_position_map_validates_columns():
    good = dict(
        pin_position_m=[0.1, 0.2, 0.3],
        frequency_hz=[10.0, 11.0, 12.0],
        k_n_m=[1.0, 1.0, 1.0],
        m_kg=[1.0, 1.0, 1.0],
        c_ns_m=[0.0, 0.0, 0.0],
    )
    PositionMap(**good)
    with pytest.raises(MapError, match="strictly increasing"):
        PositionMap(**{**good, "pin_position_m": [0.1, 0.1, 0.3]})
    with pytest.raises(MapError, match="not monotone"):
        PositionMap(**{**good, "frequency_hz": [10.0, 12.0, 11.0]})
    with pytest.raises(MapError, match="one length"):
        PositionMap(**{**good, "m_kg": [1.0, 1.0]})


def test_pin_on_the_sensor_has_a_frequency_but_no_single_dof_model(steel_rig):
    s = steel_rig.sensor.position_m
    sweep = sweep_first_mode(assemble_beam(steel_rig), np.array([s - 0.01, s, s + 0.01]))
    assert np.all(np.isfinite(sweep.frequency_hz))
    assert np.isnan(sweep.m_kg[1]) and np.all(np.isfinite(sweep.m_kg[[0, 2]]))
    m = build_position_map(steel_rig, s - 0.1, s + 0.1, 21)  # the grid hits s exactly
    with pytest.raises(MapError, match="on the sensor"):
        m.model_at(s)
    assert m.model_at(s - 0.05).k_n_m > 0


def test_a_damping_that_stops_the_first_mode_ringing_is_named(steel_rig):
    from fem.rig import DampingSpec

    # zeta_1 = pi f1 alpha: alpha = 0.05 s takes a first mode of a few hertz past 1
    heavy = dataclasses.replace(steel_rig, damping=DampingSpec(stiffness_proportional_s=0.05))
    with pytest.raises(MapError, match=r"'\[damping\] stiffness_proportional_s' = 0\.05 s gives"):
        build_position_map(heavy, 0.3, 0.6, count=5)
    light = dataclasses.replace(steel_rig, damping=DampingSpec(stiffness_proportional_s=1e-4))
    assert build_position_map(light, 0.3, 0.6, count=5).frequency_hz.size == 5
