"""Settings validation: every bad setting is a SettingsError naming the key (and the file)."""

from __future__ import annotations

import math

import pytest

from estimator import (
    EstimatorSettings,
    SettingsError,
    config_from_mapping,
    load_config,
    nominal_from_mapping,
)

GOOD = {
    "unknown": ["stiffness", "damping"],
    "observer_gain": [100.0, 5.0],
    "lyapunov_q": [1.0, 1.0],
    "learning_rate": [100.0, 10000.0],
    "cl_gain": 0.5,
    "stack": "svmax",
    "stack_size": 30,
    "novelty": 0.05,
    "initial_theta": [0.0, 0.0],
}


def test_contract_example_is_read_as_written():
    s = EstimatorSettings.from_mapping(GOOD, source="est.toml")
    assert s.unknown == ("stiffness", "damping")
    assert s.observer_gain == (100.0, 5.0)
    assert s.learning_rate == (100.0, 10000.0)
    assert s.stack == "svmax" and s.stack_size == 30 and s.novelty == 0.05
    assert s.initial_theta == (0.0, 0.0)
    assert s.source == "est.toml"
    assert s.theta_min == (-math.inf, -math.inf) and s.theta_max == (math.inf, math.inf)


def test_defaults_fill_per_unknown_vectors():
    s = EstimatorSettings.from_mapping({"unknown": ["stiffness"]})
    assert s.learning_rate == (100.0,)
    assert s.initial_theta == (1.0,)  # the nominal model
    assert s.stack == "fifo"


@pytest.mark.parametrize(
    ("key", "value", "fragment"),
    [
        ("observer_gain", [500.0, -1.0], "Hurwitz"),
        ("observer_gain", [0.0, 5.0], "Hurwitz"),
        ("observer_gain", [100.0], "2 value"),
        ("lyapunov_q", [1.0, 0.0], "> 0"),
        ("learning_rate", [100.0, -1.0], "> 0"),
        ("learning_rate", [100.0], "one per unknown"),
        ("cl_gain", -0.5, ">= 0"),
        ("stack", "lifo", "not one of"),
        ("stack_size", 1, "number of unknowns"),
        ("stack_size", 3.5, "integer"),
        ("novelty", -0.1, ">= 0"),
        ("initial_theta", [0.0], "one per unknown"),
        ("rls_forgetting", 1.5, "(0, 1]"),
        ("unknown", ["stiffness", "mass"], "'mass'"),
        ("unknown", [], "at least one"),
        ("cl_gain", "big", "a number"),
    ],
)
def test_bad_value_names_key_and_file(key, value, fragment):
    mapping = dict(GOOD, **{key: value})
    with pytest.raises(SettingsError) as info:
        EstimatorSettings.from_mapping(mapping, source="rig.toml")
    message = str(info.value)
    assert key in message
    assert "rig.toml" in message
    assert fragment in message


def test_unknown_key_is_an_error_unless_ignored():
    with pytest.raises(SettingsError, match="unknown key .*'gain'.*"):
        EstimatorSettings.from_mapping(dict(GOOD, gain=1.0), source="x.toml")
    s = EstimatorSettings.from_mapping(dict(GOOD, highpass_hz=1.0), ignore_keys={"highpass_hz"})
    assert s.stack_size == 30


def test_missing_unknown_is_an_error():
    mapping = {k: v for k, v in GOOD.items() if k != "unknown"}
    with pytest.raises(SettingsError, match="missing key .*'unknown'"):
        EstimatorSettings.from_mapping(mapping)


def test_projection_box_must_contain_initial_theta():
    with pytest.raises(SettingsError, match="initial_theta"):
        EstimatorSettings.from_mapping(dict(GOOD, theta_min=[0.5, 0.5], theta_max=[3.0, 3.0]))
    with pytest.raises(SettingsError, match="theta_min"):
        EstimatorSettings.from_mapping(dict(GOOD, theta_min=[1.0, 0.0], theta_max=[1.0, 3.0]))


def test_nominal_section():
    model = nominal_from_mapping({"k_n_m": 500.0, "m_kg": 1.0, "c_ns_m": 1.0})
    assert model.k_n_m == 500.0
    with pytest.raises(SettingsError, match=r"missing key \[nominal\] 'c_ns_m'"):
        nominal_from_mapping({"k_n_m": 500.0, "m_kg": 1.0})
    with pytest.raises(SettingsError, match="m_kg"):
        nominal_from_mapping({"k_n_m": 500.0, "m_kg": -1.0, "c_ns_m": 1.0})


