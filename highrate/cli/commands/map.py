"""`highrate map RIG --out MAP.h5 [--start X0 --stop X1 --count N] [--plot PNG]`."""

from __future__ import annotations

import argparse
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register `highrate map` and its options on the sub-command parser."""
    p = sub.add_parser("map", help="frequency <-> pin-position lookup table (HDF5)")
    p.add_argument("rig", metavar="RIG", help="rig file (TOML) or built-in rig name")
    p.add_argument("--out", required=True, metavar="MAP.h5", help="map file to write")
    p.add_argument(
        "--start",
        type=float,
        default=None,
        metavar="X0",
        help="first pin position, m (default: the rig's [pin] range_m, else 5 %% of the length)",
    )
    p.add_argument(
        "--stop",
        type=float,
        default=None,
        metavar="X1",
        help="last pin position, m (default: the rig's [pin] range_m, else just before f1 peaks)",
    )
    p.add_argument(
        "--count", type=int, default=None, metavar="N",
        help="number of pin positions (default 201)"
    )
    p.add_argument("--plot", default=None, metavar="PNG", help="also draw f1(a) and df1/da")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Carry out `highrate map` as parsed; return the exit code (errors raise)."""
    import time

    from highrate.api import load_rig
    from highrate.cli.output import print_json, progress_bar
    from highrate.errors import UserError
    from highrate.io.paths import check_outputs, replacing_note
    from highrate_common.files import StagedOutputs
    from maps import save_map

    if args.count is not None and args.count < 2:
        raise UserError(f"--count must be a whole number of positions >= 2, got {args.count}")
    replaced = check_outputs(  # fail before the work, not after it
        {"--out": args.out, "--plot": args.plot},
        {"RIG": args.rig},
        hdf5=("--out",),
    )
    rig = load_rig(args.rig)
    started = time.perf_counter()
    with progress_bar("highrate map: inverse iteration", "step") as update:
        position_map = rig.position_map(args.start, args.stop, args.count, progress=update)
    # the map and its plot are put in place together, or neither (an error, an interrupt)
    with StagedOutputs({"--out": args.out, **({"--plot": args.plot} if args.plot else {})}
                       ) as staged:
        save_map(position_map, staged.path("--out"))
        wall = time.perf_counter() - started
        if args.plot:
            from highrate.plots import plot_position_map

            plot_position_map(position_map, staged.path("--plot"),
                              title=f"{rig.name}: first mode vs pin position")
    if replacing_note(replaced):  # once both are written
        print(f"highrate map: note: {replacing_note(replaced)}", file=sys.stderr)
    a0, a1 = position_map.position_range_m
    f0, f1 = position_map.frequency_hz[0], position_map.frequency_hz[-1]
    if args.json:
        print_json(
            {
                "map": args.out,
                "plot": args.plot,
                "rig": rig.name,
                "count": position_map.pin_position_m.size,
                "start_m": a0,
                "stop_m": a1,
                "frequency_start_hz": f0,
                "frequency_stop_hz": f1,
                "wall_s": wall,
            }
        )
        return 0
    print(
        f"{rig.name}: {position_map.pin_position_m.size} pin positions "
        f"{a0 * 1e3:.1f}-{a1 * 1e3:.1f} mm -> f1 {f0:.3f}-{f1:.3f} Hz, in {wall:.2f} s"
    )
    print(f"wrote {args.out}" + (f" and {args.plot}" if args.plot else ""))
    return 0
