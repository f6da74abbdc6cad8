"""Map files and result files that try to make highrate read other files (external raw
storage, external links, virtual datasets), and map files whose numbers are no beam's: each is
refused in one line naming the file and the dataset, and nothing of the other file is read."""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pytest

import highrate
from highrate.cli import main
from highrate.errors import UserError
from maps import MapError, load_map, save_map
from tests.highrate.test_reader_hdf5_safety import HOSTILE, SECRET, _other_file


def _hostile_dataset(f: h5py.File, name: str, case: str, build, target: str) -> None:
    """Dataset `name` of `f` made by the hostile builder of `case` (which makes 'data' in a
    group; an external link is made in place)."""
    if case == "external_link":
        f[name] = h5py.ExternalLink(target, "/x")
        return
    build(target)(f.create_group("tmp"))
    f.move("tmp/data", name)
    del f["tmp"]


@pytest.fixture(scope="module")
def honest_map(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("map") / "map.h5"
    save_map(highrate.load_rig("dropbear-ds8").position_map(), path)
    return path


def _with(honest: Path, path: Path, name: str, build) -> Path:
    """A copy of the honest map file whose dataset `name` is replaced by what `build` makes."""
    path.write_bytes(honest.read_bytes())
    with h5py.File(path, "r+") as f:
        del f[name]
        build(f)
    return path


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_a_map_pointing_at_another_file_is_refused_in_one_line(tmp_path, honest_map, capsys,
                                                               shipped_recording, case) -> None:
    build, words = HOSTILE[case]
    secret = tmp_path / "id_rsa"
    secret.write_bytes(SECRET)
    other = _other_file(tmp_path)
    target = str(secret if case == "external_storage" else other)
    n = len(SECRET) // 8

    def hostile(f: h5py.File) -> None:
        _hostile_dataset(f, "c_ns_m", case, build, target)

    path = _with(honest_map, tmp_path / "hostile_map.h5", "c_ns_m", hostile)
    with h5py.File(path, "r") as f:  # the file is what it claims: h5py itself follows it
        assert f["c_ns_m"][:].tobytes() == SECRET[: n * 8] or case == "external_link"
    with pytest.raises(MapError) as caught:
        load_map(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: /c_ns_m {words} "), message
    assert "\n" not in message and "SECRET" not in message
    recording = str(shipped_recording("steps10_test0"))
    assert main(["estimate", recording, "--map", str(path), "--json"]) == 2
    out = capsys.readouterr()
    assert words in out.out and "SECRET" not in out.out + out.err


@pytest.mark.parametrize(("name", "values", "words"), [
    ("m_kg", -1.0, "'m_kg' must be positive"),
    ("k_n_m", 0.0, "'k_n_m' must be positive"),
    ("c_ns_m", -5.0, "'c_ns_m' must not be negative"),
    ("c_ns_m", np.nan, "defined at two pin positions"),
    ("c_ns_m", 1e30, "damping ratio"),
    ("c_ns_m", b"x", "not numbers"),
])
def test_a_map_whose_numbers_are_no_beams_is_refused(tmp_path, honest_map, name, values,
                                                     words) -> None:
    with h5py.File(honest_map, "r") as f:
        size = f[name].shape[0]

    def build(f: h5py.File) -> None:
        data = np.full(size, values) if not isinstance(values, bytes) else [values] * size
        f.create_dataset(name, data=data)

    path = _with(honest_map, tmp_path / "bad_map.h5", name, build)
    with pytest.raises(MapError, match=words) as caught:
        load_map(path)
    assert str(caught.value).startswith(f"{path}: ")


@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_a_result_file_pointing_at_another_file_is_refused(tmp_path, case) -> None:
    build, words = HOSTILE[case]
    secret = tmp_path / "id_rsa"
    secret.write_bytes(SECRET)
    other = _other_file(tmp_path)
    target = str(secret if case == "external_storage" else other)
    rig = highrate.load_rig("dropbear-ds8")
    t = np.arange(5000) / 5000.0
    path = tmp_path / "result.h5"
    highrate.estimate(np.sin(2 * np.pi * 30.0 * t), 5000.0, rig).save(path)
    with h5py.File(path, "r+") as f:
        _hostile_dataset(f, "stolen", case, build, target)
    with pytest.raises(UserError) as caught:
        highrate.read_result(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: /stolen {words} "), message
    assert "SECRET" not in message
