"""What a new user gets wrong on the shipped data, and what they get back: one line naming
the file, option or key (exit 2), or a note in the run's summary (exit 0); never a traceback,
a silent surprise or a misleading message.
"""

from __future__ import annotations

import gzip
import json

import numpy as np
import pytest

from highrate.cli import main
from highrate.evaluation import detect_dwells_reference
from highrate.rigs import builtin_rig_text


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


def _head(shipped_recording, tmp_path, lines: int, edit=None):
    """The first `lines` lines of the shipped 10steps trial as a plain DROPBEAR text file."""
    with gzip.open(shipped_recording("steps10_test0"), "rt") as handle:
        text = [next(handle) for _ in range(lines)]
    if edit:
        text = edit(text)
    path = tmp_path / f"head{lines}.txt"
    path.write_text("".join(text))
    return path


@pytest.mark.parametrize("rows", [2, 50, 130])
def test_a_recording_too_short_for_a_dwell_runs_without_accuracy_figures(
        shipped_recording, tmp_path, capsys, rows):
    # 2-130 samples (under 26 ms): shorter than the dwell detector's 50 ms smoothing; before,
    # a ValueError or an IndexError came out of the evaluation
    path = _head(shipped_recording, tmp_path, 9 + rows)
    assert main(["estimate", str(path), "--rig", "dropbear-ds8", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["samples"] == rows and "accuracy" not in out
    assert any("no dwell with a reference" in n for n in out["notes"])
    assert main(["dwells", str(path), "--out", str(tmp_path / "d.csv")]) == 2
    assert "no dwell found" in _one_line_error(capsys)
    assert not (tmp_path / "d.csv").exists()


def test_dwell_detector_on_records_shorter_than_its_windows():
    fs = 5000.0
    for n in (1, 2, 3, 124, 250):  # no speed can be measured over one 50 ms window
        assert detect_dwells_reference(np.zeros(n), fs) == []
    with pytest.raises(ValueError, match="1-D"):
        detect_dwells_reference(np.zeros((3, 3)), fs)
    # a move (0.1 s ramp after 0.1 s at rest) and then a stop of `still` seconds: a dwell only
    # once the stop lasts 0.3 s, the shortest kept; the record ends with the stop
    rng = np.random.default_rng(2)
    for still, expected in ((0.25, 0), (0.29, 0), (0.35, 1), (0.6, 1)):
        t = np.arange(round((0.2 + still) * fs)) / fs
        position = np.clip((t - 0.1) / 0.1, 0.0, 1.0) + 1e-4 * rng.standard_normal(t.size)
        dwells = detect_dwells_reference(position, fs)
        assert len(dwells) == expected, (still, dwells)
        if expected:
            assert dwells[0].start_s == pytest.approx(0.2, abs=0.015)
            assert dwells[0].stop == t.size


def test_a_renamed_position_channel_is_noted_and_can_be_named(shipped_recording, tmp_path,
                                                               capsys):
    def rename(text):
        text[5] = text[5].replace("PinLoc", "Pos")
        return text

    path = _head(shipped_recording, tmp_path, 9 + 15000, rename)
    args = ["estimate", str(path), "--rig", "dropbear-ds8", "--json"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert "accuracy" not in out
    assert any("no position channel" in n and "--position-channel" in n for n in out["notes"])
    assert main([*args, "--position-channel", "Pos"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["accuracy"]["median_error"] < 0.005  # the first two dwells of the trial
    assert main([*args, "--position-channel", "Nope"]) == 2
    assert "no channel 'Nope'; its channels: 'Low G Accel', 'Accel', 'Pos'" in _one_line_error(
        capsys)


def test_an_existing_output_is_replaced_with_a_note(shipped_recording, tmp_path, capsys):
    path = _head(shipped_recording, tmp_path, 9 + 2000)
    result = tmp_path / "r.h5"
    args = ["estimate", str(path), "--rig", "dropbear-ds8", "--out", str(result), "--json"]
    assert main(args) == 0
    assert not any("replaced" in n for n in json.loads(capsys.readouterr().out)["notes"])
    assert main(args) == 0
    notes = json.loads(capsys.readouterr().out)["notes"]
    assert f"replaced the existing --out {result}" in notes
    out = tmp_path / "m.h5"
    for expected in ("", f"highrate map: note: replaced the existing --out {out}"):
        assert main(["map", "dropbear-ds8", "--out", str(out), "--count", "11"]) == 0
        assert capsys.readouterr().err.strip() == expected


@pytest.mark.parametrize("command", [["estimate", "DATA", "--rig", "dropbear-ds8"],
                                     ["map", "dropbear-ds8"]])
def test_a_figure_extension_for_a_data_output_is_refused(shipped_recording, tmp_path, capsys,
                                                         command):
    data = _head(shipped_recording, tmp_path, 9 + 100)
    args = [str(data) if a == "DATA" else a for a in command]
    assert main([*args, "--out", str(tmp_path / "r.png")]) == 2
    assert "that is a figure's extension, but --out writes a data file (did you mean --plot?)" \
        in _one_line_error(capsys)
    assert not (tmp_path / "r.png").exists()


@pytest.mark.parametrize(("command", "option"), [
    (["estimate", "DATA", "--rig", "dropbear-ds8"], "--out"),
    (["estimate", "DATA", "--rig", "dropbear-ds8"], "--plot"),
    (["simulate", "dropbear-ds8", "--duration", "1"], "--out"),
])
def test_an_empty_output_path_is_refused_not_skipped(shipped_recording, tmp_path, capsys,
                                                     command, option):
    data = _head(shipped_recording, tmp_path, 9 + 100)
    args = [str(data) if a == "DATA" else a for a in command]
    assert main([*args, option, ""]) == 2
    assert f"{option}: the path is empty: give a file name" in _one_line_error(capsys)


@pytest.mark.parametrize(("command", "name"), [
    (["estimate", "DATA", "--rig", "dropbear-ds8"], "r.csv"),
    (["map", "dropbear-ds8"], "m.txt"),
    (["simulate", "dropbear-ds8", "--duration", "1"], "s.json"),
])
def test_an_hdf5_output_with_a_text_extension_is_refused(shipped_recording, tmp_path, capsys,
                                                         command, name):
    data = _head(shipped_recording, tmp_path, 9 + 100)
    args = [str(data) if a == "DATA" else a for a in command]
    assert main([*args, "--out", str(tmp_path / name)]) == 2
    assert "--out writes an HDF5 file, which a" in _one_line_error(capsys)
    assert not (tmp_path / name).exists()


def test_a_range_over_the_peak_names_the_rig_key(tmp_path, capsys):
    rig = tmp_path / "range.toml"
    rig.write_text(builtin_rig_text("dropbear-ds8").replace("range_m = [0.05, 0.20]",
                                                            "range_m = [0.05, 0.45]"))
    assert main(["map", str(rig), "--out", str(tmp_path / "m.h5")]) == 2
    message = _one_line_error(capsys)
    assert message.startswith(f"highrate map: error: {rig}: 'pin.range_m' = [0.05, 0.45]: ")
    assert "it turns at a = 0.39" in message
    assert main(["map", "dropbear-ds8", "--out", str(tmp_path / "m.h5"),
                 "--start", "0.05", "--stop", "0.45"]) == 2
    assert "map from 0.05 to 0.45 m: f1 is not monotone" in _one_line_error(capsys)
    # one end given: the message says which end the rig gave, and does not blame its key
    assert main(["map", "dropbear-ds8", "--out", str(tmp_path / "m.h5"), "--stop", "0.45"]) == 2
    message = _one_line_error(capsys)
    assert "map from 0.05 to 0.45 m (start from the rig's pin.range_m): f1 is not" in message


def test_a_map_given_as_rig_says_to_use_map(shipped_recording, tmp_path, capsys):
    position_map = tmp_path / "m.h5"
    assert main(["map", "dropbear-ds8", "--out", str(position_map), "--count", "11"]) == 0
    capsys.readouterr()
    data = _head(shipped_recording, tmp_path, 9 + 100)
    assert main(["estimate", str(data), "--rig", str(position_map)]) == 2
    assert "an HDF5 file, not a rig file (TOML text); a position map from `highrate map` " \
        "goes to --map" in _one_line_error(capsys)


@pytest.mark.parametrize("lines", [4, 7, 8])
def test_a_cut_dropbear_header_counts_its_lines(shipped_recording, tmp_path, capsys, lines):
    # from line 4 on ('Sampling Frequency - 5000') the file is recognised as DROPBEAR text; the
    # newline that ends the last line is no line of its own (an 8-line file said 'no data rows')
    path = _head(shipped_recording, tmp_path, lines)
    assert main(["estimate", str(path), "--rig", "dropbear-ds8"]) == 2
    assert f"only {lines} lines, a DROPBEAR header has 9" in _one_line_error(capsys)
    path.write_text(path.read_text().rstrip("\n"))
    assert main(["estimate", str(path), "--rig", "dropbear-ds8"]) == 2
    assert f"only {lines} lines, a DROPBEAR header has 9" in _one_line_error(capsys)


def test_a_text_that_is_no_recording_says_so(tmp_path, capsys):
    licence = tmp_path / "LICENSE.txt"
    licence.write_text("Attribution-ShareAlike 4.0 International\n\n=====\n\nCreative Commons\n")
    assert main(["estimate", str(licence), "--rig", "dropbear-ds8", "--fs", "5000"]) == 2
    assert "line 3 holds no number ('=====')" in _one_line_error(capsys)
    # a first row of missing values is data, not prose
    gaps = tmp_path / "gaps.csv"
    gaps.write_text("time,acceleration\n0,\n" + "".join(f"{n / 5000},0.5\n" for n in range(1, 40)))
    assert main(["estimate", str(gaps), "--rig", "dropbear-ds8", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["samples"] == 40


def test_a_map_from_a_newer_version_says_so(shipped_recording, tmp_path, capsys):
    import h5py

    from highrate.runtime.setup import _version_key

    assert _version_key("0.10.0") > _version_key("0.9.12") > _version_key("0.9.1+local")
    assert _version_key("0.2rc1") < _version_key("0.2") == _version_key("0.2.0") < _version_key(
        "0.2.post1")
    assert _version_key("") is None and _version_key("abc") is None
    position_map = tmp_path / "m.h5"
    assert main(["map", "dropbear-ds8", "--out", str(position_map), "--count", "11"]) == 0
    capsys.readouterr()
    data = _head(shipped_recording, tmp_path, 9 + 100)
    with h5py.File(position_map, "a") as f:  # what a later version might write
        text = f.attrs["rig_toml"]
        f.attrs["rig_toml"] = text.replace("\n[conditioning]\n",
                                           "\n[conditioning]\nfuture_key = 1.0\n")
    assert main(["estimate", str(data), "--map", str(position_map)]) == 2
    message = _one_line_error(capsys)
    assert "[conditioning] 'future_key' is not a setting" in message and "written by" not in message
    with h5py.File(position_map, "a") as f:
        f.attrs["software_version"] = "999.0.0"
    assert main(["estimate", str(data), "--map", str(position_map)]) == 2
    assert (f"; {position_map} was written by highrate 999.0.0, newer than this" in
            _one_line_error(capsys))
    # a typo in the user's own --config is theirs, not the newer map's
    with h5py.File(position_map, "a") as f:
        f.attrs["rig_toml"] = text
    config = tmp_path / "est.toml"
    config.write_text("[conditioning]\ntypo_key = 1.0\n")
    assert main(["estimate", str(data), "--map", str(position_map), "--config", str(config)]) == 2
    message = _one_line_error(capsys)
    assert f"({config}): [conditioning] 'typo_key' is not a setting" in message
    assert "written by" not in message


def test_default_channels_match_despite_case_and_spacing(shipped_recording, tmp_path, capsys):
    def rename(text):
        text[5] = text[5].replace("Low G Accel", "Low g  accel").replace("PinLoc", "Pinloc ")
        return text

    path = _head(shipped_recording, tmp_path, 9 + 15000, rename)
    assert main(["estimate", str(path), "--rig", "dropbear-ds8", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["channel"] == "Low g  accel"
    assert out["accuracy"]["median_error"] < 0.005  # PinLoc found as well: ground truth
    from highrate.io.readers import TimeSeries
    from highrate.io.recording import transducer_reading

    unitless = TimeSeries({"pinloc": np.zeros(3)}, 100.0, {"pinloc": ""}, "x.csv")
    assert transducer_reading(unitless, "pinloc") == ("pinloc_v", 1.0)  # volts, not metres
    two = TimeSeries({"pinloc": np.zeros(3), "PINLOC": np.ones(3)}, 100.0, {}, "y.csv")
    from highrate.io.recording import default_channel

    assert default_channel(two, ("PinLoc",)) is None  # two loose matches: no guess


@pytest.mark.parametrize("argv, message", [
    (["map", "dropbear-ds8", "--out", "m.h5", "--count", "-3"],
     "--count must be a whole number of positions >= 2, got -3"),
    (["calibrate", "dropbear-ds8", "--measurements", "dropbear-ds8", "--fit", "thicknes",
      "--out", "x.toml"], "--fit 'thicknes': unknown parameter(s) thicknes; choose from"),
    (["stream", "--rig", "dropbear-ds8", "--fs", "-5000", "--format", "f32le"],
     "--fs must be a positive number of Hz, got -5000.0"),
    (["batch", "data", "--rig", "dropbear-ds8", "--out", "o", "--fs", "-5"],
     "--fs: the sample rate must be a finite number of Hz > 0, got -5"),
    (["estimate", "rec.csv", "--rig", "dropbear-ds8", "--fs", "-5"],
     "--fs: the sample rate must be a finite number of Hz > 0, got -5"),
])
def test_a_bad_option_value_is_named_by_its_option(tmp_path, capsys, monkeypatch, argv, message):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert message in _one_line_error(capsys)
    assert not any(tmp_path.iterdir())  # nothing written


def test_the_shipped_dwell_table_is_named_by_its_rig_from_any_folder(tmp_path, capsys,
                                                                      monkeypatch):
    # the README's calibration of the ds8 axis, run outside the checkout: the same fit as the
    # table's own path gives
    from importlib import resources

    monkeypatch.chdir(tmp_path)
    common = ["--trials", "steps10_test0,steps10_test1", "--fit", "position_scale,position_offset",
              "--json"]
    assert main(["calibrate", "dropbear-ds8", "--measurements", "dropbear-ds8",
                 "--out", "by-name.toml", *common]) == 0
    by_name = json.loads(capsys.readouterr().out)
    table = resources.files("highrate") / "rigs" / "ds8_dwell_measurements.csv"
    assert main(["calibrate", "dropbear-ds8", "--measurements", str(table),
                 "--out", "by-path.toml", *common]) == 0
    by_path = json.loads(capsys.readouterr().out)
    assert by_name["parameters"] == by_path["parameters"]
    assert by_name["residuals_percent"] == by_path["residuals_percent"]


def test_a_beam_too_slow_for_the_derived_memory_names_the_rig_and_the_knob(tmp_path, capsys):
    # a 100 t tip on a 0.6 m steel beam: f1 about 0.04 Hz, 12.5 periods = about 300 s of memory
    rig = tmp_path / "slow.toml"
    rig.write_text('name = "slow"\n[beam]\nlength_m = 0.6\nwidth_m = 0.04\nthickness_m = 0.008\n'
                   'youngs_modulus_pa = 200e9\ndensity_kg_m3 = 7850\n[tip]\nmass_kg = 100000\n'
                   '[pin]\nstiffness_n_m = "rigid"\nrange_m = [0.08, 0.3]\n[sensor]\n'
                   'position_m = 0.55\n[mesh]\nelements = 40\n')
    assert main(["modes", str(rig)]) == 0  # the rig itself is legal
    capsys.readouterr()
    assert main(["simulate", str(rig), "--duration", "1", "--fs", "1000",
                 "--out", str(tmp_path / "s.h5")]) == 0
    capsys.readouterr()
    assert main(["estimate", str(tmp_path / "s.h5"), "--rig", str(rig)]) == 2
    message = _one_line_error(capsys)
    assert f"{rig}: estimator: the rig's lowest first mode" in message
    assert "[estimator.history] memory_s" in message


@pytest.mark.parametrize("argv, message", [
    (["estimate", "rec.h5", "--rig", "a.toml", "--rig", "b.toml"],
     "highrate estimate: error: --rig given twice (a.toml, b.toml): give it once"),
    (["simulate", "dropbear-ds8", "--out", "a.h5", "--fs", "5000", "--out", "b.h5"],
     "highrate simulate: error: --out given twice (a.h5, b.h5): give it once"),
    (["stream", "--rig", "dropbear-ds8", "--fs", "5000", "--fs=25600"],
     "highrate stream: error: --fs given twice (5000.0, 25600.0): give it once"),
])
def test_an_option_given_twice_with_two_values_is_refused(tmp_path, capsys, monkeypatch, argv,
                                                          message):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    assert capsys.readouterr().err.splitlines()[0] == message
    assert not any(tmp_path.iterdir())  # nothing written


def test_an_option_given_twice_with_one_value_is_taken(shipped_recording, tmp_path, capsys):
    path = shipped_recording("steps10_test0")
    assert main(["dwells", str(path), "--out", str(tmp_path / "d.csv"),
                 "--out", str(tmp_path / "d.csv")]) == 0
    assert (tmp_path / "d.csv").exists()


def test_nan_given_twice_is_one_value_and_refused_for_itself(capsys):
    assert main(["stream", "--rig", "dropbear-ds8", "--fs", "nan", "--fs", "nan"]) == 2
    assert "--fs must be a positive number of Hz, got nan" in _one_line_error(capsys)


def _csv_with_position(path, header, position_m):
    t = np.arange(2000) / 5000.0
    a = np.sin(2 * np.pi * 30 * t)
    rows = "\n".join(f"{ti:.6f},{ai:.6f},{position_m:g}" for ti, ai in zip(t, a, strict=True))
    path.write_text(f"time,acceleration,{header}\n{rows}\n")
    return path


def test_a_true_position_in_millimetres_without_its_unit_is_refused(tmp_path, capsys):
    """Millimetres read as metres put the roller 120 m down a 0.5 m beam: the run stops at
    the first such sample, names the file, the channel and the sample, and writes nothing;
    with the unit in the header the same numbers run."""
    data = _csv_with_position(tmp_path / "pos.csv", "pin_position", 120.0)
    out = tmp_path / "r.h5"
    assert main(["estimate", str(data), "--rig", "dropbear-ds8", "--out", str(out)]) == 2
    assert _one_line_error(capsys) == (
        f"highrate estimate: error: {data}: channel 'pin_position': sample 0 is 120 m, off "
        "the 0.501 m beam: positions are metres from the clamp (millimetres given as metres? "
        "A channel's unit goes in the file: a CSV header 'pin_position [mm]', an HDF5 "
        "channel's unit_str 'mm')")
    assert list(tmp_path.iterdir()) == [data]
    _csv_with_position(data, "pin_position [mm]", 120.0)
    assert main(["estimate", str(data), "--rig", "dropbear-ds8", "--out", str(out)]) == 0
    assert out.exists()


def test_the_off_beam_hint_names_the_channel_it_is_about(tmp_path, capsys):
    data = _csv_with_position(tmp_path / "pos.csv", "roller", 120.0)
    assert main(["estimate", str(data), "--rig", "dropbear-ds8", "--position-channel",
                 "roller"]) == 2
    assert _one_line_error(capsys).endswith("a CSV header 'roller [mm]', an HDF5 channel's "
                                            "unit_str 'mm')")


def test_a_true_position_a_little_past_the_clamp_runs(tmp_path, capsys):
    """A transducer's calibration may put a stop at the clamp just below zero: 0.1 beam
    lengths off the beam are taken (the Python front door's rule)."""
    data = _csv_with_position(tmp_path / "pos.csv", "pin_position", -0.05)
    assert main(["estimate", str(data), "--rig", "dropbear-ds8"]) == 0
    data = _csv_with_position(tmp_path / "pos.csv", "pin_position", -0.06)
    assert main(["estimate", str(data), "--rig", "dropbear-ds8"]) == 2
    assert "sample 0 is -0.06 m, off the 0.501 m beam" in _one_line_error(capsys)


def test_a_transducer_scaled_off_the_beam_names_the_rigs_conversion(shipped_recording,
                                                                    tmp_path, capsys):
    text = builtin_rig_text("dropbear-ds8")
    assert "position_m_per_v = 0.05626" in text
    rig = tmp_path / "rig.toml"
    rig.write_text(text.replace("position_m_per_v = 0.05626", "position_m_per_v = 56.26"))
    assert main(["estimate", str(shipped_recording("steps10_test0")), "--rig", str(rig)]) == 2
    message = _one_line_error(capsys)
    assert "channel 'PinLoc': sample 0 is" in message
    assert message.endswith("beam: check the rig's [instrumentation] position_m_per_v and "
                            "position_offset_m")
