"""The position's uncertainty never says less than "the roller is somewhere on its travel"."""

from __future__ import annotations

import numpy as np
import pytest

from estimator.tracking import T_TRAVEL_HI, T_TRAVEL_LO, _spread_on


@pytest.mark.parametrize("v", [0.08, 0.1, 0.19, 0.25, 0.3, 0.5])
def test_the_spread_is_the_rms_distance_to_a_point_anywhere_on_the_travel(v):
    lo, hi = 0.08, 0.30
    points = np.linspace(lo, hi, 200_001)
    rms = np.sqrt(np.mean((points - min(v, hi)) ** 2))  # numerical quadrature, v clipped
    assert _spread_on(v, lo, hi) == pytest.approx(rms, rel=1e-4)
    far = max(min(v, hi) - lo, hi - min(v, hi))
    assert 2 * _spread_on(v, lo, hi) >= far * (1 - 1e-12)  # the 2-sigma band reaches it


def test_twice_the_spread_just_reaches_the_farther_end_a_third_of_the_way_along():
    # 4 r^2 = far^2 where the near end is half as far as the far one: the bound is tight
    assert 2 * _spread_on(1.0 / 3.0, 0.0, 1.0) == pytest.approx(2.0 / 3.0, rel=1e-12)


def test_the_output_stage_knows_the_travel_from_the_maps_inverse():
    import highrate
    from highrate.runtime.settings import resolve_settings
    from highrate.runtime.tracker import tracking_tables

    rig = highrate.load_rig("dropbear-ds8")
    settings = resolve_settings(rig.setup, None, "cl", base_source=rig.source)
    o = tracking_tables(rig.setup, settings, 5000.0, None).parameter_array()
    lo, hi = rig.position_map().position_range_m
    assert (o[T_TRAVEL_LO], o[T_TRAVEL_HI]) == pytest.approx((lo, hi), abs=1e-9)


@pytest.mark.parametrize("falling", [False, True])
def test_the_travel_comes_from_either_branch_of_a_map(falling):
    import highrate
    from estimator.tracking import TrackingTables
    from maps import PositionMap

    m = highrate.load_rig("dropbear-ds8").position_map()
    if falling:  # frequency falling with position: the inverse's ends swap
        m = PositionMap(m.pin_position_m, m.frequency_hz[::-1].copy(), m.k_n_m, m.m_kg,
                        m.c_ns_m)
    knots, coefficients = m.inverse_pieces()
    o = TrackingTables(fs_hz=5000.0, w0_squared=1.0, fixed_frequency_hz=30.0,
                       map_knots_hz=knots, map_coefficients=coefficients).parameter_array()
    assert (o[T_TRAVEL_LO], o[T_TRAVEL_HI]) == pytest.approx(m.position_range_m, abs=1e-12)
