"""Model exchange in a variable-step importer that restarts CVODE only on the FMU's flags.

Every composite is integrated by CVODE (rtol 1e-10) through model exchange and compared with
its own co-simulation (RK4 at its default internal step, 1 ms communication step): they agree
to 1e-6 only if every sample hit that changes what the derivatives read is signalled as a
change of continuous states (docs/fmus.md), and if the default internal step is accurate
enough (the step-halving criterion of docs/fmus.md, "Co-simulation", tested here too).
"""

from __future__ import annotations

import fmpy
import numpy as np
import pytest
from flag_importer import simulate_on_flags

from cpgblocks.fmi.catalog import DEFAULT_STEP, catalog

COMPOSITES = [n for n, e in catalog().items() if e.kind == "composite"]
T_END, DT_OUT = 1.0, 0.01
#: The default internal step's criterion (docs/fmus.md, "Co-simulation"): halving it changes
#: no output by more than this over the run below. RK4 converges here with order ≥ 2 (the
#: guards' kinks), so the step's own error is at most 4/3 of that: a third of the 1e-6.
HALVING_LIMIT = 2.5e-7


def _inputs(md) -> dict:
    """Sines where only sampled parts read the inputs (then co-simulation at a 1 ms step sees
    them exactly as model exchange does), constants otherwise."""
    names = [v.name for v in md.modelVariables if v.causality == "input"]
    direct = {d.name for u in md.derivatives + md.outputs for d in u.dependencies or []}
    varying = not direct & set(names)
    return {n: (lambda t, i=i: 0.3 + 0.1 * i + 0.4 * np.sin(2 * np.pi * (0.7 + 0.3 * i) * t))
            if varying else (lambda t, i=i: 0.3 + 0.1 * i) for i, n in enumerate(names)}


def _as_cs_sees(inputs: dict) -> dict:
    """The inputs as co-simulation holds them: over (t_k, t_k + 1 ms], the value set at t_k
    (a hit at the end of a step samples that value)."""
    def held(u):
        return lambda t: u(1e-3 * max(np.ceil(t / 1e-3 - 1e-6) - 1, 0))
    return {n: held(u) for n, u in inputs.items()}


def _cs(path, inputs, outputs, step: float | None = None):
    """Co-simulation at a 1 ms communication step, the inputs set at every point, at internal
    step ``step`` (default: the FMU's)."""
    grid = np.arange(0.0, T_END + 5e-4, 1e-3)
    table = np.zeros(len(grid), dtype=[("time", float)] + [(n, float) for n in inputs])
    table["time"] = grid
    for n, u in inputs.items():
        table[n] = [u(t) for t in grid]
    res = fmpy.simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=T_END,
                            output_interval=1e-3, input=table, output=outputs,
                            start_values={} if step is None else {"internalStepSize": step})
    every = int(round(DT_OUT / 1e-3))
    return res["time"][::every], np.column_stack([res[n] for n in outputs])[::every]


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", COMPOSITES)
def test_me_cvode_on_flags_matches_cs(fmu, name, version):
    path = fmu(name, version)
    md = fmpy.read_model_description(str(path))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    inputs = _inputs(md)
    t_cs, y_cs = _cs(path, inputs, outputs)
    t_me, y_me = simulate_on_flags(path, version, T_END, DT_OUT, _as_cs_sees(inputs), outputs)
    np.testing.assert_allclose(t_me, t_cs, atol=1e-12)
    err = np.max(np.abs(y_me - y_cs))
    assert err <= 1e-6, f"{name} FMI {version}: ME (CVODE on flags) vs CS max error {err:.3g}"


