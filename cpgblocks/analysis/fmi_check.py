"""Cross-check of the linearisation against an FMU's FMI 3 directional derivatives.

The FMU (built by :mod:`cpgblocks.fmi` from the same diagram) is instantiated in Model Exchange
through fmpy, put at the operating point, and ``fmi3GetDirectionalDerivative`` is seeded with
each state and input in turn; the columns form [A B; C D], compared with :func:`linearize`.
"""

from __future__ import annotations

import contextlib
import shutil
from ctypes import POINTER, c_double
from pathlib import Path

import fmpy
import numpy as np
from fmpy.fmi3 import FMU3Model

from cpgblocks.analysis.linearize import NumericSystem
from cpgblocks.core import archive
from cpgblocks.core.errors import FmuError


def fmi3_jacobians(fmu_path: str | Path, num: NumericSystem, x: np.ndarray,
                   u: np.ndarray, t: float = 0.0) -> dict[str, np.ndarray]:
    """A, B, C, D from ``fmi3GetDirectionalDerivative`` at state ``x`` and external inputs
    ``u`` (held values are not supported: the diagram must have no sampled blocks)."""
    if num.system.held:
        raise FmuError("fmi3_jacobians: diagrams with sampled blocks are not supported")
    md = fmpy.read_model_description(str(fmu_path))
    if md.modelExchange is None:
        raise FmuError(f"{fmu_path}: the FMU has no Model Exchange interface")
    unzip = str(archive.extract(fmu_path, what=f"FMU {fmu_path}", prefix="cpgblocks-fmu-"))
    fmu = FMU3Model(guid=md.guid, unzipDirectory=unzip,
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="lin")
    vr = {v.name: v.valueReference for v in md.modelVariables}
    states = list(num.state_names)
    inputs = [s.name for s in num.system.inputs]
    missing = [n for n in states + inputs + [f"der({s})" for s in states] + num.output_names
               if n not in vr]
    if missing:
        raise FmuError(f"{fmu_path}: variables {missing} not in the model description")
    try:
        fmu.instantiate()
        fmu.enterInitializationMode(startTime=t)
        fmu.exitInitializationMode()
        if inputs:
            fmu.setFloat64([vr[n] for n in inputs], [float(v) for v in u[:len(inputs)]])
        fmu.updateDiscreteStates()
        fmu.enterContinuousTimeMode()
        xs = np.ascontiguousarray(x, dtype=float)
        fmu.setTime(t)
        fmu.setContinuousStates(xs.ctypes.data_as(POINTER(c_double)), len(xs))
        rows = [vr[f"der({s})"] for s in states] + [vr[n] for n in num.output_names]
        cols = [vr[n] for n in states + inputs]
        J = np.zeros((len(rows), len(cols)))
        for j, c in enumerate(cols):
            J[:, j] = fmu.getDirectionalDerivative(rows, [c], [1.0])
    finally:
        with contextlib.suppress(Exception):  # best effort
            fmu.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)
    n = len(states)
    return {"A": J[:n, :n], "B": J[:n, n:], "C": J[n:, :n], "D": J[n:, n:]}


def compare_with_fmu(fmu_path: str | Path, num: NumericSystem, x, u, params=None,
                     t: float = 0.0) -> float:
    """Largest |exact − FMI 3| over A, B, C, D at ``(x, u)`` (external inputs only)."""
    xv, uv = num.x_vector(x), num.u_vector(u)
    fm = fmi3_jacobians(fmu_path, num, xv, uv, t)
    ex = num.matrices(t, xv, uv, num.p_vector(params))
    n_ext = len(num.system.inputs)
    ex["B"], ex["D"] = ex["B"][:, :n_ext], ex["D"][:, :n_ext]
    return max(float(np.max(np.abs(ex[k] - fm[k]))) if ex[k].size else 0.0 for k in "ABCD")
