"""`highrate paper`: reproduces the paper's Section 4 and writes Figs. 5 and 8."""

from __future__ import annotations

import json

from highrate.cli import main


def test_paper_json_and_figures(capsys, tmp_path):
    assert main(["paper", "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    rows = out["convergence"]
    assert [r["paper_ms"] for r in rows] == [59.0, 65.0, 85.0, 138.0, 82.0, 60.0, 129.0]
    first = rows[0]["converged_ms"]
    assert first["cl-svmax"] <= 80.0 and first["no-cl"] is None
    forget = [r["converged_ms"]["cl-forget"] for r in rows[1:]]
    assert all(t is not None and t <= 150.0 for t in forget)
    assert [r["converged_ms"]["cl-svmax"] for r in rows[5:]] == [None, None]
    for path in out["figures"].values():
        data = open(path, "rb").read()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 50_000


def test_paper_text_summary(capsys, tmp_path):
    assert main(["paper", "--out", str(tmp_path / "figs")]) == 0
    text = capsys.readouterr().out
    assert "paper" in text and "never" in text and "figure-8.png" in text
    # cl-reset has re-converged before segment 3's impulse: its 0 carries the footnote
    assert " 0* " in text and "* 0 ms: theta was already within 5 %" in text


def test_paper_out_must_be_a_directory(capsys, tmp_path):
    path = tmp_path / "file.png"
    path.write_text("x")
    assert main(["paper", "--out", str(path)]) == 2
    assert "not a directory" in capsys.readouterr().err
