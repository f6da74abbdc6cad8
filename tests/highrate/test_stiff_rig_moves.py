"""A stiff beam's moves, whose detector band lies far above its modes, on simulated recordings.

On a 400 x 30 x 10 mm steel beam at 25.6 kS/s the move detector looks above 2 f2_max = 1.8
kHz, where the rolling contact's noise through the beam's modes has fallen by some 70 dB. The
carriage's own noise at the sensor (`highrate.simulation.excitation`, at the level of the real
DROPBEAR recordings in 1.4-2 kHz) is what it sees there.
"""

from __future__ import annotations

import numpy as np
import pytest

import highrate
from highrate.evaluation.tracking import dwell_mask
from tests.conftest import REPO

RIG = REPO / "bench" / "rigs" / "steel-400x30x10.toml"


@pytest.fixture(scope="module")
def stiff_rig():
    return highrate.load_rig(str(RIG))


@pytest.mark.parametrize("seed", [0, 1])
def test_a_stiff_beam_s_moves_are_flagged_and_its_band_covers_the_roller(stiff_rig, seed):
    # 6 s of random dwells: 62-66 % of the moving samples flagged (the rest are the slow ends
    # of the moves), 96-97 % of all samples within 2 sigma. Without the carriage's noise 0.4 %
    # are flagged, the estimate lags through every move (RMSE 17-22 mm against 5.6-5.9 mm) and
    # the band covers 75-77 %.
    rec = highrate.simulate(stiff_rig, "random", duration_s=6.0, fs_hz=25_600.0, seed=seed)
    res = highrate.estimate(rec.acceleration_m_s2, rec.fs_hz, stiff_rig,
                            true_position_m=rec.pin_position_m)
    moving = ~dwell_mask(res.samples, res.dwells)
    assert np.mean(res.motion[moving]) > 0.5
    assert 0.85 <= res.tracking_accuracy.coverage <= 0.99
    assert res.tracking_accuracy.rmse_m < 0.01
