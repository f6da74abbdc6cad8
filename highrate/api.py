"""The Python front door: the command line's jobs as functions and two classes.

``import highrate`` gives these names (loaded on first use, so the import itself is light):

>>> import highrate
>>> rig = highrate.load_rig("dropbear-ds8")
>>> [round(float(f), 1) for f in rig.modes(pin_position_m=0.1, count=2)]
[30.2, 192.7]
>>> round(rig.reduce(pin_position_m=0.1).frequency_hz, 2)
30.19

Estimating over a recording, in memory (`estimate`) or streamed to a result file
(`estimate_file`), and live, sample by sample (`Tracker`):

>>> sim = highrate.simulate(rig, schedule="steps", fs_hz=5000.0, seed=1)
>>> res = highrate.estimate(sim.acceleration_m_s2, fs_hz=sim.fs_hz, rig=rig,
...                         true_position_m=sim.pin_position_m)
>>> res.tracking_accuracy.rmse_m < 0.02
True
>>> tracker = highrate.Tracker(rig, fs_hz=5000.0)
>>> sample = tracker.step(0.0)
>>> sorted(sample._fields)[:3]
['converged', 'frequency_hz', 'frequency_std_hz']
"""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from highrate.errors import UserError
from highrate.runtime.tracker import Tracker as _Tracker

#: The rig whose ``[instrumentation]`` reads a DROPBEAR text file when no rig is given: the
#: DROPBEAR Dataset-8 channels (accelerometer conditioned to 2 V/g, PinLoc in volts).
DROPBEAR_TEXT_RIG = "dropbear-ds8"
#: The tables a `config` mapping may hold over a rig's settings (as a settings file: a
#: ``nominal`` table there is for runs without a rig, and the rig's model stands).
SETTINGS_SECTIONS = ("estimator", "conditioning", "nominal")
#: The highest sample rate taken (Hz): far above any accelerometer's, low enough that the
#: memories in samples stay whole numbers a machine holds.
MAX_SAMPLE_RATE_HZ = 1e8

if TYPE_CHECKING:
    import fem
    from highrate.io.recording import MeasuredSignals
    from highrate.jobs.batch_results import BatchResult, BatchRow
    from highrate.runtime.result import EstimateResult
    from highrate.runtime.settings import RunSettings
    from highrate.runtime.setup import ModelSetup
    from highrate.runtime.tracker import TrackerBlock
    from highrate.simulation import SimulatedRecording
    from maps import PositionMap
    from reduction import ReducedModel


