"""The native path against the Python path: same names, guards, decimation, and values."""

from __future__ import annotations

import logging

import numpy as np
import pytest

import cpgblocks.native.build as native_build
from cpgblocks.blocks.basic import Constant, Gain
from cpgblocks.blocks.conditioning import SampleHold, WindowRange
from cpgblocks.blocks.neurons import RSCell
from cpgblocks.controllers.pepper_left_arm import pepper_left_arm
from cpgblocks.controllers.reference import forced_rs_pair
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import ParameterError, SimulationError
from cpgblocks.native import compiler_available, native_model, simulate_native
from cpgblocks.scenarios import hand_trajectory

pytestmark = pytest.mark.skipif(not compiler_available(), reason="no C compiler")


@pytest.fixture(scope="module")
def rs_pair():
    return forced_rs_pair().compile()


def forcing(t):
    return np.sin(2 * np.pi * 0.5 * t)


def both(compiled, t_end, dt, **kw):
    py = compiled.simulate(t_end, dt, backend="python", progress=False, **kw)
    nat = compiled.simulate(t_end, dt, backend="native", progress=False, **kw)
    return py, nat


def assert_same(py, nat, tol=1e-12):
    assert nat.names == py.names
    assert nat.guards == py.guards
    np.testing.assert_array_equal(nat.time, py.time)
    for n in py.names:
        assert nat[n].shape == py[n].shape, n
        np.testing.assert_allclose(nat[n], py[n], rtol=0, atol=tol, err_msg=n)


@pytest.mark.parametrize("method", ["rk4", "heun", "euler"])
def test_rs_pair_matches_python(rs_pair, method):
    py, nat = both(rs_pair, 5.0, 1e-3, inputs={"F": forcing}, method=method)
    assert_same(py, nat)
    assert nat.meta["backend"] == "native"
    assert nat.meta["method"] == method


def test_record_selection_and_decimation(rs_pair):
    for every, t_end in ((7, 2.0), (5, 2.0), (1, 0.5)):
        py, nat = both(rs_pair, t_end, 1e-3, inputs={"F": forcing}, record=["VE", "F"],
                       record_every=every)
        assert_same(py, nat)
        assert nat.names == ["E.V", "F"]
        assert nat["VE"].shape == (len(py.time),)


def test_batch_of_parameter_sets(rs_pair):
    tau = np.array([0.3, 0.35, 0.4, 0.5])
    py, nat = both(rs_pair, 3.0, 1e-3, inputs={"F": forcing}, params={"E.tau_m": tau},
                   record=["E.V", "Fl.y"])
    assert nat["E.V"].shape == (3001, 4)
    assert_same(py, nat)
    # member i equals the single run with that parameter
    one = rs_pair.simulate(3.0, 1e-3, backend="native", inputs={"F": forcing},
                           params={"E.tau_m": 0.4}, record=["E.V"])
    np.testing.assert_array_equal(one["E.V"], nat["E.V"][:, 2])


def test_batched_inputs_and_start_values(rs_pair):
    t = np.linspace(0, 2, 201)
    vals = np.stack([np.sin(t), np.cos(3 * t), 0 * t], axis=-1)  # (T, B=3)
    py, nat = both(rs_pair, 2.0, 1e-3, inputs={"F": (t, vals)}, batch=3,
                   x0={"E.V": np.array([0.1, 0.0, -0.2])})
    assert_same(py, nat)


def test_guards_are_counted(rs_pair):
    # A_f = 1e-7 below the floor A_min = 1e-6 engages the A_f_floor guard on every step
    c = forced_rs_pair(A_f=1e-7).compile()
    py, nat = both(c, 1.0, 1e-3, inputs={"F": 0.0})
    assert py.guards["E.A_f_floor"] == 1000
    assert nat.guards == py.guards


def _sampled_diagram():
    d = Diagram("sampled")
    d.add("src", Gain(), k=2.0)
    d.add("hold", SampleHold(0.01))
    d.add("win", WindowRange(window=0.05, period=0.005))
    d.add("g", Gain(), k=0.5)
    d.add("one", Constant(), value=1.0)
    d.add("E", RSCell())
    d.expose_input("F", "src.u")
    d.connect("src.y", "hold.u")
    d.connect("hold.y", "E.F")
    d.connect("E.V", "win.u")
    d.connect("win.range", "g.u")
    d.connect("g.y", "E.y_other")
    d.connect("one.y", "E.sigma_s", "E.A_f", "E.eps")
    return d.compile()


