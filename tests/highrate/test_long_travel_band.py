"""A rig whose travel is so long that mode 2 at the roller's home lies close above mode 1 at the
far end: the band's low-pass corner follows the estimate, sample by sample, and the chain runs
as one loop (blocks, steps and the file pipeline give the same numbers to the bit)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import highrate
from estimator import kernels as K
from estimator.conditioning import kernel as CK
from highrate.errors import UserError
from highrate.rigs import resolve_rig
from highrate.runtime.settings import resolve_settings
from highrate.runtime.setup import setup_from_rig
from highrate.runtime.tracker import Tracker

#: 500 x 25 x 3 mm steel, roller over 50-350 mm: f1 10.7-46.9 Hz, mode 2 from 67.8 Hz (home).
LONG_TRAVEL_RIG = (Path(__file__).parents[2] / "bench" / "rigs"
                   / "steel-500x25x3-tip10g.toml").read_text()

FS = 5000.0


@pytest.fixture(scope="module")
def rig_path(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("long-travel") / "rig.toml"
    path.write_text(LONG_TRAVEL_RIG)
    return path


@pytest.fixture(scope="module")
def chain(rig_path):
    setup = setup_from_rig(resolve_rig(str(rig_path)))
    return setup, resolve_settings(setup)


@pytest.fixture(scope="module")
def recording(rig_path, tmp_path_factory) -> np.ndarray:
    schedule = tmp_path_factory.mktemp("schedule") / "to-home.csv"
    schedule.write_text("time_s,position_m\n0,0.30\n0.5,0.30\n0.8,0.08\n1.5,0.08\n")
    rec = highrate.simulate(str(rig_path), schedule, fs_hz=FS, seed=4)
    return np.asarray(rec.acceleration_m_s2)


def test_the_band_follows_the_estimate_and_the_conditioner_cannot_run_ahead(chain, recording):
    setup, settings = chain
    tracker = Tracker(setup, settings, FS)
    band = tracker.parameters["conditioning"]
    assert band["lowpass_follow_ratio"] == 2.0
    assert not tracker.conditions_ahead
    with pytest.raises(UserError, match="follows the estimate.*use process"):
        tracker.condition(recording[:10])
    with pytest.raises(ValueError, match="cannot run ahead"):
        tracker.chain.condition(recording[:10])
    # the last sample was conditioned with the output after the one before, the corner at
    # twice it, and the estimator counts residuals in that band
    out = tracker.process(recording)
    state = tracker.conditioner.state
    last = out.frequency_hz[-2]
    assert state[CK.S_F_ESTIMATE] == last
    corner = min(max(2.0 * state[CK.S_F_CORNER], band["lowpass_min_hz"]), band["lowpass_hz"])
    assert abs(state[CK.S_F_CORNER] / last - 1.0) <= CK.CORNER_UPDATE
    assert state[CK.S_G_CORNER] == pytest.approx(math.tan(math.pi * corner / FS), rel=1e-12)
    assert corner < band["lowpass_hz"]  # the roller ends at home: the corner is down
    kappa = FS / (2.0 * (corner - band["highpass_hz"]))
    assert tracker.estimator.arrays[1][K.F_KAPPA] == pytest.approx(kappa, rel=1e-9)
    widest, narrowest = tracker.parameters["residual_correlation_samples_range"]
    assert widest == pytest.approx(FS / (2.0 * (band["lowpass_hz"] - band["highpass_hz"])))
    assert narrowest == pytest.approx(FS / (2.0 * (band["lowpass_min_hz"] - band["highpass_hz"])))
    assert widest < kappa < narrowest


def test_blocks_and_steps_of_a_followed_band_give_the_same_numbers(chain, recording):
    setup, settings = chain
    whole = Tracker(setup, settings, FS).process(recording)
    tracker = Tracker(setup, settings, FS)
    cuts = [0, 1, 2, 777, 3000, 3001, recording.size]
    parts = [tracker.process(recording[a:b]) for a, b in zip(cuts, cuts[1:], strict=False)]
    for name in ("frequency_hz", "frequency_std_hz", "position_m", "usable", "motion"):
        np.testing.assert_array_equal(np.concatenate([getattr(p, name) for p in parts]),
                                      getattr(whole, name), err_msg=name)
    stepper = Tracker(setup, settings, FS)
    steps = [stepper.step(float(v)) for v in recording[:4000]]
    np.testing.assert_array_equal([s.frequency_hz for s in steps], whole.frequency_hz[:4000])
    np.testing.assert_array_equal([s.position_m for s in steps], whole.position_m[:4000])


def test_a_saved_followed_chain_goes_on_as_if_never_stopped(chain, recording):
    setup, settings = chain
    whole = Tracker(setup, settings, FS).process(recording)
    first = Tracker(setup, settings, FS)
    head = first.process(recording[:3000])
    saved = first.chain.state_dict()
    second = Tracker(setup, settings, FS)
    second.chain.load_state(saved)
    tail = second.process(recording[3000:])
    for name in ("frequency_hz", "frequency_std_hz", "position_m", "position_std_m"):
        np.testing.assert_array_equal(np.concatenate([getattr(head, name), getattr(tail, name)]),
                                      getattr(whole, name), err_msg=name)


def test_the_file_pipeline_gives_the_numbers_of_process(rig_path, chain, recording):
    setup, settings = chain
    direct = Tracker(setup, settings, FS).process(recording)
    result = highrate.estimate(recording, FS, highrate.load_rig(rig_path))
    np.testing.assert_array_equal(result.outputs.frequency_hz, direct.frequency_hz)
    np.testing.assert_array_equal(result.outputs.position_m, direct.position_m)


def _dwell_errors(rig_path: Path, schedule: Path, seed: int, band: list[float] | None):
    """Relative frequency errors over the last 1.2 s of a dwell at home, after a move from the
    far end, and the band that ran (high-pass, low-pass)."""
    text = LONG_TRAVEL_RIG
    if band is not None:
        text += f"[conditioning]\nband_hz = [{band[0]!r}, {band[1]!r}]\n"
    path = rig_path.parent / f"rig-{'fixed' if band else 'followed'}.toml"
    path.write_text(text)
    rig = highrate.load_rig(path)
    rec = highrate.simulate(rig, schedule, fs_hz=FS, seed=seed)
    result = highrate.estimate(rec.acceleration_m_s2, FS, rig)
    truth = np.asarray(rig.position_map().frequency_at(rec.pin_position_m))
    last = slice(int(1.8 * FS), int(3.0 * FS))
    error = np.abs(result.outputs.frequency_hz[last] / truth[last] - 1.0)
    cond = result.run_parameters["conditioning"]
    return error, [cond["highpass_hz"], cond["lowpass_hz"]]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_at_home_the_followed_band_keeps_mode_two_out_of_the_fit(rig_path, tmp_path, seed):
    # after the stop at home (f1 11.8 Hz, f2 75.3 Hz) the jolt rings in mode 2 far more than in
    # mode 1 (in acceleration); the fixed band's corner (49.2 Hz) lets it into the fit
    schedule = tmp_path / "to-home.csv"
    schedule.write_text("time_s,position_m\n0,0.30\n0.5,0.30\n0.8,0.08\n3.0,0.08\n")
    followed, band = _dwell_errors(rig_path, schedule, seed, None)
    fixed, _ = _dwell_errors(rig_path, schedule, seed, band)
    assert np.percentile(followed, 90) < 1e-3
    assert np.percentile(fixed, 90) > 5 * np.percentile(followed, 90)
