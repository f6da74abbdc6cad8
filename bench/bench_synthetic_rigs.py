"""The default chain on simulated recordings of rigs it was not tuned on, at several rates.

For each rig (the built-in dropbear-ds8 and the rig files in bench/rigs/: a 600 x 40 x 8 mm steel
beam with a 50 g tip, an 800 x 50 x 6 mm aluminium one with 100 g, a stiff 400 x 30 x 10 mm steel
one, and a thin 500 x 25 x 3 mm steel one whose roller travels 300 mm, so that mode 2 at home lies
close above mode 1 at the far end), each sample rate and each seed, `highrate simulate`'s random
schedule goes through `highrate.estimate` with the rig's derived settings (no [estimator] or
[conditioning] in the rig files), and the script prints the dwell figures (median and p90 of the
per-dwell median error, settle time, dwells that never settle, position error in dwells), the
tracking figures (RMSE over the recording and while moving, 2-sigma coverage all / in dwells, median
2-sigma half-width in dwells), the share of moving samples the move detector flags, and the chain's
time per sample.

    python bench/bench_synthetic_rigs.py [--rates 2560,5000,25600,51200] [--seeds 0,1]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import highrate

RIGS = ["dropbear-ds8", *sorted(str(p) for p in (Path(__file__).parent / "rigs").glob("*.toml"))]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rates", default="5000,25600")
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--rigs", default=",".join(RIGS))
    args = parser.parse_args()
    print(f"{'rig':28s} {'fs':>6s} seed dwells  med%   p90% settle never pos_mm | rmse_mm "
          "moving cov_all cov_dwell hw_mm | flagged us/sample")
    for name in args.rigs.split(","):
        rig = highrate.load_rig(name)
        for fs in (float(r) for r in args.rates.split(",")):
            for seed in (int(s) for s in args.seeds.split(",")):
                rec = highrate.simulate(rig, "random", fs_hz=fs, seed=seed)
                started = time.perf_counter()
                res = highrate.estimate(rec.acceleration_m_s2, rec.fs_hz, rig,
                                        true_position_m=rec.pin_position_m)
                wall = time.perf_counter() - started
                a, t = res.dwell_accuracy, res.tracking_accuracy
                speed = np.abs(np.gradient(rec.pin_position_m)) * fs
                moving = speed > 0.05
                flagged = float(np.mean(res.motion[moving])) if moving.any() else float("nan")
                label = Path(name).stem
                if a is None:
                    print(f"{label:28s} {fs:6.0f} {seed:4d} no dwells")
                    continue
                print(f"{label:28s} {fs:6.0f} {seed:4d} {len(a.dwells):6d} "
                      f"{100 * a.median_error:5.3f} {100 * a.p90_error:6.3f} "
                      f"{1e3 * a.median_settle_s:6.0f} {a.never_settled:5d} "
                      f"{a.median_position_error_mm:6.2f} | {1e3 * t.rmse_m:7.2f} "
                      f"{1e3 * t.rmse_moving_m:6.2f} {t.coverage:7.3f} {t.coverage_dwell:9.3f} "
                      f"{1e3 * t.half_width_dwell_m:5.2f} | {flagged:7.2f} "
                      f"{1e6 * wall / res.samples:9.2f}", flush=True)


if __name__ == "__main__":
    main()
