"""The default chain on rigs drawn at random: geometry, material, tip, travel, sensor, rate.

Rig i is drawn from its own seed (1000 + i): steel, aluminium, brass or titanium; length
0.25-1.2 m, width 20-60 mm, thickness 2 mm to min(12 mm, L / 40); no tip mass or 5-300 g; a
rigid pin travelling from 8-30 % of L over a further 20-45 % of L; the sensor at 60-97 % of L;
stiffness-proportional damping 10^-5.5 to 10^-4.3 s; a sample rate of 2.5, 5, 10, 25.6 or
51.2 kS/s; `highrate simulate`'s random or steps schedule. Drawn, not chosen, they test
the settings the chain derives from a rig (no [estimator] or [conditioning] in the files).
The script writes each rig file to --rigs-dir and prints, per rig, the first-mode range over
the travel, the dwell figures (median and p90 of the per-dwell median error, settle time,
dwells that never settle, position error), the tracking figures (RMSE while moving and over
the recording, 2-sigma coverage all / in dwells, the median 2-sigma half-width in dwells) and
the trailing FFT oracle's RMSE while moving beside them.

    python bench/bench_random_rigs.py [--first 0] [--count 20] [--draw 0] [--jobs 2]
                                      [--rigs-dir DIR]
"""

from __future__ import annotations

import argparse
import tempfile
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Young's modulus (Pa) and density (kg/m^3) of the materials drawn from.
MATERIALS = {"steel": (200e9, 7850.0), "aluminium": (69e9, 2700.0), "brass": (100e9, 8500.0),
             "titanium": (110e9, 4430.0)}
RATES_HZ = (2500.0, 5000.0, 10000.0, 25600.0, 51200.0)


@dataclass(frozen=True)
class Case:
    """One drawn rig, written to `path`, and how it is simulated."""

    path: str
    fs_hz: float
    seed: int
    schedule: str


def draw_case(index: int, folder: Path, draw: int = 0) -> Case:
    """Rig `index`: its file in `folder`, its sample rate, seed and schedule (draw 0: from the
    rig's own seed after the rig; draw k > 0: from the seed pair (1000 + index, k))."""
    rng = np.random.default_rng(1000 + index)
    material = list(MATERIALS)[rng.integers(len(MATERIALS))]
    youngs, density = MATERIALS[material]
    length = rng.uniform(0.25, 1.2)
    width = rng.uniform(0.02, 0.06)
    thickness = rng.uniform(0.002, min(0.012, length / 40.0))
    tip = float(rng.choice([0.0, rng.uniform(0.005, 0.3)]))
    start = rng.uniform(0.08, 0.3) * length
    stop = start + rng.uniform(0.2, 0.45) * length
    sensor = rng.uniform(0.6, 0.97) * length
    damping = 10.0 ** rng.uniform(-5.5, -4.3)
    name = (f"r{index}-{material}-{1e3 * length:.0f}x{1e3 * width:.0f}x{1e3 * thickness:.1f}"
            f"-tip{1e3 * tip:.0f}g")
    path = folder / f"{name}.toml"
    path.write_text(
        f'name = "{name}"\n[beam]\nlength_m = {length:.4f}\nwidth_m = {width:.4f}\n'
        f"thickness_m = {thickness:.5f}\nyoungs_modulus_pa = {youngs:.4g}\n"
        f"density_kg_m3 = {density}\n[tip]\nmass_kg = {tip:.4f}\n"
        f'[pin]\nstiffness_n_m = "rigid"\nrange_m = [{start:.4f}, {stop:.4f}]\n'
        f"[sensor]\nposition_m = {sensor:.4f}\n[damping]\n"
        f"stiffness_proportional_s = {damping:.3g}\n[mesh]\nelements = 100\n")
    if draw:
        rng = np.random.default_rng((1000 + index, draw))
    return Case(str(path), float(rng.choice(RATES_HZ)), int(rng.integers(100)),
                str(rng.choice(["random", "steps"])))


def run_case(case: Case) -> str:
    """One rig simulated and estimated: a line of figures (or the error it raised)."""
    import highrate

    label = f"{Path(case.path).stem:38s} {case.fs_hz:6.0f} {case.schedule:6s} {case.seed:3d}"
    try:
        rig = highrate.load_rig(case.path)
        rec = highrate.simulate(rig, case.schedule, fs_hz=case.fs_hz, seed=case.seed)
        res = highrate.estimate(rec.acceleration_m_s2, rec.fs_hz, rig,
                                true_position_m=rec.pin_position_m)
    except highrate.HighrateError as exc:
        return f"{label} refused: {exc}"
    f1 = rec.modal_frequencies_hz[:, 0]
    a, t = res.dwell_accuracy, res.tracking_accuracy
    dwells = ("no dwells" if a is None else
              f"{100 * a.median_error:6.3f} {100 * a.p90_error:6.3f} "
              f"{1e3 * a.median_settle_s:6.0f} {a.never_settled:5d} "
              f"{a.median_position_error_mm:6.2f}")
    trailing = res.oracles["trailing"].rmse_moving_m if res.oracles else float("nan")
    return (f"{label} {f1.min():5.1f}-{f1.max():5.1f} | {dwells} | {1e3 * t.rmse_moving_m:6.2f} "
            f"{1e3 * t.rmse_m:6.2f} {100 * t.coverage:5.1f} {100 * t.coverage_dwell:5.1f} "
            f"{1e3 * t.half_width_dwell_m:6.2f} | {1e3 * trailing:6.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--first", type=int, default=0, help="index of the first rig")
    parser.add_argument("--count", type=int, default=20, help="rigs to draw")
    parser.add_argument("--draw", type=int, default=0, help="which draw of each rig's sample "
                        "rate, seed and schedule (0, 1, ...)")
    parser.add_argument("--jobs", type=int, default=2, help="processes")
    parser.add_argument("--rigs-dir", default=None, help="where the rig files go (default: a "
                        "temporary folder)")
    args = parser.parse_args()
    folder = Path(args.rigs_dir or tempfile.mkdtemp(prefix="random-rigs-"))
    folder.mkdir(parents=True, exist_ok=True)
    cases = [draw_case(i, folder, args.draw) for i in range(args.first, args.first + args.count)]
    print(f"rig files in {folder}")
    print(f"{'rig':38s} {'fs':>6s} {'sched':6s} {'sd':>3s} {'f1 (Hz)':>11s} | "
          "  med%   p90% settle never pos_mm | moving    all  cov  covd  hw_mm | trailing")
    with ProcessPoolExecutor(args.jobs) as pool:
        for line in pool.map(run_case, cases):
            print(line, flush=True)


if __name__ == "__main__":
    main()
