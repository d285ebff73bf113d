"""Diagram assembly, subsystems, inputs, batch, results and every error path."""

import numpy as np
import pytest

from cpgblocks.blocks.basic import Constant, Gain, Lag, Sum
from cpgblocks.blocks.neurons import RSCell
from cpgblocks.controllers.reference import forced_rs_pair
from cpgblocks.core.declaration import Param, Port, SampledBlock
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import DiagramError, ParameterError, SimulationError


def lag_chain():
    d = Diagram("chain")
    d.add("a", Lag(), tau=0.2)
    d.add("b", Lag(), tau=0.5)
    d.connect("a.y", "b.u")
    d.expose_input("u", "a.u")
    d.expose_output("y", "b.y")
    return d


def test_lag_step_response_matches_closed_form(backend):
    d = Diagram("one")
    d.add("lag", Lag(), tau=0.5)
    d.expose_input("u", "lag.u")
    r = d.compile().simulate(1.0, 1e-3, inputs={"u": 1.0}, backend=backend)
    assert r["lag.y"][-1] == pytest.approx(1 - np.exp(-2.0), abs=1e-10)


def test_subsystem_equals_flattened_twin(backend):
    outer = Diagram("outer")
    outer.add("sub", lag_chain())
    outer.add("g", Gain(), k=3.0)
    outer.connect("sub.y", "g.u")
    outer.expose_input("u", "sub.u")
    flat = Diagram("flat")
    flat.add("a", Lag(), tau=0.2)
    flat.add("b", Lag(), tau=0.5)
    flat.add("g", Gain(), k=3.0)
    flat.connect("a.y", "b.u")
    flat.connect("b.y", "g.u")
    flat.expose_input("u", "a.u")
    u = lambda t: np.sin(3 * t)  # noqa: E731
    r1 = outer.compile().simulate(2.0, 1e-3, inputs={"u": u}, backend=backend)
    r2 = flat.compile().simulate(2.0, 1e-3, inputs={"u": u}, backend=backend)
    np.testing.assert_array_equal(r1["g.y"], r2["g.y"])
    np.testing.assert_array_equal(r1["sub.b.y"], r2["b.y"])


def test_external_inputs_array_on_grid_and_callable_agree(backend):
    d = lag_chain()
    c = d.compile()
    t = np.linspace(0, 2, 2001)
    r1 = c.simulate(2.0, 1e-3, inputs={"u": (t, np.sin(t))}, backend=backend)
    r2 = c.simulate(2.0, 1e-3, inputs={"u": np.sin}, backend=backend)
    assert np.max(np.abs(r1["y"] - r2["y"])) < 1e-6


def test_scalar_callable_is_accepted(backend):
    c = lag_chain().compile()
    r = c.simulate(0.5, 1e-2, inputs={"u": lambda t: 1.0 if t > 0.25 else 0.0}, backend=backend)
    assert r["a.y"][10] == 0.0 and r["a.y"][-1] > 0.0


def test_batch_equals_single_runs(backend):
    c = forced_rs_pair().compile()
    F = lambda t: np.sin(2 * np.pi * 0.5 * t)  # noqa: E731
    taus = np.array([0.3, 0.35, 0.4])
    rb = c.simulate(5.0, 1e-3, inputs={"F": F}, params={"E.tau_m": taus}, backend=backend)
    for i, tau in enumerate(taus):
        r = c.simulate(5.0, 1e-3, inputs={"F": F}, params={"E.tau_m": tau}, backend=backend)
        np.testing.assert_allclose(rb["E.V"][:, i], r["E.V"], rtol=0, atol=1e-12)


def test_batch_inputs_per_member(backend):
    c = lag_chain().compile()
    amps = np.array([1.0, 2.0])
    rb = c.simulate(1.0, 1e-2, inputs={"u": lambda t: np.outer(np.ones_like(t), amps)},
                    batch=2, backend=backend)
    assert rb["y"][-1, 1] == pytest.approx(2 * rb["y"][-1, 0], rel=1e-12)


