"""Bad input at the front door (`highrate.estimate`, `highrate.Tracker`) is a `HighrateError`
naming the argument and what is wrong, never a bare numpy or ValueError traceback; good input
of every accepted kind gives the same numbers."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

import highrate
from estimator.chain import chain_step
from highrate.errors import UserError
from highrate.rigs import resolve_rig
from highrate.runtime.settings import resolve_settings
from highrate.runtime.setup import setup_from_rig
from highrate.runtime.tracker import Tracker as RuntimeTracker

FS = 5000.0


@pytest.fixture(scope="module")
def rig():
    return highrate.load_rig("dropbear-ds8")


@pytest.fixture(scope="module")
def tracker(rig):
    return highrate.Tracker(rig, fs_hz=FS)


def _error(excinfo: pytest.ExceptionInfo) -> highrate.HighrateError:
    error = excinfo.value
    assert isinstance(error, UserError) and isinstance(error, highrate.HighrateError)
    assert "\n" not in str(error)  # one line, as the command line prints it
    return error


def test_a_2d_acceleration_names_the_argument_and_its_shape(rig):
    with pytest.raises(highrate.HighrateError) as excinfo:
        highrate.estimate(np.zeros((10, 2)), fs_hz=FS, rig=rig)
    assert str(_error(excinfo)) == \
        "acceleration_m_s2: expected a 1-D array of samples, got shape (10, 2)"


@pytest.mark.parametrize(("acceleration", "what"), [
    (np.zeros((10, 1)), r"expected a 1-D array of samples, got shape \(10, 1\)"),
    (3.0, r"expected a 1-D array of samples, got shape \(\)"),
    (np.zeros(0), "expected at least one sample, got none"),
    ([], "expected at least one sample, got none"),
    (np.array([0.0, 1.0, np.inf, 2.0]), r"sample 2 is infinite \(inf\); mark a missing sample "
                                        "with NaN"),
    (np.array([-np.inf]), r"sample 0 is infinite \(-inf\)"),
    (np.array([1e308], dtype=np.longdouble) * 10, "sample 0 is infinite"),
    (["1.0", "2.0"], "expected real numbers, got an array of strings"),
    (np.zeros(4, dtype=complex), "expected real numbers, got an array of complex numbers"),
    (np.zeros(4, dtype=bool), "expected real numbers, got an array of booleans"),
    ([1.0, {}], "expected numbers, got an item that is not one"),
    ([[1.0, 2.0], [3.0]], "expected a 1-D array of samples, got a list that is not one"),
])
def test_bad_acceleration_is_refused_naming_it(rig, acceleration, what):
    with pytest.raises(highrate.HighrateError, match=f"^acceleration_m_s2: {what}") as excinfo:
        highrate.estimate(acceleration, fs_hz=FS, rig=rig)
    _error(excinfo)


@pytest.mark.parametrize(("fs_hz", "what"), [
    (0, "the sample rate must be a finite number of Hz > 0, got 0"),
    (-5000.0, "the sample rate must be a finite number of Hz > 0, got -5000"),
    (math.nan, "the sample rate must be a finite number of Hz > 0, got nan"),
    (math.inf, "the sample rate must be a finite number of Hz > 0, got inf"),
    ("5000", r"expected a sample rate in Hz \(a number\), got str '5000'"),
    (None, r"expected a sample rate in Hz \(a number\), got NoneType None"),
    (True, r"expected a sample rate in Hz \(a number\), got bool True"),
    (5000 + 0j, r"expected a sample rate in Hz \(a number\), got complex"),
])
def test_a_bad_sample_rate_is_refused_naming_fs_hz(rig, fs_hz, what):
    with pytest.raises(highrate.HighrateError, match=f"^fs_hz: {what}") as excinfo:
        highrate.estimate(np.zeros(10), fs_hz=fs_hz, rig=rig)
    _error(excinfo)
    with pytest.raises(highrate.HighrateError, match=f"^fs_hz: {what}") as excinfo:
        highrate.Tracker(rig, fs_hz=fs_hz)
    _error(excinfo)


@pytest.mark.parametrize(("truth", "what"), [
    (np.zeros(3), "3 samples, but acceleration_m_s2 has 10; give one position per acceleration "
                  "sample"),
    (np.zeros((10, 1)), r"expected a 1-D array of samples, got shape \(10, 1\)"),
    (np.full(10, np.inf), r"sample 0 is infinite"),
    (np.full(10, 105.0), r"sample 0 is 105 m, off the 0.501 m beam: positions are metres "
                         r"from the clamp \(millimetres given as metres\?\)$"),
    (np.r_[np.full(9, 0.1), -0.06], r"sample 9 is -0.06 m, off the 0.501 m beam: positions "
                                    r"are metres from the clamp$"),  # just off: no mm hint
    (np.full(10, 0.6), r"sample 0 is 0.6 m, off the 0.501 m beam: positions are metres from "
                       r"the clamp$"),
])
def test_a_bad_true_position_is_refused_naming_it(rig, truth, what):
    with pytest.raises(highrate.HighrateError, match=f"^true_position_m: {what}") as excinfo:
        highrate.estimate(np.zeros(10), fs_hz=FS, rig=rig, true_position_m=truth)
    _error(excinfo)


def test_good_input_of_every_kind_gives_the_same_numbers(rig):
    sim = highrate.simulate(rig, schedule="steps", duration_s=2.0, fs_hz=FS, seed=3)
    a = sim.acceleration_m_s2.copy()
    a[[100, 5000]] = np.nan  # missing samples
    plain = highrate.estimate(a, fs_hz=FS, rig=rig, true_position_m=sim.pin_position_m)
    # a list with None for the missing samples, float32 samples, a numpy sample rate
    as_list = [None if np.isnan(x) else float(x) for x in a]
    listed = highrate.estimate(as_list, fs_hz=np.float64(FS), rig=rig,
                               true_position_m=list(sim.pin_position_m))
    np.testing.assert_array_equal(listed.position_m, plain.position_m)
    assert listed.tracking_accuracy == plain.tracking_accuracy
    whole = highrate.Tracker(rig, fs_hz=FS).process(a)
    np.testing.assert_array_equal(whole.position_m, plain.position_m)
    assert highrate.estimate(np.zeros(10, dtype=int), fs_hz=int(FS), rig=rig).samples == 10
    # a NaN true position is an unknown one, not an error, and a transducer's noise may put a
    # stop at the clamp a little below zero
    truth = sim.pin_position_m.copy()
    truth[:10] = np.nan
    truth[10] = -1e-4
    highrate.estimate(a, fs_hz=FS, rig=rig, true_position_m=truth)
    # numpy scalars and 0-d arrays are numbers
    assert rig.modes(np.array(0.1), count=np.int64(2)).shape == (2,)


@pytest.mark.parametrize(("block", "what"), [
    (np.zeros((3, 2)), r"expected a 1-D array of samples, got shape \(3, 2\)"),
    (np.array([np.nan, -np.inf]), r"sample 1 is infinite \(-inf\)"),
    (np.array(["a"]), "expected real numbers, got an array of strings"),
])
def test_tracker_process_and_condition_refuse_a_bad_block_naming_it(tracker, block, what):
    before = tracker.state_dict()
    for method in (tracker.process, tracker.condition):
        with pytest.raises(highrate.HighrateError, match=f"^acceleration: {what}") as excinfo:
            method(block)
        _error(excinfo)
    for key, value in tracker.state_dict().items():  # nothing ran
        np.testing.assert_array_equal(value, before[key], err_msg=key)


def test_tracker_process_takes_an_empty_block(tracker):
    assert tracker.process(np.zeros(0)).position_m.shape == (0,)
    assert tracker.process([]).position_m.shape == (0,)


@pytest.mark.parametrize(("sample", "what"), [
    ("1.0", "got str '1.0'"),
    (None, "got NoneType None"),
    (np.zeros(3), r"got an array of shape \(3,\) \(a block of samples goes to process\)"),
    (np.array(1.0), r"got an array of shape \(\)"),
    (complex(1.0, 0.0), r"got complex \(1\+0j\)"),
    (True, "got bool True"),
    (np.bool_(False), "got bool"),
])
def test_tracker_step_refuses_what_is_not_one_number(tracker, sample, what):
    compiled = len(chain_step.signatures)
    with pytest.raises(highrate.HighrateError,
                       match=rf"^acceleration: expected one sample, a number \(m/s\^2\), {what}"
                       ) as excinfo:
        tracker.step(sample)
    _error(excinfo)
    assert excinfo.value.__cause__ is None  # not numba's typing error
    # refused before the compiled step, which would spend seconds compiling for the type
    assert len(chain_step.signatures) == compiled
    assert tracker.step(0.0).converged in (True, False)  # the tracker still runs


def test_load_state_names_what_is_missing_and_chains_the_chain_error(rig):
    tracker = highrate.Tracker(rig, fs_hz=FS)
    tracker.process(np.zeros(50))
    before = tracker.state_dict()
    with pytest.raises(highrate.HighrateError) as excinfo:
        tracker.load_state({})
    error = _error(excinfo)
    assert str(error) == "state: missing 'output.state' (not a state saved by Tracker.state_dict)"
    assert type(error.__cause__) is ValueError
    assert "output.state" in str(error.__cause__)
    partial = dict(before)
    del partial["estimator.theta"]
    with pytest.raises(highrate.HighrateError, match="^state: estimator state: missing array "
                                                     "'theta'") as excinfo:
        tracker.load_state(partial)
    assert isinstance(_error(excinfo).__cause__, ValueError)
    other_rate = highrate.Tracker(rig, fs_hz=2 * FS).state_dict()
    with pytest.raises(highrate.HighrateError, match=rf"^state: saved with a sample rate of "
                                                     rf"{2 * FS:g} Hz \(here {FS:g} Hz\)$"):
        tracker.load_state(other_rate)
    other_model = highrate.Tracker("dropbear", fs_hz=FS).state_dict()
    with pytest.raises(highrate.HighrateError, match="^state: saved with another nominal model$"):
        tracker.load_state(other_model)
    with pytest.raises(highrate.HighrateError, match="^state: expected the mapping of arrays "
                                                     "state_dict gives, got NoneType"):
        tracker.load_state(None)
    for key, value in tracker.state_dict().items():  # left as it was
        np.testing.assert_array_equal(value, before[key], err_msg=key)
    again = highrate.Tracker(rig, fs_hz=FS)
    again.load_state(before)  # a good state still loads
    np.testing.assert_array_equal(again.process(np.ones(20)).frequency_raw_hz,
                                  tracker.process(np.ones(20)).frequency_raw_hz)


def test_a_missing_file_is_one_error_naming_it(tmp_path):
    with pytest.raises(highrate.HighrateError, match="no such file"):
        highrate.read_recording(tmp_path / "absent.txt")
    with pytest.raises(highrate.HighrateError):
        highrate.read_recording(tmp_path)  # a folder


def test_the_runtime_tracker_the_commands_run_is_unchanged():
    # `highrate stream` feeds the runtime tracker: an infinite value stays a missing sample there
    setup = setup_from_rig(resolve_rig("dropbear-ds8"))
    runtime = RuntimeTracker(setup, resolve_settings(setup), FS)
    block = np.array([0.0, np.inf, 0.0, np.nan])
    out = runtime.process(block)
    reference = RuntimeTracker(setup, resolve_settings(setup), FS).process(
        np.array([0.0, np.nan, 0.0, np.nan]))
    np.testing.assert_array_equal(out.frequency_raw_hz, reference.frequency_raw_hz)
    assert runtime.step(math.inf) is not None


def test_tracker_estimate_takes_only_a_block_from_condition(tracker):
    conditioned = tracker.condition(np.zeros(10))
    before = tracker.state_dict()
    for bad, shown in ((conditioned[:, :3], r"an array of shape \(10, 3\) \(float64\)"),
                       (conditioned.T, r"an array of shape \(6, 10\)"),
                       (conditioned.astype(np.float32), r"an array of shape \(10, 6\) \(float32\)"),
                       (conditioned.tolist(), "list"), (None, "NoneType None")):
        with pytest.raises(highrate.HighrateError, match=r"^conditioned: expected a block from "
                           r"condition \(N x 6, float64\), got " + shown) as excinfo:
            tracker.estimate(bad)
        _error(excinfo)
    for key, value in tracker.state_dict().items():  # nothing ran
        np.testing.assert_array_equal(value, before[key], err_msg=key)
    # a view that is not contiguous (every second row) runs as its copy does
    twice = tracker.condition(np.zeros(20))
    other = highrate.Tracker(tracker.rig, fs_hz=FS)
    other.load_state(tracker.state_dict())
    np.testing.assert_array_equal(tracker.estimate(twice[::2]).frequency_hz,
                                  other.estimate(twice[::2].copy()).frequency_hz)


def test_the_chain_refuses_a_block_of_another_layout_before_reading_it(tracker):
    chain = tracker.chain
    with pytest.raises(ValueError, match="expected a C-contiguous N x 6 float64 block"):
        chain.estimate(np.zeros((10, 3)))
    with pytest.raises(ValueError, match="C-contiguous"):
        chain.estimate(np.zeros((6, 10)).T)


@pytest.mark.parametrize(("call", "message"), [
    (lambda r: r.settings(config={"estimater": {"history": {"memory_s": 0.1}}}),
     "config: unknown section(s) 'estimater' (a settings file has 'estimator', "
     "'conditioning', 'nominal')"),
    (lambda r: highrate.Tracker(r, FS, config={"Conditioning": {}}),
     "config: unknown section(s) 'Conditioning'"),
    (lambda r: r.modes("0.1"), "pin_position_m: expected a number, got str '0.1'"),
    (lambda r: r.modes(count=True), "count: expected a whole number, got bool True"),
    (lambda r: r.modes(elements=2.5), "elements: expected a whole number, got float 2.5"),
    (lambda r: r.reduce(0.1, sensor_position_m="0.3"),
     "sensor_position_m: expected a number, got str '0.3'"),
    (lambda r: r.position_map(start_m="0.05", count=5), "start_m: expected a number"),
    (lambda r: r.position_map(progress=5), "progress: expected a function or None, got int 5"),
    (lambda r: highrate.estimate(np.zeros(10), 1e300, r), "fs_hz: 1e+300 Hz is above 1e+08 Hz"),
    (lambda r: highrate.simulate(r, fs_hz="5000"),
     "fs_hz: expected a sample rate in Hz (a number), got str '5000'"),
    (lambda r: highrate.simulate(r, fs_hz=True), "fs_hz: expected a sample rate in Hz"),
    (lambda r: highrate.simulate(r, duration_s=True), "duration_s: expected a number, got bool"),
    (lambda r: highrate.simulate(r, schedule=None),
     "schedule: expected 'random', 'steps' or a CSV file's path, got NoneType None"),
    (lambda r: highrate.simulate(r, schedule="."), ".: is a folder, not a schedule file"),
    (lambda r: highrate.read_recording(None), "path: expected a path (str or pathlib.Path)"),
    (lambda r: highrate.read_result(5), "path: expected a path (str or pathlib.Path), got int"),
    (lambda r: highrate.read_result("."), ".: is a folder, not a result file"),
    (lambda r: highrate.read_result("missing.h5"), "missing.h5: no such result file"),
])
def test_a_bad_argument_is_refused_naming_it(rig, tmp_path, monkeypatch, call, message):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(highrate.HighrateError) as excinfo:
        call(rig)
    assert str(_error(excinfo)).startswith(message), excinfo.value
    assert "--" not in str(excinfo.value)  # a Python call is told Python names
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.fixture(scope="module")
def recording(tmp_path_factory, rig):
    path = tmp_path_factory.mktemp("rec") / "sim.h5"
    highrate.simulate(rig, schedule="steps", duration_s=1.0, fs_hz=FS, out=path)
    return path


@pytest.mark.parametrize(("call", "message"), [
    (lambda r, d: highrate.estimate_file(d, r, out=True),
     "out: expected a path (str or pathlib.Path), got bool True"),
    (lambda r, d: highrate.estimate_file(d, r, out=5), "out: expected a path"),
    (lambda r, d: highrate.estimate_file(d, r, map="m.h5"), "rig and map: give one of them"),
    (lambda r, d: highrate.estimate_file(d, 5), "rig: expected a Rig, a built-in rig's name"),
    (lambda r, d: highrate.estimate_file(d, r, config={"estimator": {}}),
     "config: expected a settings file's path here; a mapping of settings goes to estimate"),
    (lambda r, d: highrate.estimate_file(d, r, progress=3), "progress: expected a function"),
    (lambda r, d: highrate.estimate_file(d, r, fs_hz="5000"), "fs_hz: expected a sample rate"),
    (lambda r, d: highrate.estimate_file(d, r, out="r.png"),
     "out r.png: that is a figure's extension, but out writes a data file"),
    (lambda r, d: highrate.estimate_file(d, r, plot="r.h5"), "plot r.h5: a plot needs one of"),
    (lambda r, d: highrate.batch([d], out=None, rig=r, jobs=1), "out: expected a path"),
    (lambda r, d: highrate.batch(None, out="o", rig=r), "data: expected recordings, folders"),
    (lambda r, d: highrate.batch([d], out="o", rig=r, jobs="2"),
     "jobs: expected a whole number of processes >= 1 or None, got str '2'"),
    (lambda r, d: highrate.batch([d], out="o", rig=r, jobs=True), "jobs: expected a whole"),
    (lambda r, d: highrate.batch([d], out="o", rig=r, jobs=0), "jobs: expected a whole"),
    (lambda r, d: highrate.batch([d], out="o", rig=r, jobs=2, scheduler="tcp://127.0.0.1:1"),
     "jobs and scheduler: give one of them"),
    (lambda r, d: highrate.batch([d], out="o", rig=r, on_row=3),
     "on_row: expected a function or None, got int 3"),
])
def test_a_bad_file_job_argument_is_refused_before_any_work(rig, recording, tmp_path,
                                                            monkeypatch, call, message):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(highrate.HighrateError) as excinfo:
        call(rig, recording)
    assert str(_error(excinfo)).startswith(message), excinfo.value
    assert not any(tmp_path.iterdir())  # no file named True, 5 or None, no folder 'o'


def test_batch_from_python_names_its_parameters_not_the_options(rig, recording, tmp_path,
                                                                 monkeypatch):
    """The checks behind `highrate batch` name `out`, `data` and `scheduler` when Python
    calls them (the command line's `--out`, `DATA`, `--scheduler`: tests/highrate/test_batch.py)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "o").write_text("")
    (tmp_path / "recs").mkdir()
    (tmp_path / "recs" / "summary.csv").write_text("")
    calls = [
        (lambda: highrate.batch([recording], out="o", rig=rig, jobs=1),
         "out o: exists and is not a folder; out takes a folder"),
        (lambda: highrate.batch(["missing.h5"], out="r", rig=rig, jobs=1),
         "data missing.h5: no such file or folder"),
        (lambda: highrate.batch(["recs/summary.csv"], out="recs", rig=rig, jobs=1),
         "the batch's summary.csv would replace the recording recs/summary.csv: give out "
         "another folder"),
    ]
    for call, message in calls:
        with pytest.raises(highrate.HighrateError) as excinfo:
            call()
        assert str(_error(excinfo)) == message
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    with pytest.raises(highrate.HighrateError) as excinfo:
        highrate.batch([recording], out="r", rig=rig, scheduler="tcp://127.0.0.1:1")
    assert str(_error(excinfo)).startswith("scheduler needs Dask distributed")


@pytest.mark.parametrize(("spec", "message"), [
    ("", "rig: the name or path is empty: give a built-in rig's name or a rig file"),
    (" ", "rig: the name or path is empty"), (".", ".: is a folder, not a rig file")])
def test_an_empty_or_folder_rig_is_named(spec, message):
    with pytest.raises(highrate.HighrateError) as excinfo:
        highrate.load_rig(spec)
    assert str(excinfo.value).startswith(message)


def test_a_file_run_without_out_has_nothing_to_save(rig, recording, tmp_path):
    result = highrate.estimate_file(recording, rig)
    with pytest.raises(highrate.HighrateError, match="kept no per-sample outputs to write"):
        result.save(tmp_path / "r.h5")
    assert not any(tmp_path.iterdir())


def test_a_map_or_a_recording_is_not_read_as_a_result(rig, recording, tmp_path):
    from maps import save_map

    path = save_map(rig.position_map(), tmp_path / "m.h5")
    with pytest.raises(highrate.HighrateError, match="m.h5: this is a position map"):
        highrate.read_result(path)
    with pytest.raises(highrate.HighrateError, match="sim.h5: this is a time-series recording"):
        highrate.read_result(recording)


def test_a_result_saves_to_an_hdf5_name_only_and_its_summary_is_strict_json(rig, tmp_path):
    import json

    result = highrate.estimate(np.zeros(50), FS, rig)
    for name in ("r.png", "r.txt", "r.csv"):
        with pytest.raises(highrate.HighrateError):
            result.save(tmp_path / name)
    with pytest.raises(highrate.HighrateError, match="path: expected a file's path"):
        result.save(None)
    assert not any(tmp_path.iterdir())
    summary = result.summary()
    json.dumps(summary, allow_nan=False)  # no NaN: a figure that is not finite is None
    assert summary["final_frequency_hz"] is None or math.isfinite(summary["final_frequency_hz"])


def test_tracker_step_takes_any_real_number_as_its_float(rig):
    from fractions import Fraction

    values = [Fraction(1, 10), np.longdouble(0.25), np.float16(-0.5), np.float32(0.3),
              np.int64(1), 2]
    stepped = highrate.Tracker(rig, fs_hz=FS)
    block = highrate.Tracker(rig, fs_hz=FS).process([float(v) for v in values])
    for i, value in enumerate(values):
        sample = stepped.step(value)
        assert sample.frequency_hz == block.frequency_hz[i], type(value)
        assert sample.position_std_m == block.position_std_m[i]


def test_a_rig_is_made_by_load_rig_not_from_a_name():
    with pytest.raises(highrate.HighrateError, match="^Rig: expected a fem.Rig, got str "
                       "'dropbear-ds8'; a rig's name or file goes to highrate.load_rig"):
        highrate.Rig("dropbear-ds8")


def test_batch_takes_any_iterable_of_recordings(rig, recording, tmp_path):
    for i, data in enumerate((recording.parent.glob("*.h5"), {str(recording)},
                              np.array([str(recording)]))):
        result = highrate.batch(data, out=tmp_path / f"o{i}", rig=rig, jobs=1)
        assert [row.status for row in result.rows] == ["ok"]


def test_estimate_file_names_its_own_parameters_where_an_output_would_replace_an_input(
        rig, recording):
    with pytest.raises(highrate.HighrateError) as excinfo:
        highrate.estimate_file(recording, rig, out=recording)
    assert str(_error(excinfo)) == (f"out {recording} is the input data: writing it would "
                                    "destroy the input")
