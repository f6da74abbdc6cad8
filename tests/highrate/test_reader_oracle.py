"""Differential test: `read_time_series` reads every case of `reader_cases` to exactly the arrays
(every bit), rate, start time and units in ``reader_oracle.json`` (the reference: a frozen
reading of each file whole, its bytes read first and then parsed), or fails with exactly the line
there; so do the shipped recordings; and so does every case read in pieces of a few bytes."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

import highrate.io.readers.byte_stream as byte_stream
import highrate.io.readers.line_stream as line_stream
import highrate.io.readers.text_parse as text_parse
from highrate.io.readers import read_time_series
from tests.highrate import reader_cases

ORACLE = json.loads(reader_cases.ORACLE.read_text())


def _mismatches(results: dict[str, dict], keys) -> list[str]:
    return [f"{key}: expected {ORACLE[key]}, got {results[key]}" for key in keys
            if results[key] != ORACLE[key]]


def test_every_case_reads_as_the_oracle_says(tmp_path: Path) -> None:
    results = reader_cases.all_outcomes(read_time_series, tmp_path)
    cases = [key for key in ORACLE if "/" not in key]
    assert sorted(results) == sorted(cases)
    assert len(cases) > 300 and sum("error" not in ORACLE[k] for k in cases) > 80
    assert _mismatches(results, cases) == []


def test_the_recordings_read_as_the_oracle_says() -> None:
    found = reader_cases.recordings()
    assert {"shipped/steps10_test0.txt.gz", "shipped/randdwell_set0_test0.txt.gz"} <= set(found)
    results = {key: reader_cases.outcome(read_time_series, path, None)
               for key, path in found.items()}
    assert _mismatches(results, results) == []


def _line(message: str) -> int:
    return int(re.search(r"line (\d+)", message).group(1))


@pytest.mark.parametrize(("read_chunk", "check_chunk", "cr_cut"), [(3, 5, 16), (61, 333, 100)])
def test_every_case_reads_alike_in_small_pieces(tmp_path: Path, monkeypatch, read_chunk,
                                                check_chunk, cr_cut) -> None:
    # files read a few bytes at a time, parsed in pieces of a few bytes, CR-ended lines cut
    # after a few bytes: the same arrays and the same messages, but for one difference
    # reading in blocks makes: a time column off its grid in an earlier block is named before
    # a bad line in a later one (the reference reads the file whole and parses every line first)
    monkeypatch.setattr(byte_stream, "READ_CHUNK", read_chunk)
    monkeypatch.setattr(text_parse, "_CHECK_CHUNK", check_chunk)
    monkeypatch.setattr(line_stream, "CR_CUT_BYTES", cr_cut)
    results = reader_cases.all_outcomes(read_time_series, tmp_path)
    earlier = []
    for key, got in results.items():
        if got == ORACLE[key]:
            continue
        old, new = ORACLE[key].get("error", ""), got.get("error", "")
        assert "is not uniformly sampled" in new and _line(new) < _line(old), (key, old, new)
        earlier.append(key)
    assert len(earlier) <= 3, earlier