class Rig:
    """A test rig: its finite-element model, reduced models, position map and settings.

    Made by `load_rig`, or from a rig changed in code
    (``Rig(rig.spec.with_changes(...))``). The default position map and the run set-up are
    built once per object, on first use.

    Parameters
    ----------
    spec : fem.Rig
        The rig file's content.

    Attributes
    ----------
    spec : fem.Rig
        The rig file's content (geometry, material, tip, pin, sensor, instrumentation).
    name : str
        The rig's name (its file's ``name``).
    source : str
        Where the rig came from: a file path, or ``builtin:NAME``.
    setup : highrate.runtime.setup.ModelSetup
        The rig as a run knows it (nominal model, default map, modal ranges, calibration,
        limits); built on first use.

    Examples
    --------
    >>> rig = load_rig("dropbear-ds8")
    >>> rig
    highrate.Rig('dropbear-ds8', source='builtin:dropbear-ds8')
    >>> rig.spec.beam.length_m
    0.501
    """

    def __init__(self, spec: fem.Rig) -> None:
        if not all(hasattr(spec, key) for key in ("beam", "pin", "sensor", "source")):
            raise UserError(f"Rig: expected a fem.Rig, got {_shown(spec)}; a rig's name or "
                            "file goes to highrate.load_rig")
        self.spec = spec

    @property
    def name(self) -> str:
        """The rig's name (its file's ``name``)."""
        return self.spec.name

    @property
    def source(self) -> str:
        """Where the rig came from: a path or ``builtin:NAME``."""
        return self.spec.source

    def __repr__(self) -> str:
        return f"highrate.Rig({self.name!r}, source={self.source!r})"

    def modes(self, pin_position_m: float | None = None, count: int = 3,
              elements: int | None = None) -> np.ndarray:
        """The beam's lowest natural frequencies, with the pin at a position or without one.

        Parameters
        ----------
        pin_position_m : float or None, optional
            The pin's distance from the clamp (m), in (0, L]; the pin is rigid or the rig's
            ``[pin] stiffness_n_m`` spring. None (the default): no pin.
        count : int, optional
            How many modes, the lowest first (default 3); at least 1 and fewer than the
            model's degrees of freedom.
        elements : int or None, optional
            Number of beam elements, 2 to 1000; None (the default): the rig's
            ``[mesh] elements``.

        Returns
        -------
        numpy.ndarray
            The `count` natural frequencies (Hz), ascending, shape ``(count,)``.

        Raises
        ------
        HighrateError
            `fem.RigError`: a pin outside the beam (or a rigid pin inside the first element
            next to a rigid clamp), a `count` or an `elements` out of range.

        Examples
        --------
        >>> [round(float(f), 1) for f in load_rig("dropbear-ds8").modes(0.1, count=2)]
        [30.2, 192.7]
        """
        from fem import apply_pin, assemble_beam, solve_modes

        pin_position_m = _number(pin_position_m, "pin_position_m", optional=True)
        count = _whole(count, "count")
        elements = None if elements is None else _whole(elements, "elements")
        model = apply_pin(assemble_beam(self.spec, elements), pin_position_m)
        return np.asarray(solve_modes(model, count).frequencies_hz)

    def reduce(self, pin_position_m: float, sensor_position_m: float | None = None
               ) -> ReducedModel:
        """The SEREP single-DOF model (k, m, c) at the sensor, with the pin at a position.

        Parameters
        ----------
        pin_position_m : float
            The pin's distance from the clamp (m), in (0, L].
        sensor_position_m : float or None, optional
            The accelerometer's distance from the clamp (m), on the beam [0, L]; it may fall
            inside an element. None (the default): the rig's ``[sensor] position_m``.

        Returns
        -------
        reduction.ReducedModel
            ``k_n_m`` (N/m), ``m_kg`` (kg), ``c_ns_m`` (N s/m: the rig's ``[damping]
            stiffness_proportional_s`` times k), ``frequency_hz`` (Hz), and the sensor and pin
            positions it was reduced at.

        Raises
        ------
        HighrateError
            `fem.RigError`: a pin or a sensor off the beam; `reduction.ReductionError`: the
            first mode has (almost) no deflection at the sensor (the pin on the sensor).

        Examples
        --------
        >>> model = load_rig("dropbear-ds8").reduce(pin_position_m=0.1)
        >>> round(model.frequency_hz, 2), round(model.m_kg, 4)
        (30.19, 0.6223)
        """
        from reduction import reduce_at_sensor

        return reduce_at_sensor(
            self.spec, _number(pin_position_m, "pin_position_m"),
            sensor_position_m=_number(sensor_position_m, "sensor_position_m", optional=True))

    def position_map(self, start_m: float | None = None, stop_m: float | None = None,
                     count: int | None = None,
                     progress: Callable[[int, int], None] | None = None) -> PositionMap:
        """The frequency <-> pin-position lookup: f1, k, m, c at `count` pin positions.

        Without `start_m`, `stop_m` and `count`, the rig's default map (its ``[pin] range_m``,
        else from 5 % of L to just before f1 peaks; 201 positions), built once per `Rig` and
        kept in the per-user cache; with any of them, a new sweep.

        Parameters
        ----------
        start_m, stop_m : float or None, optional
            The ends of the pin's range (m from the clamp), 0 < `start_m` < `stop_m` <= L; an
            end left None is the default map's.
        count : int or None, optional
            Number of evenly spaced pin positions, 2 to 20000; None: 201.
        progress : callable or None, optional
            ``progress(done, total)``, called as a new sweep goes (not for the default map).

        Returns
        -------
        maps.PositionMap
            Arrays ``pin_position_m`` (m), ``frequency_hz`` (Hz), ``k_n_m``, ``m_kg``,
            ``c_ns_m``; ``position_at(f)``, ``frequency_at(x)``, ``frequency_range_hz``.

        Raises
        ------
        HighrateError
            `maps.MapError`: a range off the beam or reversed, a `count` out of range, or a
            range over which f1 is not strictly monotone (the message says where it turns).

        Examples
        --------
        >>> pmap = load_rig("dropbear-ds8").position_map()
        >>> [round(f, 2) for f in pmap.frequency_range_hz]
        [25.33, 46.31]
        >>> round(float(pmap.position_at(30.0).position_m), 4)
        0.0983
        """
        start_m = _number(start_m, "start_m", optional=True)
        stop_m = _number(stop_m, "stop_m", optional=True)
        count = None if count is None else _whole(count, "count")
        _callable(progress, "progress")
        if start_m is None and stop_m is None and count is None:
            return self._default_map
        from maps import build_position_map

        report = None if progress is None else (lambda done, total, _stage: progress(done, total))
        return build_position_map(self.spec, start_m, stop_m, 201 if count is None else count,
                                  progress=report)

    @cached_property
    def _default_map(self) -> PositionMap:
        if "setup" in self.__dict__:
            return self.setup.position_map
        from highrate.runtime.setup import default_position_map

        return default_position_map(self.spec)

    @cached_property
    def setup(self) -> ModelSetup:
        """The rig as a run knows it: nominal model, map, modal ranges, calibration, limits."""
        from highrate.runtime.setup import setup_from_rig

        return setup_from_rig(self.spec)

    def settings(self, method: str | None = None,
                 config: Mapping[str, Any] | None = None) -> RunSettings:
        """The run's settings: the rig's own, changed key by key by `config`.

        Parameters
        ----------
        method : str or None, optional
            The estimator method (`estimator.METHODS`: ``"cl"``, ``"rls"`` (the baseline),
            ...); None (the default): ``"cl"``.
        config : mapping or None, optional
            Settings over the rig's ``[estimator]`` and ``[conditioning]`` tables, key by key,
            as in a ``--config`` file: ``{"estimator": {...}, "conditioning": {...}}``; a
            ``"nominal"`` table, which a settings file holds for runs without a rig, leaves the
            rig's model as it is. None (the default): the rig's own.

        Returns
        -------
        highrate.runtime.settings.RunSettings
            ``.method``, ``.estimator`` (every knob, the memories derived for the rig) and
            ``.conditioning``.

        Raises
        ------
        HighrateError
            `estimator.SettingsError`: an unknown method, preset, key or value (naming the key);
            a `config` that is not a mapping, or a section of it that is not a table.

        Examples
        --------
        >>> load_rig("dropbear-ds8").settings(method="rls").method
        'rls'
        """
        from highrate.runtime.settings import resolve_settings

        if config is not None and not isinstance(config, Mapping):
            raise UserError("config: expected a mapping of tables, as in a settings file "
                            "({'estimator': {...}, 'conditioning': {...}}), got "
                            f"{_shown(config)}")
        unknown = sorted(str(k) for k in (config or {}) if k not in SETTINGS_SECTIONS)
        if unknown:
            raise UserError(f"config: unknown section(s) {', '.join(map(repr, unknown))} (a "
                            f"settings file has {', '.join(map(repr, SETTINGS_SECTIONS))})")
        return resolve_settings(self.setup, config, method, base_source=self.source,
                                override_source="config" if config else None)


