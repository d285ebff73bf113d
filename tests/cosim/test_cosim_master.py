"""The master: Gauss–Seidel and Jacobi data flow, update order, units of other kinds, errors."""

from __future__ import annotations

import numpy as np
import pytest

from cpgblocks.blocks.basic import Gain
from cpgblocks.blocks.conditioning import SampleHold
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import DiagramError, SimulationError
from cpgblocks.cosim.fmu_unit import FmuUnit
from cpgblocks.cosim.master import cosimulate, unit_order
from cpgblocks.cosim.per_block import fmu_system, leaf_fmus


def _chain(reverse: bool = False) -> Diagram:
    d = Diagram("chain")
    names = [("g2", 3.0), ("g1", 2.0)] if reverse else [("g1", 2.0), ("g2", 3.0)]
    for n, k in names:
        d.add(n, Gain(), k=k)
    d.expose_input("F", "g1.u")
    d.connect("g1.y", "g2.u")
    d.expose_output("y", "g2.y")
    return d


@pytest.fixture(scope="module")
def chain_fmus(cosim_out):
    return leaf_fmus(_chain(), 2, cosim_out)


def ramp(t):
    return 1.0 + t


def test_gauss_seidel_passes_fresh_values_down_a_chain(chain_fmus):
    h = 0.01
    res = cosimulate(fmu_system(_chain(), h, fmus=chain_fmus), 0.1, h, inputs={"F": ramp})
    t = res.time
    # the FMU output after doStep(t_k) is k·u(t_k), recorded at t_{k+1}: no delay through g2
    np.testing.assert_allclose(res["y"][1:], 6.0 * ramp(t[:-1]), atol=1e-12)
    np.testing.assert_allclose(res["g1.y"][1:], 2.0 * ramp(t[:-1]), atol=1e-12)
    assert res.meta["order"] == ["g1", "g2"]


def test_jacobi_delays_every_connection_by_one_step(chain_fmus):
    h = 0.01
    res = cosimulate(fmu_system(_chain(), h, fmus=chain_fmus), 0.1, h, inputs={"F": ramp},
                     ordering="jacobi")
    t = res.time
    np.testing.assert_allclose(res["g1.y"][1:], 2.0 * ramp(t[:-1]), atol=1e-12)
    np.testing.assert_allclose(res["y"][2:], 6.0 * ramp(t[:-2]), atol=1e-12)
    # the first exchange uses g1's output at t = 0, from its input at t = 0 (direct
    # feedthrough settled before the first record) …
    assert res["g1.y"][0] == 2.0 * ramp(0.0) and res["y"][1] == 6.0 * ramp(0.0)
    # … where initial="zero" feeds 0 (fmpy's SSP simulator); from the second point on the same
    z = cosimulate(fmu_system(_chain(), h, fmus=chain_fmus), 0.1, h, inputs={"F": ramp},
                   ordering="jacobi", initial="zero")
    assert z["y"][1] == 0.0
    np.testing.assert_allclose(z["y"][2:], res["y"][2:], atol=0)


def test_gauss_seidel_in_diagram_order_upstream_last_acts_like_jacobi(chain_fmus):
    h = 0.01
    sysd = fmu_system(_chain(reverse=True), h, fmus={**chain_fmus})
    assert unit_order(sysd) == ["g1", "g2"]
    assert unit_order(sysd, "diagram") == ["g2", "g1"]
    gs_diag = cosimulate(sysd, 0.1, h, inputs={"F": ramp}, order="diagram")
    jac = cosimulate(sysd, 0.1, h, inputs={"F": ramp}, ordering="jacobi")
    np.testing.assert_allclose(gs_diag["y"], jac["y"], atol=1e-12)
    with pytest.raises(SimulationError, match="missing"):
        cosimulate(sysd, 0.1, h, inputs={"F": ramp}, order=["g1"])


def test_native_sampled_blocks_are_units():
    d = Diagram("hold")
    d.add("cam", SampleHold(0.05))
    d.expose_input("u", "cam.u")
    d.expose_output("y", "cam.y")
    res = cosimulate(d, 0.2, 0.01, inputs={"u": lambda t: 10 * t})
    # updated every 5th point with u(t_k); its output is recorded from the next point on
    np.testing.assert_allclose(res["y"][[1, 5, 6, 10, 11]], [0.0, 0.0, 0.5, 0.5, 1.0],
                               atol=1e-12)


def test_mixing_an_fmu_and_a_native_unit(chain_fmus):
    d = Diagram("mixed")
    d.add("cam", SampleHold(0.02))
    d.add("g1", FmuUnit(chain_fmus["g1"], period=0.01))
    d.expose_input("u", "cam.u")
    d.connect("cam.y", "g1.u")
    res = cosimulate(d, 0.1, 0.01, inputs={"u": lambda t: 10 * t})
    np.testing.assert_allclose(res["g1.y"][[1, 2, 3, 4]], [0.0, 0.0, 0.4, 0.4], atol=1e-12)


def test_errors_name_the_unit_and_what_is_allowed(chain_fmus):
    with pytest.raises(DiagramError, match="g1, g2 are not co-simulation units"):
        cosimulate(_chain(), 0.1, 0.01, inputs={"F": 1.0})
    sysd = fmu_system(_chain(), 0.02, fmus=chain_fmus)
    with pytest.raises(SimulationError, match=r"unit g1: its period 0.02 s is not a positive "
                                              r"integer multiple of the communication step 0.03"):
        cosimulate(sysd, 0.3, 0.03, inputs={"F": 1.0})
    with pytest.raises(SimulationError, match="ordering 'newton' is not one of"):
        cosimulate(sysd, 0.1, 0.02, inputs={"F": 1.0}, ordering="newton")
    with pytest.raises(SimulationError, match="external input 'F' is not given"):
        cosimulate(sysd, 0.1, 0.02)
    with pytest.raises(SimulationError, match="unknown external input 'G'"):
        cosimulate(sysd, 0.1, 0.02, inputs={"F": 1.0, "G": 2.0})
    d = Diagram("open")
    d.add("cam", SampleHold(0.02))
    with pytest.raises(DiagramError, match="unconnected input"):
        cosimulate(d, 0.1, 0.02)


def test_fmi3_and_fmi2_per_block_systems_agree(loop, cosim_out):
    diagram, fmus2 = loop
    fmus3 = leaf_fmus(diagram, 3, cosim_out)
    assert all(f.parent.name == "fmi3" for f in fmus3.values())
    a = cosimulate(fmu_system(diagram, 0.01, fmus=fmus2), 1.0, 0.01)
    b = cosimulate(fmu_system(diagram, 0.01, fmus=fmus3), 1.0, 0.01)
    assert np.max(np.abs(a["pos"] - b["pos"])) < 1e-12
    assert np.ptp(a["pos"]) > 0.01
