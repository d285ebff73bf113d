"""Run an interaction of Jouaiti & Hénaff 2019 (section IV) through the Fig. 2 controller of
Pepper's left arm: writes DIR/NAME/metrics.json, traces.csv and PNG figures.

``cpgblocks experiment NAME --out DIR``; the paragraph above is its ``--help`` description. The
files are those of :mod:`cpgblocks.experiments.runner`; one summary line per interaction is
printed.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from cpgblocks.controllers.joint_cpg import ENTRAINMENT_MODES
from cpgblocks.core import cli_options as opts
from cpgblocks.core.errors import UsageError
from cpgblocks.core.run import off_grid_end
from cpgblocks.experiments.runner import run_experiment, summary
from cpgblocks.robot.naoqi_cli import (
    add_naoqi_arguments,
    check_naoqi_options,
    naoqi_options,
    uses_naoqi,
)

__all__ = ["register"]

NAMES = ("frequency", "amplitude", "movement", "infinity", "all")


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "experiment", description=__doc__.split("\n\n", 1)[0],
        help="run one of the paper's interactions (or all) and write metrics, traces, figures")
    p.add_argument("name", choices=NAMES, metavar="NAME",
                   help="frequency, amplitude, movement, infinity or all")
    opts.add(p, "out", default="out", folder=True, help="one folder per interaction")
    opts.add(p, "dt", help="at most 0.1 s here")
    p.add_argument("--video", nargs="?", const=True, default=None, metavar="FILE",
                   help="drive the controller from a video through the hand tracker "
                        "(without FILE: generate the scenario's synthetic video)")
    p.add_argument("--robot", choices=("servo", "pybullet", "naoqi"), default="servo",
                   help="close the loop through the servo model, PyBullet or a NAOqi robot")
    p.add_argument("--duration", type=opts.Number(2, 3600, unit="s"), metavar="S",
                   help="length of the interaction (s), change at half (default 30)")
    p.add_argument("--entrainment", choices=ENTRAINMENT_MODES, default="paper",
                   help="frequency learning: the paper's eq. (7), the fast mode (eq. 7 with a "
                        "frequency-locked loop) or the robust mode (bounded, pauses on lost "
                        "frames; docs/model.md §10)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_naoqi_arguments(p)
    p.set_defaults(func=_run)


def _run(args) -> int:
    if not args.dt <= 0.1:
        raise UsageError(f"--dt {args.dt!r} is not allowed: expected a step in (0, 0.1] s")
    problem = off_grid_end(args.duration, args.dt) if args.duration is not None else None
    if problem:
        raise UsageError(f"--duration/--dt: {problem.replace('t_end', 'duration')}; choose one "
                         "of them")
    if args.robot != "naoqi" and uses_naoqi(args):
        raise UsageError("the --naoqi-* options and --insecure need --robot naoqi")
    if args.robot == "naoqi" and not (args.naoqi_url or os.environ.get("NAOQI_URL")):
        raise UsageError("--robot naoqi needs --naoqi-url URL (tcps://<robot-ip>:9503) or "
                         "NAOQI_URL")
    if args.robot == "naoqi":
        check_naoqi_options(args)
    if isinstance(args.video, str) and not Path(args.video).is_file():
        raise UsageError(f"--video {args.video!r}: no such file")
    out = run_experiment(
        args.name, args.out, dt=args.dt, duration=args.duration, video=args.video,
        robot=args.robot, naoqi_options=naoqi_options(args), progress=not args.no_progress,
        entrainment=args.entrainment,
    )
    runs = out["experiments"] if args.name == "all" else {args.name: out}
    for name, m in runs.items():
        s = summary(m)
        parts = []
        for j in ("SRoll", "SPitch", "EYaw"):
            parts.append(
                f"{j}: f0 {_f(s[f'{j}.f0_h1'])}/{_f(s[f'{j}.f0_h2'])} Hz "
                f"(input {_f(s[f'{j}.f_in_h1'])}/{_f(s[f'{j}.f_in_h2'])}), "
                f"amp {_f(s[f'{j}.amp_h1'])}/{_f(s[f'{j}.amp_h2'])} rad, "
                f"PLV(last {_window(m, j)} s) {_f(s[f'{j}.plv_last_10s'])}"
            )
        warn = "".join(f"; WARNING: {w}" for w in m.get("warnings", []))
        print(f"{name}: " + "; ".join(parts) + f" -> {Path(args.out) / name}{warn}",
              file=sys.stdout)
    return 0


def _window(metrics: dict, short: str) -> str:
    joint = {"SRoll": "LShoulderRoll", "SPitch": "LShoulderPitch", "EYaw": "LElbowYaw"}[short]
    return f"{metrics['joints'][joint].get('plv_window_s', 10):g}"


def _f(v) -> str:
    return "nan" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.3g}"