def load_rig(spec: str | Path) -> Rig:
    """A rig from a built-in name (``"dropbear"``, ``"dropbear-ds8"``) or a rig TOML file.

    Parameters
    ----------
    spec : str or Path
        A path to a rig TOML file, or a built-in rig's name. A value that ends in ``.toml``,
        holds a ``/`` or names an existing file is read as a file.

    Returns
    -------
    Rig
        The rig; its ``[estimator]``, ``[conditioning]`` and ``[nominal]`` tables are checked
        too.

    Raises
    ------
    HighrateError
        A missing file, an unknown built-in name (the message lists the built-in ones), a
        `spec` that is neither a name nor a path, or a bad value, naming the file and the key
        (`fem.RigError`, `estimator.SettingsError`).

    Examples
    --------
    >>> load_rig("dropbear").name
    'dropbear'
    """
    from highrate.rigs import resolve_rig

    if not isinstance(spec, str | os.PathLike):
        raise UserError(f"rig: expected a built-in rig's name or a rig file's path, got "
                        f"{_shown(spec)}")
    return Rig(resolve_rig(spec))


def _rig(rig: Rig | str | Path) -> Rig:
    return rig if isinstance(rig, Rig) else load_rig(rig)


def read_recording(path: str | Path, rig: Rig | str | Path | None = None, *,
                   channel: str | None = None, position_channel: str | None = None,
                   fs_hz: float | None = None) -> MeasuredSignals:
    """A recording (DROPBEAR text, CSV or HDF5) in SI units, held in memory.

    Parameters
    ----------
    path : str or Path
        The file (format detected; DROPBEAR and CSV text may be gzip-compressed).
    rig : Rig, str, Path or None, optional
        Whose ``[instrumentation]`` turns volts into m/s^2 and metres (`load_rig`, or its
        name or file). None (the default): a DROPBEAR text file (its channels are in volts)
        takes the built-in ``dropbear-ds8`` rig's (2 V/g and the calibrated PinLoc axis, with a
        note saying so); channels in volts in other files are refused.
    channel, position_channel : str or None, optional
        The acceleration and the true-position channels; None (the default): the first of
        ``"acceleration"``, ``"Low G Accel"`` and of ``"pin_position"``, ``"PinLoc"`` the file
        has (as ``highrate estimate``; no true position without one).
    fs_hz : float or None, optional
        Sample rate (Hz), for a CSV file without a time column; for other files, when given, it
        must agree with the file's.

    Returns
    -------
    MeasuredSignals
        ``.acceleration_m_s2``, ``.fs_hz``, ``.true_position_m`` (None without one), ``.notes``.

    Raises
    ------
    HighrateError
        A file that cannot be read or holds a bad value, a missing channel, volts without the
        rig's sensitivity, a sample rate missing or at odds with the file (`UserError`, naming
        the file).

    Examples
    --------
    >>> from importlib import resources
    >>> data = resources.files("highrate") / "data" / "dropbear-ds8" / "steps10_test0.txt.gz"
    >>> with resources.as_file(data) as path:
    ...     rec = read_recording(path, "dropbear-ds8")
    >>> rec.fs_hz, rec.acceleration_m_s2.size, rec.true_position_m is not None
    (5000.0, 70000, True)
    """
    from fem.rig import InstrumentationSpec
    from highrate.io.readers import detect_format, read_time_series
    from highrate.io.recording import signals_from_series

    notes: tuple[str, ...] = ()
    spec = _rig(rig).spec if rig is not None else None
    path = _path(path, "path", optional=False)
    fs_hz = None if fs_hz is None else _sample_rate(fs_hz)
    series = read_time_series(path, fs_hz=fs_hz)  # a missing or unreadable file: UserError
    if spec is not None:
        instrumentation = spec.instrumentation
    elif detect_format(path) == "dropbear":
        instrumentation = _rig(DROPBEAR_TEXT_RIG).spec.instrumentation
        notes = (f"{path}: volts converted with the built-in {DROPBEAR_TEXT_RIG!r} rig's "
                 "[instrumentation] (pass rig= for another rig's)",)
    else:
        instrumentation = InstrumentationSpec()
    signals = signals_from_series(series, instrumentation, channel, position_channel)
    return dataclasses.replace(signals, notes=signals.notes + notes) if notes else signals


