"""Command-line interface: a thin layer over the library.

Each feature package that has commands ships a ``cli`` module with
``register(subparsers)``; the options they share come from :mod:`cpgblocks.core.cli_options`.
This module assembles them, merges ``--config`` and turns errors into one clear line (exit code
2 for usage errors, with the closest option or choice where one is close; 1 for run-time
failures; ``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import os
import signal
import sys
import threading
import tomllib
from pathlib import Path

from cpgblocks.core import cli_options as opts
from cpgblocks.core.errors import CpgBlocksError, Interrupted, UsageError

#: Each command and the ``cli`` module whose ``register(subparsers)`` declares it, in ``--help``
#: order. Only the module of the command being run is imported: all of them together pull in
#: python-control, scipy.stats and matplotlib, slow imports a command that does not need them
#: should not wait for.
#: tests/test_layers.py counts these names as imports of this module.
COMMANDS = {
    "demo": "cpgblocks.demo.cli",
    "experiment": "cpgblocks.experiments.cli",
    "simulate": "cpgblocks.simulation.cli",
    "fmu": "cpgblocks.fmi.cli",
    "analyze": "cpgblocks.analysis.cli",
    "track": "cpgblocks.vision.cli",
    "robot": "cpgblocks.robot.cli",
    "cosim": "cpgblocks.cosim.cli",
    "ssp": "cpgblocks.cosim.cli",
    "sweep": "cpgblocks.sweep.cli",
    "blocks": "cpgblocks.library.cli",
}


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The whole parser, or, for an ``argv`` that names a command, one with only that command
    (its module alone imported)."""
    parser = opts.Parser(
        prog="cpgblocks",
        description="Plastic CPG controller for Pepper (Jouaiti & Hénaff 2019): "
        "experiments, FMUs, analysis, vision and robot backends.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    opts.add(parser, "config")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=opts.Parser)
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
        except BrokenPipeError:
            return _reader_gone()


def _reader_gone() -> int:
    """The reader of stdout went away (``cpgblocks blocks | head``): stop quietly, as a filter
    does, with 128 + SIGPIPE. stdout is pointed at /dev/null so the interpreter's last flush at
    exit cannot fail again."""
    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 128 + int(signal.SIGPIPE)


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
        chain = [p for _, p in _chain(parser, args)]
        unset = opts.missing(chain, args)
        if unset:
            chain[-1].error(f"the following arguments are required: {', '.join(unset)}")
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
    except BrokenPipeError:
        raise  # not an error of the command: main() stops quietly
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


def _subcommands(parser: argparse.ArgumentParser):
    """The parser's sub-command action (its ``dest`` and ``choices``), or None."""
    return next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)


def _chain(parser: argparse.ArgumentParser, args) -> list[tuple[str, argparse.ArgumentParser]]:
    """The (name, parser) of the command and each sub-command ``args`` chose, outermost first."""
    chain = []
    while (subs := _subcommands(parser)) is not None:
        name = getattr(args, subs.dest, None)
        if name not in subs.choices:
            break
        parser = subs.choices[name]
        chain.append((name, parser))
    return chain


def _read_config(path: Path) -> dict:
    if not path.exists():
        raise UsageError(f"config file {path} not found; pass an existing TOML file to --config")
    if not path.is_file():  # a folder, a device (/dev/zero), a FIFO: never read, never waited on
        kind = "a folder" if path.is_dir() else "not a regular file (a device or a pipe)"
        raise UsageError(f"config file {path} is {kind}; pass a TOML file to --config")
    try:
        return tomllib.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise UsageError(f"config file {path} is not UTF-8 text (byte {exc.start}: "
                         f"{exc.object[exc.start:exc.start + 1]!r}); save it as UTF-8") from None
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"config file {path} is not valid TOML: {exc}") from None


def _apply_config(parser, argv, args):
    """Re-parse with defaults from the TOML file's table for the chosen command (a sub-command's
    options from its sub-table, e.g. ``[fmu.build]``)."""
    path = Path(args.global_config)
    data = _read_config(path)
    if not args.command:
        return args
    unknown_tables = sorted(set(data) - set(COMMANDS))
    if unknown_tables:
        raise UsageError(
            f"config file {path}: unknown table(s) {unknown_tables}; "
            f"tables are command names: {', '.join(COMMANDS)}"
        )
    table, names = data, []
    for name, sub in _chain(parser, args):
        table = table.get(name, {})
        names.append(name)
        where = f"config file {path}: [{'.'.join(names)}]"
        if not isinstance(table, dict):
            raise UsageError(f"{where} is {_toml_type(table)}; expected a table of options")
        sub.set_defaults(**_table_defaults(where, sub, table))
    return parser.parse_args(argv)


def _table_defaults(where: str, sub: argparse.ArgumentParser, table: dict) -> dict:
    """The option values of one config table, checked as the options check them."""
    subs = _subcommands(sub)
    children = set(subs.choices) if subs is not None else set()
    dests = {a.dest: a for a in sub._actions if a.dest not in ("help",)}
    # a key may be any long spelling of an option (track's config = ... sets --tracker-config)
    spelt = {s[2:].replace("-", "_"): a.dest for a in sub._actions for s in a.option_strings
             if s.startswith("--") and a.dest != "help"}
    defaults = {}
    for key, value in table.items():
        if key in children and isinstance(value, dict):
            continue  # a sub-command's table
        dest = spelt.get(key.replace("-", "_"), key.replace("-", "_"))
        refusal = getattr(dests.get(dest), "config_refusal", None)
        if refusal:  # a credential's option (robot.naoqi_cli.RefuseToken): never echo the value
            raise UsageError(f"{where} {key} {refusal}")
        if dest not in dests or not dests[dest].option_strings:
            allowed = sorted(d for d, a in dests.items()
                             if a.option_strings and a.help != argparse.SUPPRESS)
            tables = f"; sub-command tables: {', '.join(sorted(children))}" if children else ""
            raise UsageError(f"{where} has unknown key {key!r}{opts.did_you_mean(dest, allowed)}"
                             f"; allowed keys: {', '.join(allowed) or 'none'}{tables}")
        defaults[dest] = _config_value(f"{where} {key}", dests[dest], value)
    return defaults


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
        values = [_config_value(where, _Single(action), v) for v in items]
        keys = [str(v).partition("=")[0].strip() for v in values]
        twice = sorted({k for k in keys if keys.count(k) > 1})
        if isinstance(action, opts.UniqueAppend) and twice:
            raise UsageError(f"{where}: {', '.join(twice)} given twice; give each name once")
        return values
    if isinstance(action.type, opts.Names) and isinstance(value, list) and all(
            isinstance(v, str) for v in value):
        value = ",".join(value)
    if action.nargs == "?" and isinstance(value, bool):  # e.g. --video without a FILE
        return action.const if value else action.default
    kind = action.type
    if isinstance(kind, opts.Number):
        try:
            value = kind.check(value)
        except argparse.ArgumentTypeError as exc:
            wrong_type = isinstance(value, bool) or not isinstance(value, (int, float))
            raise bad(f"a number: {kind.allowed()}") if wrong_type else \
                UsageError(f"{where} = {value!r}: {exc}") from None
    elif kind in (int, float):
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
