"""Calibration recovers known parameters and meets the paper's Table 1."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fem import InstrumentationSpec, TipSpec
from highrate.rigs import resolve_rig
from maps import MapError
from maps.calibration import Measurements, calibrate, model_frequencies, read_measurements

TABLE_1 = Measurements(
    np.array([0.05, 0.10, 0.15, 0.20]), np.array([17.7, 21.0, 25.0, 31.0]), "m", "paper Table 1"
)


def test_recovers_thickness_and_tip_mass_from_synthetic_pairs(steel_rig):
    truth = dataclasses.replace(
        steel_rig,
        beam=dataclasses.replace(steel_rig.beam, thickness_m=0.0046),
        tip=TipSpec(mass_kg=0.21),
    )
    a = np.linspace(0.1, 0.6, 8)
    data = Measurements(a, model_frequencies(truth, a), "m")
    start = dataclasses.replace(steel_rig, tip=TipSpec(mass_kg=0.05))
    result = calibrate(start, data, ["thickness", "tip_mass"])
    assert result.values[0] == pytest.approx(0.0046, rel=1e-6)
    assert result.values[1] == pytest.approx(0.21, rel=1e-5)
    assert result.rms_percent < 1e-6


def test_recovers_volt_axis_and_reports_uncertainty(steel_rig):
    rig = dataclasses.replace(
        steel_rig, instrumentation=InstrumentationSpec(position_m_per_v=0.05, position_offset_m=0.0)
    )
    volts = np.linspace(0.5, 4.5, 9)
    true_axis = 0.04 + 0.1 * volts
    rng = np.random.default_rng(1)
    freqs = model_frequencies(rig, true_axis) * (1 + 1e-4 * rng.standard_normal(volts.size))
    result = calibrate(rig, Measurements(volts, freqs, "V"), ["position_scale", "position_offset"])
    assert result.axis.scale == pytest.approx(0.1, rel=1e-2)
    assert result.axis.offset_m == pytest.approx(0.04, abs=1e-3)
    # the fitted values lie within a few standard errors of the truth
    assert abs(result.axis.scale - 0.1) < 4 * result.standard_errors[0]
    assert result.rig.instrumentation.position_m_per_v == result.axis.scale


def test_paper_table_1_within_half_a_percent_rms():
    result = calibrate(resolve_rig("dropbear"), TABLE_1, ["thickness", "tip_mass"])
    assert result.rms_percent < 0.5
    # the built-in rig carries the result
    shipped = model_frequencies(resolve_rig("dropbear"), TABLE_1.reading)
    assert 100 * np.sqrt(np.mean((shipped / TABLE_1.frequency_hz - 1) ** 2)) < 0.5


def test_bad_requests(steel_rig, tmp_path):
    with pytest.raises(MapError, match="unknown calibration parameter"):
        calibrate(steel_rig, TABLE_1, ["colour"])
    with pytest.raises(MapError, match="cannot be fitted"):
        calibrate(
            steel_rig,
            Measurements(np.array([0.1]), np.array([10.0]), "m"),
            ["thickness", "tip_mass"],
        )
    bad = tmp_path / "m.csv"
    bad.write_text("position_m,frequency_hz\n0.1,abc\n")
    with pytest.raises(MapError, match="line 2"):
        read_measurements(bad)
    bad.write_text("where,frequency_hz\n0.1,3\n")
    with pytest.raises(MapError, match="position_m"):
        read_measurements(bad)


def test_shipped_table_1_file_recalibrates_the_builtin_rig():
    from importlib import resources

    path = resources.files("highrate") / "rigs" / "paper_table1.csv"
    data = read_measurements(str(path))
    np.testing.assert_array_equal(data.frequency_hz, TABLE_1.frequency_hz)
    result = calibrate(resolve_rig("dropbear"), data, ["thickness", "tip_mass"])
    rig = resolve_rig("dropbear")
    assert result.values[0] == pytest.approx(rig.beam.thickness_m, rel=1e-3)
    assert result.values[1] == pytest.approx(rig.tip.mass_kg, rel=1e-2)