def estimate(acceleration_m_s2: np.ndarray, fs_hz: float, rig: Rig | str | Path, *,
             true_position_m: np.ndarray | None = None, method: str | None = None,
             config: Mapping[str, Any] | None = None) -> EstimateResult:
    """Run the online chain over a recording in memory, as ``highrate estimate`` does.

    Parameters
    ----------
    acceleration_m_s2 : array_like
        The accelerometer's samples (m/s^2): a 1-D array of at least one real number, each
        finite or NaN (NaN marks a missing sample).
    fs_hz : float
        Sample rate (Hz), finite and > 0.
    rig : Rig, str or Path
        The rig (`load_rig`, or its name or file).
    true_position_m : array_like or None, optional
        The roller's measured position (m), one per acceleration sample (NaN: not known), for
        the accuracy figures; None (the default): no accuracy figures.
    method, config : optional
        The estimator method (default ``"cl"``) and settings that change the rig's, as
        `Rig.settings`.

    Returns
    -------
    EstimateResult
        Per-sample ``frequency_hz``, ``position_m``, their 1-sigma ``*_std_*``, the flags, the
        accuracy figures when a true position is given; ``.save(path)``, ``.plot(path)``.

    Raises
    ------
    HighrateError
        An acceleration that is not a 1-D array of numbers, is empty or holds an infinite
        value, a `fs_hz` that is not a finite number > 0, a `true_position_m` of another
        length or off the beam (`UserError`, naming the argument or the sample); a bad rig,
        method or `config`.

    Examples
    --------
    >>> sim = simulate("dropbear-ds8", schedule="steps", duration_s=3.0, fs_hz=5000.0, seed=1)
    >>> res = estimate(sim.acceleration_m_s2, fs_hz=sim.fs_hz, rig="dropbear-ds8")
    >>> res.position_m.shape
    (15000,)
    >>> bool(abs(res.position_m[-1] - sim.pin_position_m[-1]) < 2 * res.position_std_m[-1])
    True
    """
    from highrate.io.recording import MeasuredSignals
    from highrate.runtime.estimate import estimate_signals

    acceleration = _samples(acceleration_m_s2, "acceleration_m_s2")
    rate = _sample_rate(fs_hz)
    rig = _rig(rig)
    truth = (None if true_position_m is None
             else _truth(true_position_m, acceleration.size, rig))
    signals = MeasuredSignals(acceleration, rate, "<memory>", "acceleration",
                              true_position_m=truth)
    return estimate_signals(signals, rig.setup, rig.settings(method, config))


def estimate_file(data: str | Path, rig: Rig | str | Path | None = None, *,
                  map: str | Path | None = None, out: str | Path | None = None,
                  plot: str | Path | None = None, method: str | None = None,
                  config: str | Path | None = None, channel: str | None = None,
                  position_channel: str | None = None, fs_hz: float | None = None,
                  progress: Callable[[int, int | None], None] | None = None
                  ) -> EstimateResult:
    """``highrate estimate DATA ...`` as a function: read, estimate and write in blocks.

    Memory stays flat with the recording's length. The per-sample outputs are in the result
    file `out` (the result's attributes read it back on access); without `out` only the
    figures remain. The arguments are the command's options.

    Parameters
    ----------
    data : str or Path
        The recording (DROPBEAR text, CSV or HDF5, as `read_recording`).
    rig : Rig, str, Path or None, optional
        The rig (`load_rig`, or its name or file). A `Rig` runs as it is, even changed in
        code. None (the default): the model comes from `map` or from the ``[nominal]`` of
        `config`.
    map : str or Path or None, optional
        A position-map file (``highrate map``); it stands for the rig's model and map.
    out : str or Path or None, optional
        The result file (HDF5) to write; an existing one is replaced (a note says so).
        None (the default): no file, no per-sample outputs.
    plot : str or Path or None, optional
        A figure of the run to write; its extension is a format matplotlib writes (``.png``,
        ``.pdf``, ...).
    method : str or None, optional
        The estimator method (default ``"cl"``), as `Rig.settings`.
    config : str or Path or None, optional
        A settings TOML file (``[estimator]``, ``[conditioning]``, ``[nominal]``) over the
        rig's settings.
    channel, position_channel : str or None, optional
        The acceleration and the true-position channels, as `read_recording`.
    fs_hz : float or None, optional
        Sample rate (Hz), as `read_recording`.
    progress : callable or None, optional
        ``progress(samples done, samples in all or None while not known)``, called after each
        block.

    Returns
    -------
    EstimateResult
        The figures, notes and settings; the per-sample outputs are read from ``.file``
        (`out`) on access.

    Raises
    ------
    HighrateError
        A recording, rig, map or settings file that does not read, a missing channel, an
        output that cannot be written or would replace an input, no model (naming the file,
        the option or the key).

    Examples
    --------
    >>> _ = simulate("dropbear-ds8", schedule="steps", duration_s=2.0, fs_hz=5000.0,
    ...              out="sim.h5")
    >>> res = estimate_file("sim.h5", "dropbear-ds8", out="r.h5")
    >>> res.file, res.samples
    (PosixPath('r.h5'), 10000)
    """
    from highrate.jobs.estimate import PYTHON_NAMES

    return _estimate_file(data, rig, map, out, plot, method, config, channel,
                          position_channel, fs_hz, progress, PYTHON_NAMES)


def _estimate_file(data: Any, rig: Any, map: Any, out: Any, plot: Any, method: str | None,
                   config: Any, channel: str | None, position_channel: str | None,
                   fs_hz: Any, progress: Any, names: Mapping[str, str]) -> EstimateResult:
    """`estimate_file`, its messages naming the paths and the rate by `names` (the Python
    parameters, or the command line's options for ``highrate estimate``)."""
    from highrate.jobs.estimate import EstimateRequest, run_estimate_job

    _check_model_arguments(rig, map, config)
    _callable(progress, "progress")
    request = EstimateRequest(
        data=_path(data, names["data"], optional=False), rig=_rig_name(rig),
        map=_path(map, names["map"]), config=_path(config, names["config"]), method=method,
        channel=channel, position_channel=position_channel,
        fs_hz=None if fs_hz is None else _sample_rate(fs_hz, names["fs_hz"]),
        out=_path(out, names["out"]), plot=_path(plot, names["plot"]), names=names)
    # a Rig object runs as it is (it may have been changed in code), not as its file reads
    setup = rig.setup if isinstance(rig, Rig) and map is None else None
    return run_estimate_job(request, progress=progress, setup=setup)


