"""A long step of the demo says it is still running; a short one says nothing."""

from __future__ import annotations

import time

from highrate.jobs.demo import still_running


def test_a_long_step_says_it_is_still_running_and_a_short_one_is_quiet():
    lines: list[str] = []
    with still_running(lines.append, "trial (default)", every_s=0.05):
        time.sleep(0.18)
    assert len(lines) >= 2
    assert lines[0].startswith("  trial (default): still running (")
    count = len(lines)
    quiet: list[str] = []
    with still_running(quiet.append, "trial", every_s=5.0):
        pass
    assert quiet == []
    time.sleep(0.1)
    assert len(lines) == count  # the beat stops with the block
