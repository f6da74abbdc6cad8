"""Bad input anywhere on the command line: one line naming the problem, exit code 2."""

from __future__ import annotations

import os
import stat

import pytest

from highrate.cli import main
from tests.conftest import STEEL_BEAM_TOML


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    return err[0]


def test_folder_given_as_data_or_config(tmp_path, capsys):
    assert main(["estimate", str(tmp_path), "--rig", "dropbear-ds8"]) == 2
    assert "folder" in _one_line_error(capsys)
    data = tmp_path / "x.csv"
    data.write_text("time,acceleration\n0,0\n0.001,1\n0.002,0\n")
    assert main(["estimate", str(data), "--rig", "dropbear-ds8", "--config", str(tmp_path)]) == 2
    assert "folder" in _one_line_error(capsys)


def test_settings_section_that_is_not_a_table(tmp_path, capsys):
    data = tmp_path / "x.csv"
    data.write_text("time,acceleration\n0,0\n0.001,1\n0.002,0\n")
    config = tmp_path / "est.toml"
    config.write_text("estimator = 3\n")
    assert main(["estimate", str(data), "--rig", "dropbear-ds8", "--config", str(config)]) == 2
    assert "[estimator] must be a table" in _one_line_error(capsys)


def test_output_folder_missing_fails_before_the_work(tmp_path, capsys):
    assert main(["map", "dropbear", "--out", str(tmp_path / "no" / "m.h5")]) == 2
    assert "does not exist" in _one_line_error(capsys)
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    assert main(["demo", "--out", str(blocker)]) == 2
    assert "not a folder" in _one_line_error(capsys)


def test_too_fine_a_mesh_is_refused(tmp_path, capsys):
    rig = tmp_path / "fine.toml"
    rig.write_text(STEEL_BEAM_TOML.replace("elements = 100", "elements = 20000"))
    assert main(["modes", str(rig)]) == 2
    assert "'mesh.elements' must be <= 1000" in _one_line_error(capsys)
    assert main(["modes", "dropbear", "--elements", "5000"]) == 2
    assert "element count must be <= 1000" in _one_line_error(capsys)


def test_written_files_have_normal_permissions(tmp_path, capsys):
    old = os.umask(0o022)
    try:
        out = tmp_path / "m.h5"
        assert main(["map", "dropbear", "--out", str(out), "--count", "11"]) == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o644


@pytest.mark.parametrize("count", ["-3", "1"])
def test_bad_map_count(tmp_path, capsys, count):
    assert main(["map", "dropbear", "--out", str(tmp_path / "m.h5"), "--count", count]) == 2
    assert "count" in _one_line_error(capsys)