def _check_model_arguments(rig: Any, map: Any, config: Any) -> None:
    """Where a file run's model comes from: a rig or a map, not both; a rig of a type that
    names one; a settings file's path for `config` (a mapping is for `estimate`)."""
    if rig is not None and map is not None:
        raise UserError("rig and map: give one of them (a map holds the rig's model and its "
                        "positions)")
    if rig is not None and not isinstance(rig, Rig | str | os.PathLike):
        raise UserError(f"rig: expected a Rig, a built-in rig's name or a rig file's path, got "
                        f"{_shown(rig)}")
    if isinstance(config, Mapping):
        raise UserError("config: expected a settings file's path here; a mapping of settings "
                        "goes to estimate or Tracker (or write it to a TOML file)")


def _check_rig_reads_as_its_source(rig: Rig) -> None:
    """A batch's workers load the rig from its file or built-in name: a `Rig` changed in code
    (or made in memory) is refused rather than silently replaced by its source."""
    from highrate_common.errors import HighrateError

    try:
        same = load_rig(_rig_name(rig)).spec == rig.spec
    except HighrateError:
        same = False
    if not same:
        raise HighrateError(
            f"batch: the rig {rig.name!r} is not what its source {rig.source!r} holds (changed "
            "in code?); the workers read the rig from a file: write it to a TOML file "
            "(fem.rig.rig_to_toml) and give that path")


def _rig_name(rig: Rig | str | Path | None) -> str | None:
    """A rig as the command line names it: a built-in name or a file path."""
    if isinstance(rig, Rig):
        return rig.source.removeprefix("builtin:")
    return None if rig is None else os.fspath(rig)


def _sample_rate(fs_hz: Any, name: str = "fs_hz") -> float:
    """`fs_hz` as a float, or a `UserError` naming it (`name`): a finite number of Hz > 0."""
    rate = None
    if not isinstance(fs_hz, bool | str | bytes | complex | np.complexfloating):
        try:
            rate = float(fs_hz)
        except (TypeError, ValueError):
            pass
    if rate is None:
        raise UserError(f"{name}: expected a sample rate in Hz (a number), got {_shown(fs_hz)}")
    if not (math.isfinite(rate) and rate > 0.0):
        raise UserError(f"{name}: the sample rate must be a finite number of Hz > 0, got {rate:g}")
    if rate > MAX_SAMPLE_RATE_HZ:
        raise UserError(f"{name}: {rate:g} Hz is above {MAX_SAMPLE_RATE_HZ:g} Hz, no "
                        "accelerometer's sample rate (Hz, not kHz or samples per period?)")
    return rate


def _path(value: Any, name: str, *, optional: bool = True) -> str | None:
    """`value` as a path's text (None stays None where `optional`), or a `UserError` naming
    the argument: a str or an os.PathLike, not a number, a bool or a mapping."""
    if value is None and optional:
        return None
    if isinstance(value, str | os.PathLike):
        text = os.fspath(value)
        if isinstance(text, str):
            return text  # an empty one is refused where the outputs are checked
    raise UserError(f"{name}: expected a path (str or pathlib.Path), got {_shown(value)}")


def _number(value: Any, name: str, *, optional: bool = False) -> float | None:
    """`value` as a float (None stays None where `optional`), or a `UserError` naming the
    argument: a real number, not a bool or a string."""
    if value is None and optional:
        return None
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]  # a numpy scalar
    if isinstance(value, bool | np.bool_ | str | bytes) or not isinstance(value, numbers.Real):
        raise UserError(f"{name}: expected a number, got {_shown(value)}")
    return float(value)


