"""Where a batch's tasks run: in this process, in a joblib process pool, or on a Dask cluster.

Each runner yields ``(index, row)`` for every task as it finishes (in any order). When the
caller stops early (Ctrl-C raises `KeyboardInterrupt` in the loop), the runner stops the work
it can: the process pool is shut down, the cluster's waiting tasks are cancelled.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator, Sequence
from pathlib import Path

from highrate.errors import UserError
from highrate.jobs.batch_results import BatchRow, failed_row
from highrate.jobs.batch_task import RecordingTask, run_task

#: What a missing Dask says, with what to install.
DASK_MISSING = "{name} needs Dask distributed, which is not installed: pip install 'highrate[dask]'"
#: How long to wait for the scheduler to answer, and for a first worker.
CONNECT_TIMEOUT_S = 10
WORKER_WAIT_S = 30


def default_jobs() -> int:
    """The number of cores this process may use (affinity and container limits count)."""
    from joblib import cpu_count

    return max(1, cpu_count())


def run_in_process(tasks: Sequence[RecordingTask]) -> Iterator[tuple[int, BatchRow]]:
    """One task after the other, in this process."""
    for index, task in enumerate(tasks):
        yield index, run_task(task)


def run_with_joblib(tasks: Sequence[RecordingTask], jobs: int) -> Iterator[tuple[int, BatchRow]]:
    """The tasks on `jobs` worker processes (joblib's loky backend), as they finish.

    Tasks go out one at a time (``batch_size=1``): a recording takes long enough that the
    overhead does not count, and a slow one does not hold others back in its batch.
    """
    from joblib import Parallel, delayed
    from joblib.externals.loky.process_executor import TerminatedWorkerError

    parallel = Parallel(n_jobs=jobs, backend="loky", batch_size=1,
                        return_as="generator_unordered")
    try:
        yield from parallel(delayed(_indexed)(index, task) for index, task in enumerate(tasks))
    except TerminatedWorkerError:
        raise WorkerLost from None


class WorkerLost(Exception):
    """A worker process ended while it ran a task (killed, or out of memory): the pool stops,
    and the tasks it had not finished are to be reported as such."""


def _indexed(index: int, task: RecordingTask) -> tuple[int, BatchRow]:
    return index, run_task(task)


def run_on_dask(tasks: Sequence[RecordingTask], scheduler: str, out_dir: str,
                name: str = "--scheduler") -> Iterator[tuple[int, BatchRow]]:
    """The tasks on the workers of the Dask scheduler at `scheduler`, as they finish.

    The workers open the tasks' paths themselves and write the result files into `out_dir`:
    both must be the same paths on every worker (a shared file system). Before any task,
    every worker is asked whether it runs this version of highrate and sees the recordings
    and `out_dir`; the first that does not is named. The messages name the address as `name`
    (the command line's option, or the Python parameter).

    Raises
    ------
    UserError
        Dask is not installed, the scheduler does not answer or has no worker, or a worker
        cannot run the batch.
    """
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise UserError(DASK_MISSING.format(name=name)) from None
    client = _connect(Client, scheduler, name)
    futures = []
    try:
        _check_workers(client, scheduler, name, tasks, out_dir)
        token = secrets.token_hex(4)  # a batch's keys are its own on a shared scheduler
        keys = [f"highrate-batch-{token}-{index}-{task.stem}" for index, task in enumerate(tasks)]
        futures = client.map(run_task, tasks, key=keys, pure=False, retries=0)
        index_of = {future.key: index for index, future in enumerate(futures)}
        for future in as_completed(futures, loop=client.loop):
            index = index_of[future.key]
            try:
                row = future.result()
            except Exception as exc:  # noqa: BLE001 - the worker died or the task was lost
                row = failed_row(tasks[index].file, tasks[index].stem,
                                 f"the cluster lost the task ({type(exc).__name__}: {exc})")
            yield index, row
    finally:
        if futures:
            client.cancel(futures)
        client.close()


def _connect(client_class, scheduler: str, name: str):
    check_address(scheduler, name)
    try:
        return client_class(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s", set_as_default=False)
    except (OSError, ValueError, TypeError) as exc:
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise UserError(f"{name} {scheduler}: cannot reach a Dask scheduler there "
                        f"({reason})") from None


def check_address(scheduler: str, name: str) -> None:
    """A scheduler's address is ``[protocol://]host:port`` (``inproc://...`` has no port):
    refused before a connection is tried, which would wait for its timeout."""
    protocol, _, rest = scheduler.rpartition("://")
    if protocol == "inproc":
        return
    host, _, port = rest.rpartition(":")
    if not (host and port.isdigit()):
        raise UserError(f"{name} {scheduler}: not a Dask scheduler's address (expected "
                        "[tcp://]host:port, as 'dask scheduler' prints it)")


def _check_workers(client, scheduler: str, name: str, tasks: Sequence[RecordingTask],
                   out_dir: str) -> None:
    """Every worker runs this highrate and sees the recordings and the output folder."""
    from highrate import __version__

    try:
        client.wait_for_workers(1, timeout=WORKER_WAIT_S)
    except (TimeoutError, OSError):
        raise UserError(f"{name} {scheduler}: no worker joined the scheduler within "
                        f"{WORKER_WAIT_S} s (start some: dask worker {scheduler})") from None
    first = tasks[0].request
    settings = [p for p in (first.map, first.config, first.rig) if p and os.path.isabs(p)]
    paths = [task.request.data for task in tasks] + settings
    try:
        answers = client.run(worker_problem, __version__, paths, out_dir)
    except ImportError as exc:
        raise UserError(f"{name} {scheduler}: a worker cannot import highrate ({exc}); "
                        "install the same highrate on every worker") from None
    for worker, problem in sorted(answers.items()):
        if problem:
            raise UserError(f"{name} {scheduler}: worker {worker} {problem}")


def worker_problem(version: str, paths: Sequence[str], out_dir: str) -> str | None:
    """What keeps this process (a cluster worker) from running a batch; None when nothing does.

    Runs on each worker before the batch: the same highrate version as the client, the input
    files (recordings, and the rig, map and settings files) at the given paths, and an output
    folder it can write into.
    """
    from highrate import __version__

    if __version__ != version:
        return f"runs highrate {__version__}, this client {version}: install one version"
    missing = [p for p in paths if not os.path.isfile(p)]
    if missing:
        return (f"does not see {len(missing)} of the {len(paths)} input files (first: "
                f"{missing[0]}); the workers must see them at the same paths as this client "
                "(a shared file system)")
    folder = Path(out_dir)
    if not folder.is_dir():
        return (f"does not see the output folder {out_dir}; the workers write the results "
                "there, so it must be on a file system they share with this client")
    if not os.access(folder, os.W_OK | os.X_OK):
        return f"cannot write into the output folder {out_dir}"
    return None