def test_results_structured_array_and_csv(tmp_path, backend):
    c = lag_chain().compile()
    r = c.simulate(0.1, 1e-2, inputs={"u": 1.0}, backend=backend)
    arr = r.to_structured()
    assert arr.dtype.names[0] == "time"
    assert "b.y" in arr.dtype.names
    np.testing.assert_array_equal(arr["b.y"], r["b.y"])
    path = r.to_csv(tmp_path / "out.csv")
    lines = path.read_text().splitlines()
    assert lines[0].split(",")[0] == "time [s]" and len(lines) == 11 + 1  # units in brackets


def test_record_selection_and_decimation(backend):
    c = lag_chain().compile()
    r = c.simulate(1.0, 1e-2, inputs={"u": 1.0}, record=["y"], record_every=10, backend=backend)
    assert r.names == ["b.y"]
    assert r.time.shape == (11,)


def test_guard_report_counts_engagements(backend):
    d = forced_rs_pair(A_f=0.0)
    r = d.compile().simulate(0.1, 1e-2, inputs={"F": 0.0}, backend=backend)
    assert r.guards["E.A_f_floor"] == 10  # one count per step
    assert r.guards_engaged == {"E.A_f_floor": 10, "Fl.A_f_floor": 10}
    r2 = forced_rs_pair().compile().simulate(0.1, 1e-2, inputs={"F": 0.0}, backend=backend)
    assert r2.guards_engaged == {}


# ---------------------------------------------------------------- multi-rate hold behaviour
class Hold(SampledBlock):
    """Sample-and-hold test twin."""

    inputs = (Port("u"),)
    outputs = (Port("y"),)

    def initial_state(self, params, batch):
        return np.zeros(batch)

    def update(self, state, u, t, params):
        return u["u"][:, 0].copy()

    def output(self, state, params):
        return {"y": state}


def test_sampled_block_holds_between_hits(backend):
    d = Diagram("mr")
    d.add("h", Hold(period=0.1))
    d.add("g", Gain(), k=1.0)
    d.connect("h.y", "g.u")
    d.expose_input("u", "h.u")
    r = d.compile().simulate(0.5, 0.01, inputs={"u": lambda t: t}, backend=backend)
    y = r["g.y"]
    # held value at step k is the input at the last hit floor(k/10)*0.1
    expected = np.floor(np.round(r.time / 0.01) / 10) * 0.1
    np.testing.assert_allclose(y, expected, atol=1e-12)


def test_sampled_period_must_be_multiple_of_step(backend):
    d = Diagram("mr")
    d.add("h", Hold(period=0.015))
    d.expose_input("u", "h.u")
    with pytest.raises(DiagramError, match=r"h: period 0.015 s is not an integer multiple.*0.01"):
        d.compile(dt=0.01)
    with pytest.raises(DiagramError, match="not an integer multiple"):
        d.compile().simulate(1.0, 0.01, inputs={"u": 0.0}, backend=backend)


# ---------------------------------------------------------------- error paths
def test_unconnected_input_is_named():
    d = Diagram("d")
    d.add("lag", Lag())
    with pytest.raises(DiagramError, match=r"unconnected input lag\.u"):
        d.compile()


def test_two_drivers_rejected():
    d = Diagram("d")
    d.add("a", Constant())
    d.add("b", Constant())
    d.add("lag", Lag())
    d.connect("a.y", "lag.u")
    with pytest.raises(DiagramError, match=r"lag\.u already has a driver"):
        d.connect("b.y", "lag.u")


def test_unknown_port_and_block_named():
    d = Diagram("d")
    d.add("lag", Lag())
    d.add("c", Constant())
    with pytest.raises(DiagramError, match=r"no input port 'v'.*inputs: u"):
        d.connect("c.y", "lag.v")
    with pytest.raises(DiagramError, match=r"no block named 'nope'"):
        d.connect("nope.y", "lag.u")


