"""A history key that the history that runs does not read is refused, naming the key and what
runs instead (the settings' kind, the method's stack, or RLS, which keeps none)."""

from __future__ import annotations

import pytest

from estimator.errors import SettingsError
from highrate.runtime.settings import layered_settings


def _run(history, method=None):
    return layered_settings({"estimator": {"history": history}}, None, method, "rig.toml")


@pytest.mark.parametrize(("history", "method", "runs"), [
    ({"size": 50}, None, "kind = 'exponential'"),
    ({"kind": "exponential", "novelty": 0.1}, None, "kind = 'exponential'"),
    ({"kind": "exponential", "reset_samples": 3}, None, "kind = 'exponential'"),
    ({"kind": "svmax", "reset_threshold": 0.2}, None, "kind = 'svmax'"),
    ({"kind": "fifo", "size": 50}, "cl-exp", "kind = 'exponential'"),  # the method's history
    ({"kind": "fifo", "size": 50}, "rls", "method 'rls'"),
])
def test_a_key_the_running_history_does_not_read_is_an_error(history, method, runs):
    key = next(k for k in history if k != "kind")
    with pytest.raises(SettingsError, match=rf"rig.toml.*{key} applies to kind.*not to {runs}"):
        _run(history, method)


@pytest.mark.parametrize(("history", "method"), [
    ({"kind": "svmax-reset", "size": 50, "reset_samples": 3}, None),
    ({"size": 50}, "cl-svmax"),  # the method's stack reads it
    ({"kind": "fifo", "size": 50, "novelty": 0.1}, "cl"),
])
def test_a_key_the_running_history_reads_is_taken(history, method):
    run = _run(history, method)
    assert run.estimator.history.size == 50


def test_a_preset_may_set_them():
    # the paper's preset chooses a stack with its size; no user key is involved
    run = layered_settings({"estimator": {"preset": "paper"}}, None, "rls", "rig.toml")
    assert run.estimator.history.kind == "fifo"
