"""The Modelica Reference FMUs 0.0.39 imported as units and run by the master, against the
results of fmusim of the same release (``tests/data/reference_fmus/``, README there) and closed
forms. Each test prints what it compared and the largest difference (docs/cosim.md has the
table)."""

from __future__ import annotations

import csv
import logging
import math
from pathlib import Path

import numpy as np
import pytest

from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import FmuError
from cpgblocks.cosim.fmu_unit import FmuUnit
from cpgblocks.cosim.master import cosimulate

DATA = Path(__file__).parents[1] / "data" / "reference_fmus"
KIND = {"cs": "co-simulation", "me": "model-exchange"}


def fmu(name: str, version: int) -> Path:
    return DATA / f"fmi{version}" / f"{name}.fmu"


def fmusim(name: str, version: int, kind: str, pick: str = "last") -> dict[str, np.ndarray]:
    """fmusim's columns; at an event time (two rows) the row before (``pick="first"``) or
    after (``"last"``) the event."""
    with open(DATA / "fmusim" / f"{name}_fmi{version}_{kind}.csv", newline="") as f:
        header, *rows = list(csv.reader(f))
    by_time: dict[float, list[str]] = {}
    for row in rows:
        t = round(float(row[0]), 9)
        if pick == "last" or t not in by_time:
            by_time[t] = row
    kept = list(by_time.values())
    return {h: np.array([r[j] for r in kept]) for j, h in enumerate(header)}


def numbers(col: np.ndarray) -> np.ndarray:
    """A column of numbers, or of space-separated arrays (one row per time)."""
    return np.array([[float(x) for x in str(c).split()] for c in col]).squeeze()


def run(unit: FmuUnit, t_end: float, step: float, inputs=None, ordering="gauss-seidel"):
    d = Diagram("host")
    d.add("u", unit)
    for p in unit.inputs:
        d.expose_input(p.name, f"u.{p.name}", size=p.size, unit=p.unit)
    return cosimulate(d, t_end, step, inputs=inputs or {}, ordering=ordering)


#: fmusim writes 16 significant digits: agreement to that is "exact"
PRINTED = 1e-15


def worst(res, ref: dict[str, np.ndarray], names: list[str], relative: bool = False) -> float:
    """The largest difference of ``names`` between the master's result and fmusim's rows at
    the master's communication points (fmusim's rows at event times in between are skipped;
    ``relative``: divided by max(1, |fmusim|))."""
    t_ref = ref["time"].astype(float)
    k = np.searchsorted(res.time, t_ref - 1e-9)
    on_grid = (k < len(res.time)) & (np.abs(res.time[np.minimum(k, len(res.time) - 1)]
                                            - t_ref) < 1e-9)
    rows = k[on_grid]
    assert len(rows) >= min(len(res.time), 10), "fmusim's rows miss the master's grid"
    out = 0.0
    for n in names:
        want = numbers(ref[n][on_grid])
        diff = np.abs(np.asarray(res[f"u.{n}"])[rows] - want)
        if relative:
            diff = diff / np.maximum(1.0, np.abs(want))
        out = max(out, float(np.max(diff)))
    return out


# -- BouncingBall: state events -------------------------------------------------------------------
FIRST_BOUNCE = math.sqrt(2 * 1.0 / 9.81)  # h(0) = 1 m, g = 9.81 m/s², v(0) = 0


@pytest.mark.parametrize("version", [2, 3])
def test_bouncing_ball_me_bounces_on_time_and_comes_to_rest_as_fmusim(version):
    unit = FmuUnit(fmu("BouncingBall", version), 0.01, interface="model-exchange")
    state = unit.initial_state({}, 1)
    h = [1.0]
    for k in range(300):
        state = unit.update(state, {}, k * 0.01, {})
        h.append(float(state.y[0, 0]))
    bounces = [t for kind, t in state.instances[0].me.event_log if kind == "state"]
    state.close()
    assert abs(bounces[0] - FIRST_BOUNCE) < 1e-6
    ref = fmusim("BouncingBall", version, "me")
    t_ref = fmusim_event_times("BouncingBall", version)
    assert len(bounces) == len(t_ref) == 11, (bounces, t_ref)
    gap = max(abs(a - b) for a, b in zip(bounces, t_ref, strict=True))
    grid = np.round(np.arange(301) * 0.01, 9)
    want = {round(float(t), 9): float(x) for t, x in zip(ref["time"], ref["h"], strict=True)}
    dh = float(np.max(np.abs(np.array(h) - np.array([want[t] for t in grid]))))
    print(f"BouncingBall FMI {version} ME: first bounce {bounces[0]!r} (analytic "
          f"{FIRST_BOUNCE!r}), bounce times vs fmusim {gap:.2e} s, h vs fmusim {dh:.2e} m")
    assert gap < 1e-6 and dh < 1e-6
    assert h[-1] < 1e-300 and float(ref["h"][-1]) < 1e-300  # at rest on the floor


def fmusim_event_times(name: str, version: int) -> list[float]:
    """The times at which fmusim wrote two rows (events)."""
    with open(DATA / "fmusim" / f"{name}_fmi{version}_me.csv", newline="") as f:
        times = [float(r[0]) for r in list(csv.reader(f))[1:]]
    return [a for a, b in zip(times, times[1:], strict=False) if a == b]


