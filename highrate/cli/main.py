"""The `highrate` command line: one sub-command per module in `highrate.cli.commands`."""

from __future__ import annotations

import argparse
import importlib
import io
import json
import os
import signal
import sys
import textwrap
from collections.abc import Callable, Sequence
from typing import NoReturn, TextIO

from highrate_common.errors import HighrateError
from highrate_common.interrupts import Interrupted, received, recording_signals
from highrate_common.text import printable

# Order shown in --help. A module that does not exist (yet) is simply not offered.
COMMANDS = ("init", "modes", "reduce", "map", "dwells", "calibrate", "simulate", "estimate",
            "batch", "stream", "paper", "demo")


class _HelpFormatter(argparse.HelpFormatter):
    """Wraps option help without breaking names such as ``cl-forget`` at their hyphen."""

    def _split_lines(self, text: str, width: int) -> list[str]:
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)


class _StoreOnce(argparse._StoreAction):
    """An option's value, refused when the option comes again with another value: of
    ``--rig a.toml --rig b.toml`` argparse would keep the last without a word."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: object, option_string: str | None = None) -> None:
        given = namespace.__dict__.setdefault(GIVEN, {})
        if self.dest in given and not _same(given[self.dest], values):
            parser.error(f"{option_string} given twice ({given[self.dest]}, {values}): give "
                         "it once")
        given[self.dest] = values
        super().__call__(parser, namespace, values, option_string)


def _same(a: object, b: object) -> bool:
    """Two values of one option alike (NaN given twice is one value)."""
    return a == b or (isinstance(a, float) and isinstance(b, float) and a != a and b != b)


#: The namespace's record of the options given (`_StoreOnce`); `main` removes it.
GIVEN = "_options_given"


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are also one JSON object when ``--json`` was given,
    and whose options refuse a second, different value (`_StoreOnce`).

    `main` sets ``json_errors`` and ``command`` (the sub-command named on the command line, None
    if none was) on the parser and on every sub-command's parser.
    """

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.register("action", None, _StoreOnce)
        self.register("action", "store", _StoreOnce)

    json_errors = False
    command: str | None = None
    # The sub-command's parser, set on the top-level parser: argparse reports a sub-command's
    # unrecognised arguments from the top level, and they should name the sub-command.
    command_parser: argparse.ArgumentParser | None = None

    def error(self, message: str) -> NoReturn:
        reporter = self.command_parser or self
        # The error comes first, so that a script reading stderr's first line gets it, as it
        # does for every other failure; the usage line follows as a reminder.
        sys.stderr.write(f"{reporter.prog}: error: {message}\n")
        reporter.print_usage(sys.stderr)
        if self.json_errors:
            _print_json_error(self.command, message, 2)
        self.exit(2)


class _VersionAction(argparse.Action):
    """``--version``: the installed version, looked up only when asked for (it scans metadata)."""

    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS,
                 default: str = argparse.SUPPRESS, help: str = "show the version and exit"
                 ) -> None:
        super().__init__(option_strings, dest, nargs=0, default=default, help=help)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: object, option_string: str | None = None) -> NoReturn:
        from highrate import __version__

        print(f"highrate {__version__}")
        parser.exit()


class _PipeSafeStdout(io.TextIOBase):
    """stdout that outlives its reader (``highrate dwells ... | head -1``).

    When the reader goes away, writing raises BrokenPipeError. Raised at a progress line, that
    aborted the command before it wrote its files. This wrapper drops everything written after
    that instead, so the command finishes its work and its files.
    """

    def __init__(self, stream: TextIO) -> None:
        super().__init__()
        self.stream = stream
        self.reader_gone = False

    def write(self, text: str) -> int:
        if not self.reader_gone:
            try:
                return self.stream.write(text)
            except BrokenPipeError:
                self._reader_went_away()
        return len(text)

    def flush(self) -> None:
        if not self.reader_gone:
            try:
                self.stream.flush()
            except BrokenPipeError:
                self._reader_went_away()

    def _reader_went_away(self) -> None:
        self.reader_gone = True
        # The interpreter flushes stdout once more at exit: point its descriptor at /dev/null,
        # or that flush raises again ("Exception ignored ... BrokenPipeError").
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self.stream.fileno())
            os.close(devnull)
        except (OSError, ValueError):  # no descriptor (a test's capture): nothing to redirect
            pass

    def isatty(self) -> bool:
        return self.stream.isatty()


