"""Per-sample cost of the whole estimator step, next to the paper's Table 2.

Signal: the paper's Section 4.2 case (1 s at 25.6 kHz, three impulses, parameter changes)
repeated 10 times: 256,000 samples, so the stack keeps being updated. For J = 10, 30, 50:

* batch: one compiled call over the whole signal (median of 5 runs);
* online: `Estimator.step` once per sample from Python, and `Estimator.update` on blocks of
  256 samples (10 ms at 25.6 kHz);
* reference: the literal pure-numpy implementation (`estimator.reference`, an SVD per stack
  candidate), on the first 25,600 samples (one run; it is slow), in the same process.

Run:  python bench/bench_estimator.py [--repeat 5] [--json]
The paper's MATLAB code: 64 / 95 / 112 us per sample for J = 10 / 30 / 50 (i7-4770, 3.4 GHz).
"""

from __future__ import annotations

import argparse
import json
import platform

import numpy as np
from timing import median_us  # bench/timing.py (the script's own folder)

from estimator import Estimator, estimate
from estimator.reference import reference_estimate
from highrate.paper import case_4_2

PAPER_US = {10: 64.0, 30: 95.0, 50: 112.0}
BLOCK = 256


def bench(repeat: int = 5, method: str = "cl-svmax") -> list[dict[str, float]]:
    """One row per J: microseconds per sample for each path, and the reference ratio."""
    case = case_4_2()
    sim = case.simulate()
    a, v, x = (np.tile(s, 10) for s in (sim.a, sim.v, sim.x))
    n = a.size
    n_online = 25_600
    rows = []
    for j in (10, 30, 50):
        settings = case.settings.with_history(size=j)
        estimate(a[:100], v[:100], x[:100], sim.dt, settings, case.nominal, method)  # compile
        batch = median_us(lambda s=settings: estimate(a, v, x, sim.dt, s, case.nominal, method),
                           n, repeat)
        forget = median_us(
            lambda s=settings: estimate(a, v, x, sim.dt, s, case.nominal, "cl-forget"),
            n, repeat)
        reset = median_us(
            lambda s=settings: estimate(a, v, x, sim.dt, s, case.nominal, "cl-reset"),
            n, repeat)

        def online_steps(s=settings):
            est = Estimator(s, case.nominal, sim.dt, method)
            step = est.step
            for i in range(n_online):
                step(a[i], v[i], x[i])

        def online_blocks(s=settings):
            est = Estimator(s, case.nominal, sim.dt, method)
            for lo in range(0, n, BLOCK):
                est.update(a[lo:lo + BLOCK], v[lo:lo + BLOCK], x[lo:lo + BLOCK])

        step_us = median_us(online_steps, n_online, repeat)
        block_us = median_us(online_blocks, n, repeat)
        ref_us = median_us(
            lambda s=settings: reference_estimate(a[:n_online], v[:n_online], x[:n_online],
                                                  sim.dt, s, case.nominal, method),
            n_online, 1)
        rows.append({"J": j, "paper_us": PAPER_US[j], "batch_us": batch,
                     "batch_forget_us": forget, "batch_reset_us": reset,
                     "online_step_us": step_us,
                     "online_block_us": block_us, "reference_us": ref_us,
                     "reference_over_batch": ref_us / batch})
    no_cl = median_us(lambda: estimate(a, v, x, sim.dt, case.settings, case.nominal, "no-cl"),
                       n, repeat)
    rls = median_us(lambda: estimate(a, v, x, sim.dt, case.settings, case.nominal, "rls"),
                     n, repeat)
    rows.append({"J": 0, "paper_us": 6.0, "batch_us": no_cl, "rls_us": rls})
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    rows = bench(args.repeat)
    if args.json:
        print(json.dumps({"rows": rows, "machine": platform.processor() or platform.machine()}))
        return
    print(f"estimator step cost, microseconds per sample ({platform.machine()}, "
          f"{platform.python_implementation()} {platform.python_version()}); "
          "method cl-svmax unless noted")
    print(f"{'J':>3} {'paper':>7} {'batch':>7} {'batch fifo':>10} {'batch reset':>11} "
          f"{'online step':>11} {'online blk256':>13} {'reference':>10} {'ref/batch':>9}")
    for r in rows[:-1]:
        print(f"{r['J']:>3} {r['paper_us']:>7.0f} {r['batch_us']:>7.3f} "
              f"{r['batch_forget_us']:>10.3f} {r['batch_reset_us']:>11.3f} "
              f"{r['online_step_us']:>11.3f} "
              f"{r['online_block_us']:>13.3f} {r['reference_us']:>10.1f} "
              f"{r['reference_over_batch']:>9.0f}")
    last = rows[-1]
    print(f"without CL: {last['batch_us']:.3f} us/sample (paper 6); RLS baseline: "
          f"{last['rls_us']:.3f} us/sample. Sample period at 25.6 kHz: 39 us.")


if __name__ == "__main__":
    main()
