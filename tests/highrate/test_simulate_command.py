"""`highrate simulate` and `simulate_recording`: determinism, ranges, sample rates, the file,
`highrate estimate` on it, bad input."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

import highrate
from highrate.cli import main
from highrate.errors import UserError
from highrate.io.readers import read_time_series
from highrate.rigs import resolve_rig
from highrate.simulation import simulate_recording
from highrate.simulation.recording import MAX_SAMPLES


@pytest.fixture(scope="module")
def ds8():
    return resolve_rig("dropbear-ds8")


def test_same_seed_same_arrays_other_seed_other_arrays(ds8):
    a = simulate_recording(ds8, "random", 2.0, 5_000.0, 7)
    b = simulate_recording(ds8, "random", 2.0, 5_000.0, 7)
    c = simulate_recording(ds8, "random", 2.0, 5_000.0, 8)
    np.testing.assert_array_equal(a.acceleration_m_s2, b.acceleration_m_s2)
    np.testing.assert_array_equal(a.pin_position_m, b.pin_position_m)
    assert not np.array_equal(a.acceleration_m_s2, c.acceleration_m_s2)


@pytest.mark.parametrize("fs_hz, seconds", [(2_500.0, 3.0), (51_200.0, 1.5)])
def test_sample_rates_from_2_5_to_51_2_ks(ds8, fs_hz, seconds):
    rec = simulate_recording(ds8, "steps", seconds, fs_hz, 0)
    assert rec.samples == int(seconds * fs_hz) and rec.fs_hz == fs_hz
    assert np.max(rec.modal_frequencies_hz) < 0.45 * fs_hz
    assert rec.mode_count >= 3
    lo, hi = ds8.pin.range_m
    assert lo <= rec.pin_position_m.min() and rec.pin_position_m.max() <= hi
    f1 = rec.mode1_frequency_hz
    assert 25.0 < f1.min() < f1.max() < 47.0
    # the roller moves, and the beam rings in g's, not in micro-g's or in kilo-g's
    assert 0.3 < np.max(np.abs(rec.acceleration_m_s2)) / 9.80665 < 5.0


def test_a_sample_rate_below_mode_1_is_refused(ds8):
    with pytest.raises(ValueError, match=r"a sample rate of 80 Hz is too low for dropbear-ds8: "
                                         r"mode 1 reaches 4\d\.\d+ Hz over the travel"):
        simulate_recording(ds8, "random", 1.0, 80.0, 0)


def test_file_round_trips_and_estimate_reads_it(tmp_path, capsys):
    out = tmp_path / "rec.h5"
    assert main(["simulate", "dropbear-ds8", "--out", str(out), "--fs", "5000",
                 "--schedule", "steps", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["samples"] == out.exists() * info["samples"] > 0
    assert info["moves"] == 10 and info["fs_hz"] == 5000.0 and info["clipped"] == 0
    series = read_time_series(out)
    assert series.fs_hz == 5000.0
    assert series.units == {"acceleration": "m/s^2", "pin_position": "m"}
    rec = simulate_recording(resolve_rig("dropbear-ds8"), "steps", None, 5000.0, 0)
    np.testing.assert_array_equal(series.channel("acceleration"), rec.acceleration_m_s2)
    np.testing.assert_array_equal(series.channel("pin_position"), rec.pin_position_m)
    with h5py.File(out) as h5:
        assert h5.attrs["rig_name"] == "dropbear-ds8" and h5.attrs["seed"] == 0
        assert h5["simulation/mode1_frequency_hz"].shape == (rec.samples,)
    assert main(["estimate", str(out), "--rig", "dropbear-ds8", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    accuracy = result["accuracy"]
    assert accuracy["dwells"] == 10
    assert 0.0 <= accuracy["median_error"] < 0.05
    assert accuracy["median_position_error_mm"] < 20.0


def test_same_seed_writes_the_same_bytes(tmp_path):
    paths = [tmp_path / "a.h5", tmp_path / "b.h5"]
    for path in paths:
        assert main(["simulate", "dropbear-ds8", "--out", str(path), "--fs", "2500",
                     "--duration", "1.5", "--seed", "5"]) == 0
    assert paths[0].read_bytes() == paths[1].read_bytes()


def test_summary_line_and_csv_schedule(tmp_path, capsys):
    csv = tmp_path / "path.csv"
    csv.write_text("time_s,position_m\n0,0.06\n0.3,0.06\n0.5,0.15\n1.5,0.15\n")
    out = tmp_path / "rec.h5"
    assert main(["simulate", "dropbear-ds8", "--out", str(out), "--schedule", str(csv),
                 "--fs", "2500", "--seed", "3"]) == 0
    text = capsys.readouterr().out
    assert "dropbear-ds8: 3750 samples, 1.50 s at 2500 Hz, 1 moves" in text
    assert "60.0-150.0 mm" in text and f"wrote {out}" in text


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--fs", "0"], "--fs must be a positive number of Hz"),
        (["--fs", "50"], "a sample rate of 50 Hz is too low for dropbear-ds8"),
        (["--duration", "-1"], "--duration must be a positive number"),
        (["--duration", "1e6"], f"more than the {MAX_SAMPLES:,}"),
        (["--seed", "-2"], "--seed must be a whole number >= 0"),
        (["--schedule", "zigzag"], "schedule 'zigzag': not random, steps and no such CSV"),
        (["--schedule", "missing.csv"], "missing.csv: no such schedule file"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch, extra, message):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "dropbear-ds8", "--out", "rec.h5", *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "rec.h5").exists()


def test_the_python_front_door_names_its_own_parameters(tmp_path):
    one_waypoint = tmp_path / "one.csv"
    one_waypoint.write_text("time_s,position_m\n0,0.1\n")
    for kwargs, message in (
            ({"fs_hz": -1.0}, "fs_hz: the sample rate must be a finite number of Hz > 0, got -1"),
            ({"duration_s": 0.0}, "duration_s: the duration must be a positive number"),
            ({"seed": -1}, "seed: must be a whole number >= 0, got -1"),
            ({"seed": 1.5}, "seed: must be a whole number >= 0, got 1.5"),
            ({"duration_s": 1e-5}, "a duration of 1e-05 s at 25600 Hz gives fewer than 2"),
            ({"schedule": one_waypoint}, "the schedule's own length, 0 s (its last waypoint's "
             "time), at 25600 Hz gives fewer than 2 samples: give waypoints over a longer "
             "time, or a duration")):
        with pytest.raises(UserError) as error:
            highrate.simulate("dropbear-ds8", **kwargs)
        assert str(error.value).startswith(message), error.value
        assert "--" not in str(error.value)  # no command-line option in a Python error


def test_bad_csv_and_bad_out_name_the_file(tmp_path, capsys):
    csv = tmp_path / "w.csv"
    csv.write_text("time_s,position_m\n0,0.06\n1,0.9\n")
    assert main(["simulate", "dropbear-ds8", "--out", str(tmp_path / "r.h5"),
                 "--schedule", str(csv), "--json"]) == 2
    captured = capsys.readouterr()
    assert f"{csv}: line 3: position 0.9 m is outside the roller's range" in captured.err
    assert json.loads(captured.out)["exit_code"] == 2
    assert main(["simulate", "dropbear-ds8", "--out", str(tmp_path / "r.png")]) == 2
    assert "figure's extension" in capsys.readouterr().err
    binary = tmp_path / "b.csv"
    binary.write_bytes(b"\xff\xfe\x00\x81\x00")
    assert main(["simulate", "dropbear-ds8", "--out", str(tmp_path / "r.h5"),
                 "--schedule", str(binary)]) == 2
    assert f"{binary}: not a text file" in capsys.readouterr().err
