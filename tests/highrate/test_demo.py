"""`highrate demo`: one command, shipped data, plots and summary in the output folder."""

from __future__ import annotations

import json

from highrate.cli import main


def test_demo_writes_map_plots_results_and_summary(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    names = {p.name for p in out.iterdir()}
    assert {"dropbear-ds8-map.h5", "dropbear-ds8-map.png", "summary.json", "summary.txt"} <= names
    assert {"steps10_test0-default.png", "randdwell_set0_test0-default.h5"} <= names
    assert len(summary["runs"]) == 4 and "CC BY-SA 4.0" in summary["attribution"]
    for run in summary["runs"]:
        acc = run["accuracy"]
        assert acc["dwells"] >= 8
        # a sanity floor, not the targets (those are measured in bench/bench_real_data.py)
        assert acc["median_error"] < 0.05 and acc["median_position_error_mm"] < 15
