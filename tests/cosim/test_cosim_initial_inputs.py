"""Inputs set in Initialization Mode: the master initialises the units in order and gives each
FMU unit the inputs known at t = 0 (external inputs, outputs of the units initialised before
it) before it leaves initialisation, as fmusim does (co-simulation and model exchange). A
zero-order hold FMU takes its first sample at t = 0 during initialisation, so it holds u(0)
over [0, T): y(t) = u(⌊t/T⌋·T). The scheduler (an FmuUnit inside a diagram run by
``compile().simulate``) initialises its sampled blocks in diagram order the same way."""

from __future__ import annotations

import fmpy
import numpy as np
import pytest

from cpgblocks.blocks.basic import Gain, Sum
from cpgblocks.blocks.conditioning import SampleHold
from cpgblocks.core.diagram import Diagram
from cpgblocks.cosim.fmu_unit import FmuUnit
from cpgblocks.cosim.master import cosimulate
from cpgblocks.cosim.per_block import fmu_system, leaf_fmus

T_HOLD, STEP = 0.1, 0.05


def gain_hold() -> Diagram:
    """u → gain (k = 2) → hold (period T_HOLD); the hold's input at t = 0 is 2·u(0)."""
    d = Diagram("gain_hold")
    d.add("g", Gain(), k=2.0)
    d.add("hold", SampleHold(T_HOLD))
    d.expose_input("u", "g.u")
    d.connect("g.y", "hold.u")
    d.expose_output("y", "hold.y")
    return d


@pytest.fixture(scope="module", params=[(2, "co-simulation"), (3, "co-simulation"),
                                        (2, "model-exchange"), (3, "model-exchange")],
                ids=lambda p: f"fmi{p[0]}-{p[1]}")
def system(request, cosim_out):
    version, interface = request.param
    fmus = leaf_fmus(gain_hold(), version, cosim_out)
    if interface == "co-simulation":
        return fmu_system(gain_hold(), STEP, fmus=fmus)
    d = Diagram("gain_hold_me")
    d.add("g", FmuUnit(fmus["g"], STEP, interface=interface))
    d.add("hold", FmuUnit(fmus["hold"], STEP, interface=interface))
    d.expose_input("u", "g.u")
    d.connect("g.y", "hold.u")
    d.expose_output("y", "hold.y")
    return d


@pytest.mark.parametrize("ordering", ["gauss-seidel", "jacobi", "jacobi-feedthrough"])
def test_a_sample_hit_at_t0_sees_the_input_at_t0(system, ordering):
    res = cosimulate(system, 0.2, STEP, inputs={"u": lambda t: 3.0 + t}, ordering=ordering)
    # the hold took 2·u(0) = 6 at its t = 0 hit and holds it until t = T_HOLD
    first = res["y"][res.time < T_HOLD - 1e-12]
    assert len(first) == 2 and np.all(first == 6.0), first
    assert res["g.y"][0] == 6.0  # the gain's output at t = 0 from u(0)


def test_initial_zero_leaves_the_inputs_at_their_start(system):
    # initial="zero" (fmpy's SSP simulator) feeds 0 to the first exchange: the t = 0 hit
    # takes the gain's input start, 0
    res = cosimulate(system, 0.2, STEP, inputs={"u": 3.0}, initial="zero")
    assert res["y"][0] == 0.0


def test_a_batch_gives_each_instance_its_own_input(system):
    res = cosimulate(system, 0.1, STEP, inputs={"u": lambda t: np.array([[1.0], [2.0]])},
                     batch=2)
    np.testing.assert_array_equal(res["y"][0], [2.0, 4.0])


# The scheduler holds an FmuUnit's output at t + STEP over [t, t + STEP) (docs/cosim.md), so
# over its first period the hold shows the sample it took at t = 0 (at dt = STEP / 5).
DT = STEP / 5


def first_period(res) -> np.ndarray:
    return res["y"][res.time < STEP - 1e-12]


@pytest.mark.parametrize("backend", ["python", "native"])
def test_the_scheduler_gives_fmu_units_their_inputs_at_t0(system, backend):
    # every unit an FMU: the hold's input at t = 0 is the gain FMU's output after its own
    # initialisation (diagram order), 2·u(0) = 6
    res = system.compile().simulate(0.2, DT, inputs={"u": lambda t: 3.0 + t}, backend=backend)
    first = first_period(res)
    assert len(first) == 5 and np.all(first == 6.0), first


def hold_fed_by(d: Diagram, version: int, cosim_out) -> Diagram:
    d.add("hold", FmuUnit(leaf_fmus(gain_hold(), version, cosim_out)["hold"], STEP))
    d.expose_output("y", "hold.y")
    return d


@pytest.mark.parametrize("backend", ["python", "native"])
@pytest.mark.parametrize("version", [2, 3])
def test_the_scheduler_gives_a_signal_at_t0(version, backend, cosim_out):
    # a symbolic gain feeds the hold: its input at t = 0 is the signal 2·u(0), one per member
    d = Diagram("gain_hold_scheduler")
    d.add("g", Gain(), k=2.0)
    d.expose_input("u", "g.u")
    hold_fed_by(d, version, cosim_out)
    d.connect("g.y", "hold.u")
    res = d.compile().simulate(0.2, DT, inputs={"u": np.array([1.0, 3.0])}, batch=2,
                               backend=backend)
    np.testing.assert_array_equal(first_period(res), np.tile([2.0, 6.0], (5, 1)))


def test_the_scheduler_leaves_an_input_fed_back_at_its_start(cosim_out):
    # hold.u = u + hold.y: the hold is not initialised when its input would be computed (a
    # feedback loop, as the master's order cuts it), so the input keeps the FMU's start value
    path = leaf_fmus(gain_hold(), 2, cosim_out)["hold"]
    start = next(float(v.start) for v in fmpy.read_model_description(str(path)).modelVariables
                 if v.causality == "input")
    d = Diagram("hold_loop")
    d.add("s", Sum())
    d.expose_input("u", "s.u0")
    hold_fed_by(d, 2, cosim_out)
    d.connect("hold.y", "s.u1")
    d.connect("s.y", "hold.u")
    res = d.compile().simulate(0.2, DT, inputs={"u": 3.0})
    first = first_period(res)
    assert len(first) == 5 and np.all(first == start), (first, start)
