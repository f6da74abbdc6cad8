"""Benchmark: pin sweep of the first mode, 1,000 positions at 200 elements.

Prints the median wall time of 5 runs of the fast sweep (`maps.sweep_first_mode`: one
factorisation, all positions iterating together), the time of the reference (an independent
shift-invert solve per position, `fem.solve_modes(apply_pin(...))`), their ratio, and the largest
relative difference between the two sets of frequencies. Target: < 1 s and < 1e-8.

    python bench/bench_map_sweep.py [--positions 1000] [--elements 200] [--runs 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from fem import apply_pin, assemble_beam, solve_modes
from highrate.rigs import resolve_rig
from maps import sweep_first_mode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rig", default="dropbear")
    parser.add_argument("--positions", type=int, default=1000)
    parser.add_argument("--elements", type=int, default=200)
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()

    rig = resolve_rig(args.rig)
    length = rig.beam.length_m
    a = np.linspace(0.02 * length, 0.8 * length, args.positions)

    times = []
    for _ in range(args.runs):
        started = time.perf_counter()
        model = assemble_beam(rig, args.elements)  # assembly counted: it is part of the job
        sweep = sweep_first_mode(model, a)
        times.append(time.perf_counter() - started)
    fast = statistics.median(times)

    started = time.perf_counter()
    reference = np.array([solve_modes(apply_pin(model, x), 1).frequencies_hz[0] for x in a])
    slow = time.perf_counter() - started
    worst = float(np.max(np.abs(sweep.frequency_hz / reference - 1.0)))

    print(f"rig {rig.name}, {args.elements} elements ({model.dof_count} DOFs), "
          f"{args.positions} pin positions {a[0] * 1e3:.1f}-{a[-1] * 1e3:.1f} mm")
    print(f"fast sweep      : median {fast:.3f} s of {args.runs} runs "
          f"(min {min(times):.3f}, max {max(times):.3f}), {sweep.iterations} iterations, "
          f"{1e3 * fast / args.positions:.3f} ms per position   target < 1 s")
    print(f"reference solves: {slow:.2f} s ({1e3 * slow / args.positions:.2f} ms per position)")
    print(f"speed-up        : {slow / fast:.1f} x")
    print(f"largest |f_fast / f_ref - 1| over all positions: {worst:.2e}   target < 1e-8")


if __name__ == "__main__":
    main()