def _whole(value: Any, name: str) -> int:
    """`value` as an int, or a `UserError` naming the argument: a whole number, not a bool, a
    float or a string."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise UserError(f"{name}: expected a whole number, got {_shown(value)}")
    return int(value)


def _callable(value: Any, name: str) -> None:
    """A `UserError` naming the argument unless `value` is None or a function."""
    if value is not None and not callable(value):
        raise UserError(f"{name}: expected a function or None, got {_shown(value)}")


def _truth(values: Any, length: int, rig: Rig) -> np.ndarray:
    """The true positions, one per sample and each on the beam to within
    `highrate.io.recording.TRUTH_MARGIN` of its length (NaN: unknown), or a `UserError`
    naming the first that is not: metres from the clamp."""
    from highrate.io.recording import off_beam_message, off_beam_sample

    truth = _samples(values, "true_position_m")
    if truth.size != length:
        raise UserError(f"true_position_m: {truth.size} samples, but acceleration_m_s2 has "
                        f"{length}; give one position per acceleration sample")
    beam = rig.spec.beam.length_m
    index = off_beam_sample(truth, beam)
    if index is not None:
        raise UserError(off_beam_message("true_position_m", index, float(truth[index]), beam))
    return truth


#: What an array of a dtype kind other than numbers holds, for the message.
_KINDS = {"b": "booleans", "c": "complex numbers", "U": "strings", "S": "bytes", "M": "dates",
          "m": "time differences", "V": "records"}


def _samples(values: Any, name: str, *, at_least_one: bool = True) -> np.ndarray:
    """`values` as a 1-D float64 array of samples, each finite or NaN (a missing sample), or a
    `UserError` naming the argument `name` and what is wrong."""
    try:
        array = np.asarray(values)
    except ValueError as exc:  # a ragged sequence
        raise UserError(f"{name}: expected a 1-D array of samples, got a {type(values).__name__} "
                        f"that is not one ({exc})") from None
    if array.ndim != 1:
        raise UserError(f"{name}: expected a 1-D array of samples, got shape {array.shape}")
    if array.dtype.kind == "O":  # a list with None for missing samples, Decimals, ...
        try:
            array = array.astype(float)
        except (TypeError, ValueError) as exc:
            raise UserError(f"{name}: expected numbers, got an item that is not one "
                            f"({exc})") from None
    elif array.dtype.kind not in "fiu":
        kind = _KINDS.get(array.dtype.kind, str(array.dtype))
        raise UserError(f"{name}: expected real numbers, got an array of {kind}")
    with np.errstate(over="ignore"):  # a long double beyond float64: infinite, refused below
        array = np.asarray(array, dtype=float)
    if at_least_one and array.size == 0:
        raise UserError(f"{name}: expected at least one sample, got none")
    infinite = np.isinf(array)
    if infinite.any():
        index = int(np.flatnonzero(infinite)[0])
        raise UserError(f"{name}: sample {index} is infinite ({array[index]}); mark a missing "
                        "sample with NaN")
    return array


def _shown(value: Any) -> str:
    """A value for a message: its type and a short repr."""
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) <= 40 else text[:37] + '...'}"


def simulate(rig: Rig | str | Path, schedule: str | Path = "random",
             duration_s: float | None = None, fs_hz: float = 25_600.0, seed: int = 0,
             out: str | Path | None = None) -> SimulatedRecording:
    """A synthetic recording of the rig, as ``highrate simulate`` makes it.

    The accelerometer at the rig's sensor (modes of the FE model, roller forcing, ground
    motion, sensor noise and ADC) while the roller follows `schedule` over the rig's travel
    (its ``[pin] range_m``, else the default map's range). With `out`, also written there as an
    HDF5 time-series recording (acceleration and the true ``pin_position`` channel, the rig and
    the schedule as attributes), which every command reads.

    Parameters
    ----------
    rig : Rig, str or Path
        The rig (`load_rig`, or its name or file).
    schedule : str or Path, optional
        ``"random"`` (the default: stops uniform over the travel, each held 0-0.5 s),
        ``"steps"`` (five equal steps up and five down, a 1 s dwell after each), or a CSV file
        of waypoints ``time_s,position_m``.
    duration_s : float or None, optional
        Length of the recording (s), > 0; None (the default): 12 s for ``"random"``, else the
        schedule's own length.
    fs_hz : float, optional
        Sample rate (Hz), > 0; default 25600.
    seed : int, optional
        Seed of every random choice (schedule, forcing, noise), a whole number >= 0; the same
        seed gives the same arrays. Default 0.
    out : str or Path or None, optional
        An HDF5 file to write the recording to (replaced when it exists). None (the default):
        kept in memory only.

    Returns
    -------
    SimulatedRecording
        ``.acceleration_m_s2`` (m/s^2), ``.pin_position_m`` (m), ``.fs_hz``, ``.samples``,
        ``.mode1_frequency_hz``, ``.schedule`` and the levels it was made with.

    Raises
    ------
    HighrateError
        A bad seed, duration or sample rate, fewer than 2 or more than 10 million samples, a
        sample rate too low for the rig's mode 1, a schedule that is no name and no CSV file
        (`UserError`), or one that leaves the beam (`fem.RigError`).

    Examples
    --------
    >>> sim = simulate("dropbear-ds8", schedule="steps", duration_s=2.0, fs_hz=5000.0)
    >>> sim.samples, sim.fs_hz, round(float(sim.pin_position_m[0]), 3)
    (10000, 5000.0, 0.05)
    """
    from highrate.simulation.recording import schedule_from_spec, simulate_recording

    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise UserError(f"seed: must be a whole number >= 0, got {seed!r}")
    rate = _sample_rate(fs_hz)
    duration = _number(duration_s, "duration_s", optional=True)
    if not isinstance(schedule, str | os.PathLike):
        raise UserError("schedule: expected 'random', 'steps' or a CSV file's path, got "
                        f"{_shown(schedule)}")
    out = _path(out, "out")
    spec = _rig(rig).spec
    recording = simulate_recording(spec, schedule_from_spec(os.fspath(schedule), spec),
                                   duration, rate, int(seed))
    if out is not None:
        from highrate.io.timeseries import write_simulated_recording

        write_simulated_recording(out, recording, spec, str(schedule))
    return recording


def batch(data: str | Path | Sequence[str | Path], out: str | Path,
          rig: Rig | str | Path | None = None, *,
          map: str | Path | None = None, config: str | Path | None = None,
          method: str | None = None, channel: str | None = None,
          position_channel: str | None = None, fs_hz: float | None = None,
          jobs: int | None = None, scheduler: Any = None,
          on_start: Callable[[int], None] | None = None,
          on_row: Callable[[BatchRow], None] | None = None) -> BatchResult:
    """``highrate batch`` as a function: estimate over many recordings, in parallel.

    One result file per recording in `out` (``STEM.h5``), and the summary (``summary.csv``,
    ``summary.json``). A recording that fails does not stop the batch: its row says
    ``"failed"`` and why.

    Parameters
    ----------
    data : str, Path or a sequence of them
        Recordings, folders (searched with their sub-folders; hidden names skipped) and glob
        patterns; one of them alone needs no list.
    out : str or Path
        The output folder (created when missing).
    rig : Rig, str, Path or None, optional
        The rig (its name or file; a `Rig` must read as its source: the workers load it from
        there). None (the default): the model comes from `map` or the `config`'s
        ``[nominal]``.
    map, config, method, channel, position_channel, fs_hz : optional
        As `estimate_file`, the same for every recording.
    jobs : int or None, optional
        Processes on this machine, >= 1; None (the default): one per core this process may
        use (at most one per recording). Excludes `scheduler`.
    scheduler : str, dask.distributed cluster or client, or None, optional
        The Dask scheduler to run on instead: its address, or a cluster or client of it.
    on_start : callable or None, optional
        ``on_start(recordings)``, called once the recordings are found and checked.
    on_row : callable or None, optional
        ``on_row(row)``, called as each recording finishes (for a progress display).

    Returns
    -------
    BatchResult
        ``.rows`` (one `BatchRow` per recording, in the order named: status, error, result
        file, figures), ``.pooled`` figures, ``.skipped`` files, ``.settings``, ``.wall_s``,
        ``.interrupted``.

    Raises
    ------
    KeyboardInterrupt
        Ctrl-C: the recordings stop, the summary of those that finished is written, and the
        interrupt goes on to the caller.
    HighrateError
        Bad options (`jobs` below 1, or with `scheduler`), a `data` entry that names nothing,
        no recording, two recordings of one stem, a result that would replace a recording, a
        model or settings that do not load, an `out` that cannot be written (`UserError`), a
        `Rig` changed in code.

    Examples
    --------
    >>> _ = simulate("dropbear-ds8", schedule="steps", duration_s=2.0, fs_hz=5000.0,
    ...              out="sim.h5")
    >>> result = batch(["sim.h5"], out="results", rig="dropbear-ds8", jobs=1)
    >>> result.pooled["ok"], sorted(p.name for p in Path("results").iterdir())
    (1, ['sim.h5', 'summary.csv', 'summary.json'])
    """
    from highrate.jobs.batch import PYTHON_NAMES

    result = _batch(data, out, rig, map, config, method, channel, position_channel, fs_hz, jobs,
                    scheduler, on_start, on_row, PYTHON_NAMES)
    if result.interrupted:  # the summary of what finished is written; the caller stops too
        raise KeyboardInterrupt
    return result


def _scheduler_address(value: Any, name: str) -> str | None:
    """A Dask scheduler's address: given as such, or of a ``dask.distributed`` cluster
    (``.scheduler_address``) or client (``.scheduler.address``); else a `UserError`."""
    if value is None or isinstance(value, str):
        return value
    address = getattr(value, "scheduler_address", None)
    if address is None:
        address = getattr(getattr(value, "scheduler", None), "address", None)
    if isinstance(address, str):
        return address
    raise UserError(f"{name}: expected a Dask scheduler's address ('tcp://host:8786') or a "
                    f"dask.distributed cluster or client, got {_shown(value)}")


def _batch(data: Any, out: Any, rig: Any, map: Any, config: Any, method: str | None,
           channel: str | None, position_channel: str | None, fs_hz: Any, jobs: Any,
           scheduler: str | None, on_start: Any, on_row: Any,
           names: Mapping[str, str]) -> BatchResult:
    """`batch`, its messages naming the arguments by `names` (the Python parameters, or the
    command line's options for ``highrate batch``)."""
    from highrate.jobs.batch import BatchSpec, plan_batch, run_plan

    _check_model_arguments(rig, map, config)
    if isinstance(rig, Rig):
        _check_rig_reads_as_its_source(rig)
    if isinstance(data, str | os.PathLike):
        data = [data]  # one recording, folder or pattern: not a sequence of its characters
    elif isinstance(data, Iterable) and not isinstance(data, bytes | Mapping):
        data = list(data)  # a generator (Path.glob), a set, an array of names
    else:
        raise UserError(f"{names['data']}: expected recordings, folders or patterns (a path "
                        f"or a list of them), got {_shown(data)}")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, numbers.Integral)
                             or jobs < 1):
        raise UserError(f"{names['jobs']}: expected a whole number of processes >= 1 or None, "
                        f"got {_shown(jobs)}")
    if jobs is not None and scheduler is not None:
        raise UserError(f"{names['jobs']} and {names['scheduler']}: give one of them (a "
                        "cluster has its workers)")
    scheduler = _scheduler_address(scheduler, names["scheduler"])
    _callable(on_start, "on_start")
    _callable(on_row, "on_row")
    plan = plan_batch(BatchSpec(
        data=tuple(_path(d, names["data"], optional=False) for d in data),
        out=_path(out, names["out"], optional=False), rig=_rig_name(rig),
        map=_path(map, names["map"]), config=_path(config, names["config"]), method=method,
        channel=channel, position_channel=position_channel,
        fs_hz=None if fs_hz is None else _sample_rate(fs_hz, names["fs_hz"]),
        jobs=None if jobs is None else int(jobs), scheduler=scheduler, names=names))
    if on_start is not None:
        on_start(len(plan.tasks))
    return run_plan(plan, on_row=on_row)


