"""`highrate batch` inputs: files, folders and globs -> recordings, stems, skipped files."""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest

from highrate.errors import UserError
from highrate.io.timeseries import write_time_series
from highrate.jobs.batch_inputs import (
    Recording,
    check_unique_stems,
    find_recordings,
    probe_recording,
    result_stem,
)

CSV_RECORDING = "time,acceleration [m/s^2]\n0,0.1\n0.0002,0.2\n0.0004,0.15\n"


@pytest.fixture
def tree(tmp_path):
    """A data folder as users have them: recordings beside notes, sub-folders, hidden ones."""
    data = tmp_path / "data"
    (data / "day2").mkdir(parents=True)
    (data / ".cache").mkdir()
    (data / "a.csv").write_text(CSV_RECORDING)
    write_time_series(data / "b.h5", {"acceleration": np.zeros(50)}, 5000.0)
    (data / "day2" / "c.csv").write_text(CSV_RECORDING)
    (data / ".cache" / "hidden.csv").write_text(CSV_RECORDING)
    (data / ".notes.csv").write_text(CSV_RECORDING)
    (data / "README.md").write_text("# Trials\n\nRecorded on the rig, 2023.\n")
    (data / "LICENSE").write_text("Attribution-ShareAlike 4.0 International\n\nTerms, ...\n")
    (data / "settings.csv").write_text("Precision Filters,CSV Save File\nNote: channel gains\n")
    (data / "photo.png").write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 8)
    with h5py.File(data / "old_result.h5", "w") as h5:  # a result file, not a recording
        h5["frequency_hz"] = np.zeros(3)
        h5.attrs["schema_version"] = 2
    return data


def names(found):
    return [os.path.basename(r.path) for r in found.recordings]


def test_a_folder_gives_its_recordings_and_skips_the_rest_with_a_reason(tree):
    found = find_recordings([str(tree)])
    assert names(found) == ["a.csv", "b.h5", "c.csv"]  # sorted, sub-folders after files
    skipped = {os.path.basename(s.path): s.reason for s in found.skipped}
    assert set(skipped) == {"README.md", "LICENSE", "settings.csv", "photo.png",
                            "old_result.h5"}
    assert "not a recording" in skipped["README.md"]
    assert "binary" in skipped["photo.png"]
    assert "result file" in skipped["old_result.h5"]


def test_a_file_named_explicitly_is_a_recording_even_when_it_is_not_one(tree):
    found = find_recordings([str(tree / "README.md"), str(tree / ".notes.csv")])
    assert names(found) == ["README.md", ".notes.csv"]
    assert found.skipped == ()


def test_globs_are_expanded_by_the_program_and_probed(tree):
    found = find_recordings([str(tree / "*.csv"), str(tree / "**" / "c.csv")])
    assert names(found) == ["a.csv", "c.csv"]  # settings.csv skipped, hidden never matched
    assert [os.path.basename(s.path) for s in found.skipped] == ["settings.csv"]


def test_a_recording_named_twice_runs_once(tree):
    found = find_recordings([str(tree / "a.csv"), str(tree), str(tree / "a.csv")])
    assert names(found) == ["a.csv", "b.h5", "c.csv"]


def test_the_output_folder_is_never_searched(tree):
    out = tree / "results"
    out.mkdir()
    (out / "z.csv").write_text(CSV_RECORDING)
    assert "z.csv" not in names(find_recordings([str(tree)], exclude=out))
    assert "z.csv" in names(find_recordings([str(tree)]))


def test_data_that_is_the_output_folder_says_so(tree):
    out = tree / "results"
    out.mkdir()
    (out / "z.csv").write_text(CSV_RECORDING)
    for data in (out, out / "."):
        with pytest.raises(UserError, match="is the output folder, which is never searched "
                           "for recordings"):
            find_recordings([str(data)], exclude=out)


@pytest.mark.parametrize(("argument", "message"), [
    ("missing.txt", "DATA missing.txt: no such file or folder"),
    ("nothing-*.txt", "the pattern matches no file"),
])
def test_data_that_names_nothing_is_an_error(tmp_path, monkeypatch, argument, message):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(UserError, match=message):
        find_recordings([argument])


