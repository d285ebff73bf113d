"""``cpgblocks analyze KIND --out DIR``: a thin layer over :func:`runner.run_analysis`."""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path

from cpgblocks.analysis.model_analysis import MODEL_KINDS, analyze_model
from cpgblocks.analysis.runner import KINDS, clean_json, run_analysis
from cpgblocks.analysis.summary import summary
from cpgblocks.core import atomic
from cpgblocks.core import cli_options as opts
from cpgblocks.core.errors import UsageError
from cpgblocks.core.model_ref import FORMS, load_model, parse_settings

log = logging.getLogger(__name__)


#: What each kind does (its ``--help``) and the options of a model of your own it takes.
KIND_HELP = {
    "equilibria": ("equilibria and their linearised stability", ("u0",)),
    "hopf": ("the Hopf boundary along a parameter", ("u0", "param", "range")),
    "floquet": ("Floquet multipliers of the forced periodic orbit",
                ("u0", "input", "freq", "amplitude")),
    "bode": ("Bode/Nyquist plots and stability margins", ("u0", "input", "output", "amplitude")),
    "tongue": ("Arnold tongues: phase locking over input frequency and amplitude",
               ("u0", "input", "output", "t_end", "dt", "window")),
    "loop": ("the closed loop of the paper's joint controller (paper's CPG only)", ()),
    "plasticity": ("the plasticity drift of the paper's CPG (paper's CPG only)", ()),
    "entrainment": ("the two entrainment modes (paper rule, fast) compared (paper's CPG only)",
                    ()),
    "robustness": ("the entrainment modes through the camera model over noise × dropouts × "
                   "frequency (paper's CPG only)", ()),
    "limit-cycle": ("the free-running periodic orbit by shooting (a model of your own only)",
                    ("u0", "t_end")),
}


def register(subparsers) -> None:
    """Add ``analyze KIND`` for each of :data:`KINDS`, each with its own options."""
    p = subparsers.add_parser(
        "analyze", help="stability and frequency-response analysis (JSON + PNG)",
        description="Linearised stability, Hopf boundary, Floquet multipliers, Bode/Nyquist "
                    "and margins, Arnold tongues, plasticity drift of the paper's CPG, and the "
                    "two entrainment modes (paper rule, fast) compared. "
                    "Writes DIR/KIND.json and PNG plots; 'analyze KIND --help' shows a kind's "
                    "options.")
    kinds = p.add_subparsers(dest="kind", metavar="KIND", required=True)
    for kind in KINDS + tuple(k for k in MODEL_KINDS if k not in KINDS):
        what, own = KIND_HELP[kind]
        k = kinds.add_parser(kind, help=what, description=f"analyze {kind}: {what}.")
        _add_kind_options(k, kind, own)
        k.set_defaults(func=_handler)


def _add_kind_options(k, kind: str, own: tuple[str, ...]) -> None:
    opts.add(k, "out", default="out", folder=True,
             help=f"{kind.replace('-', '_')}.json and its plots")
    if kind == "tongue":
        k.add_argument("--freqs", metavar="F0,F1,...",
                       help="input frequencies in Hz (comma-separated)")
        k.add_argument("--amplitudes", metavar="A0,A1,...",
                       help="input amplitudes (comma-separated)")
    if kind == "robustness":
        k.add_argument("--seeds", type=int, metavar="N",
                       help="camera-noise seeds per grid cell (default 3)")
    if kind not in MODEL_KINDS:  # accepted only to say which kinds take a model
        k.add_argument("--model", help=argparse.SUPPRESS)
        return
    m = k.add_argument_group("a model of your own (--model)",
                             "analyse any diagram instead of the paper's CPG")
    opts.add(m, "model")
    opts.add(m, "set")
    if "u0" in own:
        m.add_argument("--u0", action=opts.UniqueAppend, default=[], metavar="NAME=VALUE",
                       help="operating-point value of an external input (default 0); "
                            "repeatable, each name once")
    if "input" in own:
        opts.add(m, "input_name")
    if "output" in own:
        m.add_argument("--output", metavar="NAME", help="the observed output")
    if "param" in own:
        m.add_argument("--param", metavar="NAME", help="the parameter (block.param)")
        m.add_argument("--range", metavar="LO,HI", help="the bracket of --param")
    if "freq" in own:
        m.add_argument("--freq", type=opts.positive("Hz"), metavar="HZ",
                       help="input frequency")
    if "amplitude" in own:
        m.add_argument("--amplitude", type=opts.positive(), metavar="A",
                       help="input amplitude (default 1)" if kind == "floquet"
                       else "sine-dwell amplitude")
    if "t_end" in own:
        opts.add(m, "t_end", default=60.0, help="per grid point" if kind == "tongue" else
                 "the settling window, doubled while the motion is slower")
    if kind == "tongue":
        opts.add(m, "dt")
        m.add_argument("--window", type=opts.positive("s"), default=20.0, metavar="W",
                       help="the PLV is measured over the last W seconds")


