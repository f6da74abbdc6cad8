"""The tracker (the compiled online chain): blocks, steps and saved states give the same numbers
to the bit; invariances the physics demands; the output stage's rules."""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from highrate.io.readers import read_time_series
from highrate.io.recording import signals_from_series
from highrate.rigs import resolve_rig
from highrate.runtime.settings import resolve_settings
from highrate.runtime.setup import setup_from_rig
from highrate.runtime.tracker import Tracker, TrackerBlock

FIELDS = [f.name for f in fields(TrackerBlock)]


@pytest.fixture(scope="module")
def ds8():
    setup = setup_from_rig(resolve_rig("dropbear-ds8"))
    return setup, resolve_settings(setup)


@pytest.fixture(scope="module")
def recording(shipped_recording, ds8):
    setup, _ = ds8
    series = read_time_series(shipped_recording("randdwell_set0_test0"))
    return signals_from_series(series, setup.instrumentation).acceleration_m_s2[:20000]


def _equal(a: TrackerBlock, b: TrackerBlock) -> None:
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _joined(parts: list[TrackerBlock]) -> TrackerBlock:
    return TrackerBlock(**{n: np.concatenate([getattr(p, n) for p in parts]) for n in FIELDS})


def test_blocks_of_any_size_and_single_steps_give_the_same_numbers(recording, ds8):
    setup, settings = ds8
    whole = Tracker(setup, settings, 5000.0).process(recording)
    tracker = Tracker(setup, settings, 5000.0)
    cuts = [0, 1, 2, 777, 5000, 5001, 12345, recording.size]
    _equal(_joined([tracker.process(recording[a:b]) for a, b in zip(cuts, cuts[1:],
                                                                     strict=False)]), whole)
    stepper = Tracker(setup, settings, 5000.0)
    steps = [stepper.step(float(v)) for v in recording[:3000]]
    for column, name in ((0, "frequency_hz"), (1, "frequency_std_hz"), (2, "position_m"),
                         (3, "position_std_m")):
        np.testing.assert_array_equal([s[column] for s in steps], getattr(whole, name)[:3000])
    np.testing.assert_array_equal([s.converged for s in steps], whole.converged[:3000])


def test_a_saved_tracker_goes_on_as_if_never_stopped(recording, ds8, tmp_path):
    setup, settings = ds8
    whole = Tracker(setup, settings, 5000.0).process(recording)
    first = Tracker(setup, settings, 5000.0)
    head = first.process(recording[:9000])
    np.savez(tmp_path / "state.npz", **first.state_dict())
    second = Tracker(setup, settings, 5000.0)
    second.load_state(dict(np.load(tmp_path / "state.npz")))
    _equal(_joined([head, second.process(recording[9000:])]), whole)


def test_a_tracker_refuses_a_state_of_another_rate_or_rig(recording, ds8):
    setup, settings = ds8
    saved = Tracker(setup, settings, 5000.0)
    saved.process(recording[:100])
    state = saved.state_dict()
    with pytest.raises(ValueError, match="sample rate|other parameters"):
        Tracker(setup, settings, 10000.0).load_state(state)
    measured = Tracker(setup, settings, 5000.0, measured_states=True)
    with pytest.raises(ValueError, match="conditioner"):
        measured.load_state(state)
    unchanged = Tracker(setup, settings, 5000.0)
    before = unchanged.state_dict()
    broken = dict(state)
    broken["estimator.config_dt"] = np.array([1.0])
    with pytest.raises(ValueError, match="another configuration"):
        unchanged.load_state(broken)
    for key, value in unchanged.state_dict().items():  # left as it was
        np.testing.assert_array_equal(value, before[key])


@pytest.mark.parametrize("method", ["cl", "rls"])
def test_a_sensor_mounted_upside_down_or_read_in_other_units_gives_the_same_estimate(
        recording, ds8, method):
    # the regression is homogeneous in (a, v, x) and the chain's floors are relative to the
    # recording's own level: a sign flip or a factor of 1e-9 changes nothing but rounding
    setup, settings = ds8
    settings = type(settings)(method=method, estimator=settings.estimator,
                              conditioning=settings.conditioning)
    plain = Tracker(setup, settings, 5000.0).process(recording)
    for factor in (-1.0, 1e-9):
        other = Tracker(setup, settings, 5000.0).process(factor * recording)
        np.testing.assert_array_equal(other.motion, plain.motion)
        np.testing.assert_allclose(other.frequency_hz, plain.frequency_hz, rtol=1e-6)
        np.testing.assert_array_equal(other.converged, plain.converged)