@pytest.mark.parametrize("name", COMPOSITES)
def test_default_internal_step_is_the_largest_meeting_the_criterion(fmu, name):
    """At the default internalStepSize, halving the step moves no output by more than
    HALVING_LIMIT; a default below 1 ms is the largest 1 ms/2^k that does (at twice it, the
    criterion fails)."""
    path = fmu(name, 3)
    md = fmpy.read_model_description(str(path))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    inputs = _inputs(md)
    h = catalog()[name].step
    assert float(md.coSimulation.fixedInternalStepSize) == h

    def halving(step):
        return np.max(np.abs(_cs(path, inputs, outputs, step)[1]
                             - _cs(path, inputs, outputs, step / 2)[1]))

    assert halving(h) <= HALVING_LIMIT, f"{name}: halving {h:g} s moves the outputs"
    if h < DEFAULT_STEP:
        assert halving(2 * h) > HALVING_LIMIT, f"{name}: {2 * h:g} s meets the criterion too"


def test_without_the_restart_the_importer_goes_wrong(fmu):
    """The same importer ignoring the flag misses the held command's jumps: the check above
    can fail."""
    path = fmu("PepperJointServo", 3)
    md = fmpy.read_model_description(str(path))
    inputs = _inputs(md)
    t_cs, y_cs = _cs(path, inputs, ["pos"])
    held = _as_cs_sees(inputs)
    _, y_on = simulate_on_flags(path, 3, T_END, DT_OUT, held, ["pos"])
    try:
        _, y_off = simulate_on_flags(path, 3, T_END, DT_OUT, held, ["pos"], restart=False)
        err_off = np.max(np.abs(y_off - y_cs))
    except RuntimeError:  # CVODE's error test fails repeatedly at the jump
        err_off = np.inf
    assert np.max(np.abs(y_on - y_cs)) <= 1e-6 < err_off


@pytest.mark.parametrize("name", [n for n in COMPOSITES if n.startswith("JointCPG")])
def test_me_cvode_on_flags_with_sine_inputs_matches_the_project(fmu, compiled, name):
    """Inputs the derivatives read, as sines (co-simulation would hold them over a step): ME
    with CVODE against the project's own RK4 at 1 ms, which evaluates them at every stage."""
    path = fmu(name, 3)
    md = fmpy.read_model_description(str(path))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    names = [v.name for v in md.modelVariables if v.causality == "input"]
    inputs = {n: (lambda t, i=i: 0.3 * np.sin(2 * np.pi * (0.9 + 0.2 * i) * t) + 0.1 * i)
              for i, n in enumerate(names)}
    run = compiled(name).simulate(T_END, 1e-3, inputs=inputs, record_every=10)
    _, y_me = simulate_on_flags(path, 3, T_END, DT_OUT, inputs, outputs)
    y_py = np.column_stack([run[n] for n in outputs])
    assert np.max(np.abs(y_py)) > 0.01  # the outputs move
    err = np.max(np.abs(y_me - y_py))
    assert err <= 1e-6, f"{name}: ME (CVODE on flags) vs the project's RK4: {err:.3g}"


def test_the_fmus_declare_no_clocks_and_refuse_the_clock_calls(fmu):
    """Sample hits are time events, not clocks (docs/fmus.md, "FMI 3 clocks"): no Clock in the
    model description, and the clock functions log and return fmi3Error."""
    from ctypes import c_double, c_int

    from fmi_capture import FMICallException, initialise, open_fmu

    path = fmu("PepperJointServo", 3)
    md = fmpy.read_model_description(str(path))
    assert not [v for v in md.modelVariables if v.type == "Clock" or v.clocks]
    assert md.coSimulation.hasEventMode is False and md.scheduledExecution is None
    o = open_fmu(path, 3, "me")
    f = o.fmu
    initialise(o)
    vr = (fmpy.fmi3.fmi3ValueReference * 1)(1)
    calls = {"fmi3GetClock": lambda: f.getClock([1]),
             "fmi3GetIntervalDecimal": lambda: f.getIntervalDecimal(vr, (c_double * 1)(),
                                                                    (c_int * 1)()),
             "fmi3GetShiftDecimal": lambda: f.getShiftDecimal(vr, (c_double * 1)())}
    try:
        for name, call in calls.items():
            with pytest.raises(FMICallException, match=f"{name} failed with status 3"):
                call()
        assert "fmi3GetShiftDecimal: not supported by this FMU" in o.last()
    finally:
        f.terminate()
        f.freeInstance()
