"""`highrate demo`: one command, shipped data, plots and summary; and the real-data figures."""

from __future__ import annotations

import json

import pytest

from highrate.cli import main

#: Every test here reads one full `highrate demo` run (map, four estimates, plots, summary).
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "demo"
    assert main(["demo", "--out", str(out), "--json"]) == 0
    return out


def _summary(demo):
    return json.loads((demo / "summary.json").read_text())


def test_demo_writes_map_plots_results_and_summary(demo):
    summary = _summary(demo)
    names = {p.name for p in demo.iterdir()}
    assert {"dropbear-ds8-map.h5", "dropbear-ds8-map.png", "summary.json", "summary.txt"} <= names
    assert {"steps10_test0-default.png", "randdwell_set0_test0-default.h5"} <= names
    assert len(summary["runs"]) == 4 and "CC BY-SA 4.0" in summary["attribution"]
    assert summary["wall_s"] < 60.0  # the demo's budget (compile time included on a cold cache)


def _figures(demo, recording, method):
    runs = [r for r in _summary(demo)["runs"] if r["recording"] == recording]
    return next(r["accuracy"] for r in runs if (r["method"] == "rls") == (method == "rls"))


def test_steps_trial_meets_every_target(demo):
    acc = _figures(demo, "steps10_test0", "default")
    assert acc["median_error"] <= 0.002 and acc["p90_error"] <= 0.010
    assert acc["median_settle_s"] <= 0.150 and acc["never_settled"] <= 1
    assert acc["median_position_error_mm"] < 1.0


def test_random_dwell_trial_stays_near_its_measured_figures(demo):
    # docs/validation.md gives this trial's figures. With 8 dwells the p90 is 0.3 of the way
    # from the 7th to the worst, the near-home dwell at 7.93 s, where a roller-coupled
    # component about 2 Hz below mode 1 dominates the first 0.2 s. The guard leaves room for
    # the one dwell that moves the median.
    acc = _figures(demo, "randdwell_set0_test0", "default")
    assert acc["p90_error"] <= 0.022 and acc["median_settle_s"] <= 0.150
    assert acc["median_error"] <= 0.0035 and acc["never_settled"] <= 1
    assert acc["median_position_error_mm"] < 2.0


@pytest.mark.parametrize("recording", ["steps10_test0", "randdwell_set0_test0"])
def test_default_method_at_least_as_good_as_rls(demo, recording):
    cl, rls = _figures(demo, recording, "default"), _figures(demo, recording, "rls")
    assert cl["median_error"] <= rls["median_error"] + 5e-5  # 0.005 percentage points
    assert cl["p90_error"] <= rls["p90_error"] + 5e-5
    assert cl["median_settle_s"] <= rls["median_settle_s"] + 0.005
    assert cl["never_settled"] <= rls["never_settled"]