def _floats(text: str, what: str, positive: bool = True) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"--{what} {text!r}: expected comma-separated numbers") from None
    if not vals or not all(math.isfinite(v) for v in vals):
        raise UsageError(f"--{what} {text!r}: expected finite numbers")
    if positive and any(v <= 0 for v in vals):
        raise UsageError(f"--{what} {text!r}: expected positive numbers")
    return vals


def _model_options(args) -> dict:
    """The keyword options of :func:`analyze_model` from the command line."""
    u0 = {}
    for item in arg(args, "u0") or ():
        name, eq, text = item.partition("=")
        if not eq or not name.strip():
            raise UsageError(f"--u0 {item!r}: expected NAME=VALUE")
        u0[name.strip()] = _floats(text, "u0", positive=False)[0]
    bracket = None
    if arg(args, "range"):
        lo_hi = _floats(args.range, "range", positive=False)
        if len(lo_hi) != 2 or not lo_hi[0] < lo_hi[1]:
            raise UsageError(f"--range {args.range!r}: expected LO,HI with LO < HI")
        bracket = (lo_hi[0], lo_hi[1])
    given = {"input_name": arg(args, "input"), "output_name": arg(args, "output"),
             "param": arg(args, "param"), "freq": arg(args, "freq"),
             "amplitude": arg(args, "amplitude"), "t_end": arg(args, "t_end"),
             "dt": arg(args, "dt"), "window": arg(args, "window"),
             "freqs": _floats(args.freqs, "freqs") if arg(args, "freqs") else None,
             "amplitudes": _floats(args.amplitudes, "amplitudes") if arg(args, "amplitudes")
             else None}
    return {"u0": u0, "bracket": bracket, **{k: v for k, v in given.items() if v is not None}}


def arg(args, name: str):
    """An option's value, or None where this kind does not have the option."""
    return getattr(args, name, None)


def _model_handler(args, out: Path) -> int:
    if args.kind not in MODEL_KINDS:
        raise UsageError(f"analyze {args.kind} is an analysis of the paper's CPG and does not "
                         f"take --model; the kinds that do: {', '.join(MODEL_KINDS)}")
    options = _model_options(args)
    diagram = load_model(args.model, parse_settings(args.set))
    out.mkdir(parents=True, exist_ok=True)
    result = {"kind": args.kind, "model": args.model, "settings": list(args.set),
              **analyze_model(args.kind, diagram, out, **options)}
    name = args.kind.replace("-", "_")
    path = atomic.write_text(out / f"{name}.json", json.dumps(clean_json(result), indent=1))
    print(json.dumps({"kind": args.kind, "json": str(path), "plots": result["plots"]}))
    print(summary(args.kind, result, path, out, model=True), file=sys.stderr)
    return 0


def _handler(args) -> int:
    out = Path(args.out)
    if args.model:
        return _model_handler(args, out)
    own = [f"--{n}" for n in ("set", "u0") if arg(args, n)]
    own += [f"--{n}" for n in ("input", "output", "param", "range", "freq", "amplitude")
            if arg(args, n) is not None]
    if own:
        raise UsageError(f"{', '.join(own)} go with --model MODEL (a diagram of your own)")
    if args.kind not in KINDS:
        raise UsageError(f"analyze {args.kind} analyses a model of your own: give --model MODEL "
                         f"({FORMS})")
    options = {}
    if arg(args, "freqs"):
        options["freqs_hz"] = _floats(args.freqs, "freqs")
    if arg(args, "amplitudes"):
        options["amplitudes"] = _floats(args.amplitudes, "amplitudes")
    if arg(args, "seeds") is not None:
        if args.seeds < 1:
            raise UsageError(f"--seeds {args.seeds}: expected an integer ≥ 1")
        options["seeds"] = args.seeds
    result = run_analysis(args.kind, out, **options)
    plots = {k: result[k] for k in ("plots",) if k in result}
    path = out / f"{args.kind}.json"
    print(json.dumps({"kind": args.kind, "json": str(path), **plots}))
    print(summary(args.kind, result, path, out, model=False), file=sys.stderr)
    return 0
