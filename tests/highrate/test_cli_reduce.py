"""`highrate reduce`: the command-line contract."""

from __future__ import annotations

import json
import math

import pytest

from highrate.cli import main


def test_reduce_json_contract(capsys):
    assert main(["reduce", "dropbear", "--pin-position", "0.15", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("k_n_m", "m_kg", "c_ns_m", "frequency_hz", "sensor_position_m", "pin_position_m"):
        assert key in out
    assert out["pin_position_m"] == 0.15 and out["sensor_position_m"] == 0.3
    # f1 of the full FE model (its own eigen-solve), not sqrt(k/m) of the same numbers
    from fem import natural_frequencies_hz
    from highrate.rigs import resolve_rig

    rig = resolve_rig("dropbear")
    assert out["frequency_hz"] == pytest.approx(natural_frequencies_hz(rig, 0.15, 1)[0], rel=1e-9)
    assert out["frequency_hz"] == pytest.approx(25.0, rel=0.02)
    # stiffness-proportional damping C = alpha K: zeta_n = alpha w_n / 2 for every mode
    alpha = out["provenance"]["damping_alpha_s"]
    assert alpha == rig.damping.stiffness_proportional_s > 0
    assert out["damping_ratio"] == pytest.approx(alpha * 2 * math.pi * out["frequency_hz"] / 2,
                                                 rel=1e-12)


def test_reduce_pin_on_sensor_is_exit_2(capsys):
    assert main(["reduce", "dropbear", "--pin-position", "0.3"]) == 2
    assert "no deflection at the sensor" in capsys.readouterr().err


def test_reduce_human(capsys):
    assert main(["reduce", "dropbear", "--pin-position", "0.05"]) == 0
    assert "k =" in capsys.readouterr().out