def test_measured_states_go_through_process_measured_only(ds8):
    setup, settings = ds8
    tracker = Tracker(setup, settings, 5000.0, measured_states=True)
    t = np.arange(2000) / 5000.0
    w = 2 * math.pi * 30.0
    out = tracker.process_measured(-w * w * np.sin(w * t), w * np.cos(w * t), np.sin(w * t))
    assert out.frequency_hz[-1] == pytest.approx(30.0, rel=1e-3)
    with pytest.raises(ValueError, match="measured states"):
        tracker.process(np.zeros(3))
    with pytest.raises(ValueError, match="needs the conditioner"):
        tracker.step(0.0)


def _ring(f_hz: float, seconds: float, fs: float = 5000.0, amplitude: float = 5.0):
    t = np.arange(int(seconds * fs)) / fs
    return amplitude * np.exp(-0.3 * t) * np.sin(2 * math.pi * f_hz * t)


def test_over_a_silent_beam_the_output_holds_and_its_uncertainty_grows_at_the_speed_limit(ds8):
    setup, settings = ds8
    fs = 5000.0
    ring, silence = _ring(30.0, 2.0), np.zeros(int(2.0 * fs))
    out = Tracker(setup, settings, fs).process(np.concatenate([ring, silence, _ring(30.0, 2.0)]))
    n = ring.size
    assert out.converged[n - 500:n].all()
    quiet = slice(n + int(0.5 * fs), n + silence.size)  # the filters' tails have died by then
    assert not out.usable[quiet].any() and not out.converged[quiet].any()
    held = out.position_m[n + int(0.5 * fs)]
    np.testing.assert_array_equal(out.position_m[quiet], held)
    # sigma^2 = sigma_0^2 + (v_max t)^2 from the last usable sample on, up to the RMS distance
    # from the held position to a point anywhere on the travel
    last = int(np.flatnonzero(out.usable[:n + silence.size])[-1])
    held_span = slice(last + 1, n + silence.size)  # not usable from there on
    t = (np.arange(held_span.start, held_span.stop) - last) / fs
    lo, hi = setup.position_map.position_range_m
    a, b = held - lo, hi - held
    anywhere = np.sqrt((a**3 + b**3) / (3 * (hi - lo)))
    grown = np.hypot(out.position_std_m[last], setup.max_speed_m_s * t)
    assert grown[-1] > 2 * anywhere  # the bound holds by the end
    np.testing.assert_allclose(out.position_std_m[held_span], np.minimum(grown, anywhere),
                               rtol=1e-9)
    back = n + silence.size
    assert out.converged[back + int(0.5 * fs):].all()  # the ringing's return: converged again


def test_the_position_never_moves_faster_than_the_roller_can(ds8):
    setup, settings = ds8
    fs = 5000.0
    # a jump of the ringing's frequency from 27 to 40 Hz (about 80 mm), no move flagged
    out = Tracker(setup, settings, fs).process(np.concatenate([_ring(27.0, 1.0),
                                                               _ring(40.0, 1.5)]))
    steps = np.abs(np.diff(out.position_m))
    steps = steps[np.isfinite(steps)][int(0.2 * fs):]
    assert steps.max() <= setup.max_speed_m_s / fs * (1 + 1e-9)
    assert out.position_m[-1] == pytest.approx(setup.position_map.position_at(40.0).position_m,
                                               abs=1e-3)


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cuts=st.lists(st.integers(min_value=0, max_value=6000), max_size=8))
def test_any_split_into_blocks_gives_the_same_numbers(recording_6000, ds8, cuts):
    # the property behind streaming: the chain's state carries every sample's effect, so the
    # outputs cannot depend on where the recording is cut
    setup, settings_ = ds8
    whole = Tracker(setup, settings_, 5000.0).process(recording_6000)
    tracker = Tracker(setup, settings_, 5000.0)
    edges = [0, *sorted(cuts), recording_6000.size]
    _equal(_joined([tracker.process(recording_6000[a:b]) for a, b in zip(edges, edges[1:],
                                                                          strict=False)]), whole)


@pytest.fixture(scope="module")
def recording_6000(recording):
    return recording[:6000]
