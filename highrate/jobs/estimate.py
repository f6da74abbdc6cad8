"""`highrate estimate` as a job: read, set up, run, score, write, plot.

This is the I/O edge around `highrate.runtime.estimate`; `highrate demo` and `highrate batch`
run it too, and the Python API's `highrate.estimate_file` is this function.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from highrate.errors import UserError
from highrate.runtime.result import EstimateResult
from highrate.runtime.settings import layered_settings, resolve_settings
from highrate.runtime.setup import (
    ModelSetup,
    newer_file_hint,
    setup_from_map,
    setup_from_nominal,
    setup_from_rig,
)
from highrate_common.toml_text import TomlProblem, parse_toml, read_toml_text

#: The tables a `--config` settings file may have.
CONFIG_SECTIONS = frozenset({"nominal", "estimator", "conditioning"})


#: How the command line names a request's paths in its messages ...
CLI_NAMES = {"data": "DATA", "rig": "--rig", "map": "--map", "config": "--config",
             "out": "--out", "plot": "--plot", "fs_hz": "--fs"}
#: ... and how the Python front door names them (its parameters).
PYTHON_NAMES = {key: key for key in CLI_NAMES}


@dataclass(frozen=True)
class EstimateRequest:
    """What `highrate estimate` was asked to do (paths and names, as typed); `names` says how
    the messages name the paths (`CLI_NAMES`, or `PYTHON_NAMES` for a call from Python)."""

    data: str
    rig: str | None = None
    map: str | None = None
    config: str | None = None
    method: str | None = None
    channel: str | None = None
    position_channel: str | None = None
    fs_hz: float | None = None
    out: str | None = None
    plot: str | None = None
    names: Mapping[str, str] = field(default_factory=lambda: dict(CLI_NAMES), compare=False)


def load_settings_file(path: str | None) -> dict[str, Any] | None:
    """A `--config` settings file as a TOML document (None without one); one-line errors.

    Only ``[nominal]``, ``[estimator]`` and ``[conditioning]`` may be in it.
    """
    if path is None:
        return None
    document = read_toml(path)
    unknown = sorted(set(document) - CONFIG_SECTIONS)
    if unknown:
        raise UserError(
            f"{path}: unknown section(s) {', '.join(f'[{u}]' for u in unknown)} "
            f"(a settings file has {', '.join(f'[{k}]' for k in sorted(CONFIG_SECTIONS))})"
        )
    return document


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file as a document; one-line errors naming the file."""
    try:
        return parse_toml(read_toml_text(path))
    except TomlProblem as exc:
        raise UserError(f"{path}: {exc}") from None
    except FileNotFoundError:
        raise UserError(f"{path}: no such settings file") from None
    except IsADirectoryError:
        raise UserError(f"{path}: is a folder, not a settings file") from None
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text (UTF-8) TOML settings file") from None


def resolve_setup(request: EstimateRequest, config: dict[str, Any] | None) -> ModelSetup:
    """The rig as the run knows it, from --rig, --map or the config's [nominal].

    A ``[nominal]`` is validated even when --rig or --map overrides it (a note says so).
    """
    from estimator import nominal_from_mapping

    if config and "nominal" in config and (request.rig or request.map):
        nominal_from_mapping(config["nominal"], request.config)  # wrong values fail even here
    if request.map:
        from maps import load_map

        return setup_from_map(load_map(request.map), request.map)
    if request.rig:
        from highrate.rigs import resolve_rig

        return setup_from_rig(resolve_rig(request.rig))
    if config and "nominal" in config:
        nominal = nominal_from_mapping(config["nominal"], request.config)
        return setup_from_nominal(
            nominal, f"[nominal] of {request.config}: k = {nominal.k_n_m:g} N/m, "
            f"m = {nominal.m_kg:g} kg, c = {nominal.c_ns_m:g} N s/m")
    raise UserError("no model: give --rig RIG, --map MAP.h5, or a --config with [nominal] (rig, "
                    "map or config from Python)")


def request_settings(request: EstimateRequest, setup: ModelSetup,
                     config: dict[str, Any] | None):
    """The run's settings from the rig or map, ``--config`` and ``--method``; a map written by a
    newer highrate is named when that is the fault (`highrate estimate` and `highrate stream`)."""
    try:
        return resolve_settings(setup, config, request.method,
                                base_source=request.rig or request.map,
                                override_source=request.config)
    except ValueError:
        hint = (newer_file_hint(setup.position_map.provenance, request.map)
                if request.map and setup.position_map is not None else None)
        if hint is None:
            raise
        try:
            layered_settings(setup.sections, None, None, base_source=request.map)
        except ValueError as own:  # the map's own settings are refused: say why
            raise type(own)(f"{own}; {hint}") from None
        raise  # the map's own settings read fine: the fault is in --config or --method


