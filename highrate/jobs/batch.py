"""`highrate batch` as a job: many recordings, one `run_estimate_job` each, and a summary.

`plan_batch` finds the recordings and refuses, before any work, what would fail for all of
them (a rig that does not load, two recordings with one stem, an output folder that cannot be
written); `run_plan` runs the recordings in this process, in a joblib process pool or on a Dask
cluster (`highrate.jobs.batch_pools`), and writes ``OUT/summary.csv`` and
``OUT/summary.json`` at the end. Each result file ``OUT/STEM.h5`` is written, atomically, by
the process that estimated it, as soon as it is done.

Ctrl-C stops the batch: the result files already written stay, no half-written file is left,
and the summary is written with the unfinished recordings as rows of status ``interrupted``.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from highrate.errors import UserError
from highrate.jobs.batch_inputs import Recording, Skipped, check_unique_stems, find_recordings
from highrate.jobs.batch_results import (
    INTERRUPTED,
    OK,
    BatchResult,
    BatchRow,
    failed_row,
    pool,
)
from highrate.jobs.batch_task import RecordingTask
from highrate_common.files import sweep_partials
from highrate_common.interrupts import received, stopped_for_signal

__all__ = ["BatchPlan", "BatchResult", "BatchRow", "BatchSpec", "plan_batch",
           "run_plan", "write_summary"]

SUMMARY_CSV = "summary.csv"
SUMMARY_JSON = "summary.json"

#: How the command line names a batch's arguments in its messages ...
CLI_NAMES = {"data": "DATA", "out": "--out", "jobs": "--jobs", "scheduler": "--scheduler",
             "rig": "--rig", "map": "--map", "config": "--config", "fs_hz": "--fs"}
#: ... and how the Python front door names them (its parameters).
PYTHON_NAMES = {key: key for key in CLI_NAMES}


@dataclass(frozen=True)
class BatchSpec:
    """What `highrate batch` was asked to do (paths and names, as typed).

    ``jobs`` (processes on this machine; None: one per core) and ``scheduler`` (a Dask
    scheduler's address) exclude each other. The estimate options are those of
    `highrate.jobs.estimate.EstimateRequest`, the same for every recording. `names` says how
    the messages name the arguments (`CLI_NAMES`, or `PYTHON_NAMES` for a call from Python).
    """

    data: tuple[str, ...]
    out: str
    rig: str | None = None
    map: str | None = None
    config: str | None = None
    method: str | None = None
    channel: str | None = None
    position_channel: str | None = None
    fs_hz: float | None = None
    jobs: int | None = None
    scheduler: str | None = None
    names: Mapping[str, str] = field(default_factory=lambda: dict(CLI_NAMES), compare=False)


@dataclass(frozen=True)
class BatchPlan:
    """A batch ready to run: its tasks (one per recording, in order) and how to run them."""

    spec: BatchSpec
    tasks: tuple[RecordingTask, ...]
    skipped: tuple[Skipped, ...]
    method: str
    jobs: int
    created_out: bool = False  # the output folder did not exist before the plan

    @property
    def runner(self) -> str:
        """Where the tasks run, in words."""
        if self.spec.scheduler:
            return f"dask {self.spec.scheduler}"
        return "in-process" if self.jobs == 1 else f"joblib (loky), {self.jobs} processes"


def plan_batch(spec: BatchSpec) -> BatchPlan:
    """The batch's recordings and tasks, with every check that comes before the work.

    Creates the output folder (and its parents) when it does not exist.

    Raises
    ------
    UserError
        Bad options, a DATA argument that names nothing, no recording, two recordings with one
        stem, a result that would replace a recording, a model or settings that do not load,
        an output folder that cannot be written.
    """
    names = spec.names
    if spec.jobs is not None and spec.scheduler:
        raise UserError(f"{names['jobs']} and {names['scheduler']} exclude each other: a "
                        "cluster has its workers")
    if spec.jobs is not None and spec.jobs < 1:
        raise UserError(f"{names['jobs']} {spec.jobs}: give a number of processes of 1 or more")
    if not str(spec.out).strip():
        raise UserError(f"{names['out']}: the folder's name is empty: give the folder the "
                        "results go to")
    out = Path(spec.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"{names['out']} {out}: exists and is not a folder; {names['out']} "
                        "takes a folder")
    found = find_recordings(spec.data, exclude=out, name=names["data"])
    check_unique_stems(found.recordings)
    _check_results_are_not_inputs(found.recordings, out, names["out"])
    method = check_model(spec)
    created = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    _check_writable(out, names["out"])
    tasks = tuple(_task(spec, recording, remote=bool(spec.scheduler))
                  for recording in found.recordings)
    if spec.scheduler:
        jobs = 0
    else:
        from highrate.jobs.batch_pools import default_jobs

        jobs = min(spec.jobs or default_jobs(), len(tasks))
    return BatchPlan(spec, tasks, found.skipped, method, jobs, created)


def check_model(spec: BatchSpec) -> str:
    """Load the model and settings once, as every recording will; the method's name.

    A wrong rig, map or settings file fails here, before any work, as a usage error.
    """
    from highrate.jobs.estimate import (
        EstimateRequest,
        load_settings_file,
        request_settings,
        resolve_setup,
    )

    config = load_settings_file(spec.config)
    request = EstimateRequest(data="", rig=spec.rig, map=spec.map, config=spec.config,
                              method=spec.method, names=_request_names(spec))
    return request_settings(request, resolve_setup(request, config), config).method


def _request_names(spec: BatchSpec) -> dict[str, str]:
    """How a recording's estimate names its paths: as the batch names them."""
    from highrate.jobs.estimate import CLI_NAMES as ESTIMATE_NAMES

    return {key: spec.names.get(key, key) for key in ESTIMATE_NAMES}


def _check_results_are_not_inputs(recordings: tuple[Recording, ...], out: Path,
                                  out_name: str) -> None:
    inputs = {os.path.realpath(r.path): r.path for r in recordings}
    for recording in recordings:
        target = os.path.realpath(out / f"{recording.stem}.h5")
        if target in inputs:
            raise UserError(f"the result of {recording.path} would replace the recording "
                            f"{inputs[target]}: give {out_name} another folder")
    for name in (SUMMARY_CSV, SUMMARY_JSON):
        target = os.path.realpath(out / name)
        if target in inputs:
            raise UserError(f"the batch's {name} would replace the recording "
                            f"{inputs[target]}: give {out_name} another folder")


def _check_writable(out: Path, out_name: str) -> None:
    from highrate_common.files import OutputError, check_output_path

    for name in (SUMMARY_CSV, SUMMARY_JSON):
        try:
            check_output_path(out / name)
        except OutputError as exc:
            raise UserError(f"{out_name} {exc}") from None


def _task(spec: BatchSpec, recording: Recording, remote: bool) -> RecordingTask:
    """The task of one recording; on a cluster with absolute paths (workers run elsewhere)."""
    def where(path: str | None, is_file: bool = True) -> str | None:
        if path is None or not remote or (not is_file and not os.path.exists(path)):
            return path
        return os.path.abspath(path)

    from highrate.jobs.estimate import EstimateRequest

    return RecordingTask(file=recording.path, stem=recording.stem, request=EstimateRequest(
        data=where(recording.path),
        out=where(str(Path(spec.out) / f"{recording.stem}.h5")),
        rig=where(spec.rig, is_file=False),  # a built-in rig's name stays a name
        map=where(spec.map),
        config=where(spec.config),
        method=spec.method,
        channel=spec.channel,
        position_channel=spec.position_channel,
        fs_hz=spec.fs_hz,
        names=_request_names(spec),
    ))


def run_plan(plan: BatchPlan, on_row: Callable[[BatchRow], None] | None = None) -> BatchResult:
    """Run a planned batch and write its summary; the rows in the order of the recordings.

    Parameters
    ----------
    plan
        From `plan_batch`.
    on_row
        Called with each row as its recording finishes (in the order they finish).

    Returns
    -------
    BatchResult
        ``interrupted`` when Ctrl-C stopped the batch; the summary is written then too.
    """
    from highrate.jobs import batch_pools

    spec = plan.spec
    started, since = time.perf_counter(), time.time()
    if spec.scheduler:
        runner = batch_pools.run_on_dask(plan.tasks, spec.scheduler, os.path.abspath(spec.out),
                                         spec.names["scheduler"])
    elif plan.jobs == 1:
        runner = batch_pools.run_in_process(plan.tasks)
    else:
        runner = batch_pools.run_with_joblib(plan.tasks, plan.jobs)
    rows: dict[int, BatchRow] = {}
    interrupted = False
    lost = False  # a worker process died, which stopped the pool
    try:
        for index, row in runner:
            if row.status == OK:  # the path as the user sees it, not the worker's
                row = replace(row, result=str(Path(spec.out) / f"{row.stem}.h5"))
            rows[index] = row
            if on_row is not None:
                on_row(row)
            if received() is not None:  # an interrupt a callback swallowed is recorded
                raise KeyboardInterrupt
    except KeyboardInterrupt:
        interrupted = True
    except batch_pools.WorkerLost:
        lost = True
    except UserError:
        # the cluster refused the batch before any work (no scheduler, no worker): the output
        # folder the plan made is left as it was found
        if plan.created_out and not rows:
            _remove_if_empty(Path(spec.out))
        raise
    finally:
        runner.close()
        # temporary result files of workers an interrupt stopped (running ones stay)
        sweep_partials(Path(spec.out))
    ordered = tuple(rows.get(index) or _unfinished_row(task, Path(spec.out), since, lost)
                    for index, task in enumerate(plan.tasks))
    result = BatchResult(
        rows=ordered,
        pooled=pool(ordered),
        skipped=tuple((s.path, s.reason) for s in plan.skipped),
        settings={
            "data": list(spec.data), "out": spec.out, "rig": spec.rig, "map": spec.map,
            "config": spec.config, "method": plan.method, "runner": plan.runner,
            "jobs": plan.jobs or None, "scheduler": spec.scheduler,
        },
        wall_s=time.perf_counter() - started,
        interrupted=interrupted,
    )
    with stopped_for_signal():  # the summary of what finished is written after Ctrl-C too
        write_summary(result, spec.out)
    return result


def _remove_if_empty(folder: Path) -> None:
    try:
        folder.rmdir()  # only an empty folder goes
    except OSError:
        pass


def _unfinished_row(task: RecordingTask, out: Path, since: float,
                    lost: bool = False) -> BatchRow:
    """The row of a recording the interrupt stopped, or whose figures it kept from coming back.

    A worker that wrote its result file just before the interrupt, when its row could no
    longer reach the summary, leaves a complete file: the row names it. Where a worker process
    died (`lost`: killed, or out of memory), the pool stopped, and every recording it had not
    finished, the one the dead worker ran among them, is a failed row.
    """
    if lost:
        return failed_row(task.file, task.stem, "not finished: a worker process of the pool "
                          "died (killed by the system, or out of memory), which stopped the "
                          "pool; run it again")
    result = out / f"{task.stem}.h5"
    try:
        written = result.stat().st_mtime >= since
    except OSError:
        written = False
    if written:
        row = failed_row(task.file, task.stem, "interrupted after its result file was "
                         "written: the file is complete, its figures are not in the summary",
                         status=INTERRUPTED)
        return replace(row, result=str(result))
    return failed_row(task.file, task.stem, "not finished: the batch was interrupted",
                      status=INTERRUPTED)


def write_summary(result: BatchResult, out: str | Path) -> tuple[Path, Path]:
    """``OUT/summary.csv`` and ``OUT/summary.json``, put in place together (atomically)."""
    from highrate_common.files import OutputError, StagedOutputs

    paths = {SUMMARY_CSV: Path(out) / SUMMARY_CSV, SUMMARY_JSON: Path(out) / SUMMARY_JSON}
    try:
        with StagedOutputs(paths) as staged:
            staged.path(SUMMARY_CSV).write_text(result.csv_text(), encoding="utf-8")
            staged.path(SUMMARY_JSON).write_text(
                json.dumps(result.as_dict(), indent=2, allow_nan=False) + "\n", encoding="utf-8")
    except OSError as exc:
        raise OutputError(f"{out}: cannot write the summary: {exc.strerror or exc}") from None
    return paths[SUMMARY_CSV], paths[SUMMARY_JSON]