def test_load_config_from_file(tmp_path):
    path = tmp_path / "est.toml"
    path.write_text(
        '[nominal]\nk_n_m = 500.0\nm_kg = 1.0\nc_ns_m = 1.0\n'
        '[estimator]\nunknown = ["stiffness"]\nobserver_gain = [500.0, 1.0]\n'
        '[conditioning]\nwhatever = 1\n'
    )
    config = load_config(path)
    assert config.nominal is not None and config.nominal.m_kg == 1.0
    assert config.settings.observer_gain == (500.0, 1.0)
    path.write_text('[estimator]\nunknown = ["stiffness"]\nstack_size = 0\n')
    with pytest.raises(SettingsError) as info:
        load_config(path)
    assert str(path) in str(info.value) and "stack_size" in str(info.value)


def test_document_without_estimator_section_gives_defaults():
    config = config_from_mapping({"beam": {"length_m": 1.0}})
    assert config.settings == EstimatorSettings()
    assert config.nominal is None


def test_settings_round_trip_through_dict():
    s = EstimatorSettings.from_mapping(GOOD)
    d = s.to_dict()
    d = {k: v for k, v in d.items() if not (isinstance(v, list) and any(
        isinstance(e, float) and math.isinf(e) for e in v))}
    assert EstimatorSettings.from_mapping(d) == s


def test_damping_with_zero_nominal_damping_names_the_file(tmp_path):
    path = tmp_path / "c0.toml"
    path.write_text(
        '[nominal]\nk_n_m = 500.0\nm_kg = 1.0\nc_ns_m = 0.0\n'
        '[estimator]\nunknown = ["stiffness", "damping"]\n'
    )
    with pytest.raises(SettingsError) as info:
        load_config(path)
    message = str(info.value)
    assert str(path) in message and "[estimator] unknown" in message
    assert "damping cannot be estimated when the nominal damping c0 is 0" in message
    # stiffness alone with c0 = 0 is fine; so is a file that leaves unknown to another layer
    path.write_text('[nominal]\nk_n_m = 500.0\nm_kg = 1.0\nc_ns_m = 0.0\n'
                    '[estimator]\nunknown = ["stiffness"]\n')
    assert load_config(path).nominal.c_ns_m == 0.0
    path.write_text('[nominal]\nk_n_m = 500.0\nm_kg = 1.0\nc_ns_m = 0.0\n')
    assert load_config(path).settings.unknown == ("stiffness", "damping")


def test_rls_memory_in_seconds_holds_at_any_sample_rate():
    import math

    s = EstimatorSettings(unknown=("stiffness",), rls_memory_s=0.1)
    for fs in (2000.0, 5000.0, 25600.0):
        lam = s.rls_lambda(1.0 / fs)
        assert lam ** (0.1 * fs) == pytest.approx(math.exp(-1.0))  # e-folds once per 100 ms
    assert EstimatorSettings(unknown=("stiffness",)).rls_lambda(1e-3) == 0.999  # per sample
    with pytest.raises(SettingsError, match="rls_memory_s"):
        EstimatorSettings(unknown=("stiffness",), rls_memory_s=0.0)


def test_rls_memory_sets_the_estimators_forgetting_factor():
    import numpy as np

    from estimator import Estimator
    from reduction.model import ReducedModel

    rng = np.random.default_rng(0)
    a, v, x = rng.standard_normal((3, 500))
    nominal = ReducedModel(k_n_m=900.0, m_kg=1.0, c_ns_m=0.5)
    dt = 1.0 / 5000.0
    by_time = EstimatorSettings(unknown=("stiffness",), rls_memory_s=0.1)
    by_factor = EstimatorSettings(unknown=("stiffness",), rls_forgetting=math.exp(-dt / 0.1))
    other = EstimatorSettings(unknown=("stiffness",), rls_forgetting=0.99)
    run = [Estimator(s, nominal, dt, method="rls").update(a, v, x)[0]
           for s in (by_time, by_factor, other)]
    np.testing.assert_array_equal(run[0], run[1])
    assert not np.array_equal(run[0], run[2])
    assert "rls_forgetting" not in by_time.to_dict()  # not in effect, so not reported
    assert EstimatorSettings.from_mapping(by_time.to_dict()) == by_time
