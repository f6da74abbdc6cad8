"""`highrate map` and `highrate calibrate`: from a rig file to MAP.h5 and a plot, and back."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fem import load_rig_file
from highrate.cli import main
from maps import load_map


def test_map_writes_file_and_plot(tmp_path, capsys):
    out, png = tmp_path / "m.h5", tmp_path / "m.png"
    assert (
        main(
            [
                "map",
                "dropbear",
                "--out",
                str(out),
                "--count",
                "31",
                "--plot",
                str(png),
                "--start",
                "0.05",
                "--stop",
                "0.2",
                "--json",
            ]
        )
        == 0
    )
    info = json.loads(capsys.readouterr().out)
    assert info["count"] == 31 and png.stat().st_size > 10_000
    m = load_map(out)
    assert m.frequency_hz[0] == pytest.approx(17.7, rel=0.02)


def test_map_over_non_invertible_range_exits_2(tmp_path, capsys):
    assert (
        main(
            [
                "map",
                "dropbear",
                "--out",
                str(tmp_path / "m.h5"),
                "--start",
                "0.05",
                "--stop",
                "0.505",
            ]
        )
        == 2
    )
    assert "not monotone" in capsys.readouterr().err
    assert not (tmp_path / "m.h5").exists()


def test_calibrate_writes_a_loadable_rig(tmp_path, capsys):
    csv = tmp_path / "table1.csv"
    csv.write_text("position_m,frequency_hz\n0.05,17.7\n0.10,21.0\n0.15,25.0\n0.20,31.0\n")
    out = tmp_path / "new.toml"
    assert (
        main(
            [
                "calibrate",
                "dropbear",
                "--measurements",
                str(csv),
                "--fit",
                "thickness,tip_mass",
                "--out",
                str(out),
                "--json",
            ]
        )
        == 0
    )
    info = json.loads(capsys.readouterr().out)
    assert info["rms_percent"] < 0.5
    rig = load_rig_file(out)
    assert rig.beam.thickness_m == pytest.approx(info["parameters"]["thickness"])
    assert "rms residual" in out.read_text()


def test_calibrate_the_ds8_axis_from_its_10steps_trials(tmp_path, capsys):
    # what the dropbear-ds8 rig's comments say, reproduced: the 20 dwells at 6 stops, the
    # uncertainties from the stops (the residuals are model error shared within a stop)
    from importlib import resources

    table = resources.files("highrate") / "rigs" / "ds8_dwell_measurements.csv"
    out = tmp_path / "ds8.toml"
    assert main(["calibrate", "dropbear-ds8", "--measurements", str(table),
                 "--trials", "steps10_test0,steps10_test1",
                 "--fit", "position_scale,position_offset", "--out", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert len(info["residuals_percent"]) == 20 and info["stops"] == 6
    assert info["uncertainty_basis"] == "stops" and info["degrees_of_freedom"] == 4
    assert info["lack_of_fit_p"] < 1e-8
    assert info["parameters"]["position_scale"] == pytest.approx(0.05626, abs=1e-5)
    assert info["standard_errors"]["position_scale"] == pytest.approx(0.00076, abs=2e-5)
    assert info["standard_errors"]["position_offset"] == pytest.approx(0.0019, abs=1e-4)
    assert info["correlations"][0][1] == pytest.approx(-0.96, abs=0.01)
    assert "each position counts once" in out.read_text()
    assert main(["calibrate", "dropbear-ds8", "--measurements", str(table), "--trials", "nope",
                 "--fit", "position_offset", "--out", str(out)]) == 2
    assert "no rows of trial(s) nope" in capsys.readouterr().err
    assert main(["calibrate", "dropbear-ds8", "--measurements", str(table), "--trials", " , ",
                 "--fit", "position_offset", "--out", str(out)]) == 2
    assert "--trials ' , ': no trial names" in capsys.readouterr().err


def test_calibrate_writes_the_position_uncertainty_the_rig_then_uses(tmp_path, capsys):
    # an offset-only fit: its part is the same everywhere, the model error's grows where the
    # map is flat; the table is their quadrature sum, and the rig file carries it
    from importlib import resources

    from highrate.rigs import resolve_rig
    from maps.calibration import model_frequencies

    table = resources.files("highrate") / "rigs" / "ds8_dwell_measurements.csv"
    out = tmp_path / "ds8.toml"
    assert main(["calibrate", "dropbear-ds8", "--measurements", str(table),
                 "--trials", "steps10_test0,steps10_test1", "--fit", "position_offset",
                 "--out", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    rig = resolve_rig(out)
    written = np.array(rig.calibration.position_std_m)
    assert written.tolist() == info["position_std_m"]
    a = written[:, 0]
    assert a[0] == pytest.approx(0.05) and a[-1] == pytest.approx(0.20) and a.size == 7
    h = 1e-5
    slope = (model_frequencies(rig, a + h) - model_frequencies(rig, a - h)) / (2 * h)
    rms = np.sqrt(np.mean(np.square(info["residuals_percent"]))) / 100
    model_error = rms * model_frequencies(rig, a) / np.abs(slope)
    expected = np.hypot(info["standard_errors"]["position_offset"], model_error)
    np.testing.assert_allclose(written[:, 1], expected, rtol=2e-3)
    assert rig.instrumentation.accelerometer_range_m_s2 == pytest.approx(49.03)


def test_a_metres_table_says_its_fitted_axis_is_not_stored_in_the_rig(tmp_path, capsys):
    from highrate.rigs import resolve_rig
    from maps.calibration import model_frequencies

    rig = resolve_rig("dropbear-ds8")
    a_true = np.linspace(0.06, 0.18, 6)
    table = tmp_path / "m.csv"
    rows = zip(a_true - 0.004, model_frequencies(rig, a_true), strict=True)
    table.write_text("position_m,frequency_hz\n" + "".join(f"{a},{f}\n" for a, f in rows))
    out = tmp_path / "cal.toml"
    assert main(["calibrate", "dropbear-ds8", "--measurements", str(table),
                 "--fit", "position_offset", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "the readings are in metres" in err and "holds an axis for volts only" in err
    assert "Position axis (not stored in the rig)" in out.read_text()
