"""`highrate modes`: the command-line contract."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from highrate.cli import main
from tests.conftest import STEEL_BEAM_TOML


def test_modes_json_of_builtin_rig(capsys):
    assert main(["modes", "dropbear", "--pin-position", "0.1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["pin_position_m"] == 0.1
    assert len(out["frequencies_hz"]) == 3
    assert out["frequencies_hz"][0] == pytest.approx(21.0, rel=0.02)  # paper Table 1


def test_modes_without_pin_and_count(capsys, tmp_path):
    path = tmp_path / "beam.toml"
    path.write_text(STEEL_BEAM_TOML)
    assert main(["modes", str(path), "--count", "5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["pin_position_m"] is None and len(out["frequencies_hz"]) == 5
    # a bare cantilever: the roots of 1 + cos(bL) cosh(bL) = 0, f = (bL)^2 sqrt(EI / (m L^4))
    # / (2 pi), for the file's 1 m x 50 mm x 5 mm steel beam
    from scipy.optimize import brentq

    roots = [brentq(lambda b: 1.0 + math.cos(b) * math.cosh(b), (n - 0.5) * math.pi - 1.0,
                    (n - 0.5) * math.pi + 1.0) for n in range(1, 6)]
    stiffness = 200e9 * 0.05 * 0.005**3 / 12.0
    scale = math.sqrt(stiffness / (7850 * 0.05 * 0.005 * 1.0**4)) / (2.0 * math.pi)
    expected = [root**2 * scale for root in roots]
    assert out["frequencies_hz"] == pytest.approx(expected, rel=1e-6)


def test_human_table(capsys):
    assert main(["modes", "dropbear"]) == 0
    out = capsys.readouterr().out
    assert "no pin" in out and "frequency_hz" in out


@pytest.mark.parametrize(
    ("toml", "message"),
    [
        (STEEL_BEAM_TOML.replace("width_m = 0.05\n", ""), "missing required key 'beam.width_m'"),
        (STEEL_BEAM_TOML + "[beam2]\n", "unknown key 'beam2'"),
        (STEEL_BEAM_TOML.replace("thickness_m = 0.005", "thickness_m = -0.005"),
         "must be between 1e-05 and 10 m"),
    ],
)
def test_bad_rig_file_exits_2_with_one_line(tmp_path, toml, message):
    path = tmp_path / "bad.toml"
    path.write_text(toml)
    proc = subprocess.run(
        [sys.executable, "-m", "highrate", "modes", str(path)], capture_output=True, text=True
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and str(path) in lines[0]
    assert "Traceback" not in proc.stderr


def test_pin_outside_beam_exits_2(capsys):
    assert main(["modes", "dropbear", "--pin-position", "0.9"]) == 2
    assert "outside the beam" in capsys.readouterr().err


def test_dropbear_matches_paper_table_1_within_2_percent():
    from fem import natural_frequencies_hz
    from highrate.rigs import resolve_rig

    rig = resolve_rig("dropbear")
    for a, f_paper in [(0.05, 17.7), (0.10, 21.0), (0.15, 25.0), (0.20, 31.0)]:
        assert natural_frequencies_hz(rig, a, 1)[0] == pytest.approx(f_paper, rel=0.02)