def run_estimate_job(request: EstimateRequest, cancelled: Callable[[], bool] | None = None,
                     progress: Callable[[int, int | None], None] | None = None,
                     setup: ModelSetup | None = None) -> EstimateResult:
    """Read the recording block by block, run the chain, score it, write what was asked for.

    Memory stays flat with the recording's length: the recording is read in blocks
    (`highrate.io.readers.open_time_series`), converted to SI units block by block
    (`highrate.io.recording.plan_signals`), and the outputs are written to the result file as
    they come (`highrate.io.result_file.ResultWriter`; without ``--out``, to a temporary file
    that is removed at the end). The scores are read back from that file.

    Parameters
    ----------
    request
        The paths and names of the run.
    cancelled
        Asked before the outputs are put in place (an interrupt that arrived meanwhile keeps
        the previous outputs).
    progress
        Called with (samples done, samples in all or None while not known) after each block.
    setup
        The rig as the run knows it, when the caller holds it already (a `highrate.Rig`, which
        may have been changed in code): it stands for ``request.rig``.

    Returns
    -------
    EstimateResult
        Without per-sample outputs in memory: they are in the result file (``file``), when one
        was asked for. Any "replaced" note is in its notes.
    """
    from highrate.io.paths import check_outputs, replacing_note
    from highrate.io.readers import open_time_series
    from highrate.io.recording import checked_truth, plan_signals
    from highrate.io.result_file import ResultWriter, write_attributes
    from highrate.runtime.estimate import estimate_blocks
    from highrate.runtime.pipeline import PIPELINE_CHUNK
    from highrate_common.files import StagedOutputs, h5_file_for_writing
    from highrate_common.interrupts import signals_at_checkpoints

    names = request.names
    replaced = check_outputs(  # fail before the work, not after it
        {names["out"]: request.out, names["plot"]: request.plot},
        {names["data"]: request.data, names["config"]: request.config,
         names["map"]: request.map, names["rig"]: request.rig},
        plots=(names["plot"],), hdf5=(names["out"],),
    )
    config = load_settings_file(request.config)
    if setup is None:
        setup = resolve_setup(request, config)
    settings = request_settings(request, setup, config)
    outputs = {k: v for k, v in (("--out", request.out), ("--plot", request.plot)) if v}
    # h5py's files and numba's compiler are not cut in two by a signal: it is recorded and
    # the run stops at its next block or scoring slice (or at the end)
    with signals_at_checkpoints():
        with open_time_series(request.data, fs_hz=request.fs_hz) as source, \
                StagedOutputs(outputs, cancelled) as staged, _scratch(request.out) as scratch:
            plan = plan_signals(source, setup.instrumentation, request.channel,
                                request.position_channel)
            blocks = (plan.block(raw) for raw in source.blocks(plan.names, PIPELINE_CHUNK))
            if plan.truth is not None:
                blocks = checked_truth(blocks, setup.beam_length_m,
                                       f"{request.data}: channel '{plan.truth.name}'",
                                       plan.truth)
            report = None
            if progress is not None:
                def report(done: int) -> None:
                    progress(done, source.samples)

            target = staged.path("--out") if request.out else scratch
            with h5_file_for_writing(target) as h5:
                writer = ResultWriter(h5, plan.fs_hz, settings.estimator.n_parameters,
                                      plan.truth is not None)
                result = estimate_blocks(blocks, plan.info, setup, settings, writer,
                                         progress=report)
                extra = []
                if config and "nominal" in config and (request.rig or request.map):
                    extra.append(f"[nominal] of {request.config} ignored: the model comes from "
                                 f"{names['rig'] if request.rig else names['map']}")
                result = replace(result, notes=(*extra, *result.notes))
                write_attributes(h5, result)
            if request.plot:
                from highrate.plots import plot_estimate

                plot_estimate(staged.path("--plot"), result, title=plot_title(request, result),
                              atomic=False, image_format=Path(request.plot).suffix)
    note = replacing_note(replaced)
    return replace(result, file=Path(request.out) if request.out else None,
                   notes=(*result.notes, note) if note else result.notes)


@contextmanager
def _scratch(out: str | None) -> Iterator[Path | None]:
    """A temporary result file for a run without ``--out`` (the scores are read from it),
    removed afterwards; None when the run writes ``--out``."""
    if out:
        yield None
        return
    import os
    import tempfile

    handle, name = tempfile.mkstemp(prefix="highrate-run-", suffix=".h5")
    os.close(handle)
    try:
        yield Path(name)
    finally:
        Path(name).unlink(missing_ok=True)


def plot_title(request: EstimateRequest, result: EstimateResult) -> str:
    """What was run on what, and how well, in one line."""
    model = request.rig or (Path(request.map).name if request.map else "[nominal]")
    title = f"{Path(request.data).name}: {model}, method {result.method}"
    acc = result.dwell_accuracy
    if acc is not None:
        title += f"; dwells: median error {100 * acc.median_error:.2f} % ({len(acc.dwells)})"
    track = result.tracking_accuracy
    if track is not None:
        title += f"; position RMSE {1e3 * track.rmse_m:.1f} mm"
    return title
