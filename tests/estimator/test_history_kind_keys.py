"""A history key that the chosen kind does not read is refused, naming the key and the kind."""

from __future__ import annotations

import pytest

from estimator.errors import SettingsError
from estimator.presets import settings_from_layers


@pytest.mark.parametrize(("kind", "key", "value"), [
    ("exponential", "size", 50), ("exponential", "novelty", 0.1),
    ("exponential", "reset_samples", 3), ("svmax", "reset_threshold", 0.2),
])
def test_a_key_of_another_kind_is_an_error(kind, key, value):
    with pytest.raises(SettingsError, match=rf"rig.toml.*{key} applies to kind.*not to kind = "
                                            rf"'{kind}'"):
        settings_from_layers([({"history": {"kind": kind, key: value}}, "rig.toml")])


def test_a_key_of_the_kind_is_taken():
    s = settings_from_layers([({"history": {"kind": "svmax-reset", "size": 50,
                                            "reset_samples": 3}}, "rig.toml")])
    assert (s.history.size, s.history.reset_samples) == (50, 3)


def test_the_preset_itself_may_set_them():
    # the paper's preset chooses a stack with its size; the default history is exponential
    assert settings_from_layers([({"preset": "paper"}, None)]).history.kind == "fifo"
    assert settings_from_layers([({}, None)]).history.kind == "exponential"
