"""`highrate dwells`: the per-dwell frequency table of recordings, which `calibrate` fits."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from highrate.cli import main
from highrate.io.timeseries import write_time_series

SHIPPED_TABLE = Path(__file__).resolve().parents[2] / "highrate/rigs/ds8_dwell_measurements.csv"


def _rows(path) -> list[dict[str, str]]:
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _one_dwell_recording(path: Path) -> Path:
    """3 s at 5 kS/s: the roller moves from 60 to 100 mm at 1.0-1.2 s, then rings at 31 Hz."""
    fs = 5000.0
    t = np.arange(int(3.0 * fs)) / fs
    position = np.where(t < 1.0, 0.06, np.where(t < 1.2, 0.06 + 0.2 * (t - 1.0), 0.10))
    a = np.where(t > 1.2, np.exp(-(t - 1.2)) * np.sin(2 * np.pi * 31.0 * t), 0.0)
    return write_time_series(path, {"acceleration": a, "pin_position": position}, fs,
                             {"acceleration": "m/s^2", "pin_position": "m"})


def test_shipped_trial_gives_the_rigs_calibration_rows(shipped_recording, tmp_path, capsys):
    out = tmp_path / "meas.csv"
    assert main(["dwells", str(shipped_recording("steps10_test0")), "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    got = _rows(out)
    want = [r for r in _rows(SHIPPED_TABLE) if r["trial"] == "steps10_test0"]
    assert len(got) == len(want) == 10
    for g, w in zip(got, want, strict=True):
        assert g["trial"] == w["trial"] and g["dwell_index"] == w["dwell_index"]
        for key in ("start_s", "stop_s", "pinloc_v", "frequency_hz"):
            assert float(g[key]) == float(w[key]), key  # both rounded alike
    # and calibrate takes the table as it is
    new_rig = tmp_path / "cal.toml"
    assert main(["calibrate", "dropbear-ds8", "--measurements", str(out), "--fit",
                 "position_scale,position_offset", "--out", str(new_rig)]) == 0
    assert "position_m_per_v" in new_rig.read_text()


def test_position_in_metres_and_json(tmp_path, capsys):
    path = _one_dwell_recording(tmp_path / "r.h5")
    out = tmp_path / "m.csv"
    assert main(["dwells", str(path), "--out", str(out), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["column"] == "position_m" and info["dwells"] == 1
    row = _rows(out)[0]
    assert abs(float(row["position_m"]) - 0.10) < 1e-6
    assert abs(float(row["frequency_hz"]) - 31.0) < 0.01


def test_no_dwell_and_output_over_input_are_one_line_errors(tmp_path, capsys):
    still = write_time_series(tmp_path / "still.h5", {"acceleration": np.zeros(5000),
                                                      "pin_position": np.full(5000, 0.1)},
                              5000.0, {"acceleration": "m/s^2", "pin_position": "m"})
    assert main(["dwells", str(still), "--out", str(tmp_path / "m.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no dwell found" in err[0]
    assert main(["dwells", str(still), "--out", str(still)]) == 2
    assert "would destroy the input" in capsys.readouterr().err


def test_gaps_in_the_channels_and_a_comma_in_the_name(tmp_path, capsys):
    fs = 5000.0
    t = np.arange(int(3.0 * fs)) / fs
    position = np.where(t < 1.0, 0.06, np.where(t < 1.2, 0.06 + 0.2 * (t - 1.0), 0.10))
    a = np.where(t > 1.2, np.exp(-(t - 1.2)) * np.sin(2 * np.pi * 31.0 * t), 0.0)
    a[10000] = np.nan  # a missing sample inside the dwell
    position[12000] = np.nan  # and one of the transducer
    path = write_time_series(tmp_path / "a,b.h5", {"acceleration": a, "pin_position": position},
                             fs, {"acceleration": "m/s^2", "pin_position": "m"})
    out = tmp_path / "m.csv"
    assert main(["dwells", str(path), "--out", str(out)]) == 0
    capsys.readouterr()
    (row,) = _rows(out)
    assert row["trial"] == "a,b"  # quoted in the CSV, read back whole
    assert abs(float(row["frequency_hz"]) - 31.0) < 0.01


def test_recordings_of_one_stem_get_distinct_trial_names_and_a_file_given_twice_is_refused(
        tmp_path, capsys):
    # a trial is named by its stem, by its file name where stems clash (sim.csv, sim.h5), by
    # its path where file names clash, so that `calibrate --trials` tells them apart
    from highrate.evaluation.dwell_table import trial_names

    assert trial_names(["a/sim.csv", "a/sim.h5", "b/run.txt"]) == ["sim.csv", "sim.h5", "run"]
    assert trial_names(["a/x.txt", "b/x.txt"]) == ["a/x.txt", "b/x.txt"]
    path = _one_dwell_recording(tmp_path / "r.h5")
    capsys.readouterr()
    assert main(["dwells", str(path), str(path), "--out", str(tmp_path / "m.csv")]) == 2
    assert "given twice" in capsys.readouterr().err


def test_dwells_whose_acceleration_reads_zeros_are_named_as_such(tmp_path, capsys):
    path = tmp_path / "one.h5"
    fs = 5000.0
    t = np.arange(int(3.0 * fs)) / fs
    position = np.where(t < 1.0, 0.06, np.where(t < 1.2, 0.06 + 0.2 * (t - 1.0), 0.10))
    write_time_series(path, {"acceleration": np.zeros(position.size), "pin_position": position},
                      fs, {"acceleration": "m/s^2", "pin_position": "m"})
    assert main(["dwells", str(path), "--out", str(tmp_path / "t.csv")]) == 2
    err = capsys.readouterr().err
    assert "the position shows 1 dwell(s), but in none of them has the acceleration" in err
