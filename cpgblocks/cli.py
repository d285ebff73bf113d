"""Command-line interface: a thin layer over the library.

Each feature package that has commands ships a ``cli`` module with
``register(subparsers)``; this module only assembles them and turns errors into one clear line
(exit code 2 for usage errors, 1 for run-time failures; ``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import logging
import sys

from cpgblocks.core.errors import CpgBlocksError

#: Packages whose ``cli`` module contributes subcommands, in ``--help`` order.
COMMAND_MODULES = (
    "cpgblocks.demo_cli",
    "cpgblocks.experiments.cli",
    "cpgblocks.fmi.cli",
    "cpgblocks.analysis.cli",
    "cpgblocks.vision.cli",
    "cpgblocks.robot.cli",
    "cpgblocks.cosim.cli",
    "cpgblocks.sweep_cli",
)


def _available(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:  # the parent package is not there
        return False


class UsageError(CpgBlocksError):
    """A bad command line: exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cpgblocks",
        description="Plastic CPG controller for Pepper (Jouaiti & Hénaff 2019): "
        "experiments, FMUs, analysis, vision and robot backends.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        if not _available(name):
            continue
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    debug = "--debug" in argv
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed the one-line usage error
        return int(exc.code or 0)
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
    except (CpgBlocksError, FileNotFoundError, ValueError, OSError) as exc:
        if debug:
            raise
        print(f"cpgblocks: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
