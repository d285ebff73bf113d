"""Run one SSP in OMSimulator's Python API, in a process of its own (OMSimulator keeps one
global model table and logs to stdout): ``python oms_run.py SPEC.json OUT.json``.

SPEC: ``ssp``, ``system`` (the SSD's top system name), ``step``, ``t_end``, ``inputs`` (system
input -> value at every communication point, a list of ``t_end/step + 1`` numbers) and
``outputs`` (system outputs to read). OUT: ``time`` and each output at every communication
point, ``t_k = k·step``.

This OMSimulator's fixed-step ``stepUntil(t)`` can take one step too many when its summed time
lands just short of ``t``; stepping to ``(k − ½)·step`` takes exactly the one step to
``k·step``, and the model's time is checked after every step. It hands a system input set
between steps on to the components when it next steps; a second ``stepUntil`` to the same
target, which takes no step, does that at ``t_k`` itself, before the outputs are read.
"""

from __future__ import annotations

import ctypes
import json
import sys


def main(spec_path: str, out_path: str) -> int:
    with open(spec_path) as f:
        spec = json.load(f)
    from OMSimulator import SSP, Capi, CRef

    step, system = float(spec["step"]), spec["system"]
    n = int(round(float(spec["t_end"]) / step))
    for option in spec.get("options", ()):
        Capi.setCommandLineOption(option)
    ssp = SSP(spec["ssp"])
    model = ssp.instantiate()
    model.setFixedStepSize(step)
    model.setStopTime(n * step)
    inputs = spec["inputs"]
    for name, values in inputs.items():
        model.setValue(CRef(system, name), float(values[0]))
    model.initialize()
    rows = {name: [model.getValue(CRef(system, name))] for name in spec["outputs"]}
    now = ctypes.c_double()
    times = [0.0]
    for k in range(1, n + 1):
        model.stepUntil((k - 0.5) * step)  # the one step to t_k
        _check_time(Capi, now, k * step, k)
        for name, values in inputs.items():
            model.setValue(CRef(system, name), float(values[k]))
        # no step (t_k is past the target): OMSimulator hands the inputs of t_k on through its
        # direct-feedthrough units, so the outputs read now are those of t_k
        model.stepUntil((k - 0.5) * step)
        _check_time(Capi, now, k * step, k)
        times.append(now.value)
        for name in spec["outputs"]:
            rows[name].append(model.getValue(CRef(system, name)))
    model.terminate()
    with open(out_path, "w") as f:
        json.dump({"time": times, **rows}, f)
    return 0


def _check_time(capi, now, expected: float, k: int) -> None:
    capi.obj.oms_getTime(b"model", ctypes.byref(now))
    if abs(now.value - expected) > 1e-9 * max(expected, 1.0):
        raise RuntimeError(f"OMSimulator is at t = {now.value!r} after step {k}, expected "
                           f"{expected!r}")


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))
