"""``cpgblocks demo``: the main job (see :mod:`cpgblocks.demo`)."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="run the main job: interactions, FMUs, analyses and the HTML report",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--out", default="out", help="output folder (report.html and figures)")
    p.add_argument("--no-progress", action="store_true", help="hide progress output")
    p.set_defaults(func=_run)


def _run(args) -> int:
    from cpgblocks.demo import run_demo

    run_demo(args.out, progress=not args.no_progress)
    return 0
