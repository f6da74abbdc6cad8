"""A volt axis fitted on a rig that has none: the start from the readings' span, and the error."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fem import InstrumentationSpec
from maps import MapError
from maps.calibration import Measurements, calibrate, model_frequencies


def _volt_data(rig, scale, offset_m):
    volts = np.linspace(0.5, 4.5, 9)
    return Measurements(volts, model_frequencies(rig, offset_m + scale * volts), "V")


@pytest.mark.parametrize(("scale", "offset_m"), [(0.1, 0.04), (0.06, 0.12)])
def test_the_axis_is_found_from_the_frequencies_alone(steel_rig, scale, offset_m):
    # no [instrumentation] position_m_per_v: the start maps the readings onto the travel
    rig = dataclasses.replace(steel_rig, instrumentation=InstrumentationSpec())
    result = calibrate(rig, _volt_data(rig, scale, offset_m), ["position_scale", "position_offset"])
    assert result.axis.scale == pytest.approx(scale, rel=1e-4)
    assert result.axis.offset_m == pytest.approx(offset_m, abs=1e-5)
    assert result.rig.instrumentation.position_m_per_v == result.axis.scale


def test_the_start_follows_the_pin_travel_when_the_rig_gives_one(steel_rig):
    rig = dataclasses.replace(steel_rig, instrumentation=InstrumentationSpec(),
                              pin=dataclasses.replace(steel_rig.pin, range_m=(0.1, 0.5)))
    result = calibrate(rig, _volt_data(rig, 0.1, 0.04), ["position_scale", "position_offset"])
    assert result.axis.scale == pytest.approx(0.1, rel=1e-4)


def test_volts_without_an_axis_say_what_to_do(steel_rig):
    rig = dataclasses.replace(steel_rig, instrumentation=InstrumentationSpec())
    with pytest.raises(MapError, match=r"position_m_per_v.*position_scale,position_offset"):
        calibrate(rig, _volt_data(steel_rig, 0.1, 0.04), ["thickness"])
    with pytest.raises(MapError, match="position_m_per_v"):
        calibrate(rig, _volt_data(steel_rig, 0.1, 0.04), ["thickness", "position_scale"])


def test_readings_all_alike_cannot_give_an_axis(steel_rig):
    rig = dataclasses.replace(steel_rig, instrumentation=InstrumentationSpec())
    same = Measurements(np.full(4, 2.0), np.array([20.0, 21.0, 22.0, 23.0]), "V", "meas.csv")
    with pytest.raises(MapError, match="meas.csv: every reading is 2 V"):
        calibrate(rig, same, ["position_scale", "position_offset"])