@pytest.mark.parametrize("version", [2, 3])
def test_bouncing_ball_cs_equals_fmusim(version):
    res = run(FmuUnit(fmu("BouncingBall", version), 0.01), 3.0, 0.01)
    d = worst(res, fmusim("BouncingBall", version, "cs"), ["h", "v"])
    print(f"BouncingBall FMI {version} CS: h, v vs fmusim {d:.2e}")
    assert d <= 4 * PRINTED


# -- Stair: time events and terminateSimulation --------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["cs", "me"])
def test_stair_terminates_cleanly_at_9_s_with_its_results(version, kind, caplog):
    # fmusim steps 0.1 s over the FMI 3 fixedInternalStepSize 0.2 s, as here
    unit = FmuUnit(fmu("Stair", version), 0.1, interface=KIND[kind], strict_step=False)
    with caplog.at_level(logging.INFO):
        res = run(unit, 10.0, 0.1)
    assert res.meta["terminated"] == {"unit": "u", "time": pytest.approx(9.0)}
    assert res.time[-1] == pytest.approx(9.0)
    assert any("asked to terminate the simulation at t = 9" in r.getMessage()
               for r in caplog.records)
    d = worst(res, fmusim("Stair", version, kind), ["counter"])
    print(f"Stair FMI {version} {kind.upper()}: ends at {res.time[-1]:.6g} s, counter vs "
          f"fmusim {d:.2e}")
    assert d == 0.0 and res["u.counter"][-1] == 10


# -- Feedthrough: every type, outputs at t = 0 from the inputs at t = 0 --------------------------
def feedthrough_inputs(version: int) -> dict:
    """The piecewise inputs of ``Feedthrough_fmiV_input.csv`` as the master's inputs: the
    continuous ones linear, the discrete ones switching at 0.5 s."""
    with open(DATA / "fmusim" / f"Feedthrough_fmi{version}_input.csv", newline="") as f:
        header, *rows = list(csv.reader(f))
    out = {}
    for j, name in enumerate(header[1:], start=1):
        before, after = float(rows[0][j]), float(rows[2][j])
        if "continuous" in name:
            out[name] = (np.array([0.0, 0.5, 1.0]),
                         np.array([float(rows[0][j]), float(rows[1][j]), float(rows[3][j])]))
        else:
            out[name] = (lambda b, a: lambda t: a if t >= 0.5 - 1e-9 else b)(before, after)
    return out


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["cs", "me"])
def test_feedthrough_runs_with_all_its_ports_exactly_as_fmusim(version, kind):
    unit = FmuUnit(fmu("Feedthrough", version), 0.1, interface=KIND[kind])
    assert "String_input" in unit.ignored and "String_output" in unit.ignored
    assert ("Binary_input" in unit.ignored) == (version == 3)
    res = run(unit, 1.0, 0.1, inputs=feedthrough_inputs(version))
    # model exchange: a discrete input set at t acts from t on, so the row before the event
    ref = fmusim("Feedthrough", version, kind, pick="first" if kind == "me" else "last")
    names = [p.name for p in unit.outputs]
    floats32 = [n for n in names if n.startswith("Float32")]
    d = worst(res, ref, [n for n in names if n not in floats32], relative=True)
    for n in floats32:  # fmusim prints single precision with 7 digits
        assert np.array_equal(np.float32(res[f"u.{n}"][::1]), np.float32(numbers(ref[n])))
    print(f"Feedthrough FMI {version} {kind.upper()}: {len(names)} outputs vs fmusim {d:.2e} "
          "(relative)")
    assert d <= PRINTED
    assert res["u.Float64_continuous_output"][0] == 1.5  # y(0) = u(0)


def test_outputs_at_t0_come_from_the_inputs_at_t0():
    unit = FmuUnit(fmu("Feedthrough", 2), 0.1)
    inputs = {p.name: 1.0 for p in unit.inputs}  # Enumeration_input: 1 is its first item
    inputs["Float64_continuous_input"] = 5.0
    res = run(unit, 0.2, 0.1, inputs=inputs)
    assert res["u.Float64_continuous_output"][0] == 5.0


def test_string_values_are_set_and_read_where_the_fmu_has_them():
    unit = FmuUnit(fmu("Feedthrough", 3), 0.1, {"String_input": "hello",
                                                  "Binary_input": b"\x01\x02"})
    state = unit.initial_state({}, 1)
    try:
        assert state.read("String_output") == [["hello"]]
        assert state.read("Binary_output") == [[b"\x01\x02"]]
    finally:
        state.close()


# -- StateSpace: FMI 3 arrays and structural parameters ------------------------------------------
STATE_SPACE = {"n": 2, "A": [[0, 1], [-2, -0.5]], "B": [1, 0, 0, 0, 1, 0],
               "C": [[1, 0], [0, 1], [1, 1]], "x0": [1, 0]}


