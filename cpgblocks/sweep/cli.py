"""``cpgblocks sweep``: a parameter/scenario sweep, locally or on a Dask cluster."""

from __future__ import annotations

import argparse
import logging
import math

import numpy as np

from cpgblocks.core import cli_options as opts
from cpgblocks.core.errors import UsageError
from cpgblocks.core.run import off_grid_end
from cpgblocks.scenarios import SCENARIOS
from cpgblocks.simulation.cli import INPUT_FORMS
from cpgblocks.sweep.checks import check_keys, check_record, input_expressions
from cpgblocks.sweep.chunk import ModelSpec, compiled_model
from cpgblocks.sweep.memory import check_memory, recorded_values, samples_of
from cpgblocks.sweep.points import grid, random_points
from cpgblocks.sweep.run import run_sweep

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
    opts.add(p, "model", default="pepper_left_arm", names=tuple(MODELS),
             help=f"or one of {', '.join(MODELS)}")
    p.add_argument("--param", action=opts.UniqueAppend, default=[], metavar="NAME=LO:HI[:N]",
                   help="a swept parameter (repeatable); rs_pair also takes forcing.hz")
    p.add_argument("--scenario", default="frequency",
                   help="scenario name(s), comma-separated (pepper_left_arm only)")
    p.add_argument("--random", type=opts.COUNT, metavar="N",
                   help="N random points instead of a grid")
    p.add_argument("--seed", type=opts.Number(0, integer=True), default=0, help="seed of --random")
    opts.add(p, "t_end", default=30.0)
    opts.add(p, "dt")
    p.add_argument("--method", default="rk4", help="rk4, heun or euler")
    opts.add(p, "input", help="a model of your own only, as simulate --input: EXPR is "
             + INPUT_FORMS + "; inputs not given are held at 0")
    opts.add(p, "record", everything="the model's outputs")
    opts.add(p, "record_every")
    p.add_argument("--workers", type=opts.COUNT, help="local processes (default: CPU count)")
    p.add_argument("--chunk-size", type=opts.COUNT,
                   help="simulations per batch")
    p.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786)")
    p.add_argument("--checkpoint", type=opts.out_folder,
                   help="folder for partial results (resumable)")
    opts.add(p, "out", default="sweep.npz", suffixes=(".npz", ""),
             help="written under exactly this name")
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
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise UsageError(f"--param {text!r}: LO and HI must be finite numbers (got {lo:g} and "
                         f"{hi:g})")
    if not random and n < 1:
        raise UsageError(f"--param {text!r}: N = {n} must be ≥ 1")
    return name, [lo, hi, n]


def _run(args) -> int:
    # a name of MODELS or a model reference (checked by the option's type)
    factory, kwargs, default_record, builder = MODELS.get(args.model,
                                                          (args.model, {}, None, None))
    out = args.out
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
    record = args.record or default_record
    spec = ModelSpec(factory, kwargs)
    inputs = _checked(args, spec, specs, record, builder)
    n_points = args.random if args.random is not None else math.prod(
        [v[2] for v in specs.values()] + [len(scenarios) if pepper else 1])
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
                    inputs=builder or inputs,
                    chunk_size=args.chunk_size, workers=args.workers,
                    scheduler=args.scheduler, checkpoint=args.checkpoint,
                    progress=not args.no_progress)
    path = res.save(out)
    print(f"sweep: wrote {len(points)} simulations ({_chunks_said(res, args.checkpoint)}) "
          f"to {path}")
    return 0


def _chunks_said(res, checkpoint: str | None) -> str:
    n, computed = len(res.chunks), len(res.computed)
    if computed == n:
        return f"{n} chunk{'s' if n > 1 else ''} computed"
    return (f"{computed} of {n} chunks computed, {n - computed} read from the checkpoint "
            f"{checkpoint}")


def _checked(args, spec: ModelSpec, specs: dict, record, builder) -> dict:
    """The names of the command line checked against the model; a user model's inputs."""
    compiled = compiled_model(spec, args.dt)
    extra = {"rs_pair": ("forcing",), "pepper_left_arm": ("scenario",)}.get(args.model, ())
    check_keys(compiled, specs, extra)
    check_record(compiled, record)
    if builder is not None:
        if args.input:
            raise UsageError(f"--input: the inputs of {args.model} come from its scenario or "
                             "forcing keys; --input drives a model of your own")
        return {}
    return input_expressions(compiled.diagram, args.input, "sweep", args.t_end)

