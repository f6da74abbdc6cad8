"""The frequency's uncertainty in a settled dwell against the scatter over noise seeds.

One smooth move (a raised cosine over 0.4 s, from 20 % to 70 % of the travel) and a 2.3 s
dwell, simulated with 16 seeds of forcing and noise on the same schedule. From 0.8 s after the
stop (the move flag has dropped and the memory has grown to several periods) the reported
1-sigma (`estimator.kernels._fit_statistics`, `estimator.tracking`) is checked at twelve times
against the error over the seeds: an honest 2-sigma band holds about 95 % of the errors.
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import highrate
from tests.conftest import REPO

# the move `bench/bench_dwell_uncertainty.py` prints sigma and the error on, by time after the stop
_spec = importlib.util.spec_from_file_location(
    "bench_dwell_uncertainty", REPO / "bench" / "bench_dwell_uncertainty.py")
BENCH = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(BENCH)
SEEDS = 16
#: Times after the stop the errors are read at (s).
TIMES_S = np.linspace(0.8, 2.2, 12)


STEEL = str(REPO / "bench" / "rigs" / "steel-600x40x8-tip50g.toml")


@pytest.mark.slow
@pytest.mark.parametrize("rig_name, fs_hz", [
    (STEEL, 10_000.0), (STEEL, 25_600.0), ("dropbear-ds8", 5_000.0),
], ids=["steel-600mm-10k", "steel-600mm-25.6k", "dropbear-ds8-5k"])
def test_sigma_in_a_settled_dwell_matches_the_scatter_over_seeds(tmp_path, rig_name, fs_hz):
    # Measured: the band holds 95.3 % and 94.3 % of the 192 errors on the steel rig (10 and
    # 25.6 kS/s) and 94.8 % on the simulated DROPBEAR. With rho held at the band's kappa (the
    # residual taken as spread evenly over the band) sigma is 1.8-2.7 times as large and the band
    # holds all of them.
    rig = highrate.load_rig(rig_name)
    csv = tmp_path / "move.csv"
    BENCH.write_schedule(csv, rig)
    estimates, sigmas = [], []
    for seed in range(SEEDS):
        rec = highrate.simulate(rig, csv, fs_hz=fs_hz, seed=seed)
        res = highrate.estimate(rec.acceleration_m_s2, rec.fs_hz, rig)
        estimates.append(res.frequency_hz)
        sigmas.append(res.frequency_std_hz)
    truth = np.asarray(rig.position_map().frequency_at(rec.pin_position_m))
    f, s = np.array(estimates), np.array(sigmas)
    stop = int(round((BENCH.MOVE_START_S + BENCH.MOVE_S) * fs_hz))
    at = (stop + np.round(TIMES_S * fs_hz)).astype(int)
    within = np.abs(f[:, at] - truth[at]) <= 2.0 * s[:, at]
    assert 0.85 <= np.mean(within) <= 0.99, np.mean(within)
