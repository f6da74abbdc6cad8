"""`highrate map` and `highrate calibrate`: from a rig file to MAP.h5 and a plot, and back."""

from __future__ import annotations

import json

import pytest

from fem import load_rig_file
from highrate.cli import main
from maps import load_map


def test_map_writes_file_and_plot(tmp_path, capsys):
    out, png = tmp_path / "m.h5", tmp_path / "m.png"
    assert (
        main(
            [
                "map",
                "dropbear",
                "--out",
                str(out),
                "--count",
                "31",
                "--plot",
                str(png),
                "--start",
                "0.05",
                "--stop",
                "0.2",
                "--json",
            ]
        )
        == 0
    )
    info = json.loads(capsys.readouterr().out)
    assert info["count"] == 31 and png.stat().st_size > 10_000
    m = load_map(out)
    assert m.frequency_hz[0] == pytest.approx(17.7, rel=0.02)


def test_map_over_non_invertible_range_exits_2(tmp_path, capsys):
    assert (
        main(
            [
                "map",
                "dropbear",
                "--out",
                str(tmp_path / "m.h5"),
                "--start",
                "0.05",
                "--stop",
                "0.505",
            ]
        )
        == 2
    )
    assert "not monotone" in capsys.readouterr().err
    assert not (tmp_path / "m.h5").exists()


def test_calibrate_writes_a_loadable_rig(tmp_path, capsys):
    csv = tmp_path / "table1.csv"
    csv.write_text("position_m,frequency_hz\n0.05,17.7\n0.10,21.0\n0.15,25.0\n0.20,31.0\n")
    out = tmp_path / "new.toml"
    assert (
        main(
            [
                "calibrate",
                "dropbear",
                "--measurements",
                str(csv),
                "--fit",
                "thickness,tip_mass",
                "--out",
                str(out),
                "--json",
            ]
        )
        == 0
    )
    info = json.loads(capsys.readouterr().out)
    assert info["rms_percent"] < 0.5
    rig = load_rig_file(out)
    assert rig.beam.thickness_m == pytest.approx(info["parameters"]["thickness"])
    assert "rms residual" in out.read_text()
