"""The `highrate` command line: one sub-command per module in `highrate.commands`."""

from __future__ import annotations

import argparse
import importlib
import sys
import textwrap
from collections.abc import Sequence

from highrate import __version__
from highrate.errors import user_error_types

# Order shown in --help. A module that does not exist (yet) is simply not offered.
COMMANDS = ("modes", "reduce", "map", "dwells", "calibrate", "estimate", "paper", "demo")


class _HelpFormatter(argparse.HelpFormatter):
    """Wraps option help without breaking names such as ``cl-forget`` at their hyphen."""

    def _split_lines(self, text: str, width: int) -> list[str]:
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available sub-command registered."""
    parser = argparse.ArgumentParser(
        prog="highrate",
        formatter_class=_HelpFormatter,
        description="Roller position on a vibrating beam from one accelerometer: "
        "beam modes, SEREP reduction, position maps, online estimation.",
    )
    parser.add_argument("--version", action="version", version=f"highrate {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"highrate.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"highrate.commands.{name}":
                continue
            raise
        module.add_parser(sub)
    for command in sub.choices.values():
        command.formatter_class = _HelpFormatter
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except user_error_types() as exc:
        print(f"highrate {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except FileNotFoundError as exc:
        print(f"highrate {args.command}: error: no such file: {exc.filename}", file=sys.stderr)
        return 2
    except IsADirectoryError as exc:
        print(
            f"highrate {args.command}: error: {exc.filename}: is a folder, not a file",
            file=sys.stderr,
        )
        return 2
    except OSError as exc:  # permissions, full disk...: the file and the reason, no traceback
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"highrate {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # output piped into `head` and the like: not an error
        sys.stderr.close()
        return 0
    except KeyboardInterrupt:
        print(f"highrate {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
