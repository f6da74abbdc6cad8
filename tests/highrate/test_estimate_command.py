"""`highrate estimate`: HDF5 series with measured states, real DROPBEAR files, errors."""

from __future__ import annotations

import gzip
import json
import math
import re

import h5py
import numpy as np
import pytest

from estimator import estimate
from highrate.cli import main
from highrate.io.timeseries import write_time_series
from highrate.paper import case_4_1
from highrate.rigs import resolve_rig
from highrate.runtime.settings import resolve_settings
from highrate.runtime.setup import setup_from_rig
from tests.conftest import SHARED_DATA, SHIPPED_RECORDINGS, write_excerpt

CONFIG_4_1 = """
[nominal]
k_n_m = 500.0
m_kg = 1.0
c_ns_m = 1.0
[estimator]
preset = "paper"
unknown = ["stiffness"]
initial_theta = [0.0]
[estimator.history]
kind = "svmax"
[estimator.mras]
observer_gain = [500.0, 1.0]
"""


@pytest.fixture(scope="module")
def paper_series(tmp_path_factory):
    folder = tmp_path_factory.mktemp("paper")
    case = case_4_1()
    sim = case.simulate()
    path = write_time_series(
        folder / "case41.h5",
        {"acceleration": sim.a, "velocity": sim.v, "displacement": sim.x},
        sim.fs_hz,
        {"acceleration": "m/s^2", "velocity": "m/s", "displacement": "m"},
    )
    config = folder / "est.toml"
    config.write_text(CONFIG_4_1)
    return case, sim, path, config


