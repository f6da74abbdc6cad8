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
        (lambda t: t.replace("length_m = 1.0", "length_m = -1.0"),
         "'beam.length_m' must be between 0.001 and 100 m, got -1.0"),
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


def test_a_thickness_of_more_than_half_the_length_is_no_beam():
    # 6.66 (millimetres) typed as metres on a 1 m beam
    with pytest.raises(RigError, match="'beam.thickness_m' = 6.66 m is more than 0.5 times"):
        rig_from_toml(STEEL_BEAM_TOML.replace("thickness_m = 0.005", "thickness_m = 6.66"),
                      source="a.toml")


def _with_value(section: str, key: str, value) -> str:
    """The steel test rig with one value set (its section added when the rig lacks it)."""
    text = STEEL_BEAM_TOML
    line = f"{key} = {value!r}".replace("'", '"')
    for existing in text.splitlines():
        if existing.startswith(f"{key} = ") and f"[{section}]" in text:
            return text.replace(existing, line)
    return text + f"[{section}]\n{line}\n"


#: (section, key, lowest, highest, unit) of every physical value of a rig file.
RANGES = [
    ("beam", "length_m", 1e-3, 100.0, "m"),
    ("beam", "width_m", 1e-4, 10.0, "m"),
    ("beam", "thickness_m", 1e-5, 10.0, "m"),
    ("beam", "youngs_modulus_pa", 1e6, 2e12, "Pa"),
    ("beam", "density_kg_m3", 1.0, 3e4, "kg/m^3"),
    ("tip", "mass_kg", 0.0, 1e5, "kg"),
    ("tip", "rotary_inertia_kg_m2", 0.0, 1e7, "kg m^2"),
    ("clamp", "rotational_stiffness_n_m_per_rad", 1e-3, 1e12, "N m/rad"),
    ("pin", "stiffness_n_m", 1e-3, 1e12, "N/m"),
    ("sensor", "position_m", 1e-4, 100.0, "m"),
    ("damping", "stiffness_proportional_s", 0.0, 1.0, "s"),
    ("instrumentation", "accelerometer_v_per_m_s2", 1e-7, 100.0, "V per m/s^2"),
    ("instrumentation", "position_offset_m", -100.0, 100.0, "m"),
]


def _on_the_beam(text: str, key: str) -> str:
    """The rig on a 100 m beam, so that positions up to 100 m lie on it (and a 10 m thickness
    is half its length); with the length itself set, the sensor 1 mm from the clamp and the
    beam 0.1 mm thick, so that both fit the shortest beam."""
    if key == "length_m":
        return (text.replace("position_m = 0.3", "position_m = 0.001")
                .replace("thickness_m = 0.005", "thickness_m = 0.0001"))
    return text.replace("length_m = 1.0", "length_m = 100.0")


@pytest.mark.parametrize(("section", "key", "low", "high", "unit"), RANGES)
def test_every_physical_value_has_a_range_named_in_its_error(section, key, low, high, unit):
    for inside in (low, high):
        text = _with_value(section, key, inside)
        rig = rig_from_toml(_on_the_beam(text, key), source="r.toml")
        assert getattr(getattr(rig, section), key) == inside
    for outside in (low - max(abs(low), 1e-3) * 0.5 - 1e-300, high * 2.0, 1e308, -1e308):
        if low <= outside <= high:
            continue
        text = _with_value(section, key, outside)
        with pytest.raises(RigError) as info:
            rig_from_toml(_on_the_beam(text, key), source="r.toml")
        assert str(info.value) == (f"r.toml: '{section}.{key}' must be between {low:g} and "
                                   f"{high:g} {unit}"
                                   + (', or "rigid"' if "stiffness_n" in key else "")
                                   + f", got {outside!r}"
                                   # a length whose thousandth fits: millimetres?
                                   + (" (millimetres given as metres?)" if unit == "m"
                                      and low <= outside / 1e3 <= high else ""))


def test_stiffnesses_may_be_rigid_and_transducer_scales_of_either_sign():
    rig = rig_from_toml(STEEL_BEAM_TOML + '[clamp]\nrotational_stiffness_n_m_per_rad = "rigid"\n'
                        "[instrumentation]\nposition_m_per_v = -0.05\n", source="r.toml")
    assert rig.clamp.rotational_stiffness_n_m_per_rad == math.inf
    assert rig.instrumentation.position_m_per_v == -0.05
    for scale in (0.0, 1e-12, -2e3):
        with pytest.raises(RigError, match=r"'instrumentation.position_m_per_v' must be between "
                                           r"1e-09 and 1000 m/V in size \(of either sign\)"):
            rig_from_toml(STEEL_BEAM_TOML + f"[instrumentation]\nposition_m_per_v = {scale}\n",
                          source="r.toml")


def test_a_pin_range_lies_within_the_length_range():
    for bad, problem in (([1e-5, 0.5], "must lie between 0.0001 and 100 m"),
                         ([0.5, 0.2], "needs start < stop")):
        with pytest.raises(RigError, match=f"'pin.range_m' {problem}"):
            rig_from_toml(STEEL_BEAM_TOML + f"[pin]\nrange_m = {bad}\n", source="r.toml")


def test_a_deeply_nested_toml_is_one_line_naming_the_file():
    text = STEEL_BEAM_TOML + "junk = " + "[" * 600 + "]" * 600 + "\n"
    with pytest.raises(RigError) as info:
        rig_from_toml(text, source="deep.toml")
    assert str(info.value).startswith("deep.toml: not a rig or settings file: arrays or tables "
                                      "nested too")


@pytest.mark.parametrize(("edit", "message"), [
    (("length_m = 1.0", "length_m = 700"),
     "'beam.length_m' must be between 0.001 and 100 m, got 700 (millimetres given as metres?)"),
    (("position_m = 0.3", "position_m = 680"),
     "'sensor.position_m' must be between 0.0001 and 100 m, got 680 (millimetres given as "
     "metres?)"),
    (("position_m = 0.3", "position_m = 1.5"),
     "'sensor.position_m' = 1.5 is outside the beam (0, 1.0] m"),
    (("position_m = 0.3", "position_m = 40"),
     "'sensor.position_m' = 40.0 is outside the beam (0, 1.0] m (millimetres given as "
     "metres?)"),
])
def test_a_length_in_millimetres_is_named_as_such(edit, message):
    text = STEEL_BEAM_TOML.replace(*edit)
    assert text != STEEL_BEAM_TOML
    with pytest.raises(RigError) as info:
        rig_from_toml(text, source="r.toml")
    assert str(info.value) == f"r.toml: {message}"


def test_a_pin_range_in_millimetres_is_named_as_such():
    for bad, message in (
            ("[100, 400]", "'pin.range_m' must lie between 0.0001 and 100 m, got [100, 400] "
                           "(millimetres given as metres?)"),
            ("[0.1, 5]", "'pin.range_m' = [0.1, 5.0] ends outside the beam (0, 1.0] m"),
            ("[10, 90]", "'pin.range_m' = [10.0, 90.0] ends outside the beam (0, 1.0] m "
                         "(millimetres given as metres?)")):
        with pytest.raises(RigError) as info:
            rig_from_toml(STEEL_BEAM_TOML + f"[pin]\nrange_m = {bad}\n", source="r.toml")
        assert str(info.value) == f"r.toml: {message}"