def test_size_mismatch_named():
    from cpgblocks.blocks.basic import LinearSystem

    d = Diagram("d")
    d.add("two", LinearSystem(np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2))))
    d.add("lag", Lag())
    with pytest.raises(DiagramError, match=r"size mismatch.*two\.y \(size 2\).*lag\.u \(size 1\)"):
        d.connect("two.y", "lag.u")


def test_out_of_range_parameter_named(backend):
    d = Diagram("d")
    with pytest.raises(ParameterError, match=r"d\.lag\.tau = -1.0 is outside.*\[1e-09"):
        d.add("lag", Lag(), tau=-1.0)
    d.add("cell", RSCell())
    with pytest.raises(ParameterError, match=r"tau_m"):
        d.set("cell.tau_m", 0.0)
    c = lag_chain().compile()
    with pytest.raises(ParameterError, match=r"a\.tau = 0.0 is outside"):
        c.simulate(1.0, 0.01, inputs={"u": 1.0}, params={"a.tau": np.array([0.1, 0.0])},
                   backend=backend)
    with pytest.raises(ParameterError, match=r"unknown parameter 'a.taux'.*a\.tau"):
        c.simulate(1.0, 0.01, inputs={"u": 1.0}, params={"a.taux": 1.0}, backend=backend)


def test_algebraic_loop_names_the_cycle():
    d = Diagram("loop")
    d.add("g1", Gain())
    d.add("g2", Gain())
    d.add("s", Sum("++"))
    d.add("c", Constant())
    d.connect("c.y", "s.u0")
    d.connect("s.y", "g1.u")
    d.connect("g1.y", "g2.u")
    d.connect("g2.y", "s.u1")
    cycle = r"algebraic loop.*(g1 -> g2 -> s|g2 -> s -> g1|s -> g1)"
    with pytest.raises(DiagramError, match=cycle):
        d.compile()


def test_loop_through_state_is_fine(backend):
    d = Diagram("fb")
    d.add("lag", Lag())
    d.add("neg", Gain(), k=-1.0)
    d.add("s", Sum("++"))
    d.add("c", Constant(), value=1.0)
    d.connect("c.y", "s.u0")
    d.connect("lag.y", "neg.u")
    d.connect("neg.y", "s.u1")
    d.connect("s.y", "lag.u")
    r = d.compile().simulate(3.0, 1e-3, backend=backend)
    assert r["lag.y"][-1] == pytest.approx(0.5, abs=1e-3)


def test_simulation_argument_errors(backend):
    c = lag_chain().compile()
    with pytest.raises(SimulationError, match="external input 'u' is not given"):
        c.simulate(1.0, 0.01, backend=backend)
    with pytest.raises(SimulationError, match=r"method 'rk5' is not one of"):
        c.simulate(1.0, 0.01, inputs={"u": 1.0}, method="rk5", backend=backend)
    with pytest.raises(DiagramError, match=r"dt = -0.1 must be a positive"):
        c.simulate(1.0, -0.1, inputs={"u": 1.0}, backend=backend)
    with pytest.raises(SimulationError, match=r"input 'u' is not finite at t = 0.5"):
        c.simulate(1.0, 0.1, inputs={"u": lambda t: np.where(t >= 0.5, np.nan, 0.0)},
                   backend=backend)
    with pytest.raises(SimulationError, match=r"unknown external input 'v'"):
        c.simulate(1.0, 0.1, inputs={"u": 1.0, "v": 2.0}, backend=backend)
    with pytest.raises(SimulationError, match="record"):
        c.simulate(1.0, 0.1, inputs={"u": 1.0}, record=["zz"], backend=backend)


def test_non_finite_state_reports_and_keeps_partial(backend):
    d = Diagram("blow")
    d.add("lag", Lag(), tau=1e-6, k=1.0)
    d.add("c", Constant(), value=1.0)
    d.connect("c.y", "lag.u")
    with pytest.raises(SimulationError, match=r"lag\.y became non-finite") as exc:
        d.compile().simulate(1.0, 0.01, backend=backend)
    assert len(exc.value.partial.time) > 0


