"""Command-line interface: a thin layer over the library.

Each feature package that has commands ships a ``cli`` module with
``register(subparsers)``; this module only assembles them and turns errors into one clear line
(exit code 2 for usage errors, 1 for run-time failures; ``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import signal
import sys
import threading
import tomllib
from pathlib import Path

# UsageError is defined with the other errors; scripts that import it from here keep working.
from cpgblocks.core.errors import CpgBlocksError, Interrupted, UsageError

#: Each command and the ``cli`` module whose ``register(subparsers)`` declares it, in ``--help``
#: order. Only the module of the command being run is imported: all of them together pull in
#: python-control, scipy.stats and matplotlib, seconds before any work starts.
#: tests/test_layers.py counts these names as imports of this module.
COMMANDS = {
    "demo": "cpgblocks.demo_cli",
    "experiment": "cpgblocks.experiments.cli",
    "simulate": "cpgblocks.simulate_cli",
    "fmu": "cpgblocks.fmi.cli",
    "analyze": "cpgblocks.analysis.cli",
    "track": "cpgblocks.vision.cli",
    "robot": "cpgblocks.robot.cli",
    "cosim": "cpgblocks.cosim.cli",
    "ssp": "cpgblocks.cosim.cli",
    "sweep": "cpgblocks.sweep_cli",
}


class _HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, except where there is none to show."""

    def _get_help_string(self, action):
        if action.default in (None, False, [], argparse.SUPPRESS) or "%(default)" in (
                action.help or ""):
            return action.help
        return super()._get_help_string(action)


