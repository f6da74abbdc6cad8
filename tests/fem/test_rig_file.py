"""Rig-file parsing: every bad input is one clear error naming the file and key."""

from __future__ import annotations

import math

import pytest

from fem import RigError, load_rig_file, rig_from_toml
from tests.conftest import STEEL_BEAM_TOML


def test_valid_rig_round_trips_the_values():
    rig = rig_from_toml(STEEL_BEAM_TOML + '[pin]\nstiffness_n_m = "rigid"\n', source="a.toml")
    assert rig.beam.length_m == 1.0
    assert rig.beam.bending_stiffness_n_m2 == pytest.approx(200e9 * 0.05 * 0.005**3 / 12)
    assert rig.beam.mass_per_length_kg_m == pytest.approx(7850 * 0.05 * 0.005)
    assert math.isinf(rig.pin.stiffness_n_m) and rig.pin.rigid
    assert rig.tip.mass_kg == 0.0 and rig.mesh.elements == 100


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda t: t.replace("length_m = 1.0\n", ""), "missing required key 'beam.length_m'"),
        (lambda t: t + "[tip]\nmass = 1.0\n", "unknown key 'tip.mass'"),
        (lambda t: t.replace("length_m = 1.0", "length_m = -1.0"), "'beam.length_m' must be > 0"),
        (lambda t: t.replace("position_m = 0.3", "position_m = 1.5"), "'sensor.position_m'"),
        (lambda t: t + '[pin]\nstiffness_n_m = "soft"\n', "'pin.stiffness_n_m'"),
        (lambda t: t.replace("elements = 100", "elements = 1.5"), "'mesh.elements'"),
        (lambda t: "colour = 'red'\n" + t, "unknown key 'colour'"),
        (lambda t: t.replace('name = "test-beam"', ""), "missing required key 'name'"),
        (lambda t: t + "[beam\n", "not valid TOML"),
    ],
)
def test_bad_rig_files_name_file_and_key(edit, message):
    with pytest.raises(RigError) as info:
        rig_from_toml(edit(STEEL_BEAM_TOML), source="bad.toml")
    text = str(info.value)
    assert "bad.toml" in text and message in text and "\n" not in text


def test_missing_file_is_a_rig_error(tmp_path):
    with pytest.raises(RigError, match="no such rig file"):
        load_rig_file(tmp_path / "absent.toml")


def test_pin_outside_the_beam_is_rejected(steel_rig):
    from fem import apply_pin, assemble_beam

    model = assemble_beam(steel_rig)
    for bad in (0.0, -0.1, 1.2, float("nan")):
        with pytest.raises(RigError, match="outside the beam"):
            apply_pin(model, bad)


def test_pin_range_is_checked():
    rig = rig_from_toml(STEEL_BEAM_TOML + "[pin]\nrange_m = [0.1, 0.4]\n", source="a.toml")
    assert rig.pin.range_m == (0.1, 0.4)
    for bad, message in (("[0.4, 0.1]", "start < stop"), ("[0.1, 2.0]", "outside the beam"),
                         ("0.3", "two numbers")):
        with pytest.raises(RigError, match=message):
            rig_from_toml(STEEL_BEAM_TOML + f"[pin]\nrange_m = {bad}\n", source="a.toml")
