"""FMU performance: the three-joint controller in fmpy, and the cost of one doStep.

    .venv/bin/python benchmarks/fmu_bench.py [--repeat 5] [--json out.json]

1. ``PepperLeftArm`` (the Fig. 2 three-joint controller with its servos) simulated for 30 s in
   fmpy co-simulation at a 1 ms internal step and a 10 ms communication step, recording every
   output. Timed with the FMU already extracted and its model description read (what a tool
   does once per session); the time including extraction and parsing is shown too.
2. One ``doStep`` plus reading every output, through fmpy, for ``PepperLeftArm`` against a
   trivial FMU built the same way (``Gain``: no state, one output): the ratio shows how much of
   the per-step cost is the model rather than the FMI call overhead.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import time

import fmpy

from cpgblocks.fmi.export import export_named
from cpgblocks.fmi.spec import FMUS_DIR

OUT = FMUS_DIR / "build" / "bench"


def _median_time(fn, repeat: int, clock=time.perf_counter) -> float:
    times = []
    for _ in range(repeat):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return statistics.median(times)


def _cpu(fn, repeat: int) -> float:
    """Process CPU time: meaningful on a loaded machine, where wall time is not."""
    return _median_time(fn, repeat, time.process_time)


def simulate_30s(path, repeat: int) -> dict:
    unzip = fmpy.extract(str(path))
    md = fmpy.read_model_description(unzip)
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]

    def run():
        res = fmpy.simulate_fmu(unzip, model_description=md, fmi_type="CoSimulation",
                                stop_time=30.0, output_interval=0.01, output=outputs,
                                start_values={"internalStepSize": 1e-3}, validate=False)
        assert len(res) == 3001

    def cold():
        fmpy.simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=30.0,
                          output_interval=0.01, output=outputs, validate=False)

    t = _median_time(run, repeat)
    t_cpu = _cpu(run, repeat)
    t_cold = _median_time(cold, max(1, repeat // 2))
    shutil.rmtree(unzip, ignore_errors=True)
    return {"seconds": t, "cpu_seconds": t_cpu, "seconds_with_extract_and_parse": t_cold,
            "outputs": len(outputs)}


def step_cost(path, h: float, n: int, repeat: int, n_outputs: int | None = None) -> float:
    """CPU seconds per doStep(h) + getFloat64(all outputs), median over ``repeat`` runs."""
    from fmpy.fmi3 import FMU3Slave

    unzip = fmpy.extract(str(path))
    md = fmpy.read_model_description(unzip)
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    outs = outs[:n_outputs] if n_outputs else outs
    fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzip,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    fmu.instantiate()
    fmu.enterInitializationMode(startTime=0.0)
    fmu.exitInitializationMode()
    state = {"t": 0.0}

    def run():
        t = state["t"]
        for _ in range(n):
            fmu.doStep(t, h)
            t += h
            fmu.getFloat64(outs)
        state["t"] = t

    per = _cpu(run, repeat) / n
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzip, ignore_errors=True)
    return per


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", help="also write the numbers to this file")
    args = ap.parse_args(argv)

    arm = export_named("PepperLeftArm", 3, OUT)
    trivial = export_named("Gain", 3, OUT)
    sim = simulate_30s(arm, args.repeat)
    rows = [("PepperLeftArm FMI 3 CS: 30 s, h=1 ms, comm 10 ms (extracted, parsed): wall",
             f"{sim['seconds']:.3f} s", "< 0.25 s"),
            ("  same, process CPU time", f"{sim['cpu_seconds']:.3f} s", "< 0.25 s"),
            ("  same, including extraction and modelDescription parsing",
             f"{sim['seconds_with_extract_and_parse']:.3f} s", "")]
    result = {"simulate_30s": sim}
    for h, label in ((1e-3, "1 ms (1 internal step)"), (1e-2, "10 ms (10 internal steps)")):
        c_arm = step_cost(arm, h, 2000, args.repeat)
        c_triv = step_cost(trivial, h, 2000, args.repeat)
        ratio = c_arm / c_triv
        rows.append((f"doStep {label} + read outputs: PepperLeftArm (CPU)",
                     f"{c_arm * 1e6:.1f} us",
                     ""))
        rows.append((f"doStep {label} + read outputs: trivial Gain FMU (CPU)",
                     f"{c_triv * 1e6:.1f} us", ""))
        rows.append((f"  ratio at {label}", f"{ratio:.2f}x", "<= 1.2x"))
        c_one = step_cost(arm, h, 2000, args.repeat, n_outputs=1)
        rows.append(("  PepperLeftArm reading 1 output (as the trivial FMU): ratio",
                     f"{c_one / c_triv:.2f}x", ""))
        result[f"step_{h:g}"] = {"arm_s": c_arm, "trivial_s": c_triv, "ratio": ratio,
                                 "arm_one_output_s": c_one, "ratio_one_output": c_one / c_triv}
    width = max(len(r[0]) for r in rows)
    for name, value, target in rows:
        print(f"{name:<{width}}  {value:>10}  {target}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
