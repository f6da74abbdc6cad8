"""The front door (`import highrate`) gives the command line's numbers, to the last bit."""

from __future__ import annotations

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

import highrate


@pytest.fixture(scope="module")
def recording(shipped_recording):
    return shipped_recording("steps10_test0")


def test_the_five_lines_equal_highrate_estimate(recording, tmp_path):
    rig = highrate.load_rig("dropbear-ds8")
    rec = highrate.read_recording(recording, rig)
    res = highrate.estimate(rec.acceleration_m_s2, fs_hz=rec.fs_hz, rig=rig,
                            true_position_m=rec.true_position_m)
    out = tmp_path / "r.h5"
    run = subprocess.run([sys.executable, "-m", "highrate", "estimate", str(recording), "--rig",
                          "dropbear-ds8", "--out", str(out), "--json"], capture_output=True,
                         text=True, check=True, cwd=tmp_path, timeout=300)
    cli = json.loads(run.stdout)
    with h5py.File(out, "r") as h5:
        for attribute, dataset in (("frequency_hz", "frequency_hz"),
                                   ("position_m", "pin_position_m"),
                                   ("position_std_m", "pin_position_std_m")):
            ours = getattr(res, attribute).astype(np.float32)
            assert ours.tobytes() == h5[dataset][()].tobytes(), attribute
        assert np.array_equal(res.converged, h5["converged"][()].astype(bool))
    assert res.summary()["accuracy"] == cli["accuracy"]
    assert res.summary()["tracking"] == cli["tracking"]
    # the median uncertainties: numpy's median of the stored values outside flagged moves
    still = ~res.motion
    for figure, values in (("median_frequency_std_hz", res.frequency_std_hz),
                           ("median_position_std_m", res.position_std_m)):
        stored = values[still].astype(np.float32).astype(float)
        want = float(np.median(stored[np.isfinite(stored)]))
        assert res.summary()[figure] == cli[figure] == want, figure
    # the file the API writes is the command's, datasets bit for bit
    saved = res.save(tmp_path / "api.h5")
    with h5py.File(saved, "r") as a, h5py.File(out, "r") as b:
        assert sorted(a) == sorted(b)
        for name, item in b.items():
            if isinstance(item, h5py.Dataset):
                assert a[name][()].tobytes() == item[()].tobytes(), name


def test_a_tracker_step_by_step_equals_the_batch_run(recording):
    rig = highrate.load_rig("dropbear-ds8")
    rec = highrate.read_recording(recording, rig)
    a = rec.acceleration_m_s2[:4000]
    whole = highrate.Tracker(rig, fs_hz=rec.fs_hz).process(a)
    tracker = highrate.Tracker(rig, fs_hz=rec.fs_hz)
    steps = [tracker.step(float(x)) for x in a]
    assert np.array_equal([s.frequency_hz for s in steps], whole.frequency_hz, equal_nan=True)
    assert np.array_equal([s.position_std_m for s in steps], whole.position_std_m,
                          equal_nan=True)


def test_rig_methods_and_the_public_names(tmp_path):
    rig = highrate.load_rig("dropbear-ds8")
    f = rig.modes(pin_position_m=0.1, count=3)
    reduced = rig.reduce(pin_position_m=0.1)
    assert f.shape == (3,) and reduced.frequency_hz == pytest.approx(f[0], rel=1e-6)
    pmap = rig.position_map()
    assert float(pmap.position_at(float(pmap.frequency_at(0.1))).position_m) == \
        pytest.approx(0.1, abs=1e-6)
    assert set(highrate.__all__) >= {"load_rig", "read_recording", "estimate", "Tracker",
                                     "estimate_file", "simulate", "batch", "HighrateError"}
    with pytest.raises(highrate.HighrateError, match="no rig file 'nope'"):
        highrate.load_rig("nope")


def test_read_result_gives_back_every_dataset_and_group(recording, tmp_path):
    out = tmp_path / "r.h5"
    res = highrate.estimate_file(recording, rig="dropbear-ds8", out=out)
    back = highrate.read_result(out)
    assert back["schema_version"] == 2
    assert {"settings", "run_parameters", "nominal_model", "accuracy", "tracking",
            "oracles"} <= set(back)
    assert back["accuracy"]["median_error"] == res.dwell_accuracy.median_error
    assert back["oracles"]["trailing.rmse_m"] == res.oracles["trailing"].rmse_m
    assert back["nominal_model"]["k_n_m"] == res.nominal.k_n_m
    np.testing.assert_array_equal(back["datasets"]["frequency_hz"], res.frequency_hz)
    with h5py.File(out, "r") as h5:
        assert all("unit" in h5[name].attrs for name in h5 if isinstance(h5[name], h5py.Dataset))


