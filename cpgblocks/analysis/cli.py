"""``cpgblocks analyze KIND --out DIR``: a thin layer over :func:`runner.run_analysis`."""

from __future__ import annotations

import json
import logging
from pathlib import Path

from cpgblocks.analysis.runner import KINDS

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    """Add ``analyze {equilibria,hopf,floquet,bode,tongue,loop,plasticity}``."""
    p = subparsers.add_parser(
        "analyze", help="stability and frequency-response analysis (JSON + PNG)",
        description="Linearised stability, Hopf boundary, Floquet multipliers, Bode/Nyquist "
                    "and margins, Arnold tongues, and plasticity drift of the paper's CPG. "
                    "Writes DIR/KIND.json and PNG plots.")
    p.add_argument("kind", choices=KINDS, help="which analysis to run")
    p.add_argument("--out", default="out", metavar="DIR", help="output directory")
    p.add_argument("--freqs", metavar="F0,F1,...",
                   help="tongue only: input frequencies in Hz (comma-separated)")
    p.add_argument("--amplitudes", metavar="A0,A1,...",
                   help="tongue only: input amplitudes (comma-separated)")
    p.set_defaults(func=_handler)


def _floats(text: str, what: str) -> list[float]:
    from cpgblocks.cli import UsageError

    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"--{what} {text!r}: expected comma-separated numbers") from None
    if not vals or any(v <= 0 for v in vals):
        raise UsageError(f"--{what} {text!r}: expected positive numbers")
    return vals


def _handler(args) -> int:
    from cpgblocks.analysis.runner import run_analysis
    from cpgblocks.cli import UsageError

    opts = {}
    if args.freqs or args.amplitudes:
        if args.kind != "tongue":
            raise UsageError("--freqs/--amplitudes apply to 'analyze tongue' only")
        if args.freqs:
            opts["freqs_hz"] = _floats(args.freqs, "freqs")
        if args.amplitudes:
            opts["amplitudes"] = _floats(args.amplitudes, "amplitudes")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {args.out!r} exists and is not a directory")
    result = run_analysis(args.kind, out, **opts)
    summary = {k: result[k] for k in ("plots",) if k in result}
    print(json.dumps({"kind": args.kind, "json": str(out / f"{args.kind}.json"), **summary}))
    return 0
