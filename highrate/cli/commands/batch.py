"""`highrate batch DATA... --rig RIG --out DIR [--jobs N | --scheduler ADDRESS] ...`."""

from __future__ import annotations

import argparse
import sys

from highrate.cli.options import add_channel_options, add_model_options, positive_int

#: Failed rows and skipped files listed in the printed summary (the rest: summary.csv).
SHOWN = 10


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register `highrate batch` and its options on the sub-command parser."""
    p = sub.add_parser(
        "batch",
        help="run the online estimator over many recordings at once",
        description="Runs `highrate estimate` on every recording named: one result file "
        "DIR/STEM.h5 each (what `highrate estimate FILE --out DIR/STEM.h5` writes), and "
        "DIR/summary.csv and DIR/summary.json with one row per recording and pooled figures. "
        "A recording that fails is a row with its error; the others go on. On this machine "
        "the recordings run on a pool of processes (--jobs); on a cluster, on the workers of "
        "a Dask scheduler (--scheduler), which must see the recordings and DIR at the same "
        "paths (a shared file system).",
        epilog="Exit code: 0 when every recording was estimated, 1 when some failed (their "
        "rows in summary.csv say why), 2 for a usage error (before any work: bad options, "
        "DATA that names nothing, two recordings with one stem, a rig, map or settings file "
        "that does not load), 130 when interrupted (Ctrl-C: the result files already written "
        "stay, and the summary lists the unfinished recordings as 'interrupted').",
    )
    p.add_argument(
        "data", metavar="DATA", nargs="+",
        help="recordings: files, folders (the recordings in them and their sub-folders, but "
        "not in hidden ones; other files, such as a README, are skipped with a note) or glob "
        "patterns (quoted or not)",
    )
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (created if missing): STEM.h5 per recording, summary.csv, "
                   "summary.json")
    add_model_options(p)
    add_channel_options(p)
    where = p.add_mutually_exclusive_group()
    where.add_argument("--jobs", type=positive_int, default=None, metavar="N",
                       help="processes on this machine (default: one per core; 1: in this "
                       "process)")
    where.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                       help="run on the workers of this Dask scheduler (pip install "
                       "'highrate[dask]')")
    p.add_argument("--progress", action="store_true",
                   help="draw the progress bar even when stderr is not a terminal")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (the content of summary.json)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Carry out `highrate batch` as parsed; return the exit code (usage errors raise)."""
    from tqdm import tqdm

    from highrate.api import _batch
    from highrate.cli.output import print_json
    from highrate.jobs.batch import CLI_NAMES

    show = args.progress or sys.stderr.isatty()
    with tqdm(total=None, unit="rec", desc="highrate batch", file=sys.stderr,
              disable=not show, dynamic_ncols=True) as bar:
        failed = 0

        def advance(row) -> None:
            nonlocal failed
            failed += row.status != "ok"
            if failed:
                bar.set_postfix(failed=failed, refresh=False)
            bar.update()

        result = _batch(args.data, args.out, args.rig, args.map, args.config, args.method,
                        args.channel, args.position_channel, args.fs, args.jobs,
                        args.scheduler, lambda count: bar.reset(total=count), advance,
                        CLI_NAMES)
    if args.json:
        print_json(result.as_dict())
    else:
        print("\n".join(summary_lines(result)))
    if result.interrupted:
        done = sum(r.status != "interrupted" for r in result.rows)
        print(f"highrate batch: interrupted: {done} of {len(result.rows)} recordings finished; "
              f"their results and the summary are in {args.out}", file=sys.stderr)
    return result.exit_code


def summary_lines(result) -> list[str]:
    """What `highrate batch` prints: counts, failures, pooled accuracy, skipped files, files."""
    p, settings = result.pooled, result.settings
    lines = [
        f"{_count(p['recordings'], 'recording')}: {p['ok']} ok, {p['failed']} failed"
        + (f", {p['interrupted']} not finished (interrupted)" if p["interrupted"] else "")
        + f" (method {settings['method']}, {settings['runner']}, {result.wall_s:.1f} s)"
    ]
    failed = result.failed
    for row in failed[:SHOWN]:
        named = row.error if row.error.startswith(row.file) else f"{row.file}: {row.error}"
        lines.append(f"  failed: {named}")
    if len(failed) > SHOWN:
        lines.append(f"  ... and {len(failed) - SHOWN} more failed (summary.csv)")
    if p.get("recordings_with_accuracy"):
        settle = p.get("median_settle_s")
        lines.append(
            f"  dwell accuracy, medians over {_count(p['recordings_with_accuracy'], 'recording')}: "
            f"frequency error {_percent(p.get('median_error'))}, p90 "
            f"{_percent(p.get('p90_error'))}, settle "
            + ("-" if settle is None else f"{1e3 * settle:.0f} ms")
            + f", position error {_number(p.get('median_position_error_mm'), '.2f')} mm; "
            f"{_count(p.get('dwells', 0), 'dwell')}, {p.get('never_settled', 0)} never settled"
        )
    if p.get("rmse_m") is not None:
        lines.append(
            "  tracking, medians over the recordings with a true position: position RMSE "
            f"{_millimetres(p.get('rmse_m'))} (while moving {_millimetres(p.get('rmse_moving_m'))}"
            f", in dwells {_millimetres(p.get('rmse_dwell_m'))}), within 2 sigma "
            f"{_percent1(p.get('coverage'))}"
        )
    for file, reason in result.skipped[:SHOWN]:
        lines.append(f"  skipped {file}: {reason}")
    if len(result.skipped) > SHOWN:
        lines.append(f"  ... and {len(result.skipped) - SHOWN} more skipped (summary.json)")
    lines.append(f"  wrote {_count(p['ok'], 'result file')}, summary.csv and summary.json in "
                 f"{settings['out']}")
    return lines


def _count(n: int, noun: str) -> str:
    """``1 recording``, ``2 recordings``."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.3f} %"


def _millimetres(value: float | None) -> str:
    return "-" if value is None else f"{1e3 * value:.2f} mm"


def _percent1(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f} %"


def _number(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)
