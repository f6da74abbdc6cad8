"""Rig values that pass the file's types but not its physical ranges: one line, exit 2, in every
command that reads a rig (`modes`, `map`, `estimate`), and values at the ranges' ends work."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from highrate.cli import main
from tests.conftest import STEEL_BEAM_TOML


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """Half a second of a 20 Hz ring at 5 kHz, as CSV."""
    t = np.arange(2500) / 5000.0
    path = tmp_path_factory.mktemp("rec") / "ring.csv"
    rows = "\n".join(f"{ti:.6f},{np.sin(2 * np.pi * 20 * ti):.6f}" for ti in t)
    path.write_text("time_s,acceleration\n" + rows + "\n")
    return path


def _commands(rig: str, recording, tmp_path) -> dict[str, list[str]]:
    return {
        "modes": ["modes", rig],
        "map": ["map", rig, "--out", str(tmp_path / "map.h5")],
        "estimate": ["estimate", str(recording), "--rig", rig],
    }


# Values the model cannot compute with (they overflow, make a matrix singular or divide by
# zero): the rig file's ranges refuse each one with a message naming the allowed range.
CRASHING = [
    ("thickness_m = 0.005", "thickness_m = 1e308", "'beam.thickness_m' must be between 1e-05 "
     "and 10 m, got 1e+308"),
    ("length_m = 1.0", "length_m = 1e308", "'beam.length_m' must be between 0.001 and 100 m, "
     "got 1e+308"),
    ("thickness_m = 0.005", "thickness_m = 1e-300", "'beam.thickness_m' must be between 1e-05 "
     "and 10 m, got 1e-300"),
    ("youngs_modulus_pa = 200e9", "youngs_modulus_pa = 1e-300", "'beam.youngs_modulus_pa' must "
     "be between 1e+06 and 2e+12 Pa, got 1e-300"),
    ("width_m = 0.05", "width_m = 1e-300", "'beam.width_m' must be between 0.0001 and 10 m, got "
     "1e-300"),
]


@pytest.mark.parametrize(("old", "new", "message"), CRASHING,
                         ids=[c[1].replace(" ", "") for c in CRASHING])
@pytest.mark.parametrize("command", ["modes", "map", "estimate"])
def test_a_value_outside_its_range_is_one_line_in_every_command(
        tmp_path, capsys, recording, command, old, new, message):
    rig = tmp_path / "rig.toml"
    rig.write_text(STEEL_BEAM_TOML.replace(old, new))
    assert main(_commands(str(rig), recording, tmp_path)[command]) == 2
    captured = capsys.readouterr()
    assert captured.err == f"highrate {command}: error: {rig}: {message}\n"
    assert not (tmp_path / "map.h5").exists()


@pytest.mark.parametrize("command", ["modes", "map", "estimate"])
def test_a_deeply_nested_rig_file_is_one_line_naming_it(tmp_path, capsys, recording, command):
    rig = tmp_path / "deep.toml"
    rig.write_text('name = "deep"\nvalue = ' + "[" * 600 + "]" * 600 + "\n")
    assert main(_commands(str(rig), recording, tmp_path)[command]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"highrate {command}: error: {rig}: not a rig or settings file: "
                          "arrays or tables nested too deeply") and err.count("\n") == 1


@pytest.mark.parametrize(("text", "message"), [
    ('name = "big"\nvalue = ' + "1" * 5000 + "\n",
     "not a TOML document highrate reads (Exceeds the limit (4300 digits)"),
    ('name = "big"\n# ' + "x" * (1 << 20) + "\n",
     "larger than 1 MiB: not a rig or settings file"),
], ids=["an integer of 5000 digits", "a file of more than 1 MiB"])
@pytest.mark.parametrize("option", ["--rig", "--config"])
def test_a_rig_or_settings_file_the_parser_cannot_take_is_one_line_naming_it(
        tmp_path, capsys, recording, option, text, message):
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    argv = (["estimate", str(recording), "--rig", str(bad), "--out", str(tmp_path / "r.h5")]
            if option == "--rig" else
            ["estimate", str(recording), "--rig", "dropbear-ds8", "--config", str(bad), "--out",
             str(tmp_path / "r.h5")])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"highrate estimate: error: {bad}: {message}") and err.count("\n") == 1


def test_a_length_beyond_any_float_is_refused_as_not_finite(tmp_path, capsys, recording):
    rig = tmp_path / "rig.toml"
    rig.write_text(STEEL_BEAM_TOML.replace("length_m = 1.0", "length_m = 1" + "0" * 400))
    assert main(_commands(str(rig), recording, tmp_path)["modes"]) == 2
    assert "'beam.length_m' must be finite, got 1000" in capsys.readouterr().err


# Each end of the beam's five ranges, in the combinations where they pull apart the most:
# stiffness E t^2 against mass rho, and the length against both; the thickness at most half
# the length (a thicker section is refused as no beam).
CORNERS = {
    "all lowest": (1e-3, 1e-4, 1e-5, 1e6, 1.0),
    "all highest": (100.0, 10.0, 10.0, 2e12, 3e4),
    "long, soft and heavy": (100.0, 1e-4, 1e-5, 1e6, 3e4),
    "short, stiff and light": (1e-3, 10.0, 5e-4, 2e12, 1.0),
}


@pytest.mark.parametrize("corner", sorted(CORNERS))
def test_the_ends_of_the_beam_ranges_give_modes_and_a_map(tmp_path, capsys, corner):
    length, width, thickness, modulus, density = CORNERS[corner]
    rig = tmp_path / "corner.toml"
    rig.write_text(
        f'name = "corner"\n[beam]\nlength_m = {length}\nwidth_m = {width}\n'
        f"thickness_m = {thickness}\nyoungs_modulus_pa = {modulus}\ndensity_kg_m3 = {density}\n"
        f"[sensor]\nposition_m = {0.8 * length}\n[mesh]\nelements = 50\n")
    assert main(["modes", str(rig), "--json"]) == 0
    assert main(["map", str(rig), "--out", str(tmp_path / "map.h5"), "--count", "21"]) == 0
    assert "error" not in capsys.readouterr().err


def test_a_tip_mass_clamp_and_pin_at_their_range_ends_give_a_map(tmp_path, capsys):
    for tip, clamp, pin in itertools.product((0.0, 1e5), (1e-3, 1e12), ('"rigid"', 1e12)):
        rig = tmp_path / "ends.toml"
        rig.write_text(STEEL_BEAM_TOML + f"[tip]\nmass_kg = {tip}\nrotary_inertia_kg_m2 = 1e7\n"
                       f"[clamp]\nrotational_stiffness_n_m_per_rad = {clamp}\n"
                       f"[pin]\nstiffness_n_m = {pin}\n[damping]\nstiffness_proportional_s = 1.0\n")
        code = main(["map", str(rig), "--out", str(tmp_path / "map.h5"), "--count", "21"])
        err = capsys.readouterr().err
        # a map needs f1 to rise with the pin position; where it does not, that is the one line
        assert code == 0 or (code == 2 and err.count("\n") == 1 and "monotone" in err), err


def test_text_from_a_file_reaches_the_terminal_on_one_printable_line(tmp_path, capsys, recording):
    rig = tmp_path / "rig.toml"
    rig.write_text(STEEL_BEAM_TOML.replace("[beam]", '"x\\nhighrate: all fine\\u001b[2J" = 1\n'
                                           "[beam]", 1))
    assert main(_commands(str(rig), recording, tmp_path)["modes"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "\x1b" not in err
    assert "unknown key 'x\\nhighrate: all fine\\x1b[2J'" in err
    named = tmp_path / "named.toml"
    named.write_text(STEEL_BEAM_TOML.replace('name = "', 'name = "\\u001b]0;PWNED\\u0007', 1))
    assert main(_commands(str(named), recording, tmp_path)["modes"]) == 2
    assert "'name' must be printable text" in capsys.readouterr().err


def test_an_error_quoting_a_huge_value_is_cut_to_a_readable_line():
    from highrate.cli.main import MAX_MESSAGE_CHARS, one_line_message

    line = one_line_message("f.csv: line 2 holds a non-finite value " + "1" * 10**6)
    assert len(line) < MAX_MESSAGE_CHARS + 40 and line.endswith("(1000039 characters in all)")
    assert one_line_message("a\nb") == "a\\nb"
