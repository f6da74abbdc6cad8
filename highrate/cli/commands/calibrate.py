"""`highrate calibrate RIG --measurements FILE.csv --fit NAMES --out NEW_RIG.toml`."""

from __future__ import annotations

import argparse

#: The names `--fit` takes: the keys of `maps.calibration.PARAMETERS`, written out here because
#: the parser is built at every start and importing the calibration (scipy.optimize,
#: scipy.stats, scikit-fem) costs about a second. A test checks that the two lists agree.
FIT_NAMES = ("tip_mass", "thickness", "youngs_modulus", "pin_stiffness", "clamp_stiffness",
             "position_scale", "position_offset")


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Register `highrate calibrate` and its options on the sub-command parser."""
    p = sub.add_parser("calibrate", help="fit rig parameters to measured (position, f1) pairs")
    p.add_argument("rig", metavar="RIG", help="rig file (TOML) or built-in rig name")
    p.add_argument(
        "--measurements",
        required=True,
        metavar="FILE.csv",
        help="CSV with frequency_hz and position_m (or pinloc_v) columns (highrate dwells "
        "writes one); or the name of a built-in rig whose dwell table ships with it "
        "(dropbear-ds8)",
    )
    p.add_argument(
        "--trials",
        metavar="NAMES",
        help="comma-separated trial names: use only those rows (the CSV's 'trial' column)",
    )
    p.add_argument(
        "--fit",
        required=True,
        metavar="NAMES",
        help=f"comma-separated parameters: {', '.join(FIT_NAMES)}",
    )
    p.add_argument(
        "--bound",
        action="append",
        default=[],
        metavar="NAME=LOW:HIGH",
        help="bounds of one parameter in SI units (repeatable)",
    )
    p.add_argument("--out", required=True, metavar="NEW_RIG.toml", help="calibrated rig file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _parse_bounds(items: list[str]) -> dict[str, tuple[float, float]]:
    from highrate.errors import UserError

    bounds = {}
    for item in items:
        try:
            name, span = item.split("=", 1)
            low, high = (float(v) for v in span.split(":", 1))
        except ValueError:
            raise UserError(f"--bound {item!r}: expected NAME=LOW:HIGH") from None
        bounds[name.strip()] = (low, high)
    return bounds


def run(args: argparse.Namespace) -> int:
    """Carry out `highrate calibrate` as parsed; return the exit code (errors raise)."""
    import dataclasses
    import sys
    from pathlib import Path

    from fem.rig import CalibrationSpec, rig_to_toml
    from highrate.cli.output import print_json
    from highrate.errors import UserError
    from highrate.io.paths import check_outputs, replacing_note
    from highrate.rigs import resolve_rig
    from highrate_common.files import write_text_atomically
    from maps import default_range
    from maps.calibration import PARAMETERS, calibrate, position_uncertainty_table

    replaced = check_outputs(
        {"--out": args.out},
        {"--measurements": args.measurements,
         "RIG": args.rig},
    )
    out = Path(args.out)
    rig = resolve_rig(args.rig)
    trials = None if args.trials is None else [t for t in args.trials.split(",") if t.strip()]
    if trials == []:
        raise UserError(f"--trials {args.trials!r}: no trial names (give them separated by "
                        "commas, or leave --trials out for every row)")
    measurements = _read_measurements(args.measurements, trials)
    names = [n.strip() for n in args.fit.split(",") if n.strip()]
    unknown = [n for n in names if n not in PARAMETERS]
    if unknown or not names:
        raise UserError(f"--fit {args.fit!r}: unknown parameter(s) "
                        f"{', '.join(unknown) or '(none given)'}; choose from "
                        f"{', '.join(PARAMETERS)}")
    result = calibrate(rig, measurements, names, _parse_bounds(args.bound))
    report = result.report_lines()
    header = "\n".join(
        [
            f"Calibrated by `highrate calibrate` from {rig.source}",
            f"against {measurements.source} ({measurements.frequency_hz.size} points, "
            f"readings in {measurements.unit}).",
            *report,
        ]
    )
    if measurements.unit == "m" and {"position_scale", "position_offset"} & set(names):
        header += (
            f"\nPosition axis (not stored in the rig): a = {result.axis.offset_m:.6g} m + "
            f"{result.axis.scale:.6g} x reading"
        )
    travel = rig.pin.range_m or default_range(result.rig)
    table = position_uncertainty_table(result, travel)
    header += ("\n[calibration] position_std_m: the 1-sigma position uncertainty over the travel "
               "(the fitted parameters' covariance and the rms residual, through the map's slope)")
    calibrated = dataclasses.replace(result.rig, calibration=CalibrationSpec(table))
    write_text_atomically(out, rig_to_toml(calibrated, header))
    if replacing_note(replaced):
        print(f"highrate calibrate: note: {replacing_note(replaced)}", file=sys.stderr)
    if measurements.unit == "m" and {"position_scale", "position_offset"} & set(names):
        print("highrate calibrate: note: the readings are in metres, so the fitted position "
              "axis corrects the table's positions; the rig file holds an axis for volts only "
              f"([instrumentation]), and {out} keeps it in its header, not in its tables",
              file=sys.stderr)
    if result.rms_percent > result.POOR_FIT_PERCENT:
        print(
            f"highrate calibrate: warning: rms residual {result.rms_percent:.2f} %", file=sys.stderr
        )
    if args.json:
        print_json(
            {
                "rig": str(out),
                "parameters": {n: v for n, v in zip(result.names, result.values, strict=True)},
                "standard_errors": {
                    n: e for n, e in zip(result.names, result.standard_errors, strict=True)
                },
                "at_bound": {n: b for n, b in zip(result.names, result.at_bound, strict=True)},
                "undetermined": {n: b for n, b in zip(result.names, result.undetermined,
                                                      strict=True)},
                "degrees_of_freedom": result.degrees_of_freedom,
                "uncertainty_basis": result.uncertainty_basis,
                "stops": result.stops,
                "lack_of_fit_p": result.lack_of_fit_p,
                "repeatability_percent": result.repeatability_percent,
                "correlations": result.correlations,
                "rms_percent": result.rms_percent,
                "residuals_percent": 100 * result.relative_residuals,
                "positions_m": result.positions_m,
                "position_axis": {"scale": result.axis.scale, "offset_m": result.axis.offset_m},
                "position_std_m": [list(pair) for pair in table],
            }
        )
        return 0
    print("\n".join(report))
    print(f"wrote {out}")
    return 0


def _read_measurements(spec: str, trials: list[str] | None):
    """The measurements CSV `spec`, or, when no such file exists, the dwell table shipped with
    the built-in rig of that name."""
    from importlib import resources
    from pathlib import Path

    from highrate.rigs import builtin_measurements
    from maps.calibration import read_measurements

    shipped = None if Path(spec).exists() else builtin_measurements(spec)
    if shipped is None:
        return read_measurements(spec, trials)
    with resources.as_file(shipped) as path:
        return read_measurements(path, trials)
