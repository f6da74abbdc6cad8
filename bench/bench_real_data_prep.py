"""Measure the dwells of the shipped DROPBEAR trials; score the online chain against them.

For every trial: dwells from PinLoc (offline detector), mean PinLoc volts per dwell and the
first-mode reference frequency from the FFT of the raw `Low G Accel` signal over the dwell. The
table feeds the least-squares calibration of the beam model (PinLoc volts -> metres, clamp).

Run:  python bench/bench_real_data_prep.py [DATA_DIR] [--out CSV] [--chain]
It prints the table, the trial-to-trial repeatability, and writes
highrate/rigs/ds8_dwell_measurements.csv by default. With ``--chain`` it also runs the causal
chain (conditioning defaults -> estimator) with the recommended settings and prints the accuracy
figures of docs/study/2026-12-ds8-chain-study.md.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np
from data_dir import shared_data_dir  # bench/data_dir.py (the script's own folder)

from highrate.evaluation import accuracy, detect_dwells_reference, reference_frequencies_hz
from highrate.io.readers import acceleration_from_volts, read_time_series
from highrate.io.units import G_N

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = shared_data_dir()  # HIGHRATE_SHARED_DATA, else ../shared/data/dropbear-ds8
DEFAULT_OUT = ROOT / "highrate/rigs/ds8_dwell_measurements.csv"
TRIALS = ("steps10_test0", "steps10_test1", "randdwell_set0_test0", "randdwell_set0_test1")
# The rig's first-mode range (home 26.2 Hz, top plateau 42.0 Hz): the band centre is its
# geometric middle, and the nominal model sits there too.
F1_RANGE_HZ = (26.2, 42.0)
NOMINAL_ZETA = 0.005
# Recommended estimator settings: stiffness only, memory 67 ms (two periods of f1).
CHAIN_METHODS = {
    "rls": {"unknown": ["stiffness"], "rls_forgetting": 0.997, "rls_initial_covariance": 1e3},
    "cl-exp": {"unknown": ["stiffness"], "memory_s": 0.067, "cl_gain": 1.0, "learning_rate": [1.0]},
}


def measure(data_dir: Path) -> list[dict[str, object]]:
    """One row per dwell and trial: trial, dwell_index, start_s, stop_s, pinloc_v, frequency_hz."""
    rows: list[dict[str, object]] = []
    for trial in TRIALS:
        ts = read_time_series(data_dir / f"{trial}.txt")
        dwells = detect_dwells_reference(ts.channel("PinLoc"), ts.fs_hz)
        freqs = reference_frequencies_hz(ts.channel("Low G Accel"), dwells)
        for dwell, f in zip(dwells, freqs, strict=True):
            rows.append(
                {
                    "trial": trial,
                    "dwell_index": dwell.index,
                    "start_s": round(dwell.start_s, 4),
                    "stop_s": round(dwell.stop_s, 4),
                    "pinloc_v": round(dwell.level, 5),
                    "frequency_hz": round(float(f), 4),
                }
            )
    return rows


def repeatability(rows: list[dict[str, object]]) -> None:
    """Pair the dwells of test0 and test1 of each kind (same programme) and print the spread.

    Dwells are paired by start time (within 0.3 s) and PinLoc level (within 5 mV): pairing by
    level alone is ambiguous, since two dwells of one trial can sit at the same PinLoc level with
    different frequencies (e.g. randdwell 1.782 V: 28.48 Hz and 28.89 Hz).
    """
    for kind in ("steps10", "randdwell_set0"):
        a = [r for r in rows if r["trial"] == f"{kind}_test0"]
        b = [r for r in rows if r["trial"] == f"{kind}_test1"]
        df = []
        for ra in a:
            rb = min(b, key=lambda r, ra=ra: abs(float(r["start_s"]) - float(ra["start_s"])))
            same_time = abs(float(rb["start_s"]) - float(ra["start_s"])) < 0.3
            same_level = abs(float(rb["pinloc_v"]) - float(ra["pinloc_v"])) < 0.005
            if same_time and same_level:
                df.append(float(rb["frequency_hz"]) - float(ra["frequency_hz"]))
        d = np.abs(np.array(df))
        print(
            f"{kind}: {len(d)} paired dwells, |f(test1) - f(test0)| median {np.median(d):.3f} Hz, "
            f"90th percentile {np.percentile(d, 90):.3f} Hz, max {d.max():.3f} Hz"
        )


def chain(data_dir: Path) -> None:
    """Condition `Low G Accel`, estimate online, print median / p90 / settle / never per trial."""
    import math

    from estimator import EstimatorSettings, estimate
    from estimator.conditioning import ConditioningSettings, condition, unwarp_frequency_hz
    from reduction.model import ReducedModel

    f_c = math.sqrt(F1_RANGE_HZ[0] * F1_RANGE_HZ[1])
    w0 = 2 * math.pi * f_c
    nominal = ReducedModel(k_n_m=w0**2, m_kg=1.0, c_ns_m=2 * NOMINAL_ZETA * w0)
    print(f"chain: f_c = {f_c:.1f} Hz; median / p90 (%) / settle (ms) / never settled")
    for method, keys in CHAIN_METHODS.items():
        settings = EstimatorSettings.from_mapping(keys)
        cells = []
        for trial in TRIALS:
            ts = read_time_series(data_dir / f"{trial}.txt")
            dwells = detect_dwells_reference(ts.channel("PinLoc"), ts.fs_hz)
            refs = reference_frequencies_hz(ts.channel("Low G Accel"), dwells)
            acc = acceleration_from_volts(ts.channel("Low G Accel"), 2.0 / G_N)
            out = condition(acc, ts.fs_hz, ConditioningSettings(), center_hz=f_c)
            result = estimate(out.acceleration, out.velocity, out.displacement,
                              1.0 / ts.fs_hz, settings, nominal, method=method)  # fmt: skip
            f = unwarp_frequency_hz(result.frequency_hz, ts.fs_hz)
            s = accuracy(f, dwells, refs)
            cells.append(
                f"{100 * s.median_error:.2f} / {100 * s.p90_error:.2f} / "
                f"{1e3 * s.median_settle_s:.0f} / {s.never_settled}"
            )
        print(f"{method:8s} " + " | ".join(cells))


def main() -> None:
    """Command line entry."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data_dir", nargs="?", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--chain", action="store_true", help="also score the online chain")
    args = parser.parse_args()
    rows = measure(args.data_dir)
    with open(args.out, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    for r in rows:
        print(
            f"{r['trial']:22s} {r['dwell_index']:3d} {r['start_s']:8.3f} {r['stop_s']:8.3f} "
            f"{r['pinloc_v']:8.4f} V {r['frequency_hz']:8.3f} Hz"
        )
    repeatability(rows)
    print(f"wrote {args.out}")
    if args.chain:
        chain(args.data_dir)


if __name__ == "__main__":
    main()
