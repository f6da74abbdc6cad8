"""Peak memory and wall time of `highrate estimate` on a long recording, per sample.

Builds a long DROPBEAR text file by repeating the shipped 10steps trial (``--repeats`` times,
the time column continued, as LabVIEW prints it), then runs ``highrate estimate FILE --rig
dropbear-ds8 --out R.h5 --plot P.png`` in a fresh process per run and reads that process's
peak resident set size. The same command on one copy of the trial gives the fixed cost (the
interpreter, numpy, scipy, numba, h5py, matplotlib); what grows with the recording is reported
per sample. Medians of ``--repeat`` runs.

    python bench/bench_estimate_memory.py [--repeats 26] [--repeat 3]
"""

from __future__ import annotations

import argparse
import gzip
import statistics
import subprocess
import sys
import tempfile
from importlib import resources
from pathlib import Path

import numpy as np

HEADER_LINES = 9


def write_long_recording(target: Path, repeats: int) -> int:
    """The shipped 10steps trial, ``repeats`` times in a row; returns the number of rows."""
    source = resources.files("highrate") / "data" / "dropbear-ds8" / "steps10_test0.txt.gz"
    with resources.as_file(source) as path, gzip.open(path, "rt") as handle:
        lines = handle.read().splitlines()
    header, rows = lines[:HEADER_LINES], lines[HEADER_LINES:]
    data = np.loadtxt(rows)
    fs = 5000.0
    n = data.shape[0]
    with target.open("w") as out:
        out.write("\n".join(header) + "\n")
        for r in range(repeats):
            block = data.copy()
            block[:, -1] = (np.arange(n) + r * n) / fs  # the time column runs on
            np.savetxt(out, block, fmt="%.5E", delimiter="\t")
    return n * repeats


def measure(path: Path, folder: Path, repeat: int) -> tuple[float, float]:
    """Median peak RSS (bytes) and wall time (s) over `repeat` runs, each its own process."""
    peaks, walls = [], []
    for i in range(repeat):
        # a grandchild, so that RUSAGE_CHILDREN of this bench's child is this run alone
        code = (
            "import resource, subprocess, sys, time; t = time.perf_counter(); "
            "r = subprocess.run(sys.argv[1:], capture_output=True); "
            "w = time.perf_counter() - t; "
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, w, r.returncode)"
        )
        args = [sys.executable, "-m", "highrate", "estimate", str(path), "--rig", "dropbear-ds8",
                "--out", str(folder / f"r{i}.h5"), "--plot", str(folder / f"p{i}.png")]
        out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                             check=True).stdout.split()
        if out[2] != "0":
            raise SystemExit(f"highrate estimate {path} failed (exit {out[2]})")
        peaks.append(int(out[0]) * 1024)
        walls.append(float(out[1]))
    return statistics.median(peaks), statistics.median(walls)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=26, help="copies of the 14 s trial")
    parser.add_argument("--repeat", type=int, default=3, help="runs per measurement")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        short, long_ = folder / "short.txt", folder / "long.txt"
        n_short = write_long_recording(short, 1)
        n_long = write_long_recording(long_, args.repeats)
        base_rss, base_wall = measure(short, folder, args.repeat)
        rss, wall = measure(long_, folder, args.repeat)
    per_sample = (rss - base_rss) / (n_long - n_short)
    hour = 3600 * 5000
    print(f"recording: {n_long} samples ({n_long / 5000 / 60:.1f} min at 5 kS/s), "
          f"{args.repeat} runs each, medians")
    print(f"one trial ({n_short} samples): peak RSS {base_rss / 1e9:.3f} GB, {base_wall:.1f} s")
    print(f"long recording:      peak RSS {rss / 1e9:.3f} GB, {wall:.1f} s "
          f"({1e6 * (wall - base_wall) / (n_long - n_short):.2f} us per extra sample)")
    print(f"growth: {per_sample:.0f} bytes per sample -> an hour at 5 kS/s needs about "
          f"{(base_rss + per_sample * hour) / 1e9:.1f} GB")


if __name__ == "__main__":
    main()