class _Parser(argparse.ArgumentParser):
    """Usage errors as one line plus where to look, exit code 2; help shows defaults."""

    def __init__(self, *args, **kwargs):
        if kwargs.get("formatter_class") in (None, argparse.HelpFormatter,
                                             argparse.ArgumentDefaultsHelpFormatter):
            kwargs["formatter_class"] = _HelpFormatter
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n  fix: see '{self.prog} --help'\n")


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The whole parser, or, for an ``argv`` that names a command, one with only that command
    (its module alone imported)."""
    parser = _Parser(
        prog="cpgblocks",
        description="Plastic CPG controller for Pepper (Jouaiti & Hénaff 2019): "
        "experiments, FMUs, analysis, vision and robot backends.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    parser.add_argument(
        "--config", dest="global_config", metavar="TOML",
        help="read option defaults from a TOML file: one table per command, e.g. "
        "[experiment] dt = 0.01 (keys are the long option names, '-' or '_')",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    chosen = _command_of(argv or [])
    for name in dict.fromkeys([COMMANDS[chosen]] if chosen else COMMANDS.values()):
        importlib.import_module(name).register(sub)
    return parser


def _command_of(argv: list[str]) -> str | None:
    """The command ``argv`` runs, or None where the whole parser is needed: no command, an
    unknown one (its error lists them all), or help asked before the command."""
    skip = False
    for token in argv:
        if skip:
            skip = False
        elif token == "--config":
            skip = True
        elif token in ("-h", "--help", "--"):
            return None
        elif not token.startswith("-"):
            return token if token in COMMANDS else None
    return None


def main(argv: list[str] | None = None) -> int:
    with _signals_interrupt() as interrupted:
        try:
            return _main(argv)
        except KeyboardInterrupt as exc:
            if "--debug" in (sys.argv[1:] if argv is None else argv):
                raise
            return interrupted(exc)


@contextlib.contextmanager
def _signals_interrupt():
    """SIGINT and SIGTERM raise :class:`Interrupted` while a command runs; the caller turns it
    into one line (what was kept) and exit code 128 + signal (130, 143)."""
    seen: list[int] = []

    def handler(signum, frame):
        if seen:  # already stopping: let the clean-up finish
            return
        seen.append(signum)
        raise Interrupted(signum)

    def report(exc: KeyboardInterrupt) -> int:
        signum = getattr(exc, "signum", signal.SIGINT)
        kept = getattr(exc, "kept", None) or ("no partial output (every file is written whole "
                                              "or not at all)")
        print(f"cpgblocks: interrupted by {signal.Signals(signum).name}; {kept}",
              file=sys.stderr)
        return 128 + int(signum)

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
    try:
        yield report
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


def _main(argv: list[str] | None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    debug = "--debug" in argv
    try:
        args = parser.parse_args(argv)
        if args.global_config:
            args = _apply_config(parser, argv, args)
    except SystemExit as exc:  # argparse already printed the one-line usage error
        return int(exc.code or 0)
    except UsageError as exc:
        print(f"cpgblocks: error: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except UsageError as exc:
        if debug:
            raise
        print(f"cpgblocks: error: {exc}", file=sys.stderr)
        return 2
    except (CpgBlocksError, FileNotFoundError, ValueError, OSError, ArithmeticError) as exc:
        if debug:
            raise
        print(f"cpgblocks: error: {exc}", file=sys.stderr)
        return 1
    except MemoryError:
        if debug:
            raise
        print("cpgblocks: error: out of memory; make the run smaller (shorter, fewer points or "
              "recorded signals)", file=sys.stderr)
        return 1


def _subparser(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices[name]
    raise UsageError(f"unknown command {name!r}")  # pragma: no cover


def _apply_config(parser, argv, args):
    """Re-parse with defaults from the TOML file's table for the chosen command."""
    path = Path(args.global_config)
    if not path.is_file():
        raise UsageError(f"config file {path} not found; pass an existing TOML file to --config")
    try:
        data = tomllib.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise UsageError(f"config file {path} is not UTF-8 text (byte {exc.start}: "
                         f"{exc.object[exc.start:exc.start + 1]!r}); save it as UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"config file {path} is not valid TOML: {exc}") from None
    if not args.command:
        return args
    unknown_tables = sorted(set(data) - set(COMMANDS))
    if unknown_tables:
        raise UsageError(
            f"config file {path}: unknown table(s) {unknown_tables}; "
            f"tables are command names: {', '.join(COMMANDS)}"
        )
    table = data.get(args.command, {})
    sub = _subparser(parser, args.command)
    dests = {a.dest: a for a in sub._actions if a.dest not in ("help",)}
    defaults = {}
    for key, value in table.items():
        dest = key.replace("-", "_")
        refusal = getattr(dests.get(dest), "config_refusal", None)
        if refusal:  # a credential's option (robot.naoqi_cli.RefuseToken): never echo the value
            raise UsageError(f"config file {path}: [{args.command}] {key} {refusal}")
        if dest not in dests or not dests[dest].option_strings:
            allowed = ", ".join(sorted(d for d, a in dests.items()
                                       if a.option_strings and a.help != argparse.SUPPRESS))
            raise UsageError(
                f"config file {path}: [{args.command}] has unknown key {key!r}; "
                f"allowed keys: {allowed}"
            )
        defaults[dest] = _config_value(f"config file {path}: [{args.command}] {key}",
                                       dests[dest], value)
    sub.set_defaults(**defaults)
    return parser.parse_args(argv)


def _config_value(where: str, action: argparse.Action, value):
    """A TOML value checked against the option it sets (and converted as the option would)."""
    def bad(expected: str):
        kind = _toml_type(value)
        article = "an" if kind[0] in "aeiou" else "a"
        return UsageError(f"{where} = {value!r} is {article} {kind}; expected {expected}")

    if action.nargs == 0:  # a flag: store_true / store_false
        if not isinstance(value, bool):
            raise bad("true or false (a TOML boolean, no quotes)")
        return value
    if isinstance(action, argparse._AppendAction):
        items = value if isinstance(value, list) else [value]
        return [_config_value(where, _Single(action), v) for v in items]
    if action.nargs == "?" and isinstance(value, bool):  # e.g. --video without a FILE
        return action.const if value else action.default
    kind = action.type
    if kind in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (
                kind is int and not isinstance(value, int)):
            raise bad("an integer" if kind is int else "a number")
        value = kind(value)
    elif not isinstance(value, str):
        raise bad("a string" + (" (a path)" if kind is not None else ""))
    elif kind is not None:
        try:
            value = kind(value)
        except (TypeError, ValueError, argparse.ArgumentTypeError) as exc:
            raise UsageError(f"{where} = {value!r}: {exc}") from None
    if action.choices is not None and value not in action.choices:
        raise UsageError(f"{where} = {value!r} is not one of "
                         f"{', '.join(map(str, action.choices))}")
    return value


class _Single:
    """One item of an append option (its type and choices)."""

    nargs = None

    def __init__(self, action):
        self.type, self.choices, self.const, self.default = (action.type, action.choices,
                                                             action.const, None)


def _toml_type(value) -> str:
    return {bool: "boolean", int: "integer", float: "number", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)


if __name__ == "__main__":
    sys.exit(main())