class Tracker(_Tracker):
    """The online chain for a rig at a sample rate, with its state, for live use.

    ``.step(a)`` per sample, ``.process(block)`` per block (the same numbers for any
    blocking, and as `estimate`), ``.state_dict()`` / ``.load_state(state)`` to stop and go on.

    Its ``.rig``, ``.setup`` and ``.settings`` are the rig, the rig as the run knows it and
    the settings it runs with; ``.fs_hz`` the sample rate (Hz); ``.parameters`` every number
    the chain runs with (what a result file records).

    Parameters
    ----------
    rig : Rig, str or Path
        The rig (`load_rig`, or its name or file).
    fs_hz : float
        Sample rate of the acceleration (Hz), finite and > 0.
    method, config : optional
        As `estimate`.

    Raises
    ------
    HighrateError
        A `fs_hz` that is not a finite number > 0 (`UserError`, naming it); a bad rig, method
        or `config`.

    Examples
    --------
    >>> tracker = Tracker("dropbear-ds8", fs_hz=5000.0)
    >>> sample = tracker.step(0.0)
    >>> sample.converged
    False
    """

    def __init__(self, rig: Rig | str | Path, fs_hz: float, *, method: str | None = None,
                 config: Mapping[str, Any] | None = None) -> None:
        rate = _sample_rate(fs_hz)
        rig = _rig(rig)
        super().__init__(rig.setup, rig.settings(method, config), rate)
        self.rig = rig
        # load the compiled step and block now, not on a control loop's first sample (0.1 s)
        start = self.state_dict()
        self.step(0.0)
        self.process(np.zeros(1))
        self.load_state(start)

    def __repr__(self) -> str:
        return (f"highrate.Tracker({self.rig.name!r}, fs_hz={self.fs_hz:g}, method="
                f"{self.settings.method!r})")

    def process(self, acceleration: np.ndarray) -> TrackerBlock:
        """Run a block of raw acceleration; the state carries over to the next call.

        Parameters
        ----------
        acceleration : array_like
            The block's samples (m/s^2): a 1-D array of real numbers, each finite or NaN (a
            missing sample, bridged by the chain); it may be empty.

        Returns
        -------
        TrackerBlock
            Arrays of the block's length: ``frequency_hz``, ``position_m``, their 1-sigma
            ``frequency_std_hz``, ``position_std_m``, the flags (``converged``, ``motion``,
            ...), ``theta``, ``svmin``.

        Raises
        ------
        HighrateError
            An `acceleration` that is not a 1-D array of numbers or holds an infinite value
            (`UserError`, naming the sample).

        Examples
        --------
        >>> tracker = Tracker("dropbear-ds8", fs_hz=5000.0)
        >>> tracker.process(np.zeros(100)).position_m.shape
        (100,)
        """
        return super().process(_samples(acceleration, "acceleration", at_least_one=False))

    def condition(self, acceleration: np.ndarray) -> np.ndarray:
        """The conditioner's part of `process`: it may run a block ahead of `estimate`.

        `estimate` takes the conditioned blocks in their order, possibly on another thread.
        Not on a rig whose band's low-pass corner follows the estimate (`conditions_ahead` is
        False: its mode 2 lies close above mode 1 over the travel): there each sample is
        conditioned with the estimate of the one before, so use `process` or `step`.

        Parameters
        ----------
        acceleration : array_like
            As `process`.

        Returns
        -------
        numpy.ndarray
            The block's conditioned samples, N x 6, for `estimate`, in their order.

        Raises
        ------
        HighrateError
            As `process`; and on a rig whose band follows the estimate (`UserError`).

        Examples
        --------
        >>> tracker = Tracker("dropbear-ds8", fs_hz=5000.0)
        >>> tracker.estimate(tracker.condition(np.zeros(100))).position_m.shape
        (100,)
        """
        return super().condition(_samples(acceleration, "acceleration", at_least_one=False))

    def estimate(self, conditioned: np.ndarray) -> TrackerBlock:
        """The rest of `process`, on the blocks `condition` gave, in their order.

        Parameters
        ----------
        conditioned : numpy.ndarray
            A block from `condition` (N x 6, float64), unchanged.

        Returns
        -------
        TrackerBlock
            As `process` gives for the block's raw samples.

        Raises
        ------
        HighrateError
            Anything but an N x 6 float64 array (`UserError`).
        """
        from estimator.conditioning.kernel import N_OUT as width
        if not (isinstance(conditioned, np.ndarray) and conditioned.ndim == 2
                and conditioned.shape[1] == width and conditioned.dtype == np.float64):
            shown = (f"an array of shape {conditioned.shape} ({conditioned.dtype})"
                     if isinstance(conditioned, np.ndarray) else _shown(conditioned))
            raise UserError(f"conditioned: expected a block from condition (N x {width}, "
                            f"float64), got {shown}")
        return super().estimate(np.ascontiguousarray(conditioned))