def _print_json_error(command: str | None, message: str, code: int) -> None:
    """With ``--json``, stdout carries one object even on failure (scripts parse it, not stderr)."""
    print(json.dumps({"command": command, "error": message, "exit_code": code}))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every available sub-command registered."""
    parser = _Parser(
        prog="highrate",
        formatter_class=_HelpFormatter,
        description="Roller position on a vibrating beam from one accelerometer: "
        "beam modes, SEREP reduction, position maps, online estimation.",
    )
    parser.add_argument("--version", action=_VersionAction)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"highrate.cli.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name == f"highrate.cli.commands.{name}":
                continue
            raise
        module.add_parser(sub)
    for command in sub.choices.values():
        command.formatter_class = _HelpFormatter
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code.

    Failures print one line on stderr (``highrate COMMAND: error: ...``) and return 2; a run
    ended by SIGINT returns 130, by SIGTERM 143, and puts none of its outputs in place. With
    ``--json`` stdout also gets one object ``{"command", "error", "exit_code"}``, so a script
    always has JSON to parse. An internal error (a bug) also prints that object (exit code 1)
    and then raises, so its traceback reaches the report.
    """
    arguments = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    # argparse takes any unambiguous prefix of an option (--jso), so the usage errors do too;
    # "--json=1" is a usage error that must itself be JSON
    wants_json = any(len(a.split("=", 1)[0]) > 2 and "--json".startswith(a.split("=", 1)[0])
                     for a in arguments if a.startswith("--"))
    subcommands = _subcommand_parsers(parser)
    named = next((a for a in arguments if a in subcommands), None)
    for p in (parser, *subcommands.values()):
        p.json_errors, p.command = wants_json, named
    # a top-level option before the sub-command (`highrate --bogus estimate f`) is not the
    # sub-command's fault: its errors then name `highrate`
    before = arguments[: arguments.index(named)] if named else []
    parser.command_parser = None if any(a.startswith("-") for a in before) else (
        subcommands.get(named))
    args = parser.parse_args(arguments)
    vars(args).pop(GIVEN, None)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2

    def fail(message: str, code: int = 2) -> int:
        word = "" if code in _SIGNAL_WORDS.values() else "error: "
        print(f"highrate {args.command}: {word}{one_line_message(message)}", file=sys.stderr)
        if getattr(args, "json", False):
            _print_json_error(args.command, message, code)
        return code

    real_stdout = sys.stdout
    sys.stdout = _PipeSafeStdout(real_stdout)
    try:
        with recording_signals():
            try:
                code = _run_command(args, fail)
            except KeyboardInterrupt as exc:
                code = exc.exit_code if isinstance(exc, Interrupted) else 130
            except Exception:
                # an interrupt that lands inside a C extension (a module's initialisation, a
                # library callback) can come out as that library's own error: the signal came
                # first, so the run ends as interrupted, not with the error's traceback
                if received() is None:
                    raise
                code = 130
            # A signal whose KeyboardInterrupt a library swallowed (in a weakref callback, an
            # h5py callback) still ends the run as interrupted: the record says it came.
            signum = received()
            if signum is not None:
                code = 128 + signum
            word = next((w for w, c in _SIGNAL_WORDS.items() if c == code), None)
            return fail(word, code) if word else code
    finally:
        sys.stdout = real_stdout


#: Longest error line printed (characters): a message quoting a 50 MB cell stays readable.
MAX_MESSAGE_CHARS = 2000


def one_line_message(message: str) -> str:
    """An error message as one printable line: control characters (a newline, an escape
    sequence from a crafted file or name) escaped, and cut at `MAX_MESSAGE_CHARS`."""
    text = printable(message[:MAX_MESSAGE_CHARS])
    if len(message) > MAX_MESSAGE_CHARS or len(text) > MAX_MESSAGE_CHARS:
        text = text[:MAX_MESSAGE_CHARS] + f" ... ({len(message)} characters in all)"
    return text


#: What a run ended by a signal prints, and its exit code (128 + the signal's number).
_SIGNAL_WORDS = {"interrupted": 128 + signal.SIGINT, "terminated": 128 + signal.SIGTERM}


def _run_command(args: argparse.Namespace, fail: Callable[[str, int], int]) -> int:
    """Run the parsed sub-command; its errors become one line on stderr and an exit code."""
    try:
        return int(args.func(args) or 0)
    except HighrateError as exc:
        return fail(str(exc), 2)
    except FileNotFoundError as exc:
        return fail(f"no such file: {exc.filename}", 2)
    except IsADirectoryError as exc:
        return fail(f"{exc.filename}: is a folder, not a file", 2)
    except BrokenPipeError:  # output piped into `head` and the like: not an error (an OSError,
        sys.stderr.close()  # so it is caught first)
        return 0
    except OSError as exc:  # permissions, full disk...: the file and the reason, no traceback
        where = f"{exc.filename}: " if exc.filename else ""
        return fail(f"{where}{exc.strerror or exc}", 2)
    except Exception as exc:  # a bug: the traceback is for the report, the JSON for the script
        if getattr(args, "json", False):
            _print_json_error(args.command, f"internal error: {type(exc).__name__}: {exc}", 1)
        raise


def _subcommand_parsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    return {name: sub for action in parser._actions
            if isinstance(action, argparse._SubParsersAction)
            for name, sub in action.choices.items()}


if __name__ == "__main__":
    sys.exit(main())
