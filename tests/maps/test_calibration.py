"""Calibration recovers known parameters and meets the paper's Table 1."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fem import InstrumentationSpec, TipSpec
from highrate.rigs import resolve_rig
from maps import MapError
from maps.calibration import (
    LACK_OF_FIT_P,
    Measurements,
    calibrate,
    model_frequencies,
    read_measurements,
)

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
    with pytest.raises(MapError, match="do not determine .*1 distinct position"):
        calibrate(steel_rig, same, ["thickness", "position_offset"])
    # without a tip mass f scales with t sqrt(E) exactly: distinct positions do not help, and
    # one of the two is reported undetermined (round-off keeps the Jacobian from singular)
    a = np.linspace(0.2, 0.6, 5)
    rng = np.random.default_rng(1)
    spread = Measurements(a, model_frequencies(steel_rig, a) * (1 + 1e-3 * rng.standard_normal(5)),
                          "m")
    result = calibrate(steel_rig, spread, ["thickness", "youngs_modulus"])
    assert sum(result.undetermined) == 1
    # with a tip mass they differ (the tip's inertia does not scale with t): a fit, not an error
    tipped = dataclasses.replace(steel_rig, tip=TipSpec(mass_kg=0.3))
    spread = Measurements(a, model_frequencies(tipped, a) * (1 + 1e-5 * rng.standard_normal(5)),
                          "m")
    result = calibrate(tipped, spread, ["thickness", "youngs_modulus"])
    assert not any(result.undetermined)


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


def _independent_standard_errors(columns: list[np.ndarray], residuals: np.ndarray) -> np.ndarray:
    """Gauss-Newton standard errors from derivative columns computed by the test itself."""
    jac = np.column_stack(columns)
    n, p = jac.shape
    s2 = residuals @ residuals / (n - p)
    return np.sqrt(np.diag(s2 * np.linalg.inv(jac.T @ jac)))


def test_standard_errors_equal_an_independent_gauss_newton_computation(steel_rig):
    # Central differences of the model (not the fit's forward differences), s^2 with n - p
    # degrees of freedom, the inverse of J^T J, and log10 parameters back in natural units:
    # a wrong divisor (sqrt(7/9) here), scale or missing inverse fails this by far more than 2 %
    rig = dataclasses.replace(
        steel_rig, instrumentation=InstrumentationSpec(position_m_per_v=0.1, position_offset_m=0.04)
    )
    volts = np.linspace(0.5, 4.5, 9)
    rng = np.random.default_rng(7)
    freqs = model_frequencies(rig, 0.04 + 0.1 * volts) * (1 + 2e-3 * rng.standard_normal(9))
    result = calibrate(rig, Measurements(volts, freqs, "V"), ["position_scale", "position_offset"])
    assert result.uncertainty_basis == "points" and result.degrees_of_freedom == 7
    a = result.axis(volts)
    h = 1e-5
    dfda = (model_frequencies(result.rig, a + h) - model_frequencies(result.rig, a - h)) / (2 * h)
    expected = _independent_standard_errors([dfda * volts / freqs, dfda / freqs],
                                            result.relative_residuals)
    np.testing.assert_allclose(result.standard_errors, expected, rtol=0.02)
    # the correlation of scale and offset, from the same matrix
    jac = np.column_stack([dfda * volts / freqs, dfda / freqs])
    cov = np.linalg.inv(jac.T @ jac)
    assert result.correlations[0, 1] == pytest.approx(cov[0, 1] / np.sqrt(cov[0, 0] * cov[1, 1]),
                                                      abs=0.01)

    # a stiffness fitted in log10 (a spring pin): its error in N/m, not in decades
    from maps.calibration import PositionAxis, apply_parameters

    def with_pin(k):
        return apply_parameters(steel_rig, PositionAxis(1.0, 0.0), {"pin_stiffness": k})[0]

    a = np.linspace(0.15, 0.7, 8)
    freqs = model_frequencies(with_pin(3e3), a) * (1 + 2e-3 * rng.standard_normal(8))
    result = calibrate(with_pin(1e4), Measurements(a, freqs, "m"), ["pin_stiffness"])
    k = result.values[0]
    dfdk = (model_frequencies(with_pin(k * 1.0001), a)
            - model_frequencies(with_pin(k / 1.0001), a)) / (k * 1.0001 - k / 1.0001)
    expected = _independent_standard_errors([dfdk / freqs], result.relative_residuals)
    assert result.standard_errors[0] == pytest.approx(expected[0], rel=0.02)


def test_replicates_with_a_model_error_per_stop_count_each_stop_once(steel_rig):
    # 5 stops x 4 repeats: a model error of 0.3 % shared by the repeats of a stop, and 0.02 %
    # of scatter within it. The 20 residuals are not independent; the errors then come from
    # the 5 stop means (3 degrees of freedom), as an independent fit to those means gives them
    rng = np.random.default_rng(11)
    stops = np.linspace(0.2, 0.6, 5)
    shared = 3e-3 * rng.standard_normal(5)
    a = np.repeat(stops, 4) + 1e-5 * rng.standard_normal(20)  # repeat readings differ a little
    truth = dataclasses.replace(steel_rig, tip=TipSpec(mass_kg=0.2))
    freqs = model_frequencies(truth, a) * (1 + np.repeat(shared, 4)
                                           + 2e-4 * rng.standard_normal(20))
    result = calibrate(truth, Measurements(a, freqs, "m"), ["position_offset", "tip_mass"])
    assert result.stops == 5 and result.uncertainty_basis == "stops"
    assert result.degrees_of_freedom == 3 and result.lack_of_fit_p < 1e-6
    assert result.repeatability_percent == pytest.approx(0.02, rel=0.5)  # the scatter put in
    # the pure error from the residuals themselves: their scatter about each stop's mean, on
    # n - G = 20 - 5 degrees of freedom
    r = result.relative_residuals
    within = r - np.repeat(r.reshape(5, 4).mean(axis=1), 4)
    assert result.repeatability_percent == pytest.approx(
        100 * np.sqrt(np.sum(within**2) / (20 - 5)), rel=1e-9)
    # independently: residuals and central-difference derivatives averaged per stop
    from maps.calibration import apply_parameters

    fitted = result.rig
    pos = result.positions_m
    h = 1e-5
    dfda = (model_frequencies(fitted, pos + h) - model_frequencies(fitted, pos - h)) / (2 * h)
    mass = result.values[1]
    heavier = apply_parameters(fitted, result.axis, {"tip_mass": mass + 1e-4})[0]
    lighter = apply_parameters(fitted, result.axis, {"tip_mass": mass - 1e-4})[0]
    dfdm = (model_frequencies(heavier, pos) - model_frequencies(lighter, pos)) / 2e-4
    group = np.repeat(np.arange(5), 4)

    def per_stop(values):
        return np.bincount(group, values) / 4

    expected = _independent_standard_errors(
        [per_stop(dfda / freqs), per_stop(dfdm / freqs)], per_stop(result.relative_residuals))
    np.testing.assert_allclose(result.standard_errors, expected, rtol=0.02)
    # treating the 20 points as independent would have claimed about 2x less
    points = _independent_standard_errors([dfda / freqs, dfdm / freqs], result.relative_residuals)
    assert np.all(result.standard_errors > 1.5 * points)

    # the same stops with independent scatter only: no lack of fit, the points' formula holds
    freqs = model_frequencies(truth, a) * (1 + 2e-4 * rng.standard_normal(20))
    result = calibrate(truth, Measurements(a, freqs, "m"), ["position_offset"])
    assert result.uncertainty_basis == "points" and result.lack_of_fit_p > LACK_OF_FIT_P
    assert result.degrees_of_freedom == 19


def _data_that_want_a_negative_tip_mass(rig):
    # frequencies 0.3 % high at the last position and 0.3 % low at the first, against the
    # model: a tip mass would have to be negative to follow, a clamp more than rigid
    a = np.linspace(0.2, 0.6, 7)
    freqs = model_frequencies(rig, a + 0.01) * (1 - 3e-3 * (a - 0.4) / 0.2)
    return Measurements(a, freqs, "m")


def test_a_parameter_at_its_bound_is_held_there_and_the_others_keep_their_errors(steel_rig):
    # the fitted tip mass goes to 0, to round-off above it (1e-22 kg, which the optimiser's own
    # active-bound test can miss): it is flagged, has no standard error, and the offset's error
    # is the one of a fit without it
    data = _data_that_want_a_negative_tip_mass(steel_rig)
    both = calibrate(steel_rig, data, ["tip_mass", "position_offset"])
    alone = calibrate(steel_rig, data, ["position_offset"])
    assert both.at_bound == (True, False) and both.values[0] < 1e-9
    assert np.isnan(both.standard_errors[0])
    assert both.standard_errors[1] == pytest.approx(alone.standard_errors[0], rel=1e-3)
    assert "at its bound" in "\n".join(both.report_lines())


def test_a_parameter_the_data_do_not_constrain_is_reported_undetermined(steel_rig):
    # a clamp spring fitted to data that want it stiffer than rigid, with a bound far out: it
    # wanders off to 1e10-1e15 N m/rad, where f no longer depends on it, without reaching the
    # bound. Its standard error would be a huge number that inflates the offset's: it is
    # flagged undetermined, has no standard error, and is held for the offset's error
    data = _data_that_want_a_negative_tip_mass(steel_rig)
    result = calibrate(steel_rig, data, ["clamp_stiffness", "position_offset"],
                       {"clamp_stiffness": (1.0, 1e16)})
    alone = calibrate(steel_rig, data, ["position_offset"])
    assert result.undetermined == (True, False) and not any(result.at_bound)
    assert result.values[0] > 1e9 and np.isnan(result.standard_errors[0])
    # the same fit, but the spring was fitted and costs a degree of freedom (5 against 6)
    assert result.degrees_of_freedom == alone.degrees_of_freedom - 1 == 5
    assert result.standard_errors[1] == pytest.approx(alone.standard_errors[0] * np.sqrt(6 / 5),
                                                      rel=1e-3)
    assert "not determined by these data" in "\n".join(result.report_lines())


def test_a_fitted_axis_inside_the_first_element_is_refused(steel_rig):
    # Readings taken 4-200 mm from the clamp on a beam modelled with 1000 elements (1 mm), fitted
    # with the 100-element rig (10 mm elements): the best offset puts the lowest reading 4 mm
    # from the clamp, inside the first element, where the search clips trial positions to the
    # first node. Such a fit is refused rather than reported with that point at the node (a fit
    # of the ds8 dwells with thickness and a clamp spring can put home at 2.4 mm).
    fine = dataclasses.replace(steel_rig, mesh=dataclasses.replace(steel_rig.mesh, elements=1000))
    volts = np.linspace(0.0, 4.0, 9)
    readings = Measurements(volts, model_frequencies(fine, 0.004 + 0.049 * volts), "V")
    rig = dataclasses.replace(steel_rig, instrumentation=InstrumentationSpec(
        position_m_per_v=0.049, position_offset_m=0.02))
    with pytest.raises(MapError, match=r"point 1 .* inside the first element"):
        calibrate(rig, readings, ["position_offset"])
    # with the lowest reading left out, the same fit is fine and finds the offset
    rest = Measurements(volts[1:], readings.frequency_hz[1:], "V")
    assert calibrate(rig, rest, ["position_offset"]).axis.offset_m == pytest.approx(0.004,
                                                                                   abs=2e-4)


def test_measurements_of_chosen_trials(tmp_path):
    path = tmp_path / "m.csv"
    path.write_text("trial,pinloc_v,frequency_hz\na,1.0,20\nb,2.0,25\na,3.0,30\n")
    data = read_measurements(path, trials=["a"])
    np.testing.assert_array_equal(data.reading, [1.0, 3.0])
    assert data.source.endswith("(trials a)")
    with pytest.raises(MapError, match=r"no rows of trial\(s\) c \(its trials: a, b\)"):
        read_measurements(path, trials=["a", "c"])
    (tmp_path / "n.csv").write_text("pinloc_v,frequency_hz\n1.0,20\n")
    with pytest.raises(MapError, match="no 'trial' column"):
        read_measurements(tmp_path / "n.csv", trials=["a"])


def test_stops_are_positions_not_fractions_of_the_readings_span(steel_rig):
    from maps.calibration import replicate_stops

    # four repeats of one stop are one position (0.5 % of their own span made them four) ...
    rng = np.random.default_rng(2)
    one = 0.3 + 2e-5 * rng.standard_normal(4)
    assert set(replicate_stops(one, 1e-3)) == {0}
    with pytest.raises(MapError, match="1 distinct position"):
        calibrate(steel_rig, Measurements(one, model_frequencies(steel_rig, one), "m"),
                  ["thickness", "position_offset"])
    # ... and a dense sweep stays a sweep (chaining by gaps merged 250 positions into one)
    dense = np.linspace(0.05, 0.20, 250)
    assert replicate_stops(dense, 0.5e-3).max() + 1 > 100
    assert list(replicate_stops(np.array([0.0, 0.4, 0.8, 1.2, 5.0]), 1.0)) == [0, 0, 0, 1, 2]


def test_as_many_stops_as_parameters_warns_and_as_many_points_gives_no_errors(steel_rig):
    tipped = dataclasses.replace(steel_rig, tip=TipSpec(mass_kg=0.2))
    rng = np.random.default_rng(4)
    a = np.repeat([0.3, 0.5], 2) + 1e-5 * rng.standard_normal(4)
    freqs = model_frequencies(tipped, a) * (1 + 1e-4 * rng.standard_normal(4))
    result = calibrate(tipped, Measurements(a, freqs, "m"), ["thickness", "tip_mass"])
    assert result.stops == 2 and result.lack_of_fit_p is None
    assert "the errors come from the repeats' scatter alone" in "\n".join(result.report_lines())
    # n = p: no residual variance, so no errors, and no parameter called undetermined for it
    a = np.array([0.3, 0.5])
    result = calibrate(tipped, Measurements(a, model_frequencies(tipped, a) * 1.001, "m"),
                       ["thickness", "tip_mass"])
    assert result.degrees_of_freedom == 0 and not any(result.undetermined)
    assert np.isnan(result.standard_errors).all()


def test_stops_of_unequal_size_get_the_covariance_of_the_point_weighted_fit(steel_rig):
    # 10 repeats at one stop and 1 at each of four others, one error per stop: the fit weighs
    # the first stop 10 times; its covariance, computed here from the per-point Jacobian and the
    # stop membership, tau^2 (J^T J)^-1 J^T E E^T J (J^T J)^-1 (the means' formula is 15 % off)
    truth = dataclasses.replace(steel_rig, tip=TipSpec(mass_kg=0.2))
    rng = np.random.default_rng(3)
    counts = np.array([10, 1, 1, 1, 1])
    a = np.repeat([0.2, 0.3, 0.4, 0.5, 0.6], counts) + 1e-5 * rng.standard_normal(14)
    freqs = model_frequencies(truth, a + 0.01) * (
        1 + np.repeat(3e-3 * rng.standard_normal(5), counts) + 1e-5 * rng.standard_normal(14))
    result = calibrate(truth, Measurements(a, freqs, "m"), ["position_offset"])
    assert result.uncertainty_basis == "stops" and result.degrees_of_freedom == 4
    pos = result.positions_m
    h = 1e-5
    jac = ((model_frequencies(result.rig, pos + h) - model_frequencies(result.rig, pos - h))
           / (2 * h) / freqs)[:, None]
    member = np.repeat(np.eye(5), counts, axis=0)  # E, points x stops
    rbar = member.T @ result.relative_residuals / counts
    jbar = member.T @ jac / counts[:, None]
    weight = np.diag(counts.astype(float))
    hat = jbar @ np.linalg.inv(jbar.T @ weight @ jbar) @ jbar.T @ weight
    tau2 = rbar @ rbar / np.trace((np.eye(5) - hat).T @ (np.eye(5) - hat))
    inv = np.linalg.inv(jac.T @ jac)
    expected = np.sqrt(tau2 * inv @ jac.T @ member @ member.T @ jac @ inv)[0, 0]
    assert result.standard_errors[0] == pytest.approx(expected, rel=0.02)
    means_formula = np.sqrt(rbar @ rbar / 4 * np.linalg.inv(jbar.T @ jbar))[0, 0]
    assert abs(means_formula / expected - 1) > 0.05  # so the test can tell the two apart


def test_a_measurements_cell_beyond_the_csv_field_limit_is_one_line(tmp_path):
    path = tmp_path / "meas.csv"
    path.write_text("frequency_hz,position_m\n" + "1" * 200_000 + ",0.1\n")
    with pytest.raises(MapError, match=r"meas\.csv: not a measurements CSV file \(field larger"):
        read_measurements(path)
