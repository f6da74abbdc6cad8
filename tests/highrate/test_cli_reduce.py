"""`highrate reduce`: the command-line contract."""

from __future__ import annotations

import json

import pytest

from highrate.cli import main


def test_reduce_json_contract(capsys):
    assert main(["reduce", "dropbear", "--pin-position", "0.15", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("k_n_m", "m_kg", "c_ns_m", "frequency_hz", "sensor_position_m", "pin_position_m"):
        assert key in out
    assert out["pin_position_m"] == 0.15 and out["sensor_position_m"] == 0.3
    assert out["frequency_hz"] == pytest.approx((out["k_n_m"] / out["m_kg"]) ** 0.5 / 6.283185307)
    assert out["frequency_hz"] == pytest.approx(25.0, rel=0.02)


def test_reduce_pin_on_sensor_is_exit_2(capsys):
    assert main(["reduce", "dropbear", "--pin-position", "0.3"]) == 2
    assert "no deflection at the sensor" in capsys.readouterr().err


def test_reduce_human(capsys):
    assert main(["reduce", "dropbear", "--pin-position", "0.05"]) == 0
    assert "k =" in capsys.readouterr().out