def test_a_rig_changed_in_code_runs_as_changed_or_is_refused(tmp_path):
    import dataclasses

    from highrate_common.errors import HighrateError

    rig = highrate.load_rig("dropbear-ds8")
    heavy = highrate.Rig(rig.spec.with_changes(tip=dataclasses.replace(rig.spec.tip,
                                                                       mass_kg=0.5)))
    sim = highrate.simulate(heavy, schedule="steps", duration_s=2.0, fs_hz=5000.0, seed=2,
                            out=tmp_path / "sim.h5")
    in_memory = highrate.estimate(sim.acceleration_m_s2, fs_hz=sim.fs_hz, rig=heavy)
    streamed = highrate.estimate_file(tmp_path / "sim.h5", heavy, out=tmp_path / "r.h5")
    shipped = highrate.estimate_file(tmp_path / "sim.h5", rig, out=tmp_path / "s.h5")
    with h5py.File(tmp_path / "r.h5") as r, h5py.File(tmp_path / "s.h5") as s:
        ours, theirs = r["pin_position_m"][()], s["pin_position_m"][()]
    # the heavy rig's own map, not the shipped one's: the same numbers as in memory
    assert ours.tobytes() == in_memory.position_m.astype(np.float32).tobytes()
    assert not np.array_equal(ours, theirs)
    assert streamed.samples == shipped.samples == sim.samples
    with pytest.raises(HighrateError, match="changed in code"):
        highrate.batch([tmp_path / "sim.h5"], out=tmp_path / "b", rig=heavy, jobs=1)


def test_a_dropbear_file_reads_without_a_rig_as_with_the_dataset_rig():
    from importlib import resources

    data = resources.files("highrate") / "data" / "dropbear-ds8" / "steps10_test0.txt.gz"
    with resources.as_file(data) as path:
        bare = highrate.read_recording(path)
        with_rig = highrate.read_recording(path, "dropbear-ds8")
    np.testing.assert_array_equal(bare.acceleration_m_s2, with_rig.acceleration_m_s2)
    np.testing.assert_array_equal(bare.true_position_m, with_rig.true_position_m)
    assert any("built-in 'dropbear-ds8'" in note for note in bare.notes)


@pytest.mark.parametrize("call", [
    lambda: highrate.load_rig(None),
    lambda: highrate.load_rig(3),
    lambda: highrate.load_rig("dropbear-ds8").settings(config=[1, 2]),
    lambda: highrate.estimate(np.zeros(100), 5000.0, "dropbear-ds8", config="estimator"),
])
def test_a_wrong_type_at_the_front_door_is_a_highrate_error_naming_the_argument(call):
    with pytest.raises(highrate.HighrateError, match=r"^(rig|config): expected "):
        call()


def test_a_plot_path_that_is_no_figure_is_refused_before_drawing(tmp_path):
    result = highrate.estimate(np.zeros(1000), 5000.0, "dropbear-ds8")
    with pytest.raises(highrate.HighrateError, match="a plot needs one of the extensions"):
        result.plot(tmp_path / "r.txt")
    assert not (tmp_path / "r.txt").exists()


def test_what_the_front_door_returns_shows_as_one_line_of_its_facts(recording):
    """A REPL shows a map, a recording, a result or a tracker as one line of what it is,
    not its arrays or its rig file."""
    rig = highrate.load_rig("dropbear-ds8")
    rec = highrate.read_recording(recording, rig)
    res = highrate.estimate(rec.acceleration_m_s2, fs_hz=rec.fs_hz, rig=rig,
                            true_position_m=rec.true_position_m)
    sim = highrate.simulate(rig, "steps", duration_s=2.0, fs_hz=5000.0, seed=0)
    lo, hi = rig.position_map().frequency_range_hz
    shown = {
        "map": (repr(rig.position_map()),
                f"PositionMap(201 positions 0.05-0.2 m, {lo:.4g}-{hi:.4g} Hz, rig "
                "'dropbear-ds8')"),
        "recording": (repr(rec), f"MeasuredSignals(70000 samples at 5000 Hz of {str(recording)!r} "
                      "channel 'Low G Accel', with a true position, 1 note)"),
        "result": (repr(res), "EstimateResult(70000 samples at 5000 Hz, method 'cl', dwell "
                   f"median {100 * res.dwell_accuracy.median_error:.3f} %, position RMSE "
                   f"{1e3 * res.tracking_accuracy.rmse_m:.2f} mm, {len(res.notes)} note"
                   f"{'' if len(res.notes) == 1 else 's'}; .summary() for all the figures)"),
        "simulation": (repr(sim), f"SimulatedRecording(10000 samples at 5000 Hz (2 s), "
                       f"{sim.moves} moves over 0.05-{sim.pin_position_m.max():.4g} m, "
                       f"{sim.mode_count} modes, seed 0)"),
        "tracker": (repr(highrate.Tracker(rig, fs_hz=5000.0)),
                    "highrate.Tracker('dropbear-ds8', fs_hz=5000, method='cl')"),
    }
    for name, (text, expected) in shown.items():
        assert text == expected, name
