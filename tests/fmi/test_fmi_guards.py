"""Guard counters of the FMUs (``guard.<name>``) against the project's own run."""

from __future__ import annotations

import fmpy
import pytest
from fmi_capture import initialise, open_fmu

from cpgblocks.cosim.fmu_me import ModelExchange
from cpgblocks.experiments.runner import input_samples, scenario_options, zero_order_hold

DT, FRAME, DURATION = 0.01, 0.1, 600.0


@pytest.fixture(scope="module")
def noisy(compiled):
    """PepperLeftArm on 10 minutes of noisy camera input at the experiments' step (10 ms): the
    camera frames and the project's run."""
    opts = scenario_options("frequency", DURATION, noise=0.05)
    samples, _ = input_samples("frequency", opts)
    frames = {ch: samples[ch] for ch in ("F_H", "F_V")}
    assert abs(samples["time"][1] - FRAME) < 1e-12
    run = compiled("PepperLeftArm").simulate(
        DURATION, DT, inputs={ch: zero_order_hold(samples["time"], v) for ch, v in frames.items()})
    engaged = [g for g, c in run.guards.items() if c]
    assert len(engaged) >= 2, run.guards  # the comparison is not all zeros
    return frames, run


def _first_engagements(o, run) -> None:
    """The FMU logs each engaged guard's first engagement once (information, logging on), at
    the time the scheduler's run gives (``SimResult.guards_first``: another implementation)."""
    warnings = [m for m in o.messages if "engaged for the first time" in m]
    engaged = [g for g, c in run.guards.items() if c]
    assert sorted(m.split(":")[0] for m in warnings) == sorted(f"guard.{g}" for g in engaged)
    logged = {m.split(":")[0][len("guard."):]: float(m.rsplit("t = ", 1)[1]) for m in warnings}
    assert sorted(run.guards_first) == sorted(engaged)
    for g, t in logged.items():  # the FMU prints %g: six significant digits
        assert t == pytest.approx(run.guards_first[g], rel=1e-5, abs=1e-9), g


def test_guard_counts_equal_the_python_run_on_ten_noisy_minutes(fmu, noisy):
    """Co-simulation: every guard engages on as many steps in the FMU as in SimResult.guards."""
    frames, run = noisy
    o = open_fmu(fmu("PepperLeftArm", 3), 3, "cs", logging_on=True)
    o.set(["internalStepSize", "F_H", "F_V"], [DT, frames["F_H"][0], frames["F_V"][0]])
    initialise(o)
    n = int(round(DURATION / FRAME))
    for j in range(n):
        # The camera hold samples at the end of this step (t = (j+1)·0.1 s): it must read the
        # frame shown from then on, as the scheduler's hold does; nothing else reads the input.
        k = min(j + 1, len(frames["F_H"]) - 1)
        o.set(["F_H", "F_V"], [frames["F_H"][k], frames["F_V"][k]])
        o.fmu.doStep(j * FRAME, FRAME)
    counts = dict(zip(run.guards, o.get([f"guard.{g}" for g in run.guards]), strict=True))
    o.fmu.terminate()
    assert counts == {g: float(c) for g, c in run.guards.items()}
    _first_engagements(o, run)


@pytest.mark.parametrize("version", [2, 3])
def test_model_exchange_counts_per_completed_step_as_the_python_run(fmu, noisy, version):
    """Model exchange in an importer with the scheduler's own step (RK4 at 10 ms, stopping at
    the sample hits, completedIntegratorStep after each step): the guards engaged at each
    step's first derivative evaluation, counted as the scheduler counts them."""
    frames, run = noisy
    path = fmu("PepperLeftArm", version)
    md = fmpy.read_model_description(str(path))
    o = open_fmu(path, version, "me", logging_on=True)
    o.set(["F_H", "F_V"], [frames["F_H"][0], frames["F_V"][0]])
    initialise(o)
    me = ModelExchange(o.fmu, version, md.numberOfContinuousStates,
                       md.numberOfEventIndicators, "arm")
    me.start()
    per_frame = int(round(FRAME / DT))
    for i in range(int(round(DURATION / DT))):
        k = min((i + 1) // per_frame, len(frames["F_H"]) - 1)  # sampled if the step ends on a hit
        o.set(["F_H", "F_V"], [frames["F_H"][k], frames["F_V"][k]])
        me.advance(i * DT, DT)
    counts = dict(zip(run.guards, o.get([f"guard.{g}" for g in run.guards]), strict=True))
    o.fmu.terminate()
    assert counts == {g: float(c) for g, c in run.guards.items()}
    _first_engagements(o, run)