@pytest.mark.parametrize("mode", ["c", "python"])
def test_sampled_blocks_twins_and_python(mode):
    c = _sampled_diagram()
    py = c.simulate(2.0, 1e-3, backend="python", inputs={"F": forcing})
    nat = simulate_native(c, 2.0, 1e-3, backend="native", sampled=mode, inputs={"F": forcing})
    assert nat.meta["sampled"] == mode
    assert_same(py, nat)
    assert np.ptp(nat["win.range"]) > 0.01  # the window did move


def test_sampled_batch_and_decimation():
    c = _sampled_diagram()
    kw = dict(inputs={"F": forcing}, params={"E.tau_m": np.array([0.3, 0.4])},
              record_every=3)
    py = c.simulate(1.0, 1e-3, backend="python", **kw)
    for mode in ("c", "python"):
        nat = simulate_native(c, 1.0, 1e-3, backend="native", sampled=mode, **kw)
        assert_same(py, nat)


@pytest.mark.parametrize("servo", ["simple", None])
def test_pepper_left_arm_matches_python(servo):
    from cpgblocks.controllers.pepper_left_arm import pepper_left_arm
    from cpgblocks.scenarios import hand_trajectory

    c = pepper_left_arm(servo).compile()
    t = np.arange(0, 3.0001, 0.001)
    fh, fv = hand_trajectory("frequency", t)
    py, nat = both(c, 3.0, 1e-3, inputs={"F_H": (t, fh), "F_V": (t, fv)})
    assert_same(py, nat, tol=1e-11)
    assert len(c.system.sampled) == 5 and nat.meta["sampled"] == "c"


def test_errors_match_python(rs_pair):
    with pytest.raises(SimulationError, match="backend 'fortran' is not one of"):
        rs_pair.simulate(1.0, 1e-3, backend="fortran", inputs={"F": 0.0})
    with pytest.raises(SimulationError, match="method 'rk5'"):
        rs_pair.simulate(1.0, 1e-3, backend="native", method="rk5", inputs={"F": 0.0})
    with pytest.raises(ParameterError, match="unknown parameter 'E.tau'"):
        rs_pair.simulate(1.0, 1e-3, backend="native", params={"E.tau": 1.0}, inputs={"F": 0})
    with pytest.raises(SimulationError, match="external input 'F' is not given"):
        rs_pair.simulate(1.0, 1e-3, backend="native")
    with pytest.raises(SimulationError, match="unknown signal to record"):
        rs_pair.simulate(1.0, 1e-3, backend="native", inputs={"F": 0.0}, record=["nope"])
    with pytest.raises(SimulationError, match="sampled = 'x'"):
        simulate_native(rs_pair, 1.0, 1e-3, backend="native", sampled="x", inputs={"F": 0.0})


def test_non_finite_state_raises_with_partial(rs_pair):
    with pytest.raises(SimulationError, match="became non-finite") as info:
        rs_pair.simulate(1.0, 1e-3, backend="native", inputs={"F": 0.0},
                         params={"E.tau_m": 1e-4, "E.tau_s": 1e-4}, x0={"E.y": 1e200})
    part = info.value.partial
    assert part.time.shape[0] < 1001
    assert set(part.names) == set(rs_pair.simulate(0.01, 1e-3, backend="python",
                                                   inputs={"F": 0.0}).names)


def test_no_compiler_falls_back_with_a_message(rs_pair, monkeypatch, caplog):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    monkeypatch.setattr("shutil.which", lambda name: None)
    c = forced_rs_pair().compile()  # fresh: nothing cached on it
    with caplog.at_level(logging.WARNING):
        res = c.simulate(0.5, 1e-3, inputs={"F": forcing})
    assert "no C compiler found" in caplog.text
    assert "backend" not in res.meta
    with pytest.raises(SimulationError, match="no C compiler found"):
        c.simulate(0.5, 1e-3, backend="native", inputs={"F": forcing})


def test_library_is_cached_by_content(rs_pair, tmp_path, monkeypatch):
    monkeypatch.setenv("CPGBLOCKS_CACHE", str(tmp_path))
    a = native_model(forced_rs_pair().compile())
    b = native_model(forced_rs_pair(sigma_s=3.0).compile())  # same structure, other values
    assert a.path == b.path and str(tmp_path) in a.path
    c = native_model(forced_rs_pair(inhibition="paper").compile()
                     if _has_paper_inhibition() else _sampled_diagram())
    assert c.path != a.path


def _has_paper_inhibition() -> bool:
    try:
        forced_rs_pair(inhibition="paper")
    except Exception:
        return False
    return True


def test_diagram_without_states_or_inputs():
    d = Diagram("nostate")
    d.add("c", Constant(), value=2.0)
    d.add("g", Gain(), k=3.0)
    d.connect("c.y", "g.u")
    d.expose_output("y", "g.y")
    py, nat = both(d.compile(), 0.01, 1e-3)
    assert_same(py, nat)
    np.testing.assert_array_equal(nat["y"], np.full(11, 6.0))
    assert nat.meta["sampled"] is None


