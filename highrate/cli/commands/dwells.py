"""`highrate dwells DATA [DATA ...] --out MEAS.csv`: f1 per dwell, the table to calibrate."""

from __future__ import annotations

import argparse
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register `highrate dwells` and its options on the sub-command parser."""
    p = sub.add_parser(
        "dwells",
        help="measure f1 in every dwell of recordings (the table highrate calibrate fits)",
    )
    p.add_argument("data", nargs="+", metavar="DATA", help="recordings (DROPBEAR text, CSV, HDF5)")
    p.add_argument("--out", required=True, metavar="MEAS.csv", help="table to write")
    p.add_argument("--channel", default=None, help="acceleration channel (default: "
                   "'acceleration', else 'Low G Accel')")
    p.add_argument("--position-channel", default=None, help="position transducer channel "
                   "(default: 'pin_position', else 'PinLoc')")
    p.add_argument("--fs", type=float, default=None, dest="fs_hz",
                   help="sample rate in Hz (a CSV file without a time column)")
    p.add_argument("--min-search-hz", type=float, default=None, metavar="F",
                   help="lowest frequency the first mode can have (default 5 Hz); raise it "
                   "above slow components of the rig (rocking, the rate of kicks)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Carry out `highrate dwells` as parsed; return the exit code (errors raise)."""
    import math
    from dataclasses import asdict

    from highrate.cli.output import announce_large_read, print_json
    from highrate.errors import UserError
    from highrate.evaluation import MIN_SEARCH_HZ
    from highrate.evaluation.dwell_table import dwell_table_csv, measure_dwells, trial_names
    from highrate.io.paths import check_outputs, replacing_note
    from highrate.io.readers import read_time_series
    from highrate_common.files import write_text_atomically

    if args.min_search_hz is None:
        args.min_search_hz = MIN_SEARCH_HZ
    if not (math.isfinite(args.min_search_hz) and args.min_search_hz > 0):
        raise UserError(f"--min-search-hz must be a positive number of Hz, got "
                        f"{args.min_search_hz!r}")
    replaced = check_outputs({"--out": args.out}, {f"DATA {d}": d for d in args.data})
    column = None
    rows, still = [], 0
    for path, trial in zip(args.data, trial_names(args.data), strict=True):
        announce_large_read(path)
        series = read_time_series(path, fs_hz=args.fs_hz)
        this_column, these, shown = measure_dwells(series, trial, args.channel,
                                                   args.position_channel, args.min_search_hz)
        still += shown
        if column is not None and this_column != column:
            raise UserError(f"{path}: its position is in {this_column}, the files before it "
                            f"in {column}: give recordings of one kind")
        column = this_column
        rows += these
        if not args.json:
            without = shown - len(these)
            print(f"{path}: {len(these)} dwells"
                  + (f" ({without} more without a spectral peak in the acceleration)"
                     if without else ""))
    if not rows and still:
        raise UserError(f"the position shows {still} dwell(s), but in none of them has the "
                        "acceleration a spectral peak (a channel that reads zeros or a "
                        "constant, or a first mode below --min-search-hz?): no frequency to "
                        "tabulate")
    if not rows:
        raise UserError("no dwell found in any recording (the transducer never stands still "
                        "after a move for 0.3 s)")
    write_text_atomically(args.out, dwell_table_csv(column, rows))
    if replacing_note(replaced):
        print(f"highrate dwells: note: {replacing_note(replaced)}", file=sys.stderr)
    if args.json:
        print_json({"out": args.out, "column": column, "dwells": len(rows),
                    "rows": [asdict(r) for r in rows]})
        return 0
    for r in rows:
        print(f"  {r.trial:24s} dwell {r.dwell_index:2d} {r.start_s:7.3f}-{r.stop_s:7.3f} s "
              f"{column} {r.reading:9.5g}  f1 {r.frequency_hz:8.3f} Hz")
    print(f"wrote {args.out} ({len(rows)} dwells)")
    return 0