def test_bad_param_type_and_period():
    with pytest.raises(ParameterError, match="not a number"):
        Param("a", 1.0).check("blk", "abc")
    with pytest.raises(ParameterError, match="period"):
        Hold(period=-1)


def test_jacobians_and_latex_of_rs_cell():
    cell = RSCell()
    J = cell.jacobians()
    assert J["A"].shape == (2, 2) and J["B"].shape == (2, 5)
    assert J["C"].shape == (2, 2) and J["D"].shape == (2, 5)
    lines = cell.latex()
    assert lines[0].startswith(r"\dot{V} =") and r"\tau_{m}" in lines[1]


def test_sampled_chain_through_feedthrough_sees_fresh_values(backend):
    d = Diagram("chain2")
    d.add("h1", Hold(period=0.1))
    d.add("g", Gain(), k=2.0)
    d.add("h2", Hold(period=0.1))
    d.connect("h1.y", "g.u")
    d.connect("g.y", "h2.u")
    d.expose_input("u", "h1.u")
    r = d.compile().simulate(0.5, 0.05, inputs={"u": lambda t: t}, backend=backend)
    # at each hit h2 holds 2 × the value h1 took at that same hit
    np.testing.assert_allclose(r["h2.y"], 2 * r["h1.y"], atol=1e-12)
    assert r["h2.y"][-1] == pytest.approx(1.0)


def test_abs_of_a_clipped_signal_generates_code():
    """|u| of a signal sympy cannot prove real (here a clipped ratio) must not turn into
    conjugate(...) when the fused system is expanded (sympy re-evaluates Abs on substitution)."""
    import sympy as sp

    from cpgblocks.core.declaration import Equations, State, SymbolicBlock

    class Clip(SymbolicBlock):
        inputs = (Port("a"), Port("b"))
        outputs = (Port("y"),)

        def equations(self, s):
            return Equations(der={}, out={"y": sp.Min(1, sp.Max(-1, s.u.a / (s.u.b - 1)))})

    class AbsLag(SymbolicBlock):
        states = (State("x", 0.0),)
        inputs = (Port("u"),)
        outputs = (Port("x"),)

        def equations(self, s):
            return Equations(der={"x": sp.Abs(s.u.u) - s.x.x}, out={"x": s.x.x})

    d = Diagram("absd")
    d.add("c", Clip())
    d.add("l", AbsLag())
    d.connect("c.y", "l.u")
    d.expose_input("a", "c.a")
    d.expose_input("b", "c.b")
    c = d.compile()
    for backend in ("python", "native"):
        r = c.simulate(1.0, 0.01, inputs={"a": -0.5, "b": 3.0}, backend=backend)
        assert r["l.x"][-1] == pytest.approx(0.25 * (1 - np.exp(-1.0)), abs=1e-8)


class OffsetHold(Hold):
    """Holds u + offset: a sampled block whose update reads a parameter."""

    params = (Param("offset", 0.0, "1", (-10.0, 10.0), "added to each sample"),)

    def update(self, state, u, t, params):
        return u["u"][:, 0] + np.asarray(params["offset"], float)


def test_sampled_block_parameter_override_applies():
    d = Diagram("ov")
    d.add("h", OffsetHold(period=0.1), offset=1.0)
    d.add("g", Gain())
    d.connect("h.y", "g.u")
    d.expose_input("u", "h.u")
    c = d.compile()
    for backend in ("python", "auto"):
        r = c.simulate(0.2, 0.05, inputs={"u": 1.0}, backend=backend)
        assert r["g.y"][-1] == pytest.approx(2.0)
        r = c.simulate(0.2, 0.05, inputs={"u": 1.0}, params={"h.offset": 3.0}, backend=backend)
        assert r["g.y"][-1] == pytest.approx(4.0), backend