def test_hdf5_series_with_measured_states_equals_direct_estimator(paper_series, tmp_path, capsys):
    case, sim, path, config = paper_series
    out = tmp_path / "result.h5"
    assert (
        main(
            [
                "estimate",
                str(path),
                "--config",
                str(config),
                "--method",
                "cl-svmax",
                "--out",
                str(out),
                "--json",
            ]
        )
        == 0
    )
    info = json.loads(capsys.readouterr().out)
    assert info["samples"] == sim.a.size and "conditioning" not in info["run_parameters"]
    assert info["us_per_sample"] > 0 and info["wall_s"] > 0
    case_settings = case.settings.with_history(kind="svmax")
    direct = estimate(sim.a, sim.v, sim.x, sim.dt, case_settings, case.nominal, "cl-svmax")
    with h5py.File(out) as h5:
        # the result file keeps float32: 7 significant digits of the direct run's numbers
        np.testing.assert_allclose(h5["theta"][()], direct.theta, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(h5["frequency_raw_hz"][()], direct.frequency_hz, rtol=1e-6)
        assert h5["time_s"].shape == (sim.a.size,)
        assert np.all(np.isnan(h5["pin_position_m"][()]))  # no map: no position
        assert h5["settings"].attrs["estimator.history.kind"] == "svmax"
        assert h5.attrs["method"] == "cl-svmax"
        assert h5["frequency_hz"].attrs["unit"] == "Hz"
    # the paper's result: theta_1 -> 0.8 (true k 400 against nominal 500)
    assert info["final_theta"][0] == pytest.approx(0.8, rel=0.01)
    assert info["final_frequency_hz"] == pytest.approx(np.sqrt(400.0) / (2 * np.pi), rel=0.01)


@pytest.fixture(scope="module")
def dropbear_file(tmp_path_factory, shipped_recording):
    # a 4 s excerpt of the shipped trial keeps the test fast; the reader must take gzip too
    return write_excerpt(shipped_recording("steps10_test0"),
                         tmp_path_factory.mktemp("db") / "steps10_head.txt.gz", 20000)


def test_dropbear_file_with_rig_gives_frequency_and_position_per_sample(
    dropbear_file, tmp_path, capsys
):
    out, png = tmp_path / "r.h5", tmp_path / "r.png"
    assert (
        main(
            [
                "estimate",
                str(dropbear_file),
                "--rig",
                "dropbear-ds8",
                "--out",
                str(out),
                "--plot",
                str(png),
                "--json",
            ]
        )
        == 0
    )
    info = json.loads(capsys.readouterr().out)
    assert info["samples"] == 20000 and "conditioning" in info["run_parameters"]
    assert info["channel"] == "Low G Accel"
    assert "accuracy" in info and info["accuracy"]["dwells"] >= 2
    assert info["tracking"]["rmse_m"] < 0.02 and 0.5 < info["tracking"]["coverage"] <= 1.0
    with h5py.File(out) as h5:
        f = h5["frequency_hz"][()]
        a = h5["pin_position_m"][()]
        assert f.shape == a.shape == (20000,)
        # first dwells of this trial: 28.2 and 30.8 Hz (FFT references), roller 50-200 mm
        assert 25.0 < np.nanmedian(f[-4000:]) < 36.0
        assert 0.05 <= np.nanmedian(a[-4000:]) <= 0.2
        assert "map_rig_toml" in h5.attrs and "created_utc" in h5.attrs
        assert np.all(h5["pin_position_std_m"][-4000:] > 0)
        assert h5["pin_position_std_m"].attrs["unit"] == "m"
        assert h5["tracking"].attrs["rmse_m"] == pytest.approx(info["tracking"]["rmse_m"])
    assert png.stat().st_size > 20_000


def test_csv_with_missing_samples_is_conditioned_skipped_and_counted(
    dropbear_file, tmp_path, capsys
):
    # empty cells and "nan" in a CSV reach the chain as NaN: the conditioner passes them on
    # without poisoning its state, the estimator skips and counts them
    from highrate.io.readers import read_time_series

    ts = read_time_series(dropbear_file)
    clean = ts.channel("Low G Accel")
    volts = clean.copy()
    gaps = np.r_[3000, 7000:7040, 12000]
    volts[gaps] = np.nan

    def run(name: str, values: np.ndarray) -> tuple[dict, np.ndarray]:
        cells = [repr(v) if math.isfinite(v) else "" for v in values.tolist()]
        if not math.isfinite(values[12000]):
            cells[12000] = "nan"
        path = tmp_path / f"{name}.csv"
        rows = [f"{t!r},{c}" for t, c in zip(ts.time_s.tolist(), cells, strict=True)]
        path.write_text("time,Low G Accel [V]\n" + "\n".join(rows) + "\n")
        out = tmp_path / f"{name}.h5"
        assert main(["estimate", str(path), "--rig", "dropbear-ds8", "--out", str(out),
                     "--json"]) == 0
        with h5py.File(out) as h5:
            return json.loads(capsys.readouterr().out), h5["frequency_hz"][()]

    info, f = run("gaps", volts)
    assert info["samples"] == 20000 and info["skipped"] == gaps.size
    _, f_clean = run("clean", clean)
    # the estimate goes on after the gaps, to the clean run's dwell estimate, which is the
    # dwell's FFT reference
    assert np.all(np.isfinite(f[-4000:]))
    assert np.median(np.abs(f[-4000:] / f_clean[-4000:] - 1.0)) < 5e-4
    from highrate.evaluation.references import dwell_reference_frequency_hz

    reference = dwell_reference_frequency_hz(clean[-4000:], ts.fs_hz, (20.0, 50.0))
    assert np.median(f_clean[-4000:]) == pytest.approx(reference, rel=5e-3)


def test_the_files_own_start_time_is_kept_in_the_result(dropbear_file, tmp_path, capsys):
    # a recording cut from a longer one: its Time column starts at 3.7 s; time_s counts from
    # the first sample (as every time the run prints), and t0_s keeps the file's own
    from highrate.io.readers import read_time_series

    ts = read_time_series(dropbear_file)
    path = tmp_path / "cut.csv"
    rows = [f"{3.7 + t!r},{v!r}" for t, v in zip(ts.time_s.tolist(),
                                                  ts.channel("Low G Accel").tolist(), strict=True)]
    path.write_text("time,Low G Accel [V]\n" + "\n".join(rows) + "\n")
    out = tmp_path / "r.h5"
    assert main(["estimate", str(path), "--rig", "dropbear-ds8", "--out", str(out)]) == 0
    with h5py.File(out) as h5:
        assert h5.attrs["t0_s"] == pytest.approx(3.7)
        assert h5["time_s"][0] == 0.0 and h5["time_s"][1] == pytest.approx(1 / ts.fs_hz)


@pytest.mark.parametrize("fault", ["none", "clipped", "stuck"])
def test_a_clipped_or_stuck_channel_is_named(dropbear_file, tmp_path, capsys, fault):
    from highrate.io.readers import read_time_series

    ts = read_time_series(dropbear_file)
    volts = ts.channel("Low G Accel").copy()
    if fault == "clipped":  # an ADC range at a third of the jolts' peaks
        limit = np.abs(volts).max() / 3
        volts = np.clip(volts, -limit, limit)
    elif fault == "stuck":  # 200 ms at the positive rail inside a dwell
        volts[15000:16000] = 9.99878
    rows = [f"{t!r},{v!r}" for t, v in zip(ts.time_s.tolist(), volts.tolist(), strict=True)]
    path = tmp_path / f"{fault}.csv"
    path.write_text("time,Low G Accel [V]\n" + "\n".join(rows) + "\n")
    assert main(["estimate", str(path), "--rig", "dropbear-ds8", "--json"]) == 0
    notes = [n for n in json.loads(capsys.readouterr().out)["notes"] if "extreme values" in n]
    if fault == "none":
        assert notes == []  # a ringing beam passes its peaks: no run at the extremes
    else:
        assert len(notes) == 1 and "clips at its range or is stuck" in notes[0]
    if fault == "stuck":
        assert "the longest 1000 samples (200 ms) at 49.03 m/s^2 from t = 3.0000 s" in notes[0]


def test_a_corrupt_value_is_skipped_and_named(dropbear_file, tmp_path, capsys):
    # A row of 1e30 V (a corrupt file) is beyond twice the rig's 49 m/s^2 range: missing, like
    # NaN, and the notes say which sample and why; the rest of the run is the clean one's.
    from highrate.io.readers import read_time_series

    ts = read_time_series(dropbear_file)
    volts = ts.channel("Low G Accel").copy()
    volts[5000] = 1e30
    rows = [f"{t!r},{v!r}" for t, v in zip(ts.time_s.tolist(), volts.tolist(), strict=True)]
    path = tmp_path / "corrupt.csv"
    path.write_text("time,Low G Accel [V]\n" + "\n".join(rows) + "\n")
    assert main(["estimate", str(path), "--rig", "dropbear-ds8", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["skipped"] == 1
    assert any("1 sample(s) beyond +-98.06 m/s^2" in n and "at sample 5000" in n
               for n in info["notes"])


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--rig", "dropbear-ds8", "--channel", "Nope"], "no channel 'Nope'"),
        ([], "no model"),
        (["--rig", "dropbear-ds8", "--method", "magic"], "unknown estimator method 'magic'"),
    ],
)
def test_bad_requests_exit_2_with_one_line(dropbear_file, capsys, args, message):
    assert main(["estimate", str(dropbear_file), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


def test_bad_config_key_names_file_and_key(paper_series, tmp_path, capsys):
    _, _, path, _ = paper_series
    bad = tmp_path / "bad.toml"
    bad.write_text(CONFIG_4_1.replace("observer_gain", "observer_gian"))
    assert main(["estimate", str(path), "--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "observer_gian" in err and str(bad) in err


def test_truncated_file_is_exit_2(dropbear_file, tmp_path, capsys):
    broken = tmp_path / "broken.txt"
    with gzip.open(dropbear_file, "rt") as src:
        text = src.read()
    broken.write_text(text[: len(text) // 2].rsplit("\t", 1)[0])
    assert main(["estimate", str(broken), "--rig", "dropbear-ds8"]) == 2
    assert "broken.txt" in capsys.readouterr().err


def test_damping_with_zero_nominal_damping_is_exit_2(paper_series, tmp_path, capsys):
    _, _, path, _ = paper_series
    config = tmp_path / "c0.toml"
    config.write_text(
        CONFIG_4_1.replace("c_ns_m = 1.0", "c_ns_m = 0.0")
        .replace('unknown = ["stiffness"]', 'unknown = ["stiffness", "damping"]')
        .replace("initial_theta = [0.0]", "initial_theta = [0.0, 0.0]")
    )
    assert main(["estimate", str(path), "--config", str(config)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1
    assert "damping cannot be estimated when the nominal damping c0 is 0" in err[0]


def test_settings_are_laid_key_by_key_over_the_preset():
    setup = setup_from_rig(resolve_rig("dropbear-ds8"))
    rig_sections = {"estimator": {"unknown": ["stiffness", "damping"],
                                  "mras": {"cl_gain": 0.25}},
                    "conditioning": {"motion": {"threshold": 3.0}}}
    config = {"estimator": {"mras": {"cl_gain": 0.75}}, "conditioning": {"tilt": False}}
    from dataclasses import replace

    s = resolve_settings(replace(setup, sections=rig_sections), config, "rls")
    assert s.method == "rls" and s.estimator.mras.cl_gain == 0.75
    assert s.estimator.unknown == ("stiffness", "damping")
    assert s.conditioning.motion.threshold == 3.0 and s.conditioning.tilt is False
    # derived: the memories from the map's lowest f1, the move change from its flattest slope
    assert s.estimator.history.memory_s == pytest.approx(12.5 / setup.modes.f1_min, rel=1e-5)
    assert s.estimator.history.move_change == pytest.approx(setup.move_change, rel=1e-5)


@pytest.mark.parametrize("name", SHIPPED_RECORDINGS)
def test_shipped_recordings_are_byte_identical_to_the_dataset(name, shipped_recording):
    # the shipped copies stand in for the data set in every other test; check them where the
    # data set is at hand (not on CI)
    source = SHARED_DATA / f"{name}.txt"
    if not source.exists():
        pytest.skip(f"shared DROPBEAR data not present at {SHARED_DATA} (set HIGHRATE_SHARED_DATA)")
    with gzip.open(shipped_recording(name)) as handle:
        assert handle.read() == source.read_bytes()


def test_a_stop_at_the_start_of_the_record_is_named_as_unscored():
    # "accuracy over 4 dwells" for a record with 5 stops: the first, standing since the record
    # began, has no move before it; the note says so (and nothing when the record starts moving)
    from highrate.runtime.notes import initial_stop_note

    fs = 1000.0
    t = np.arange(4000) / fs
    position = np.where(t < 1.0, 0.1, np.where(t < 1.5, 0.1 + 0.2 * (t - 1.0), 0.2))
    note = initial_stop_note(position, fs)
    assert note is not None and "begins with (0-0.9" in note  # smoothing ends it 40 ms early
    assert initial_stop_note(0.1 + 0.05 * np.minimum(t, 0.5), fs) is None
    assert initial_stop_note(np.zeros(3), fs) is None


def test_a_square_wave_holds_each_extreme_in_runs_of_its_own():
    # the high and the low extreme are separate runs
    from highrate.runtime.notes import clipped_channel_note
    from highrate.runtime.watch import InputWatch

    square = np.where((np.arange(20000) // 500) % 2 == 0, 1.0, -1.0)
    note = clipped_channel_note(InputWatch.of(square, 5000.0))
    assert note is not None and "in 40 run(s)" in note and "the longest 500 samples" in note


@pytest.mark.parametrize("block", [1, 333, 20000])
def test_an_infinite_sample_is_no_extreme(block):
    # a stream passes an infinite value on as a missing sample: the clipped channel's note
    # names the finite extremes and their runs, as without it
    from highrate.io.recording import SignalBlock
    from highrate.runtime.notes import clipped_channel_note
    from highrate.runtime.watch import InputWatch

    square = np.where((np.arange(20000) // 500) % 2 == 0, 1.0, -1.0)
    spiked = square.copy()
    spiked[[7250, 9250]] = [np.inf, -np.inf]  # inside a high and a low run
    watch = InputWatch(5000.0)
    for i in range(0, spiked.size, block):
        watch.add(i, SignalBlock(spiked[i:i + block]))
    watch.close()
    note = clipped_channel_note(watch)
    assert note.startswith("the acceleration holds its extreme values (-1 / 1 m/s^2) in 42 run(s)")


@pytest.mark.parametrize("block", [1, 7, 499, 500, 501, 4096, 20000])
def test_input_findings_do_not_depend_on_the_blocks(block):
    # a clipped square wave with NaN gaps, a spike beyond the limit and a later, larger
    # extreme: every finding is the same however the signal is cut
    from highrate.io.recording import SignalBlock
    from highrate.runtime.notes import beyond_limit_note, clipped_channel_note
    from highrate.runtime.watch import InputWatch

    a = np.where((np.arange(20000) // 500) % 2 == 0, 1.0, -1.0)
    a[[3, 777, 5000]] = np.nan
    a[12000:12600] = 1.5
    a[15000] = 99.0
    whole = InputWatch.of(a, 5000.0, limit_m_s2=50.0)
    cut = InputWatch(5000.0, limit_m_s2=50.0)
    for i in range(0, a.size, block):
        cut.add(i, SignalBlock(a[i:i + block]))
    cut.close()
    assert clipped_channel_note(cut) == clipped_channel_note(whole)
    assert beyond_limit_note(cut) == beyond_limit_note(whole)
    assert "1 sample(s) beyond" in beyond_limit_note(whole)
    assert cut.high.longest == whole.high.longest and cut.low.count == whole.low.count


@pytest.mark.parametrize("shift_v", [0.0, 0.3])
def test_a_steady_position_offset_is_named(dropbear_file, tmp_path, capsys, shift_v):
    # PinLoc read 0.3 V high (17 mm with the rig's 56.26 mm/V): the frequency figures do not
    # change, the position error does, on the same side in every dwell; the run says where to
    # look. Unshifted, the errors change sign between dwells and no note is given.
    from highrate.io.readers import read_time_series

    ts = read_time_series(dropbear_file)
    rows = [f"{t!r},{a!r},{p + shift_v!r}" for t, a, p in zip(
        ts.time_s.tolist(), ts.channel("Low G Accel").tolist(), ts.channel("PinLoc").tolist(),
        strict=True)]
    path = tmp_path / "pin.csv"
    path.write_text("time,Low G Accel [V],PinLoc [V]\n" + "\n".join(rows) + "\n")
    assert main(["estimate", str(path), "--rig", "dropbear-ds8", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    notes = [n for n in info["notes"] if "same side of the position channel" in n]
    if shift_v == 0.0:
        assert notes == [] and info["accuracy"]["dwells"] >= 3
    else:
        assert len(notes) == 1
        bias_mm = float(re.search(r"by ([-+][\d.]+) mm", notes[0]).group(1))
        assert -19.0 < bias_mm < -15.0  # 0.3 V x 56.26 mm/V = 16.9 mm, plus the estimate's own


def test_progress_is_drawn_on_request_and_not_into_a_pipe(dropbear_file, tmp_path):
    import subprocess
    import sys

    def run(*extra):
        return subprocess.run([sys.executable, "-m", "highrate", "estimate", str(dropbear_file),
                               "--rig", "dropbear-ds8", "--json", *extra], capture_output=True,
                              text=True, timeout=300, check=True)

    forced, quiet = run("--progress"), run()
    assert "highrate estimate" in forced.stderr and "sample" in forced.stderr
    assert quiet.stderr == ""
    assert json.loads(forced.stdout)["samples"] == json.loads(quiet.stdout)["samples"]