def test_failed_build_falls_back_once(rs_pair, monkeypatch, caplog):
    import cpgblocks.native.simulate as ns

    calls = []

    def broken(compiled, twins, batch):
        calls.append(1)
        raise SimulationError("native: the C compiler rejected the generated code")

    monkeypatch.setattr(ns, "_build_model", broken)
    c = forced_rs_pair().compile()
    with caplog.at_level(logging.WARNING):
        for _ in range(3):
            res = c.simulate(0.05, 1e-3, inputs={"F": 0.0})
    assert "backend" not in res.meta and len(calls) == 1
    assert caplog.text.count("rejected the generated code") == 1


def test_members_run_in_pairs_match_single_runs(rs_pair):
    # five members: two lockstep pairs and one alone; each equals its own single run
    tau = np.array([0.3, 0.33, 0.36, 0.4, 0.5])
    nat = rs_pair.simulate(2.0, 1e-3, backend="native", inputs={"F": forcing},
                           params={"E.tau_m": tau}, record=["E.V", "Fl.V"], progress=False)
    for i, v in enumerate(tau):
        one = rs_pair.simulate(2.0, 1e-3, backend="native", inputs={"F": forcing},
                               params={"E.tau_m": float(v)}, record=["E.V", "Fl.V"],
                               progress=False)
        np.testing.assert_array_equal(one["E.V"], nat["E.V"][:, i])
        np.testing.assert_array_equal(one["Fl.V"], nat["Fl.V"][:, i])


def _partial_of_failing_batch(rs_pair, tau, tau_s, y0):
    """The partial result (and its rows) of a 1 s batch in which a member becomes non-finite."""
    with pytest.raises(SimulationError, match="became non-finite") as info:
        rs_pair.simulate(1.0, 1e-3, backend="native", inputs={"F": forcing},
                         params={"E.tau_m": tau, "E.tau_s": tau_s},
                         x0={"E.y": y0}, record=["E.V"], progress=False)
    part = info.value.partial
    rows = part.time.shape[0]
    assert 0 < rows < 1001
    return part, rows


def test_a_failing_member_leaves_its_partner_intact(rs_pair):
    # member 1 (paired with 0) blows up; 0 and 2 agree with their single runs up to the failure
    tau = np.array([0.35, 1e-4, 0.4])
    tau_s = np.array([0.3, 1e-4, 0.3])
    y0 = np.array([0.0, 1e200, 0.0])
    part, rows = _partial_of_failing_batch(rs_pair, tau, tau_s, y0)
    for i in (0, 2):
        one = rs_pair.simulate(1.0, 1e-3, backend="native", inputs={"F": forcing},
                               params={"E.tau_m": float(tau[i]), "E.tau_s": float(tau_s[i])},
                               x0={"E.y": 0.0}, record=["E.V"], progress=False)
        np.testing.assert_array_equal(part["E.V"][:, i], one["E.V"][:rows])


def lanes_of(compiled) -> int:
    """Members per SIMD lane group of the library built here (8, 4 or 2)."""
    return native_model(compiled).lib.cpg_lanes()


def test_lanes_follow_the_compiler_target(rs_pair):
    assert lanes_of(rs_pair) in (2, 4, 8)


@pytest.mark.parametrize("method", ["rk4", "heun", "euler"])
def test_members_in_lanes_match_single_runs(rs_pair, method):
    # one group of SIMD lanes, a lockstep pair, one alone
    tau = np.linspace(0.3, 0.5, lanes_of(rs_pair) + 3)
    nat = rs_pair.simulate(2.0, 1e-3, backend="native", inputs={"F": forcing}, method=method,
                           params={"E.tau_m": tau}, record=["E.V", "Fl.y"], progress=False)
    assert nat.guards == rs_pair.simulate(2.0, 1e-3, backend="python", inputs={"F": forcing},
                                          method=method, params={"E.tau_m": tau},
                                          record=["E.V"], progress=False).guards
    for i, v in enumerate(tau):
        one = rs_pair.simulate(2.0, 1e-3, backend="native", inputs={"F": forcing},
                               method=method, params={"E.tau_m": float(v)},
                               record=["E.V", "Fl.y"], progress=False)
        # the same operations per lane, every exp from the same vector exp: equal to the bit
        np.testing.assert_array_equal(one["E.V"], nat["E.V"][:, i])
        np.testing.assert_array_equal(one["Fl.y"], nat["Fl.y"][:, i])


