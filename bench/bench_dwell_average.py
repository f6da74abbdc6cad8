"""Per-sample cost of the dwell averager (`estimator.averaging`), next to the direct window mean.

Signal: 60,000 samples at 5 kHz (one random-dwell trial's length) with a move flagged on 5 % of
the samples (a run of 75 flags every 1.5 s, so the window also reaches its 0.5 s cap), the rig's
settings (skip 100 ms, window at most 0.5 s). Prints the median over --repeat runs of:
one `process` call on the whole signal, `process` on blocks of 64 samples, `step` per sample,
and `dwell_average_reference` (each window summed afresh, NumPy), with the ratios.

Run:  python bench/bench_dwell_average.py [--repeat 5]
"""

from __future__ import annotations

import argparse

import numpy as np
from timing import median_us  # bench/timing.py (the script's own folder)

from estimator.averaging import DwellAverager, dwell_average_reference

FS = 5000.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    n = 60_000
    values = 30.0 + 0.1 * rng.standard_normal(n)
    reset = np.zeros(n, dtype=bool)
    for start in range(0, n, int(1.5 * FS)):
        reset[start : start + 75] = True
    skip, longest = int(0.1 * FS), int(0.5 * FS)
    DwellAverager(skip, longest).process(values[:10], reset[:10])  # compile / load the cache

    def whole() -> None:
        DwellAverager(skip, longest).process(values, reset)

    def blocks() -> None:
        averager = DwellAverager(skip, longest)
        for start in range(0, n, 64):
            averager.process(values[start : start + 64], reset[start : start + 64])

    def steps() -> None:
        averager = DwellAverager(skip, longest)
        for v, r in zip(values.tolist(), reset.tolist(), strict=True):
            averager.step(v, r)

    reference_n = 6000
    rows = [
        ("process, whole signal", median_us(whole, n, args.repeat)),
        ("process, blocks of 64", median_us(blocks, n, args.repeat)),
        ("step, per sample", median_us(steps, n, args.repeat)),
        ("reference (NumPy, per window)", median_us(
            lambda: dwell_average_reference(values[:reference_n], reset[:reference_n], skip,
                                            longest), reference_n, max(1, args.repeat // 2))),
    ]
    ref = rows[-1][1]
    print(f"{'variant':32s} {'us/sample':>10s} {'samples/s':>12s} {'x faster than ref':>18s}")
    for name, us in rows:
        print(f"{name:32s} {us:10.4f} {1e6 / us:12.0f} {ref / us:18.1f}")


if __name__ == "__main__":
    main()
