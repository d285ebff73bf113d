"""One command that prints the performance table (median of repeated runs, ratios in-run).

    python benchmarks/run.py [--json FILE] [--repeat N] [--only A,B] [--models 1,2]
                             [--markdown docs/performance.md]

Each contender returns the output trace of its model; its maximum absolute difference to the
hand-written scalar loop (``scalar-loop``) is reported beside its time. ``batch`` reports
seconds per simulation.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import rs_pair_reference as m1  # noqa: E402

from cpgblocks.controllers.reference import forced_rs_pair  # noqa: E402

BATCH_N = 1000


def _compiled():
    return forced_rs_pair().compile()


def contender_scalar_loop():
    return lambda: m1.scalar_loop()


def contender_compiled():
    c = _compiled()
    kw = dict(inputs={"F": m1.forcing}, params=m1.diagram_params(), record=["E.V"],
              progress=False)
    c.simulate(0.01, m1.DT, **kw)  # generate the code once, outside the timing

    def run():
        return c.simulate(m1.T_END, m1.DT, **kw)["E.V"]

    return run


def contender_batch():
    c = _compiled()
    params = m1.diagram_params()
    params["E.tau_m"] = np.full(BATCH_N, m1.PARAMS["tau_m"])
    kw = dict(inputs={"F": m1.forcing}, params=params, record=["E.V"], progress=False)
    c.simulate(0.01, m1.DT, **kw)

    def run():
        return c.simulate(m1.T_END, m1.DT, **kw)["E.V"][:, 0]

    run.per_simulation = BATCH_N
    return run


CONTENDERS = {
    "scalar-loop": (1, contender_scalar_loop),
    "compiled": (1, contender_compiled),
    "batch": (1, contender_batch),
}


def measure(repeat: int, only: list[str] | None, models: list[int]) -> list[dict]:
    baseline = {1: m1.scalar_loop()}
    rows = []
    for name, (model, factory) in CONTENDERS.items():
        if (only and name not in only) or model not in models:
            continue
        run = factory()
        times, out = [], None
        for _ in range(repeat):
            t0 = time.perf_counter()
            out = run()
            times.append(time.perf_counter() - t0)
        per = getattr(run, "per_simulation", 1)
        ref = baseline[model]
        diff = float(np.max(np.abs(np.asarray(out)[: len(ref)] - ref[: len(out)])))
        rows.append({"contender": name, "model": model,
                     "seconds_median": statistics.median(times) / per,
                     "max_abs_diff": diff, "runs": repeat})
    base = {r["model"]: r["seconds_median"] for r in rows if r["contender"] == "scalar-loop"}
    for r in rows:
        if r["model"] in base:
            r["speedup_vs_scalar_loop"] = base[r["model"]] / r["seconds_median"]
    return rows


def table(rows: list[dict]) -> str:
    lines = ["| model | contender | seconds (median) | × scalar loop | max abs diff |",
             "|---|---|---|---|---|"]
    for r in rows:
        sp_ = r.get("speedup_vs_scalar_loop")
        lines.append(f"| {r['model']} | {r['contender']} | {r['seconds_median']:.4g} | "
                     f"{sp_:.2f} | {r['max_abs_diff']:.2e} |" if sp_ else
                     f"| {r['model']} | {r['contender']} | {r['seconds_median']:.4g} | – | "
                     f"{r['max_abs_diff']:.2e} |")
    return "\n".join(lines)


def compile_time_30_states() -> float:
    """Seconds to compile a diagram of 15 forced RS pairs... (30 states)."""
    from cpgblocks.blocks.basic import Constant, Gain
    from cpgblocks.blocks.neurons import RSCell
    from cpgblocks.core.diagram import Diagram

    d = Diagram("thirty_states")
    d.add("one", Constant(), value=1.0)
    d.add("neg", Gain(), k=-1.0)
    d.expose_input("F", "neg.u")
    for i in range(15):
        d.add(f"E{i}", RSCell())
        d.add(f"F{i}", RSCell())
        d.connect("neg.y", f"E{i}.F")
        d.connect(f"E{i}.y", f"F{i}.y_other")
        d.connect(f"F{i}.y", f"E{i}.y_other")
        d.connect("one.y", f"E{i}.sigma_s", f"E{i}.A_f", f"E{i}.eps", f"F{i}.sigma_s",
                  f"F{i}.A_f", f"F{i}.eps", f"F{i}.F")
    t0 = time.perf_counter()
    c = d.compile()
    c.simulate(0.01, 1e-3, inputs={"F": 0.0}, progress=False)  # includes code generation
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the rows as JSON to this file")
    ap.add_argument("--markdown", help="write the table and its command to this Markdown file")
    ap.add_argument("--repeat", type=int, default=5, help="runs per contender (median)")
    ap.add_argument("--only", help="comma-separated contenders (default: all)")
    ap.add_argument("--models", default="1,2", help="comma-separated models")
    args = ap.parse_args(argv)
    only = args.only.split(",") if args.only else None
    if only:
        unknown = set(only) - set(CONTENDERS)
        if unknown:
            ap.error(f"unknown contender(s) {sorted(unknown)}; known: {', '.join(CONTENDERS)}")
    models = [int(m) for m in args.models.split(",")]
    rows = measure(args.repeat, only, models)
    text = table(rows)
    ct = compile_time_30_states()
    print(text)
    print(f"\ncompile + code generation of a 30-state diagram: {ct:.3f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    if args.markdown:
        cmd = "python benchmarks/run.py " + " ".join(argv if argv is not None else sys.argv[1:])
        Path(args.markdown).write_text(
            "# Performance\n\n"
            f"Made by `{cmd.strip()}` on {platform.node()} ({platform.processor() or 'cpu'}), "
            f"Python {platform.python_version()}, {time.strftime('%Y-%m-%d')}.\n"
            "Model 1: forced RS cell pair, eqs. (1)-(2), 30 s at dt = 1 ms, RK4. "
            "Seconds are medians; `batch` is seconds per simulation of a batch of "
            f"{BATCH_N}.\n\n{text}\n\n"
            f"Compile + code generation of a 30-state diagram: {ct:.3f} s.\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
