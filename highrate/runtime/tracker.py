"""The tracker: raw acceleration in, frequency and roller position (with their uncertainties) out.

`Tracker` builds the compiled online chain (`estimator.chain.Chain`: conditioner -> estimator
-> output stage) for a rig, its settings and a sample rate, and runs it block by block
(`process`, or its two parts `condition` and `estimate`, which may run on two threads a block
apart) or sample by sample (`step`, one compiled call per sample, for live use). Any block
size gives the same numbers, to the bit, as one call on the whole recording.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from estimator import Estimator
from estimator.chain import C_MOTION, C_THETA, Chain, ChainSample
from estimator.conditioning import Conditioner, group_delay_s
from estimator.tracking import (
    R_CONVERGED,
    R_F,
    R_F_RAW,
    R_IN,
    R_SF,
    R_SX,
    R_USABLE,
    R_X,
    TrackingTables,
)
from highrate.errors import HighrateError, UserError
from highrate.runtime.settings import RunSettings
from highrate.runtime.setup import ModelSetup

#: Points of the group-delay table the output stage interpolates in.
GROUP_DELAY_POINTS = 64

__all__ = ["ChainSample", "Tracker", "TrackerBlock"]


def _shown_sample(value: object) -> str:
    """What `Tracker.step` was given instead of a number, for its message."""
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape} (a block of samples goes to process)"
    return f"{type(value).__name__} {value!r:.40}"


@dataclass(frozen=True)
class TrackerBlock:
    """What the tracker gives for a block of N samples (arrays of length N; theta N x P).

    ``frequency_hz`` and ``position_m`` are the outputs (held over a silent beam),
    ``frequency_std_hz`` and ``position_std_m`` their 1-sigma uncertainties,
    ``frequency_raw_hz`` the estimator's own frequency, ``in_range`` whether it lies inside the
    map, ``converged`` whether the estimate is known to 1 %, ``usable`` whether the beam gives
    a signal the single-DOF model explains, ``motion`` the move flags.
    """

    frequency_hz: np.ndarray
    frequency_raw_hz: np.ndarray
    frequency_std_hz: np.ndarray
    position_m: np.ndarray
    position_std_m: np.ndarray
    in_range: np.ndarray
    converged: np.ndarray
    usable: np.ndarray
    motion: np.ndarray
    theta: np.ndarray
    svmin: np.ndarray

    @classmethod
    def from_columns(cls, out: np.ndarray, p: int) -> TrackerBlock:
        """The named arrays of the chain's output columns (`estimator.chain`).

        The chain's output is column-major, so the value columns are views of it (no copies);
        the flags are bool arrays of their own.
        """
        return cls(
            frequency_hz=out[:, R_F], frequency_raw_hz=out[:, R_F_RAW],
            frequency_std_hz=out[:, R_SF], position_m=out[:, R_X],
            position_std_m=out[:, R_SX], in_range=out[:, R_IN] > 0.5,
            converged=out[:, R_CONVERGED] > 0.5, usable=out[:, R_USABLE] > 0.5,
            motion=out[:, C_MOTION] > 0.5, theta=out[:, C_THETA:C_THETA + p],
            svmin=out[:, C_THETA + p])


def tracking_tables(setup: ModelSetup, settings: RunSettings, fs_hz: float,
                    conditioner: Conditioner | None) -> TrackingTables:
    """The output stage's tables for a rig, its settings and a sample rate."""
    nominal = setup.nominal
    stiffness = "stiffness" in settings.estimator.unknown
    f_lo, f_hi = setup.modes.f1_min, setup.modes.f1_max
    gd_f0, gd_df, gd = 0.0, 1.0, np.zeros(0)
    longest_delay = 0.0
    if conditioner is not None:
        grid = np.linspace(0.5 * f_lo, 1.5 * f_hi, GROUP_DELAY_POINTS)
        gd = np.maximum(group_delay_s(conditioner.parameters, grid), 0.0)
        gd_f0, gd_df = float(grid[0]), float(grid[1] - grid[0])
        longest_delay = float(gd.max())
    knots, coef = setup.map_inverse_pieces()
    cal_x, cal_s = setup.calibration_table()
    memory_s = settings.estimator.history.memory_s or 0.0
    ring = int(math.ceil((memory_s + longest_delay) * fs_hz)) + 2
    return TrackingTables(
        fs_hz=float(fs_hz), w0_squared=nominal.k_n_m / nominal.m_kg if stiffness else 0.0,
        fixed_frequency_hz=nominal.frequency_hz, group_delay_f0_hz=gd_f0,
        group_delay_df_hz=gd_df, group_delay_s=gd, map_knots_hz=knots, map_coefficients=coef,
        calibration_position_m=cal_x, calibration_std_m=cal_s,
        max_speed_m_s=setup.max_speed_m_s, ring_samples=ring)


