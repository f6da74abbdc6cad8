"""The frequency's 1-sigma after a stop against the error over noise seeds, on simulated rigs.

One smooth move (a raised cosine over 0.4 s, from 20 % to 70 % of the rig's travel) and a 2.3 s
dwell, simulated with N seeds of forcing and noise on the same schedule (`highrate simulate`
with a waypoint schedule). At each time after the stop the script prints the RMS of the
frequency error over the seeds, its mean (the part every seed shares), the median reported
1-sigma, their ratio, and the share of the errors within 2 sigma. An honest sigma gives a ratio
near 1 and about 95 % within 2 sigma; see docs/study/2026-12-fit-uncertainty.md.

    python bench/bench_dwell_uncertainty.py [--rig RIG] [--fs 10000] [--seeds 16]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import highrate

MOVE_START_S, MOVE_S, END_S = 0.8, 0.4, 3.5
TIMES_S = (0.05, 0.1, 0.15, 0.2, 0.3, 0.5, 0.8, 1.2, 1.6, 2.0)


def write_schedule(path: Path, rig: highrate.Rig) -> None:
    """The move's waypoints (every 5 ms of the raised cosine) as a schedule CSV."""
    lo, hi = rig.position_map().position_range_m
    a, b = lo + 0.2 * (hi - lo), lo + 0.7 * (hi - lo)
    t = np.linspace(0.0, MOVE_S, 81)
    x = a + (b - a) * (1.0 - np.cos(np.pi * t / MOVE_S)) / 2.0
    rows = ["time_s,position_m", f"0,{a}"]
    rows += [f"{MOVE_START_S + ti:.4f},{xi:.6f}" for ti, xi in zip(t, x, strict=True)]
    rows.append(f"{END_S},{b}")
    path.write_text("\n".join(rows) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rig", default=str(Path(__file__).parent / "rigs"
                                             / "steel-600x40x8-tip50g.toml"))
    parser.add_argument("--fs", type=float, default=10_000.0)
    parser.add_argument("--seeds", type=int, default=16)
    args = parser.parse_args()
    if args.seeds < 2:
        parser.error("--seeds must be at least 2 (the figures are over seeds)")
    rig = highrate.load_rig(args.rig)
    with tempfile.TemporaryDirectory() as folder:
        csv = Path(folder) / "move.csv"
        write_schedule(csv, rig)
        runs = []
        for seed in range(args.seeds):
            rec = highrate.simulate(rig, csv, fs_hz=args.fs, seed=seed)
            res = highrate.estimate(rec.acceleration_m_s2, rec.fs_hz, rig)
            runs.append((res.frequency_hz, res.frequency_std_hz))
    truth = np.asarray(rig.position_map().frequency_at(rec.pin_position_m))
    f = np.array([r[0] for r in runs])
    s = np.array([r[1] for r in runs])
    stop = int(round((MOVE_START_S + MOVE_S) * args.fs))
    print(f"{Path(args.rig).stem}, {args.fs:.0f} S/s, {args.seeds} seeds")
    print(f"{'after stop':>10s} {'RMS error':>10s} {'mean error':>11s} {'median sigma':>13s} "
          f"{'sigma / RMS':>12s} {'within 2 sigma':>15s}")
    for t in TIMES_S:
        i = stop + int(round(t * args.fs))
        err = 100.0 * (f[:, i] - truth[i]) / truth[i]
        sigma = 100.0 * s[:, i] / truth[i]
        rms = float(np.sqrt(np.mean(err**2)))
        mean, median_sigma = float(np.mean(err)), float(np.median(sigma))
        within = 100.0 * float(np.mean(np.abs(err) <= 2.0 * sigma))
        print(f"{t:9.2f}s {rms:9.4f}% {mean:+10.4f}% {median_sigma:12.4f}% "
              f"{median_sigma / rms:12.2f} {within:14.1f}%")


if __name__ == "__main__":
    main()
