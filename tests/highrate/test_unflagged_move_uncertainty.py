"""The position's uncertainty while the roller moves and no flag says so.

A steel beam's simulated recordings, run with a move detector made deaf (100 dB): only the
estimator's change test sees the moves, so the fit's long memory lags the roller. The output
stage counts the lag its own trajectory shows: the change over the lag, less the fit's scatter
in quadrature (`estimator.tracking`).
"""

from __future__ import annotations

import numpy as np
import pytest

import highrate
from highrate.evaluation.tracking import dwell_mask
from tests.conftest import REPO

RIG = REPO / "bench" / "rigs" / "steel-600x40x8-tip50g.toml"
#: A move detector made deaf: 100 dB above its quiet level
DEAF = "\n[conditioning.motion]\nthreshold = 1e5\n"


@pytest.fixture(scope="module")
def deaf_rig(tmp_path_factory):
    path = tmp_path_factory.mktemp("deaf") / "steel.toml"
    path.write_text(RIG.read_text() + DEAF)
    return highrate.load_rig(str(path))


def _moving_coverage(rig, fs_hz: float, seed: int) -> float:
    """Share of the moving samples whose position error lies within 2 sigma."""
    rec = highrate.simulate(rig, "random", fs_hz=fs_hz, seed=seed, duration_s=6.0)
    res = highrate.estimate(rec.acceleration_m_s2, rec.fs_hz, rig,
                            true_position_m=rec.pin_position_m)
    moving = ~dwell_mask(res.samples, res.dwells)
    within = np.abs(res.position_m - rec.pin_position_m) <= 2.0 * res.position_std_m
    return float(np.mean(within[moving]))


def test_the_band_covers_the_lag_of_a_move_no_flag_saw(deaf_rig):
    # Three recordings (10 and 25.6 kS/s, three seeds). The band covers 65-66 % of the moving
    # samples (the first part of each move stays uncovered: no causal estimate knows yet that
    # the roller has left). With the scatter taken off the change linearly (a change of
    # 2-3.3 sigma then gets a band narrower than itself) it covers 53-58 %.
    shares = [_moving_coverage(deaf_rig, fs, seed)
              for fs, seed in ((10_000.0, 0), (10_000.0, 1), (25_600.0, 2))]
    assert np.mean(shares) > 0.62, shares
