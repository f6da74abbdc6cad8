"""`highrate simulate RIG --out REC.h5 [--schedule random|steps|FILE.csv] [--duration S] ...`."""

from __future__ import annotations

import argparse
import math
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register `highrate simulate` and its options on the sub-command parser."""
    p = sub.add_parser(
        "simulate",
        help="synthetic recording of a rig (acceleration and true roller position, HDF5)",
        description="Simulates the rig's accelerometer while its roller moves: modes from the "
        "rig's FE model at every roller position, the jolt of each move, rolling noise, "
        "the carriage's own noise, floor vibration and sensor noise "
        "(docs/theory/simulation.md). The file reads with highrate estimate REC.h5 --rig RIG.",
    )
    p.add_argument("rig", metavar="RIG", help="rig file (TOML) or built-in rig name")
    p.add_argument("--out", required=True, metavar="REC.h5", help="recording to write")
    p.add_argument(
        "--schedule",
        default="random",
        metavar="random|steps|FILE.csv",
        help="roller schedule: random stops over the rig's travel with 0-0.5 s dwells "
        "(default), steps (5 steps up and 5 down, 1 s dwells), or a CSV file of waypoints "
        "time_s,position_m (linearly interpolated)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=None,
        metavar="S",
        help="length in seconds (default: 12 s for random, the schedule's own length for "
        "steps and a CSV file)",
    )
    p.add_argument("--fs", type=float, default=25_600.0, metavar="HZ",
                   help="sample rate (default 25600 Hz)")
    p.add_argument("--seed", type=int, default=0, metavar="N",
                   help="seed of every random choice (default 0): the same seed, the same file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _check_options(args: argparse.Namespace) -> None:
    """--fs, --duration and --seed in their ranges, named by their options (`UserError`)."""
    from highrate.errors import UserError

    if not (math.isfinite(args.fs) and args.fs > 0.0):
        raise UserError(f"--fs must be a positive number of Hz, got {args.fs!r}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0.0):
        raise UserError(f"--duration must be a positive number of seconds, got {args.duration!r}")
    if args.seed < 0:
        raise UserError(f"--seed must be a whole number >= 0, got {args.seed}")


def run(args: argparse.Namespace) -> int:
    """Carry out `highrate simulate` as parsed; return the exit code (errors raise)."""
    _check_options(args)
    import time

    import numpy as np

    from highrate.api import load_rig, simulate
    from highrate.cli.output import print_json
    from highrate.io.paths import check_outputs, replacing_note
    from highrate.simulation.recording import NAMED_SCHEDULES

    named = args.schedule in NAMED_SCHEDULES
    replaced = check_outputs({"--out": args.out},
                             {"RIG": args.rig, "--schedule": None if named else args.schedule},
                             hdf5=("--out",))
    rig = load_rig(args.rig)
    started = time.perf_counter()
    rec = simulate(rig, args.schedule, args.duration, args.fs, args.seed, out=args.out)
    wall = time.perf_counter() - started
    notes = []
    if rec.modes_capped:
        notes.append(f"{rec.mode_count} modes simulated, the most there are; higher modes below "
                     "Nyquist are left out")
    if rec.clipped:
        notes.append(f"{rec.clipped} samples at the ADC's full scale (clipped)")
    if replacing_note(replaced):
        notes.append(replacing_note(replaced))
    for note in notes:
        print(f"highrate simulate: note: {note}", file=sys.stderr)
    f1 = rec.mode1_frequency_hz
    x = rec.pin_position_m
    if args.json:
        print_json({
            "out": args.out,
            "rig": rig.name,
            "schedule": args.schedule,
            "seed": rec.seed,
            "samples": rec.samples,
            "duration_s": rec.duration_s,
            "fs_hz": rec.fs_hz,
            "moves": rec.moves,
            "modes": rec.mode_count,
            "mode_frequencies_hz": rec.modal_frequencies_hz.T,
            "f1_min_hz": float(np.min(f1)),
            "f1_max_hz": float(np.max(f1)),
            "position_min_m": float(np.min(x)),
            "position_max_m": float(np.max(x)),
            "peak_acceleration_m_s2": float(np.max(np.abs(rec.acceleration_m_s2))),
            "clipped": rec.clipped,
            "wall_s": wall,
        })
        return 0
    print(f"{rig.name}: {rec.samples} samples, {rec.duration_s:.2f} s at {rec.fs_hz:g} Hz, "
          f"{rec.moves} moves ({args.schedule}, seed {rec.seed}) over "
          f"{np.min(x) * 1e3:.1f}-{np.max(x) * 1e3:.1f} mm, {rec.mode_count} modes, "
          f"f1 {np.min(f1):.2f}-{np.max(f1):.2f} Hz, in {wall:.2f} s")
    print(f"wrote {args.out}")
    return 0