def read_result(path: str | Path) -> dict[str, Any]:
    """A result file of ``highrate estimate`` (any schema version) as arrays and attributes.

    Parameters
    ----------
    path : str or Path
        The result file (HDF5), from ``highrate estimate --out``, `estimate_file`,
        ``EstimateResult.save`` or `batch`.

    Returns
    -------
    dict
        ``"schema_version"`` (1 or 2), ``"datasets"`` (name -> array: ``frequency_hz``,
        ``pin_position_m``, ``pin_position_std_m``, ...), ``"attributes"``, and one mapping per
        group of attributes: ``"settings"``, ``"run_parameters"``, ``"nominal_model"``,
        ``"accuracy"``, ``"tracking"``, ``"oracles"`` (as ``"trailing.rmse_m"`` and the like).

    Raises
    ------
    HighrateError
        Not a readable HDF5 file, not a highrate result file, or one of a newer schema
        (`UserError`, naming the file).

    Examples
    --------
    >>> sim = simulate("dropbear-ds8", schedule="steps", duration_s=2.0, fs_hz=5000.0)
    >>> estimate(sim.acceleration_m_s2, fs_hz=sim.fs_hz, rig="dropbear-ds8").save("r.h5")
    PosixPath('r.h5')
    >>> result = read_result("r.h5")
    >>> result["schema_version"], result["datasets"]["pin_position_std_m"].shape
    (2, (10000,))
    """
    from highrate.io.result_file import read_result as read

    return read(_path(path, "path", optional=False))
