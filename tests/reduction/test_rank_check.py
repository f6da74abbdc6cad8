"""The SEREP rank check at its boundary: a pin at the sensor leaves no model."""

from __future__ import annotations

import pytest

from reduction import ReductionError, reduce_at_sensor


@pytest.mark.parametrize("offset_m", [1e-12, 1e-9])
def test_a_pin_within_nanometres_of_the_sensor_is_refused(steel_rig, offset_m):
    # phi_1(s) ~ 1e-9 of the mode's amplitude: m = 1/phi_s^2 would be ~1e18 kg, not a model
    with pytest.raises(ReductionError, match="no deflection at the sensor"):
        reduce_at_sensor(steel_rig, steel_rig.sensor.position_m + offset_m)
    # a micrometre away the (large but finite) model is still given
    assert reduce_at_sensor(steel_rig, steel_rig.sensor.position_m + 1e-4).m_kg > 0
