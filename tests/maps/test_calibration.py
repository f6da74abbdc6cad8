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
    # the fitted values lie within a few standard errors of the truth, and those are sensible
    assert abs(result.axis.scale - 0.1) < 4 * result.standard_errors[0]
    assert 1e-6 < result.standard_errors[0] < 1e-2
    assert result.rig.instrumentation.position_m_per_v == result.axis.scale


def test_a_start_near_the_clamp_still_converges(steel_rig):
    # A rough starting axis that puts the lowest reading 2 mm from the clamp (inside the first
    # element): the fit's trial positions are clipped to the first node, where the rigid pin is
    # modelled, and the fit walks out to the true axis.
    rig = dataclasses.replace(
        steel_rig, instrumentation=InstrumentationSpec(position_m_per_v=0.1, position_offset_m=0.0)
    )
    volts = np.linspace(0.0, 4.0, 9)
    freqs = model_frequencies(rig, 0.04 + 0.1 * volts)
    start = dataclasses.replace(rig, instrumentation=InstrumentationSpec(
        position_m_per_v=0.1, position_offset_m=0.002))
    result = calibrate(start, Measurements(volts, freqs, "V"), ["position_offset"])
    assert result.axis.offset_m == pytest.approx(0.04, abs=1e-6)


@pytest.mark.parametrize("offset0", [-0.048, -0.02, 0.0, 0.01])
def test_offset_fit_converges_from_either_side_of_zero(steel_rig, offset0):
    # The fit's path crosses offset 0, where a relative difference step would vanish.
    rig = dataclasses.replace(
        steel_rig, instrumentation=InstrumentationSpec(position_m_per_v=0.1, position_offset_m=0.0)
    )
    volts = np.linspace(0.5, 4.5, 9)
    freqs = model_frequencies(rig, 0.04 + 0.1 * volts)
    start = dataclasses.replace(rig, instrumentation=InstrumentationSpec(
        position_m_per_v=0.1, position_offset_m=offset0))
    result = calibrate(start, Measurements(volts, freqs, "V"), ["position_offset"])
    assert result.axis.offset_m == pytest.approx(0.04, abs=1e-6)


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


@pytest.mark.parametrize(
    ("name", "true_value", "start_value"),
    [("pin_stiffness", 3.0e3, 1.0e5), ("clamp_stiffness", 2.0e2, 1.0e4),
     ("youngs_modulus", 180e9, 200e9)],
)
def test_recovers_stiffness_parameters(steel_rig, name, true_value, start_value):
    from maps.calibration import PositionAxis, apply_parameters

    def with_value(value):
        return apply_parameters(steel_rig, PositionAxis(1.0, 0.0), {name: value})[0]

    a = np.linspace(0.15, 0.7, 7)
    data = Measurements(a, model_frequencies(with_value(true_value), a), "m")
    result = calibrate(with_value(start_value), data, [name])
    assert result.values[0] == pytest.approx(true_value, rel=1e-4)
    assert 0 < result.standard_errors[0] < 0.01 * true_value
    assert not any(result.at_bound)


def test_recovers_a_position_offset_in_metres(steel_rig):
    a_true = np.linspace(0.15, 0.6, 6)
    data = Measurements(a_true - 0.012, model_frequencies(steel_rig, a_true), "m")
    result = calibrate(steel_rig, data, ["position_offset"])
    assert result.axis.offset_m == pytest.approx(0.012, abs=1e-6)


def test_unfitted_fields_survive(steel_rig):
    from fem import PinSpec
    from maps.calibration import PositionAxis, apply_parameters

    rig = dataclasses.replace(steel_rig, pin=PinSpec(stiffness_n_m=1e4, range_m=(0.1, 0.5)))
    new, _ = apply_parameters(rig, PositionAxis(1.0, 0.0), {"pin_stiffness": 2e4})
    assert new.pin.range_m == (0.1, 0.5) and new.pin.stiffness_n_m == 2e4


def test_unphysical_bounds_off_beam_points_and_undetermined_fits_are_refused(steel_rig):
    with pytest.raises(MapError, match="lower bound of pin_stiffness must be > 0"):
        calibrate(steel_rig, TABLE_1, ["pin_stiffness"], {"pin_stiffness": (0.0, 1e6)})
    with pytest.raises(MapError, match="lower bound of tip_mass must be >= 0"):
        calibrate(steel_rig, TABLE_1, ["tip_mass"], {"tip_mass": (-1.0, 1.0)})
    with pytest.raises(MapError, match="not fitted"):
        calibrate(steel_rig, TABLE_1, ["tip_mass"], {"thickness": (0.001, 0.01)})
    off = Measurements(np.array([0.2, 1.4]), np.array([10.0, 12.0]), "m", "pts.csv")
    with pytest.raises(MapError, match="pts.csv: point 2 .* off the beam"):
        calibrate(steel_rig, off, ["tip_mass"])
    same = Measurements(np.array([0.3, 0.3]), np.array([12.0, 12.0]), "m")
    with pytest.raises(MapError, match="do not determine"):
        calibrate(steel_rig, same, ["thickness", "youngs_modulus"])


def test_ds8_rig_reproduces_its_calibration_dwells():
    from importlib import resources

    table = resources.files("highrate") / "rigs" / "ds8_dwell_measurements.csv"
    lines = table.read_text().splitlines()
    steps = [lines[0]] + [line for line in lines[1:] if line.startswith("steps10")]
    rig = resolve_rig("dropbear-ds8")
    volts = np.array([float(line.split(",")[4]) for line in steps[1:]])
    freqs = np.array([float(line.split(",")[5]) for line in steps[1:]])
    inst = rig.instrumentation
    model = model_frequencies(rig, inst.position_offset_m + inst.position_m_per_v * volts)
    rms = 100 * np.sqrt(np.mean((model / freqs - 1) ** 2))
    assert rms < 0.40  # the rig's comment: 0.36 %
    refit = calibrate(rig, Measurements(volts, freqs, "V"), ["position_scale", "position_offset"])
    assert refit.axis.scale == pytest.approx(inst.position_m_per_v, rel=2e-3)
    assert refit.axis.offset_m == pytest.approx(inst.position_offset_m, abs=2e-4)
