"""``cpgblocks sweep``: a parameter/scenario sweep, locally or on a Dask cluster."""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path

import numpy as np

from cpgblocks.core.errors import UsageError
from cpgblocks.core.run import off_grid_end
from cpgblocks.experiments.scenarios import SCENARIOS
from cpgblocks.sweep import (
    ModelSpec,
    check_memory,
    grid,
    random_points,
    recorded_values,
    run_sweep,
    samples_of,
)

log = logging.getLogger(__name__)

#: name -> (factory, its keyword arguments, signals recorded by default, input builder)
MODELS = {
    "pepper_left_arm": ("cpgblocks.controllers.pepper_left_arm:pepper_left_arm",
                        {"servo_factory": "simple"},
                        ["pos_LShoulderRoll", "pos_LShoulderPitch", "pos_LElbowYaw"],
                        "cpgblocks.sweep:scenario_inputs"),
    "rs_pair": ("cpgblocks.controllers.reference:forced_rs_pair", {}, ["VE", "VF"],
                "cpgblocks.sweep:forcing_inputs"),
}


def register(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a grid or random sample of parameters and scenarios (local or Dask)",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
        description="Each --param NAME=LO:HI:N adds a grid axis (N values from LO to HI); "
        "with --random N, --param NAME=LO:HI gives a uniform range instead. "
        "--scenario takes one or more comma-separated scenario names (an axis).",
    )
    p.add_argument("--model", default="pepper_left_arm",
                   help=f"{', '.join(MODELS)} or 'package.module:function'")
    p.add_argument("--param", action="append", default=[], metavar="NAME=LO:HI[:N]",
                   help="a swept parameter (repeatable); rs_pair also takes forcing.hz")
    p.add_argument("--scenario", default="frequency",
                   help="scenario name(s), comma-separated (pepper_left_arm only)")
    p.add_argument("--random", type=int, metavar="N", help="N random points instead of a grid")
    p.add_argument("--seed", type=int, default=0, help="seed of --random")
    p.add_argument("--t-end", type=float, default=30.0, help="simulated time (s)")
    p.add_argument("--dt", type=float, default=0.01, help="base step (s)")
    p.add_argument("--method", default="rk4", help="rk4, heun or euler")
    p.add_argument("--record", default="",
                   help="comma-separated signals to keep (default: the model's outputs)")
    p.add_argument("--record-every", type=int, default=10, help="keep every n-th step")
    p.add_argument("--workers", type=int, help="local processes (default: CPU count)")
    p.add_argument("--chunk-size", type=int, help="simulations per batch")
    p.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786)")
    p.add_argument("--checkpoint", help="folder for partial results (resumable)")
    p.add_argument("--out", default="sweep.npz", metavar="FILE",
                   help="result file, written under exactly this name (.npz format)")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=_run)


def _parse_param(text: str, random: bool) -> tuple[str, list[float]]:
    name, eq, spec = text.partition("=")
    parts = spec.split(":")
    want = 2 if random else 3
    if not eq or not name or len(parts) != want:
        form = "NAME=LO:HI" if random else "NAME=LO:HI:N"
        raise UsageError(f"--param {text!r}: expected {form}")
    try:
        lo, hi = float(parts[0]), float(parts[1])
        n = int(parts[2]) if not random else 0
    except ValueError:
        raise UsageError(f"--param {text!r}: LO and HI must be numbers, N an integer") from None
    if not random and n < 1:
        raise UsageError(f"--param {text!r}: N = {n} must be ≥ 1")
    return name, [lo, hi, n]


def _run(args) -> int:
    if args.model in MODELS:
        factory, kwargs, default_record, builder = MODELS[args.model]
    elif ":" in args.model:
        factory, kwargs, default_record, builder = args.model, {}, None, None
    else:
        raise UsageError(f"--model {args.model!r}: expected one of {', '.join(MODELS)} or "
                         "'package.module:function'")
    if args.random is not None and args.random < 1:
        raise UsageError(f"--random {args.random}: expected a positive number of points")
    out = _out_file(args.out)
    problem = off_grid_end(args.t_end, args.dt) if args.dt > 0 else None
    if problem:
        raise UsageError(f"--t-end/--dt: {problem}; choose one of them or a dt that divides "
                         "t_end")
    specs = dict(_parse_param(t, args.random is not None) for t in args.param)
    scenarios = [s for s in args.scenario.split(",") if s]
    pepper = args.model == "pepper_left_arm"
    if pepper:
        bad = [s for s in scenarios if s not in SCENARIOS]
        if bad:
            raise UsageError(f"--scenario {','.join(bad)}: expected {', '.join(SCENARIOS)}")
    record = [r for r in args.record.split(",") if r] or default_record
    if args.record_every < 1:
        raise UsageError(f"--record-every {args.record_every}: expected a positive integer")
    n_points = args.random if args.random is not None else math.prod(
        [v[2] for v in specs.values()] + [len(scenarios) if pepper else 1])
    spec = ModelSpec(factory, kwargs)
    # before the points exist: a grid too large is refused, not built
    check_memory(n_points, len(specs) + pepper, recorded_values(spec, args.dt, record),
                 samples_of(args.t_end, args.dt, args.record_every))
    if args.random is not None:
        points = random_points(args.random, {k: (v[0], v[1]) for k, v in specs.items()},
                               seed=args.seed)
        if pepper:
            for i, pt in enumerate(points):
                pt["scenario"] = scenarios[i % len(scenarios)]
    else:
        axes = {k: list(np.linspace(v[0], v[1], v[2])) for k, v in specs.items()}
        if pepper:
            axes["scenario"] = scenarios
        if not axes:
            raise UsageError("nothing to sweep: give --param or --scenario")
        points = grid(axes)
    res = run_sweep(spec, points, t_end=args.t_end, dt=args.dt,
                    method=args.method, record=record, record_every=args.record_every,
                    inputs=builder or {},
                    chunk_size=args.chunk_size, workers=args.workers,
                    scheduler=args.scheduler, checkpoint=args.checkpoint,
                    progress=not args.no_progress)
    path = res.save(out)
    print(f"sweep: wrote {len(points)} simulations ({len(res.computed)} of {len(res.chunks)} "
          f"chunks computed, the rest from the checkpoint) to {path}")
    return 0


def _out_file(text: str):
    """``--out`` as a file path: a folder (existing, or written with a trailing '/') is refused."""
    path = Path(text)
    if path.is_dir() or text.endswith(("/", "\\")):
        raise UsageError(f"--out {text!r} is a folder; --out takes the result's file name, "
                         f"e.g. {str(path / 'sweep.npz')!r}")
    return path