def test_a_folder_without_recordings_is_an_error_that_counts_the_skipped(tmp_path):
    (tmp_path / "README.md").write_text("# nothing here\n\ntext\n")
    with pytest.raises(UserError, match=r"no recording in .*1 files skipped"):
        find_recordings([str(tmp_path)])


@pytest.mark.parametrize(("name", "stem"), [
    ("a.txt.gz", "a"), ("steps10_test0.txt", "steps10_test0"), ("b.h5", "b"), ("c.CSV.GZ", "c"),
    ("run.2024-05-01.csv", "run.2024-05-01"), ("NOTES", "NOTES"), ("dir/x.csv", "x"),
])
def test_result_stem(name, stem):
    assert result_stem(name) == stem


def test_two_recordings_with_one_stem_are_refused_naming_both():
    recordings = [Recording("day1/a.txt", "a"), Recording("b.csv", "b"),
                  Recording("day2/A.csv", "A")]
    with pytest.raises(UserError, match=r"A\.h5: day1/a\.txt and day2/A\.csv"):
        check_unique_stems(recordings)
    check_unique_stems(recordings[:2])


def test_a_temporary_output_and_an_empty_file_are_no_recordings(tmp_path):
    partial = tmp_path / "a.h5.highrate-partial-host-1-abcd"
    partial.write_text(CSV_RECORDING)
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    assert "temporary" in probe_recording(partial)
    assert probe_recording(empty) is not None
    (tmp_path / "ok.csv").write_text(CSV_RECORDING)
    assert probe_recording(tmp_path / "ok.csv") is None


def test_a_tab_separated_export_is_a_recording_and_prose_in_tabs_is_not(tmp_path):
    (tmp_path / "t.tsv").write_text(CSV_RECORDING.replace(",", "\t"))
    assert probe_recording(tmp_path / "t.tsv") is None
    (tmp_path / "notes.tsv").write_text("name\tvalue\nbeam\tsteel\n")
    assert "not a recording" in probe_recording(tmp_path / "notes.tsv")


def test_a_cut_short_hdf5_file_is_a_recording_that_fails_not_one_skipped(tree):
    good = (tree / "b.h5").read_bytes()
    (tree / "cut.h5").write_bytes(good[: len(good) // 2])  # a copy that stopped half way
    found = find_recordings([str(tree)])
    assert "cut.h5" in names(found)
    assert "cut.h5" not in {os.path.basename(s.path) for s in found.skipped}


def test_a_link_to_a_folder_is_named_as_skipped_and_a_pattern_keeps_the_shortest_spelling(tree):
    (tree / "day2" / "up").symlink_to("..", target_is_directory=True)  # a loop, as users make
    found = find_recordings([str(tree)])
    assert names(found) == ["a.csv", "b.h5", "c.csv"]
    skipped = {os.path.relpath(s.path, tree): s.reason for s in found.skipped}
    assert skipped[os.path.join("day2", "up")].startswith("a link to a folder, not followed")
    through = find_recordings([str(tree / "**" / "c.csv")])
    assert [r.path for r in through.recordings] == [str(tree / "day2" / "c.csv")]


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="needs POSIX permissions that bind the user running the tests")
def test_a_folder_that_cannot_be_read_is_named_as_skipped(tree):
    locked = tree / "locked"
    locked.mkdir()
    (locked / "d.csv").write_text(CSV_RECORDING)
    locked.chmod(0)
    try:
        found = find_recordings([str(tree)])
    finally:
        locked.chmod(0o755)
    skipped = {os.path.basename(s.path): s.reason for s in found.skipped}
    assert skipped["locked"].startswith("a folder that cannot be read")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no named pipes here")
def test_a_named_pipe_in_a_folder_is_skipped_not_read(tree):
    os.mkfifo(tree / "live.csv")  # reading it would wait for a writer for ever
    for found in (find_recordings([str(tree)]), find_recordings([str(tree / "*.csv")])):
        assert "live.csv" not in names(found)
        skipped = {os.path.basename(s.path): s.reason for s in found.skipped}
        assert skipped["live.csv"].startswith("not a regular file (a named pipe")
