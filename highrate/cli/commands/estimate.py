"""`highrate estimate DATA [--rig RIG | --map MAP.h5] [--config EST.toml] [--method NAME] ...`."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import TYPE_CHECKING

from highrate.cli.options import add_channel_options, add_model_options

if TYPE_CHECKING:
    from highrate.runtime.result import EstimateResult


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register `highrate estimate` and its options on the sub-command parser."""
    p = sub.add_parser(
        "estimate",
        help="run the online estimator over a recorded signal",
        description="Runs the online chain (conditioning, MRAS + concurrent learning, position "
        "lookup) over a DROPBEAR text file, a CSV file or an HDF5 time-series file.",
    )
    p.add_argument("data", metavar="DATA", help="recording: DROPBEAR .txt(.gz), .csv or .h5")
    add_model_options(p)
    add_channel_options(p)
    p.add_argument("--out", default=None, metavar="RESULT.h5", help="write the result file")
    p.add_argument("--plot", default=None, metavar="PNG", help="draw estimate vs reference")
    p.add_argument("--progress", action="store_true",
                   help="draw the progress bar even when stderr is not a terminal")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Carry out `highrate estimate` as parsed; return the exit code (errors raise)."""
    from highrate.api import _estimate_file  # the front door's, naming the options
    from highrate.cli.output import print_json, progress_bar
    from highrate.jobs.estimate import CLI_NAMES

    with progress_bar("highrate estimate", "sample", args.progress) as update:
        result = _estimate_file(args.data, args.rig, args.map, args.out, args.plot, args.method,
                                args.config, args.channel, args.position_channel, args.fs,
                                update, CLI_NAMES)
    if args.json:
        print_json({"data": args.data, "out": args.out, "plot": args.plot, **result.summary()})
    else:
        print("\n".join(summary_lines(args.data, result, (args.out, args.plot))))
    return 0


def summary_lines(data: str, result: EstimateResult,
                  written: Sequence[str | None]) -> list[str]:
    """The summary `highrate estimate` prints for the recording `data`; `written`: the files
    it wrote (None where not asked for)."""
    s = result.summary()
    theta = ", ".join(f"{t:.4g}" for t in s["final_theta"])
    line = (f"  final theta {theta} ({', '.join(s['parameters'])}), frequency "
            + ("-" if s["final_frequency_hz"] is None else f"{s['final_frequency_hz']:.3f}"))
    spread = False  # whether a +- is shown
    if s["final_frequency_hz"] is not None:
        if s["final_frequency_std_hz"] is not None:
            line += f" +- {s['final_frequency_std_hz']:.3f}"
            spread = True
        line += " Hz"
    if s.get("final_position_m") is not None:
        line += f", position {1e3 * s['final_position_m']:.1f}"
        if s.get("final_position_std_m") is not None:
            line += f" +- {1e3 * s['final_position_std_m']:.1f}"
            spread = True
        line += " mm"
    if spread:
        line += " (+- 1 sigma)"
    if s.get("final_position_m") is not None and s.get("final_in_range") is False:
        line += " (the frequency lies beyond the map's range: the travel's end)"
    line += "" if s["final_converged"] else ", not converged"
    skipped = s["skipped"]
    out = [
        f"{data}: {s['samples']} samples at {s['fs_hz']:g} Hz, channel '{s['channel']}'",
        f"  model: {s['model']}",
        f"  method {s['method']}: {s['wall_s']:.3f} s, {s['us_per_sample']:.3f} us per sample"
        + (f", {skipped} missing sample{'s' if skipped != 1 else ''} skipped" if skipped else ""),
        line,
    ]
    acc = result.dwell_accuracy
    if acc is not None:
        settles = acc.median_settle_s == acc.median_settle_s
        settle = f"{1e3 * acc.median_settle_s:.0f} ms" if settles else "- (no dwell settles)"
        out.append(f"  dwells ({len(acc.dwells)}): frequency error median "
                   f"{100 * acc.median_error:.3f} %, "
                   f"p90 {100 * acc.p90_error:.3f} %, settle {settle}, never settled "
                   f"{acc.never_settled}, median position error "
                   f"{acc.median_position_error_mm:.2f} mm")
    track = result.tracking_accuracy
    if track is not None:
        out.append(f"  tracking: position RMSE {1e3 * track.rmse_m:.2f} mm (moving "
                   f"{1e3 * track.rmse_moving_m:.2f} mm), SNR {track.snr_db:.1f} dB, TRAC "
                   f"{track.trac:.4f}, lag {1e3 * track.lag_s:.0f} ms; within 2 sigma "
                   f"{100 * track.coverage:.1f} % (dwells {100 * track.coverage_dwell:.1f} %, "
                   f"2-sigma half-width {1e3 * track.half_width_dwell_m:.1f} mm)")
    for name, oracle in result.oracles.items():
        out.append(f"  oracle ({name} FFT, {1e3 * oracle.window_s:.0f} ms window): position "
                   f"RMSE {1e3 * oracle.rmse_m:.2f} mm (moving {1e3 * oracle.rmse_moving_m:.2f} "
                   f"mm), lag {1e3 * oracle.lag_s:.0f} ms")
    for note in result.notes:
        out.append(f"  note: {note}")
    for path in written:
        if path:
            out.append(f"  wrote {path}")
    return out
