"""Estimator settings: read as written, every bad value one error naming the key and the file,
presets laid under a user's keys, memories derived from the rig, the reference generated."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from estimator import (
    PRESETS,
    Estimator,
    EstimatorSettings,
    SettingsError,
    nominal_from_mapping,
    preset_names,
    settings_from_layers,
)
from estimator.settings import MEMORY_PERIODS, MOVE_MEMORY_PERIODS
from highrate_common.settings_schema import reference_rows
from reduction.model import ReducedModel

CONTRACT = {
    "unknown": ["stiffness", "damping"],
    "history": {"kind": "svmax", "size": 30, "novelty": 0.05},
    "mras": {"observer_gain": [100.0, 5.0], "lyapunov_q": [1.0, 1.0],
             "learning_rate": [100.0, 10000.0], "cl_gain": 0.5},
    "initial_theta": [0.0, 0.0],
}


def test_the_contract_example_is_read_as_written():
    s = EstimatorSettings.from_mapping(CONTRACT, source="est.toml")
    assert s.unknown == ("stiffness", "damping")
    assert s.mras.observer_gain == (100.0, 5.0)
    assert s.mras.learning_rate == (100.0, 10000.0)
    assert (s.history.kind, s.history.size, s.history.novelty) == ("svmax", 30, 0.05)
    assert s.initial_theta == (0.0, 0.0)
    assert s.source == "est.toml"
    assert s.theta_min == (-math.inf, -math.inf) and s.theta_max == (math.inf, math.inf)
    assert EstimatorSettings.from_mapping(s.to_dict()) == s


@pytest.mark.parametrize(
    ("table", "fragment"),
    [
        ({"mras": {"observer_gain": [500.0, -1.0]}}, r"\[estimator.mras\] observer_gain must be "
                                                     "> 0"),
        ({"mras": {"observer_gain": [100.0]}}, "observer_gain needs 2 values"),
        ({"mras": {"lyapunov_q": [1.0, 0.0]}}, "lyapunov_q must be > 0"),
        ({"mras": {"learning_rate": [100.0, -1.0]}}, "learning_rate must be > 0"),
        ({"unknown": ["stiffness", "damping"], "mras": {"learning_rate": [100.0]}},
         "learning_rate needs 2 value"),
        ({"mras": {"cl_gain": -0.5}}, "cl_gain must be >= 0"),
        ({"history": {"kind": "lifo"}}, 'kind must be "exponential" or "fifo"'),
        ({"unknown": ["stiffness", "damping"], "history": {"size": 1}},
         "number of unknowns"),
        ({"history": {"size": 3.5}}, "size must be a whole number"),
        ({"history": {"memory_s": 0.0}}, "memory_s must be > 0"),
        ({"history": {"memory_s": 0.1, "move_memory_s": 0.2}}, "must not exceed memory_s"),
        ({"unknown": ["mass"]}, 'unknown must be "stiffness" or "damping"'),
        ({"unknown": ["stiffness", "stiffness"]}, "repeats a parameter"),
        ({"unknown": []}, "at least one parameter"),
        ({"initial_theta": [1.0, 2.0]}, "initial_theta needs 1 value"),
        ({"theta_min": [2.0], "theta_max": [1.0]}, "below theta_max"),
        ({"theta_min": [0.5], "initial_theta": [0.1]}, "lies outside"),
        ({"stack": "svmax"}, r"'stack' is not a setting \(known: history, initial_theta, "),
        ({"mras": {"gain": 1.0}}, r"\[estimator.mras\] 'gain' is not a setting"),
        ({"history": 3}, r"\[estimator.history\] must be a table"),
        ({"mras": {"cl_gain": "big"}}, "cl_gain must be a number, got 'big'"),
        ({"mras": {"cl_gain": math.nan}}, "cl_gain must be finite"),
    ],
)
def test_a_bad_setting_is_one_error_naming_the_table_the_key_and_the_file(table, fragment):
    with pytest.raises(SettingsError, match=fragment) as info:
        EstimatorSettings.from_mapping({"unknown": ["stiffness"], **table}, source="rig.toml")
    assert "rig.toml" in str(info.value)


def test_the_memories_follow_the_lowest_first_mode_frequency():
    s = EstimatorSettings()
    assert s.history.memory_s is None and s.history.move_memory_s is None  # derived
    for f_lo in (6.0, 25.3, 120.0):
        r = s.resolved(f_lo)
        assert r.history.memory_s == pytest.approx(MEMORY_PERIODS / f_lo, rel=1e-5)
        assert r.history.move_memory_s == pytest.approx(MOVE_MEMORY_PERIODS / f_lo, rel=1e-5)
    given_ = s.with_history(memory_s=0.3).resolved(25.0)
    assert given_.history.memory_s == 0.3  # a value the user gives stays
    with pytest.raises(SettingsError, match="lowest first-mode frequency must be > 0"):
        s.resolved(0.0)


def test_the_presets_and_the_layers_over_them():
    assert preset_names() == ("rig", "paper")
    rig = settings_from_layers([])
    assert rig.unknown == ("stiffness",) and rig.history.kind == "exponential"
    assert rig.mras.cl_gain == 100.0 and rig.mras.learning_rate == (1.0,)
    paper = settings_from_layers([({"preset": "paper"}, "a.toml")])
    assert paper.unknown == ("stiffness", "damping") and paper.history.kind == "fifo"
    assert paper.mras.cl_gain == 0.5 and paper.mras.learning_rate == (100.0, 1.0e4)
    # a user's key changes one value; nested tables merge key by key; the last preset wins
    layered = settings_from_layers([
        ({"preset": "paper", "mras": {"cl_gain": 2.0}}, "rig.toml"),
        ({"unknown": ["stiffness"], "history": {"size": 10}}, "est.toml"),
    ])
    assert layered.mras.cl_gain == 2.0 and layered.mras.observer_gain == (100.0, 5.0)
    assert layered.history.size == 10 and layered.history.kind == "fifo"
    assert layered.mras.learning_rate == (100.0,)  # the preset's rate for the named unknown
    assert layered.source == "rig.toml + est.toml"
    with pytest.raises(SettingsError, match=r"\(est.toml\): \[estimator\] preset must be 'rig' "
                                            "or 'paper', got 'fast'"):
        settings_from_layers([({"preset": "fast"}, "est.toml")])
    assert set(PRESETS) == set(preset_names())


def test_nominal_from_mapping_and_its_errors():
    m = nominal_from_mapping({"k_n_m": 500, "m_kg": 1.0, "c_ns_m": 1.0}, "est.toml")
    assert (m.k_n_m, m.m_kg, m.c_ns_m) == (500.0, 1.0, 1.0)
    for bad, fragment in (({"k_n_m": 500, "m_kg": 1.0}, "c_ns_m is missing"),
                          ({"k_n_m": 500, "m_kg": 1.0, "c_ns_m": 1, "x": 1}, "'x' is not"),
                          ({"k_n_m": "a", "m_kg": 1.0, "c_ns_m": 1}, "must be a number")):
        with pytest.raises(SettingsError, match=fragment):
            nominal_from_mapping(bad, "est.toml")


def test_the_reference_lists_every_knob_with_its_unit_and_range():
    rows = reference_rows(EstimatorSettings, "estimator")
    keys = [r[0] for r in rows]
    assert "[estimator.history] memory_s" in keys and "[estimator.mras] cl_gain" in keys
    memory = rows[keys.index("[estimator.history] memory_s")]
    assert memory[1] == "derived" and memory[2] == "s" and "> 0" in memory[3] and memory[4]
    assert all(r[4] for r in rows)  # every knob says what it does


def test_the_memory_sets_the_forgetting_of_the_history_and_of_rls():
    # with no move flagged the memory grows from the restart memory (twice the move memory) by
    # half a sample per sample: after n samples it is 2 move + n / 2 (capped), and
    # lambda = 1 - 1 / memory
    rng = np.random.default_rng(0)
    a, v, x = rng.standard_normal((3, 500))
    nominal = ReducedModel(k_n_m=900.0, m_kg=1.0, c_ns_m=0.5)
    dt = 1.0 / 5000.0
    s = EstimatorSettings().with_history(memory_s=0.02, move_memory_s=0.004)
    for method in ("cl", "rls"):
        est = Estimator(s, nominal, dt, method)
        est.update(a[:50], v[:50], x[:50])
        assert est.memory_samples == pytest.approx(2 * 0.004 / dt + 25)
        est.update(a[50:], v[50:], x[50:])
        assert est.memory_samples == pytest.approx(0.02 / dt)  # the cap


_NUMBER = st.floats(min_value=1e-3, max_value=1e3, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(unknown=st.sampled_from([["stiffness"], ["stiffness", "damping"], ["damping"]]),
       kind=st.sampled_from(["exponential", "fifo", "svmax", "svmax-reset"]),
       size=st.integers(2, 200), gain=_NUMBER, memory=st.floats(0.01, 10.0),
       fraction=st.floats(0.01, 1.0))
def test_any_valid_table_reads_back_from_what_it_writes(unknown, kind, size, gain, memory,
                                                        fraction):
    table = {"unknown": unknown, "history": {"kind": kind, "size": size, "memory_s": memory,
                                             "move_memory_s": memory * fraction},
             "mras": {"cl_gain": gain}}
    s = EstimatorSettings.from_mapping(table)
    assert EstimatorSettings.from_mapping(s.to_dict()) == s