@pytest.mark.parametrize("lanes", [2, 4])
def test_narrower_lane_groups_match_single_runs(lanes, tmp_path, monkeypatch):
    # the groups of an AVX2 or SSE2 build (chosen here by the flags): members still equal their
    # single runs, lockstep pairs and lone members included
    monkeypatch.setenv("CPGBLOCKS_CACHE", str(tmp_path))
    monkeypatch.setattr(native_build, "lane_flags", lambda cc: (f"-DCPG_LANES={lanes}",))
    c = _sampled_diagram()
    assert lanes_of(c) == lanes
    tau = np.linspace(0.3, 0.45, 2 * lanes + 3)
    kw = dict(inputs={"F": forcing}, record=["E.V", "win.range"], progress=False)
    nat = c.simulate(1.0, 1e-3, backend="native", params={"E.tau_m": tau}, **kw)
    for i, v in enumerate(tau):
        one = c.simulate(1.0, 1e-3, backend="native", params={"E.tau_m": float(v)}, **kw)
        for name in ("E.V", "win.range"):
            np.testing.assert_array_equal(one[name], nat[name][:, i], err_msg=f"{name} {i}")


def test_guards_are_counted_in_lanes():
    # A_f below A_min engages the floor guard on every step of every member, lanes included
    c = forced_rs_pair().compile()
    n = lanes_of(c) + 3
    py, nat = both(c, 1.0, 1e-3, inputs={"F": 0.0}, params={"A_f.value": np.full(n, 1e-7)})
    assert py.guards["E.A_f_floor"] == 1000 * n
    assert nat.guards == py.guards


def test_a_guard_reading_nothing_batched_is_counted_for_every_member():
    # A_f = 1e-7 shared by every member (only tau_m is batched) engages the floor guard on every
    # step of each of them: 1000 steps times n members on both paths
    c = forced_rs_pair(A_f=1e-7).compile()
    n = lanes_of(c) + 3
    py, nat = both(c, 1.0, 1e-3, inputs={"F": 0.0}, params={"E.tau_m": np.linspace(0.3, 0.4, n)})
    assert py.guards["E.A_f_floor"] == 1000 * n
    assert nat.guards == py.guards


def test_a_failing_lane_leaves_the_other_lanes_intact(rs_pair):
    # member 2 of the first lane group blows up; the others go on to their single runs
    n = lanes_of(rs_pair) + 1
    tau, tau_s, y0 = np.full(n, 0.35), np.full(n, 0.3), np.zeros(n)
    tau[2], tau_s[2], y0[2] = 1e-4, 1e-4, 1e200
    part, rows = _partial_of_failing_batch(rs_pair, tau, tau_s, y0)
    one = rs_pair.simulate(1.0, 1e-3, backend="native", inputs={"F": forcing},
                           params={"E.tau_m": 0.35, "E.tau_s": 0.3}, x0={"E.y": 0.0},
                           record=["E.V"], progress=False)
    for i in (i for i in range(n) if i != 2):
        np.testing.assert_array_equal(part["E.V"][:, i], one["E.V"][:rows])


def test_sampled_blocks_in_lanes_match_python():
    # members with sampled twins: a lane group (hits per lane) and one member alone
    c = _sampled_diagram()
    kw = dict(inputs={"F": forcing},
              params={"E.tau_m": np.linspace(0.3, 0.45, lanes_of(c) + 1)}, record_every=2)
    py = c.simulate(1.0, 1e-3, backend="python", **kw)
    nat = simulate_native(c, 1.0, 1e-3, backend="native", sampled="c", **kw)
    assert_same(py, nat)


def test_pepper_left_arm_members_in_lanes_match_single_runs():
    # sampled twins on the lane arrays, exp waves with remainders: each member equals its
    # single run to the bit
    c = pepper_left_arm().compile()
    t = np.arange(0, 0.5001, 0.001)
    fh, fv = hand_trajectory("frequency", t)
    n = lanes_of(c) + 1
    inputs = {"F_H": (t, fh), "F_V": (t, fv)}
    tau = float(next(p.value for p in c.system.params if p.name == "cpg1.E.tau_m"))
    gains = np.linspace(0.8, 1.2, n)
    nat = c.simulate(0.5, 1e-3, backend="native", inputs=inputs,
                     params={"cpg1.E.tau_m": tau * gains}, progress=False)
    assert nat.meta["sampled"] == "c"
    for i, g in enumerate(gains):
        one = c.simulate(0.5, 1e-3, backend="native", inputs=inputs,
                         params={"cpg1.E.tau_m": float(tau * g)}, progress=False)
        for name in one.names:
            np.testing.assert_array_equal(one[name], nat[name][:, i],
                                          err_msg=f"{name}, member {i}")
