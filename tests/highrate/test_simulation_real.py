"""The simulated `dropbear-ds8` against the real Dataset-8 recordings, figure by figure.

The figures are those of `highrate.simulation.signature`, measured alike on both; the bounds
are factors around the real values, wide enough for one random realisation, narrow enough that
a forcing ten times off, a mode missing or a wrong damping fails. The two trials the package
ships run everywhere; the other two when the shared data folder is there.
"""

from __future__ import annotations

import numpy as np
import pytest

from highrate.io.readers import read_time_series
from highrate.io.recording import signals_from_series
from highrate.rigs import resolve_rig
from highrate.simulation import recording_signature, simulate_recording
from tests.conftest import SHARED_DATA

FS_HZ = 5_000.0  # the recordings' rate


@pytest.fixture(scope="module")
def ds8():
    return resolve_rig("dropbear-ds8")


def _real(path, rig):
    signals = signals_from_series(read_time_series(path), rig.instrumentation)
    return recording_signature(signals.acceleration_m_s2, signals.true_position_m,
                               signals.fs_hz).summary()


@pytest.fixture(scope="module")
def simulated(ds8):
    out = {}
    for schedule in ("steps", "random"):
        rec = simulate_recording(ds8, schedule, None, FS_HZ, 0)
        out[schedule] = recording_signature(rec.acceleration_m_s2, rec.pin_position_m,
                                            rec.fs_hz).summary()
    return out


def _check_against(real, sim):
    # the real rig: mode 2 carries the moves, mode 1 the dwells, light damping, g-level jolts
    assert real["band_ratio_moving"] > 8.0
    assert real["band_ratio_dwell_median"] < 0.2
    assert 0.001 <= real["damping_ratio_median"] <= 0.007
    assert 2.5 <= real["move_peak_g_max"] <= 4.5
    # the simulation, against it
    def within(key, factor):
        assert real[key] / factor < sim[key] < real[key] * factor, (key, sim[key], real[key])

    within("band_ratio_moving", 3.5)
    assert sim["band_ratio_dwell_median"] < 0.3
    assert 0.0005 <= sim["damping_ratio_median"] <= 0.007
    within("move_peak_g_max", 2.0)
    within("move_peak_g_median", 2.0)
    # the random schedule rings 1.5 times the real level in its dwells (median over 8 seeds:
    # 0.95 against 0.56-0.69 m/s^2; docs/study/2026-12-simulator-vs-dropbear.md), the
    # staircase as the real one does
    within("dwell_rms_median_m_s2", 2.5)
    # the carriage's noise while moving, far above the modes that matter (without it the
    # beam's modes alone give 0.05-0.09 m/s^2 there, against 0.31-0.60 on the real rig)
    within("high_band_rms_moving_m_s2", 2.0)
    # the noise floor in the dwells, far above the modes that matter: sensor noise and ADC
    assert (real["high_band_rms_dwell_m_s2"] / 3 < sim["high_band_rms_dwell_m_s2"]
            < real["high_band_rms_dwell_m_s2"] * 3)


@pytest.mark.parametrize("name, schedule", [("steps10_test0", "steps"),
                                            ("randdwell_set0_test0", "random")])
def test_simulated_ds8_resembles_the_shipped_recordings(ds8, simulated, shipped_recording, name,
                                                        schedule):
    _check_against(_real(shipped_recording(name), ds8), simulated[schedule])


@pytest.mark.skipif(not (SHARED_DATA / "steps10_test1.txt").is_file(),
                    reason=f"the other two Dataset-8 trials are not in {SHARED_DATA} "
                    "(set HIGHRATE_SHARED_DATA to the folder that holds them)")
@pytest.mark.parametrize("name, schedule", [("steps10_test1", "steps"),
                                            ("randdwell_set0_test1", "random")])
def test_simulated_ds8_resembles_the_other_recordings(ds8, simulated, name, schedule):
    _check_against(_real(SHARED_DATA / f"{name}.txt", ds8), simulated[schedule])


def test_a_forcing_ten_times_off_fails_the_comparison(ds8, shipped_recording):
    """The comparison can fail: rolling noise ten times too strong breaks the move figures."""
    from highrate.simulation import Excitation

    rec = simulate_recording(ds8, "steps", None, FS_HZ, 0,
                             Excitation(rolling_m_s2_per_sqrt_hz=4.5))
    loud = recording_signature(rec.acceleration_m_s2, rec.pin_position_m, FS_HZ).summary()
    with pytest.raises(AssertionError):
        _check_against(_real(shipped_recording("steps10_test0"), ds8), loud)
    assert np.isfinite(loud["band_ratio_moving"])
