"""``cpgblocks demo``: the main job (see :mod:`cpgblocks.demo.run`)."""

from __future__ import annotations

import argparse
import logging
import sys

from cpgblocks.core import cli_options as opts
from cpgblocks.demo.run import progress_log, run_demo


def register(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="run the main job: interactions, FMUs, analyses and the HTML report",
        description="Run the main job and write OUT/report.html (self-contained) with the "
                    "figures beside it: the controller drawn from its code; the paper's four "
                    "interactions from synthetic video through the hand tracker, the Fig. 2 "
                    "controller and the servo model, against the paper's reported behaviour; "
                    "every FMU built (FMI 2.0 and 3.0), validated and compared with the "
                    "project's own run; the key analyses (rest state, Floquet multipliers, "
                    "Bode and margins, entrainment map). The parts run in parallel in --jobs "
                    "worker processes; progress goes to stderr with an ETA for the long ones.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    opts.add(p, "out", default="out", folder=True, help="report.html and its figures")
    p.add_argument("--no-progress", action="store_true", help="hide progress output")
    p.add_argument("--jobs", type=opts.COUNT, default=2, help="worker processes for the parts")
    p.set_defaults(func=_run)


def _run(args) -> int:
    if not args.no_progress:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(message)s"))
        progress_log.addHandler(handler)
        progress_log.setLevel(logging.INFO)
        progress_log.propagate = False
    result = run_demo(args.out, progress=not args.no_progress, jobs=args.jobs)
    print(result["report"])
    if not result["ok"]:
        print(f"cpgblocks: some parts failed: {', '.join(result['failed'])} "
              f"(see {result['report']})", file=sys.stderr)
        return 1
    return 0
