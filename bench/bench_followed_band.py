"""The cost of a band that follows the estimate: the chain on a long-travel rig, both ways.

The thin 500 x 25 x 3 mm steel rig of bench/rigs/ (roller over 50-350 mm: mode 2 at home,
67.8 Hz, lies 1.45 times above mode 1 at the far end) has its low-pass corner follow the
first-mode estimate, so `Chain.process` runs the whole chain in one compiled loop
(`estimator.chain.followed_block`), each sample conditioned with the estimate of the one
before. The reference, in the same process: the same rig with the same band held fixed
(``[conditioning] band_hz``), whose `Chain.process` runs the conditioner's and the
estimator's block loops one after the other on one thread. Both on `highrate simulate`'s
random schedule (10 s at 25.6 kS/s, seed 0), in blocks of 65,536; the figures are us per
sample, medians over ``--repeat`` runs, and their ratio.

    python bench/bench_followed_band.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

import highrate
from highrate.rigs import resolve_rig
from highrate.runtime.settings import resolve_settings
from highrate.runtime.setup import setup_from_rig
from highrate.runtime.tracker import Tracker

RIG = Path(__file__).parent / "rigs" / "steel-500x25x3-tip10g.toml"
FS = 25_600.0
BLOCK = 65_536


def _us_per_sample(tracker_of, acceleration: np.ndarray, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        tracker = tracker_of()
        started = time.perf_counter()
        for at in range(0, acceleration.size, BLOCK):
            tracker.process(acceleration[at:at + BLOCK])
        times.append(time.perf_counter() - started)
    return 1e6 * statistics.median(times) / acceleration.size


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    rec = highrate.simulate(str(RIG), "random", fs_hz=FS, seed=0, duration_s=10.0)
    acceleration = np.asarray(rec.acceleration_m_s2)
    followed = setup_from_rig(resolve_rig(str(RIG)))
    followed_settings = resolve_settings(followed)
    band = Tracker(followed, followed_settings, FS).parameters["conditioning"]
    assert band["lowpass_follow_ratio"] > 0
    with tempfile.TemporaryDirectory() as folder:
        fixed_rig = Path(folder) / "fixed.toml"
        fixed_rig.write_text(RIG.read_text() + "[conditioning]\nband_hz = ["
                             f"{band['highpass_hz']!r}, {band['lowpass_hz']!r}]\n")
        fixed = setup_from_rig(resolve_rig(str(fixed_rig)))
        fixed_settings = resolve_settings(fixed)
    runs = {
        "followed (one loop)": lambda: Tracker(followed, followed_settings, FS),
        "fixed (two loops)": lambda: Tracker(fixed, fixed_settings, FS),
    }
    for make in runs.values():  # compile outside the timing
        make().process(acceleration[:100])
    figures = {name: _us_per_sample(make, acceleration, args.repeat) for name, make in runs.items()}
    for name, us in figures.items():
        print(f"{name:22s} {us:6.3f} us/sample")
    ratio = figures["followed (one loop)"] / figures["fixed (two loops)"]
    print(f"followed / fixed       {ratio:6.3f}")


if __name__ == "__main__":
    main()
