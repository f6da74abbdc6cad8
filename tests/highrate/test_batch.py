"""`highrate batch` end to end: in this process, on a joblib process pool, on a Dask cluster.

Every result file must equal what `highrate estimate FILE --out STEM.h5` writes, dataset by
dataset and bit for bit; the summary must carry the single runs' figures.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import highrate
from highrate.cli.main import main
from highrate.errors import UserError
from highrate.jobs.estimate import EstimateRequest, run_estimate_job

RIG = "dropbear-ds8"
STEMS = ("steps10_test0", "randdwell_set0_test0")
BROKEN = "Not a recording.\nJust a note someone saved with the data.\n"
#: Result attributes that differ between two runs of the same recording: a timing, and the
#: time at which the run built its position map from the rig (also in the nominal model's
#: provenance).
RUN_TIMES = {"us_per_sample", "map_created_utc"}


@pytest.fixture(scope="module")
def shipped_folder(shipped_recording) -> Path:
    """The folder of the shipped recordings (with their LICENSE.txt and README.md)."""
    folder = shipped_recording(STEMS[0]).parent
    assert shipped_recording(STEMS[1]).parent == folder
    return folder


@pytest.fixture(scope="module")
def single_runs(shipped_recording, tmp_path_factory) -> dict[str, tuple[Path, dict]]:
    """``highrate estimate FILE --rig dropbear-ds8 --out STEM.h5`` per shipped recording."""
    folder = tmp_path_factory.mktemp("single")
    runs = {}
    for stem in STEMS:
        out = folder / f"{stem}.h5"
        summary = run_estimate_job(EstimateRequest(data=str(shipped_recording(stem)), rig=RIG,
                                                   out=str(out)))
        runs[stem] = (out, summary.summary())
    return runs


@pytest.fixture
def broken(tmp_path) -> Path:
    path = tmp_path / "broken.txt"
    path.write_text(BROKEN)
    return path


def run_cli(argv, capsys) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse's usage errors
        code = exc.code
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def assert_same_result(batch_file: Path, single_file: Path) -> None:
    """Same datasets (names, dtypes, values bit for bit) and the same attributes but timings."""
    def same_attributes(x, y, where: str) -> None:
        assert set(x.attrs) == set(y.attrs), where
        for key in set(y.attrs) - RUN_TIMES:
            if key.endswith("created_utc"):
                continue
            assert np.array_equal(x.attrs[key], y.attrs[key]), f"{where}: {key}"

    with h5py.File(batch_file, "r") as a, h5py.File(single_file, "r") as b:
        assert sorted(a) == sorted(b)
        same_attributes(a, b, "/")
        for name, item in b.items():
            if isinstance(item, h5py.Group):
                same_attributes(a[name], item, name)
                continue
            x, y = a[name][()], item[()]
            assert x.dtype == y.dtype and x.shape == y.shape, name
            assert x.tobytes() == y.tobytes(), f"{batch_file.name}: dataset {name} differs"


def read_summary(out: Path) -> tuple[list[dict], dict]:
    with (out / "summary.csv").open(newline="") as handle:
        table = list(csv.DictReader(handle))
    return table, json.loads((out / "summary.json").read_text())


def check_batch(out: Path, single_runs, broken_name: str | None = "broken.txt") -> dict:
    """The summary and result files of a batch of the shipped folder (plus the broken file)."""
    table, document = read_summary(out)
    expected = [*STEMS[::-1]] + (["broken"] if broken_name else [])  # folder order: sorted
    assert [row["stem"] for row in table] == expected
    assert [row["stem"] for row in document["rows"]] == expected
    for row in table:
        if row["stem"] == "broken":
            assert row["status"] == "failed" and row["result"] == ""
            assert row["error"].startswith(str(row["file"])) and "\n" not in row["error"]
            continue
        single_file, single = single_runs[row["stem"]]
        assert row["status"] == "ok" and row["error"] == ""
        assert Path(row["result"]).name == f"{row['stem']}.h5"
        assert_same_result(out / f"{row['stem']}.h5", single_file)
        assert int(row["samples"]) == single["samples"] and float(row["fs_hz"]) == 5000.0
        assert float(row["final_frequency_hz"]) == single["final_frequency_hz"]
        assert float(row["final_position_m"]) == single["final_position_m"]
        for key, value in single["accuracy"].items():
            assert float(row[key]) == value, key
    singles = [single for _, single in single_runs.values()]
    pooled = document["pooled"]
    assert pooled["recordings"] == len(expected) and pooled["ok"] == 2
    assert pooled["failed"] == (1 if broken_name else 0)
    assert pooled["dwells"] == sum(s["accuracy"]["dwells"] for s in singles)
    assert pooled["median_error"] == pytest.approx(
        np.median([s["accuracy"]["median_error"] for s in singles]))
    assert pooled["samples"] == sum(s["samples"] for s in singles)
    assert {Path(s["file"]).name for s in document["skipped"]} == {"LICENSE.txt", "README.md"}
    assert not [p for p in os.listdir(out) if "partial" in p]
    return document


def test_in_process_batch_equals_single_runs_and_reports_the_broken_file(
        shipped_folder, broken, single_runs, tmp_path, capsys):
    out = tmp_path / "out"
    code, stdout, stderr = run_cli(["batch", str(shipped_folder), str(broken), "--rig", RIG,
                                    "--out", str(out), "--jobs", "1", "--progress"], capsys)
    assert code == 1
    document = check_batch(out, single_runs)
    assert document["runner"] == "in-process"
    assert "3/3" in stderr  # --progress draws the bar on a stream that is no terminal
    assert {row["worker"].rsplit(":", 1)[1] for row in document["rows"]} == {str(os.getpid())}
    assert "3 recordings: 2 ok, 1 failed" in stdout
    assert f"failed: {broken}" in stdout and "skipped" in stdout
    pooled = document["pooled"]
    rmse = np.median([single["tracking"]["rmse_m"] for _, single in single_runs.values()])
    assert pooled["rmse_m"] == pytest.approx(rmse)
    assert ("  tracking, medians over the recordings with a true position: position RMSE "
            f"{1e3 * rmse:.2f} mm (while moving {1e3 * pooled['rmse_moving_m']:.2f} mm, in "
            f"dwells {1e3 * pooled['rmse_dwell_m']:.2f} mm), within 2 sigma "
            f"{100 * pooled['coverage']:.1f} %") in stdout.splitlines()


@pytest.mark.slow
def test_joblib_batch_runs_in_worker_processes_and_equals_single_runs(
        shipped_folder, broken, single_runs, tmp_path, capsys):
    out = tmp_path / "out"
    code, stdout, _ = run_cli(["batch", str(shipped_folder), str(broken), "--rig", RIG,
                               "--out", str(out), "--jobs", "2", "--json"], capsys)
    assert code == 1
    document = check_batch(out, single_runs)
    assert json.loads(stdout) == document  # --json prints summary.json
    assert document["runner"] == "joblib (loky), 2 processes"
    pids = {int(row["worker"].rsplit(":", 1)[1]) for row in document["rows"]}
    assert os.getpid() not in pids


def test_all_ok_is_exit_code_0_and_a_recording_without_truth_has_no_figures(
        shipped_recording, tmp_path, capsys):
    from highrate.io.timeseries import write_time_series

    fs = 5000.0
    t = np.arange(int(2 * fs)) / fs
    synthetic = write_time_series(tmp_path / "synthetic.h5",
                                  {"acceleration": np.exp(-t) * np.sin(2 * np.pi * 30 * t)},
                                  fs, {"acceleration": "m/s^2"})
    out = tmp_path / "new" / "out"  # created, parents too
    code, _, stderr = run_cli(["batch", str(shipped_recording(STEMS[0])), str(synthetic),
                               "--rig", RIG, "--out", str(out), "--jobs", "1"], capsys)
    assert code == 0
    assert stderr == ""  # no bar when stderr is no terminal
    table, document = read_summary(out)
    assert [r["status"] for r in table] == ["ok", "ok"]
    assert table[1]["samples"] == "10000" and table[1]["median_error"] == ""
    assert document["pooled"]["recordings_with_accuracy"] == 1


def test_two_recordings_with_one_stem_fail_before_any_work(shipped_recording, tmp_path,
                                                            capsys):
    other = tmp_path / "day2"
    other.mkdir()
    copy = shutil.copy(shipped_recording(STEMS[0]), other / f"{STEMS[0]}.csv")
    out = tmp_path / "out"
    code, _, err = run_cli(["batch", str(shipped_recording(STEMS[0])), str(copy), "--rig", RIG,
                            "--out", str(out)], capsys)
    assert code == 2 and not out.exists()
    assert f"two recordings would write {STEMS[0]}.h5: {shipped_recording(STEMS[0])} and " \
           f"{copy}" in err


def test_a_recording_named_summary_csv_is_not_replaced_by_the_summary(shipped_recording,
                                                                      tmp_path, capsys):
    recording = shutil.copy(shipped_recording(STEMS[0]), tmp_path / "summary.csv")
    before = Path(recording).read_bytes()
    code, _, err = run_cli(["batch", str(recording), "--rig", RIG, "--out", str(tmp_path)],
                           capsys)
    assert code == 2 and "summary.csv would replace the recording" in err
    assert Path(recording).read_bytes() == before


def test_the_front_door_takes_one_recording_without_a_list(shipped_recording, tmp_path):
    import highrate

    with pytest.raises(highrate.HighrateError, match="no recording named"):
        highrate.batch([], out=tmp_path / "none", rig=RIG)
    missing = str(tmp_path / "nowhere.csv")  # one name, not its characters one by one
    with pytest.raises(highrate.HighrateError, match=f"data {missing}: no such file"):
        highrate.batch(missing, out=tmp_path / "out", rig=RIG)


@pytest.mark.parametrize(("options", "message"), [
    (["--rig", "no-such-rig"], "no-such-rig"),
    (["--rig", RIG, "--method", "bogus"], "bogus"),
    (["--rig", RIG, "--jobs", "0"], "--jobs"),
    (["--rig", RIG, "--jobs", "2", "--scheduler", "tcp://127.0.0.1:1"], "not allowed with"),
])
def test_usage_errors_are_exit_code_2_before_any_work(shipped_recording, tmp_path, capsys,
                                                       options, message):
    out = tmp_path / "out"
    code, _, err = run_cli(["batch", str(shipped_recording(STEMS[0])), "--out", str(out),
                            *options], capsys)
    first = err.splitlines()[0]  # argparse's usage line may follow
    assert code == 2 and not out.exists()
    assert first.startswith("highrate batch: error: ") and message in first


def test_help_states_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        main(["batch", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "0 when every recording was estimated, 1 when some failed" in text
    assert "2 for a usage error" in text


def test_an_empty_output_folder_name_is_refused(shipped_recording, tmp_path, capsys,
                                                monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli(["batch", str(shipped_recording(STEMS[0])), "--rig", RIG,
                            "--out", ""], capsys)
    assert code == 2
    assert err.strip() == ("highrate batch: error: --out: the folder's name is empty: give the "
                           "folder the results go to")
    assert not list(tmp_path.iterdir())


def test_the_command_line_names_its_options_and_data(shipped_recording, tmp_path, capsys):
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    code, _, err = run_cli(["batch", str(shipped_recording(STEMS[0])), "--rig", RIG,
                            "--out", str(blocker)], capsys)
    assert code == 2
    assert err.strip() == (f"highrate batch: error: --out {blocker}: exists and is not a "
                           "folder; --out takes a folder")
    code, _, err = run_cli(["batch", str(tmp_path / "missing.txt"), "--rig", RIG,
                            "--out", str(tmp_path / "out")], capsys)
    assert code == 2
    assert err.strip() == (f"highrate batch: error: DATA {tmp_path / 'missing.txt'}: no such "
                           "file or folder")
    assert not (tmp_path / "out").exists()


def test_without_dask_the_scheduler_option_names_the_extra(shipped_recording, tmp_path,
                                                           capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    code, _, err = run_cli(["batch", str(shipped_recording(STEMS[0])), "--rig", RIG,
                            "--out", str(tmp_path / "out"), "--scheduler",
                            "tcp://127.0.0.1:1"], capsys)
    assert code == 2
    assert err.strip() == ("highrate batch: error: --scheduler needs Dask distributed, which "
                           "is not installed: pip install 'highrate[dask]'")


def test_an_unreachable_scheduler_is_a_usage_error(shipped_recording, tmp_path, capsys,
                                                   monkeypatch):
    pytest.importorskip("distributed", reason="Dask distributed is not installed")
    import socket

    from highrate.jobs import batch_pools

    monkeypatch.setattr(batch_pools, "CONNECT_TIMEOUT_S", 1)
    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    code, _, err = run_cli(["batch", str(shipped_recording(STEMS[0])), "--rig", RIG, "--out",
                            str(tmp_path / "out"), "--scheduler", f"tcp://127.0.0.1:{port}"],
                           capsys)
    assert code == 2
    assert err.startswith(f"highrate batch: error: --scheduler tcp://127.0.0.1:{port}: cannot "
                          "reach a Dask scheduler there")
    assert not (tmp_path / "out").exists()  # the folder it made for the results is gone


def test_a_scheduler_is_an_address_a_cluster_or_a_client_and_a_bad_address_fails_at_once():
    from types import SimpleNamespace

    from highrate.api import _scheduler_address
    from highrate.jobs.batch_pools import check_address

    cluster = SimpleNamespace(scheduler_address="tcp://127.0.0.1:8786")
    client = SimpleNamespace(scheduler=SimpleNamespace(address="tls://10.0.0.2:8786"))
    assert _scheduler_address(cluster, "scheduler") == "tcp://127.0.0.1:8786"
    assert _scheduler_address(client, "scheduler") == "tls://10.0.0.2:8786"
    assert _scheduler_address(None, "scheduler") is None
    with pytest.raises(UserError, match="^scheduler: expected a Dask scheduler's address "):
        _scheduler_address(8786, "scheduler")
    for good in ("tcp://127.0.0.1:8786", "localhost:8786", "inproc://10.0.0.1/123/1"):
        check_address(good, "--scheduler")
    for bad in ("localhost", "tcp://host", "tcp://:8786"):
        with pytest.raises(UserError, match=f"^--scheduler {bad}: not a Dask scheduler's "):
            check_address(bad, "--scheduler")


def test_a_worker_process_that_dies_fails_what_it_had_not_finished_and_the_summary_is_written(
        shipped_recording, tmp_path, monkeypatch):
    from highrate.jobs import batch_pools

    def dying_pool(tasks, jobs):
        yield 0, batch_pools.run_task(tasks[0])
        raise batch_pools.WorkerLost

    monkeypatch.setattr(batch_pools, "run_with_joblib", dying_pool)
    files = [str(shipped_recording(stem)) for stem in STEMS]
    result = highrate.batch(files, out=tmp_path / "out", rig=RIG, jobs=2)
    assert [row.status for row in result.rows] == ["ok"] + ["failed"] * (len(files) - 1)
    assert result.rows[1].error.startswith("not finished: a worker process of the pool died")
    assert result.exit_code == 1
    rows, _ = read_summary(tmp_path / "out")
    assert [row["status"] for row in rows] == [row.status for row in result.rows]


def test_ctrl_c_in_python_writes_the_summary_then_goes_on_to_the_caller(shipped_recording,
                                                                        tmp_path):
    def stop(row):
        raise KeyboardInterrupt

    files = [str(shipped_recording(stem)) for stem in STEMS]
    with pytest.raises(KeyboardInterrupt):
        highrate.batch(files, out=tmp_path / "out", rig=RIG, jobs=1, on_row=stop)
    rows, _ = read_summary(tmp_path / "out")
    assert [row["status"] for row in rows] == ["ok"] + ["interrupted"] * (len(files) - 1)


def test_a_worker_that_cannot_run_the_batch_says_why(tmp_path):
    from highrate import __version__
    from highrate.jobs.batch_pools import worker_problem

    recording = tmp_path / "a.txt"
    recording.write_text("x")
    out = tmp_path / "out"
    out.mkdir()
    assert worker_problem(__version__, [str(recording)], str(out)) is None
    assert "install one version" in worker_problem("0.0.1", [str(recording)], str(out))
    missing = worker_problem(__version__, [str(recording), str(tmp_path / "b.txt")], str(out))
    assert "1 of the 2 input files (first: " in missing and "shared file system" in missing
    assert "output folder" in worker_problem(__version__, [str(recording)],
                                             str(tmp_path / "nowhere"))


def test_after_an_interrupt_the_summary_is_put_in_place_and_the_signal_kept(tmp_path):
    # a recorded signal keeps outputs from their place, except the account of what finished
    from highrate_common.files import StagedOutputs
    from highrate_common.interrupts import received, recording_signals, stopped_for_signal

    with recording_signals():
        with pytest.raises(KeyboardInterrupt):
            signal.raise_signal(signal.SIGINT)
        with pytest.raises(KeyboardInterrupt), StagedOutputs({"out": tmp_path / "r.h5"}) as s:
            s.path("out").write_text("a result")
        with stopped_for_signal(), StagedOutputs({"summary": tmp_path / "summary.csv"}) as s:
            s.path("summary").write_text("what finished")
        assert received() == signal.SIGINT  # the command still ends as interrupted
    assert not (tmp_path / "r.h5").exists()
    assert (tmp_path / "summary.csv").read_text() == "what finished"


def _interruptible() -> None:
    """In the child before it runs: Ctrl-C as at a terminal, even when this test runs in the
    background of a shell (which starts it with SIGINT ignored, and Python keeps that)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