class Tracker:
    """The online chain for one rig and sample rate, with its state.

    Parameters
    ----------
    setup
        The rig as a run knows it (`highrate.runtime.setup`).
    settings
        Method, estimator and conditioning settings (`highrate.runtime.settings`).
    fs_hz
        Sample rate of the acceleration.
    measured_states
        True when velocity and displacement are measured too (no conditioner; the paper's
        numerical cases): feed them with `process_measured`.
    """

    def __init__(self, setup: ModelSetup, settings: RunSettings, fs_hz: float,
                 measured_states: bool = False) -> None:
        self.setup = setup
        self.settings = settings
        self.fs_hz = float(fs_hz)
        self.measured_states = measured_states
        conditioner = None
        correlation = 1.0
        if not measured_states:
            conditioner = Conditioner(settings.conditioning_parameters(setup, self.fs_hz))
            correlation = conditioner.residual_correlation_samples()
        estimator = Estimator(settings.estimator, setup.nominal, 1.0 / self.fs_hz,
                              settings.method, residual_correlation=correlation)
        self.conditioner = conditioner
        self.estimator = estimator
        self.chain = Chain(conditioner, estimator,
                           tracking_tables(setup, settings, self.fs_hz, conditioner))

    @property
    def parameters(self) -> dict[str, object]:
        """Every number the chain runs with, derived or given (what a result file records)."""
        out: dict[str, object] = {"estimator": self.estimator.settings.to_dict()}
        if self.conditioner is not None:
            out["conditioning"] = self.conditioner.parameters.to_dict()
        out["max_speed_m_s"] = self.setup.max_speed_m_s
        out["residual_correlation_samples"] = float(
            self.conditioner.residual_correlation_samples() if self.conditioner else 1.0)
        if self.chain.follows_estimate:
            # the band's width, and with it the correlation, follows the corner: from the
            # fixed corner's (above, until there is an estimate) to the lowest corner's
            band = self.conditioner.parameters
            out["residual_correlation_samples_range"] = [
                out["residual_correlation_samples"],
                band.residual_correlation_samples(band.lowpass_min_hz)]
        return out

    def process(self, acceleration: np.ndarray) -> TrackerBlock:
        """Run a block of raw acceleration (m/s^2); the state carries over to the next call.

        Parameters
        ----------
        acceleration : numpy.ndarray
            The block's samples (m/s^2), flattened; NaN or an infinite value is a missing
            sample. No checks here (`highrate.Tracker.process` checks its input).

        Returns
        -------
        TrackerBlock
            The outputs, arrays of the block's length.
        """
        return self.block(self.chain.process(acceleration))

    def block(self, columns: np.ndarray) -> TrackerBlock:
        """The named arrays of the chain's output columns (`estimator.chain.Chain.process`:
        N x width), as `process` gives them; views, no copies."""
        return TrackerBlock.from_columns(columns, self.estimator.settings.n_parameters)

    @property
    def conditions_ahead(self) -> bool:
        """Whether `condition` may run a block ahead of `estimate`: not with measured states
        (nothing to condition), nor where the band's low-pass corner follows the estimate
        (each sample is conditioned with the estimate of the one before)."""
        return not self.measured_states and not self.chain.follows_estimate

    def condition(self, acceleration: np.ndarray) -> np.ndarray:
        """The conditioner's part of `process` (`estimator.chain.Chain.condition`): it may run
        a block ahead of `estimate`, on another thread (where `conditions_ahead`)."""
        try:
            return self.chain.condition(acceleration)
        except ValueError as error:  # measured states, or a band that follows the estimate
            raise UserError(str(error)) from None

    def estimate(self, conditioned: np.ndarray) -> TrackerBlock:
        """The rest of `process`, on the blocks `condition` gave, in their order."""
        return TrackerBlock.from_columns(self.chain.estimate(conditioned),
                                         self.estimator.settings.n_parameters)

    def process_measured(self, acceleration: np.ndarray, velocity: np.ndarray,
                         displacement: np.ndarray) -> TrackerBlock:
        """Run measured acceleration, velocity and displacement (`measured_states`).

        Parameters
        ----------
        acceleration, velocity, displacement : numpy.ndarray
            The block's measured states (m/s^2, m/s, m), one per sample each.

        Returns
        -------
        TrackerBlock
            The outputs, arrays of the block's length.
        """
        return TrackerBlock.from_columns(
            self.chain.process_measured(acceleration, velocity, displacement),
            self.estimator.settings.n_parameters)

    def step(self, acceleration: float) -> ChainSample:
        """One raw acceleration sample in; frequency, position and their uncertainties out.

        For real-time use: one compiled call, with the convergence and move flags.

        Parameters
        ----------
        acceleration : float
            The sample (m/s^2), a real number (not a bool); NaN (or an infinite value) is a
            missing sample, which the chain bridges. A live feed cannot stop at a bad sample,
            so `step` takes an infinite value as missing, where `process` and
            `highrate.estimate`, which see a whole block or recording, refuse it.

        Returns
        -------
        ChainSample
            A named tuple: ``frequency_hz``, ``frequency_std_hz``, ``position_m``,
            ``position_std_m`` (1 sigma; NaN position without a map), ``converged`` (the
            frequency known to 1 %), ``motion`` (the roller is moving). The same numbers as
            `process` on a block of one.

        Raises
        ------
        HighrateError
            An `acceleration` that is not one number (an array, a string: `UserError`).
        ValueError
            A tracker of measured states (no conditioner): use `process_measured`.

        Examples
        --------
        >>> import highrate
        >>> highrate.Tracker("dropbear-ds8", fs_hz=5000.0).step(0.0).converged
        False
        """
        if self.conditioner is None:
            raise ValueError("step needs the conditioner: use process_measured with measured "
                             "states")
        if type(acceleration) is not float:
            # checked here, before the compiled step, which would try to compile for the type
            # (seconds, in a control loop) before refusing it
            if not isinstance(acceleration, numbers.Real) or isinstance(acceleration,
                                                                        bool | np.bool_):
                raise UserError(f"acceleration: expected one sample, a number (m/s^2), got "
                                f"{_shown_sample(acceleration)}")
            acceleration = float(acceleration)  # a numpy scalar, a Fraction, a long double
        return self.chain.step(acceleration)

    def state_dict(self) -> dict[str, np.ndarray]:
        """A copy of the whole chain's state, to go on from later (`load_state`).

        Returns
        -------
        dict of str to numpy.ndarray
            One flat dict of arrays (``conditioner.*``, ``estimator.*``, ``output.*``), ready
            for ``numpy.savez(path, **state)`` or HDF5 (`estimator.chain.Chain.state_dict`).
        """
        return self.chain.state_dict()

    def load_state(self, state: Mapping[str, np.ndarray]) -> None:
        """Restore a state saved by `state_dict` of a tracker built the same way.

        The same rig, settings and sample rate: the tracker goes on as if never stopped.

        Parameters
        ----------
        state : mapping of str to array_like
            What `state_dict` gave (or its copy read back from an npz or HDF5 file).

        Raises
        ------
        HighrateError
            `UserError` naming what is wrong: not a mapping, a key missing, a state of a tracker
            with other stages, another sample rate, speed limit, nominal model, band, map,
            calibration or settings (the first that differs, named), or arrays of another size.
            The tracker is then unchanged.

        Examples
        --------
        >>> import highrate, numpy as np
        >>> tracker = highrate.Tracker("dropbear-ds8", fs_hz=5000.0)
        >>> _ = tracker.process(np.zeros(100))
        >>> again = highrate.Tracker("dropbear-ds8", fs_hz=5000.0)
        >>> again.load_state(tracker.state_dict())
        >>> again.load_state({})  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        highrate.errors.UserError: state: missing 'output.state' (not a state saved by ...)
        """
        if not (hasattr(state, "items") and hasattr(state, "__getitem__")):
            raise UserError(f"state: expected the mapping of arrays state_dict gives, got "
                            f"{type(state).__name__}")
        try:
            self.chain.load_state(state)
        except HighrateError:
            raise
        except ValueError as exc:
            detail = str(exc).removeprefix("chain state: ").replace("Chain.state_dict",
                                                                     "Tracker.state_dict")
            raise UserError(f"state: {detail}") from exc