@pytest.mark.parametrize("kind", ["cs", "me"])
def test_state_space_with_a_set_and_n_reconfigured(kind):
    step = 0.1 if kind == "cs" else 0.01
    unit = FmuUnit(fmu("StateSpace", 3), step, STATE_SPACE, interface=KIND[kind],
                   strict_step=False)
    assert unit.sizes["A"] == 4 and unit.sizes["x0"] == 2
    inputs = {"u": [1.0, 2.0, 3.0]}
    res = run(unit, 2.0, step, inputs=inputs)
    d = worst(res, fmusim("StateSpace", 3, kind), ["y"])
    print(f"StateSpace FMI 3 {kind.upper()} (n = 2, A set): y vs fmusim {d:.2e}")
    assert d < (4 * PRINTED if kind == "cs" else 1e-7)


def test_state_space_errors_name_the_value_and_what_is_allowed():
    with pytest.raises(FmuError, match=r"A = .* has 3 value\(s\); allowed: 4 numbers"):
        FmuUnit(fmu("StateSpace", 3), 0.1, {**STATE_SPACE, "A": [1, 2, 3]},
                interface="model-exchange").initial_state({}, 1)
    with pytest.raises(FmuError, match=r"structural parameter n = 7 cannot size array 'A'; "
                                       r"allowed: an integer from 1 to 5"):
        FmuUnit(fmu("StateSpace", 3), 0.1, {"n": 7}, interface="model-exchange")
    with pytest.raises(FmuError, match=r"x0 = 'abc' is not a number"):
        FmuUnit(fmu("StateSpace", 3), 0.1, {"x0": "abc"},
                interface="model-exchange").initial_state({}, 1)
    with pytest.raises(FmuError, match=r"A = \[\[0, 1\], \[-2\]\] is a ragged nested sequence; "
                                       r"allowed: 4 numbers \(flat or nested, row-major\)"):
        FmuUnit(fmu("StateSpace", 3), 0.1, {**STATE_SPACE, "A": [[0, 1], [-2]]},
                interface="model-exchange").initial_state({}, 1)
    with pytest.raises(FmuError, match=r"A = \[\[0, 1\], \[-2, 'q'\]\] is not a number"):
        FmuUnit(fmu("StateSpace", 3), 0.1, {**STATE_SPACE, "A": [[0, 1], [-2, "q"]]},
                interface="model-exchange").initial_state({}, 1)


# -- fixedInternalStepSize, Scheduled Execution ---------------------------------------------------
def test_fixed_internal_step_binds_co_simulation_only():
    with pytest.raises(FmuError, match="fixedInternalStepSize 1 s"):
        FmuUnit(fmu("StateSpace", 3), 0.1)
    FmuUnit(fmu("StateSpace", 3), 0.1, interface="model-exchange")
    FmuUnit(fmu("Resource", 3), 0.1, interface="model-exchange")


def test_scheduled_execution_only_is_named_unsupported():
    with pytest.raises(FmuError) as err:
        FmuUnit(fmu("Clocks", 3), 0.1)
    assert "only the Scheduled Execution interface" in str(err.value)
    assert "\n" not in str(err.value)


# -- Resource, VanDerPol, Dahlquist --------------------------------------------------------------
@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("kind", ["cs", "me"])
def test_resource_reads_its_file_as_fmusim(version, kind):
    # fmusim steps 0.1 s over the FMI 3 fixedInternalStepSize 1 s, as here
    unit = FmuUnit(fmu("Resource", version), 0.1, interface=KIND[kind], strict_step=False)
    res = run(unit, 1.0, 0.1)
    d = worst(res, fmusim("Resource", version, kind), ["y"])
    print(f"Resource FMI {version} {kind.upper()}: y vs fmusim {d:.2e}")
    assert d == 0.0 and res["u.y"][0] == 97  # 'a' in resources/y.txt


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name, t_end, names, me_tol", [
    ("VanDerPol", 20.0, ["x0", "x1"], 1e-7), ("Dahlquist", 2.0, ["x"], 1e-9)])
def test_continuous_models_as_fmusim(version, name, t_end, names, me_tol):
    cs = run(FmuUnit(fmu(name, version), 0.1), t_end, 0.1)
    d_cs = worst(cs, fmusim(name, version, "cs"), names)
    me = run(FmuUnit(fmu(name, version), 0.01, interface="model-exchange"), t_end, 0.01)
    d_me = worst(me, fmusim(name, version, "me"), names)
    print(f"{name} FMI {version}: CS vs fmusim {d_cs:.2e}, ME (RK4 at 10 ms) vs fmusim's "
          f"CVODE {d_me:.2e}")
    assert d_cs <= 4 * PRINTED * 10 and d_me < me_tol
    if name == "Dahlquist":  # der(x) = -k x, x(0) = 1, k = 1
        assert np.max(np.abs(me["u.x"] - np.exp(-me.time))) < 1e-9


def test_the_scheduler_stops_at_a_terminated_fmu_with_a_clear_error():
    d = Diagram("host")
    d.add("u", FmuUnit(fmu("Stair", 2), 0.1))
    with pytest.raises(FmuError, match=r"after it asked to terminate the simulation at "
                                       r"t = 9 s"):
        d.compile().simulate(10.0, 0.1)