def test_an_interrupt_keeps_finished_results_and_leaves_no_partial_file(shipped_recording,
                                                                         tmp_path):
    data = tmp_path / "data"
    data.mkdir()
    for i in range(6):
        shutil.copy(shipped_recording(STEMS[0]), data / f"trial{i}.txt.gz")
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [sys.executable, "-m", "highrate", "batch", str(data), "--rig", RIG, "--out", str(out),
         "--jobs", "1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=_interruptible)
    try:
        deadline = time.monotonic() + 60
        while not (out / "trial0.h5").exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        assert proc.poll() is None, "the batch ended before the interrupt"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    table, document = read_summary(out)
    assert document["interrupted"] is True
    assert len(table) == 6 and table[-1]["status"] == "interrupted"
    for row in table:  # the summary says which result files there are, and only those
        written = (out / f"{row['stem']}.h5").exists()
        assert row["status"] in ("ok", "interrupted")
        assert written == (row["result"] != ""), row
        if row["status"] == "interrupted" and written:  # its row was lost to the interrupt
            assert "interrupted after its result file was written" in row["error"]
    assert (out / "trial0.h5").exists()
    assert not [p for p in os.listdir(out) if "partial" in p]
    for path in out.glob("*.h5"):  # every result file that is there is complete
        with h5py.File(path, "r") as handle:
            assert handle["frequency_hz"].shape == (70000,)


# --- a real Dask cluster on this machine -----------------------------------------------------


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """A ``dask scheduler`` on a free port and two ``dask worker`` processes, on this machine.

    The workers run without a nanny, so each worker is the process started here. Yields the
    scheduler's TCP address and the workers' process ids.
    """
    if os.environ.get("CI") != "true":  # CI installs it with the test extra: it must run there
        pytest.importorskip("distributed", reason="Dask distributed is not installed "
                            "(pip install 'highrate[dask]'): the cluster test needs it")
    from distributed import Client

    folder = tmp_path_factory.mktemp("dask")
    scheduler_file = folder / "scheduler.json"
    dask = [sys.executable, "-m", "dask"]
    log = (folder / "cluster.log").open("w")
    processes = [subprocess.Popen(
        [*dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
         "--scheduler-file", str(scheduler_file)], stdout=log, stderr=subprocess.STDOUT)]
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not scheduler_file.exists():
            assert processes[0].poll() is None, "dask scheduler did not start"
            time.sleep(0.05)
        time.sleep(0.1)  # the file is written whole before it is read
        address = json.loads(scheduler_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        workers = [subprocess.Popen(
            [*dask, "worker", address, "--no-nanny", "--nthreads", "1", "--no-dashboard",
             "--local-directory", str(folder)], stdout=log, stderr=subprocess.STDOUT)
            for _ in range(2)]
        processes += workers
        with Client(address, timeout="30s", set_as_default=False) as client:
            client.wait_for_workers(2, timeout=60)
            assert set(client.run(os.getpid).values()) == {w.pid for w in workers}
        yield address, {w.pid for w in workers}
    finally:
        for process in reversed(processes):  # workers first, then the scheduler
            process.terminate()
        for process in reversed(processes):
            try:
                process.wait(timeout=2)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
        log.close()


@pytest.mark.slow
def test_dask_batch_runs_on_the_cluster_workers_and_equals_single_runs(
        dask_cluster, shipped_folder, single_runs, tmp_path):
    address, worker_pids = dask_cluster
    out = tmp_path / "out"
    broken = tmp_path / "broken.txt"
    broken.write_text(BROKEN)
    # relative paths, from another folder than the workers': they get absolute ones
    proc = subprocess.run(
        [sys.executable, "-m", "highrate", "batch", os.path.relpath(shipped_folder, tmp_path),
         "broken.txt", "--rig", RIG, "--out", "out", "--scheduler", address],
        cwd=tmp_path, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 1, proc.stderr
    document = check_batch(out, single_runs)
    assert document["runner"] == f"dask {address}"
    pids = {int(row["worker"].rsplit(":", 1)[1]) for row in document["rows"]}
    assert pids <= worker_pids  # the worker processes started above, not this one
    failed = next(row for row in document["rows"] if row["status"] == "failed")
    assert failed["error"].startswith("broken.txt: ")  # named as the user named it
