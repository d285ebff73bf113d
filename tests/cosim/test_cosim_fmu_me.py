"""Richer import: a model-exchange-only FMU with Integer and Boolean ports, time and state
events, integrated by the unit with the scheduler's RK4 (hand-written FMU, ``foreign_me/``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import FmuError
from cpgblocks.cosim.fmu_unit import FmuUnit
from cpgblocks.cosim.master import cosimulate

TAU = 0.1
HALF = 0.2505  # off the 10 ms grid: a missed time event costs ~1e-2, not 1e-6


def square(t: float, amplitude: float = 2.0, half: float = HALF) -> float:
    return amplitude * (1 if int(math.floor(t / half + 1e-12)) % 2 == 0 else -1)


def lag_closed_form(t: float, amplitude: float = 2.0) -> float:
    """x(t) of der(x) = (square - x)/tau, x(0) = 0, piece by piece between flips."""
    x, t0, k = 0.0, 0.0, 0
    while t0 < t - 1e-15:
        t1 = min(t, (k + 1) * HALF)
        level = amplitude * (1 if k % 2 == 0 else -1)
        x = level + (x - level) * math.exp(-(t1 - t0) / TAU)
        if t1 >= (k + 1) * HALF - 1e-15:
            k += 1
        t0 = t1
    return x


def _wave(fmu, period=0.01):
    d = Diagram("wave")
    d.add("sq", FmuUnit(fmu, period=period, start_values={"half_period": HALF}))
    d.expose_input("amp", "sq.amplitude")
    d.expose_input("on", "sq.enable")
    d.expose_output("y", "sq.y")
    return d


def test_ports_types_and_interface(square_wave_fmu):
    u = FmuUnit(square_wave_fmu, period=0.01)
    assert u.interface == "model-exchange"
    assert [p.name for p in u.inputs] == ["amplitude", "enable"]
    assert [p.name for p in u.outputs] == ["level", "crossings", "positive", "y"]
    assert [v.type for v in (u.port_variables["amplitude"], u.port_variables["positive"])] == [
        "Integer", "Boolean"]
    with pytest.raises(FmuError, match="has no co-simulation interface; allowed: model-exchange"):
        FmuUnit(square_wave_fmu, period=0.01, interface="co-simulation")


def test_rk4_with_time_and_state_events_matches_the_closed_form(square_wave_fmu):
    res = cosimulate(_wave(square_wave_fmu), 2.0, 0.01, inputs={"amp": 2.0, "on": 1.0})
    exact = np.array([lag_closed_form(t) for t in res.time])
    # RK4 at 10 ms on a 0.1 s lag; the flips at k·0.2505 s are met exactly (time events)
    assert np.max(np.abs(res["y"] - exact)) < 1e-5
    assert np.ptp(res["y"]) > 3.0
    # the Integer output is the square wave at the communication points (row k: t_k)
    level = np.asarray(res["sq.level"])[1:]
    assert np.array_equal(level, [square(t) for t in res.time[1:]])
    # state events at the step boundaries: x crossed 0 once at the start and after each flip
    # whose crossing (ln 2 · tau later) falls before t = 2 s
    flips = [k * HALF for k in range(1, 10) if k * HALF + math.log(2) * TAU < 2.0]
    assert res["sq.crossings"][-1] == 1 + len(flips) == 8
    assert set(np.unique(res["sq.positive"])) == {0.0, 1.0}


def test_discrete_inputs_convert_explicitly(square_wave_fmu):
    t = np.arange(0, 1.0001, 0.01)
    amp = (t, np.where(t < 0.5, 1.4, 3.0))  # 1.4 rounds to 1
    res = cosimulate(_wave(square_wave_fmu), 1.0, 0.01, inputs={"amp": amp, "on": 0.7})
    assert res["sq.level"][10] == 1.0 and res["sq.level"][-1] == -3.0
    off = cosimulate(_wave(square_wave_fmu), 1.0, 0.01, inputs={"amp": 2.0, "on": 0.2})
    assert np.all(np.asarray(off["sq.level"])[1:] == 0.0) and np.all(off["y"] == 0.0)
    with pytest.raises(FmuError, match=r"input amplitude = 3000000000.0 .* outside Integer's "
                                       r"range \[-2147483648, 2147483647\]"):
        cosimulate(_wave(square_wave_fmu), 0.1, 0.01, inputs={"amp": 3e9, "on": 1.0})


def test_model_exchange_and_integer_ports_drive_a_joint_cpg(square_wave_fmu, cosim_out):
    from cpgblocks.fmi.build import build_fmu
    from cpgblocks.fmi.catalog import entry
    from cpgblocks.fmi.export import diagram_spec

    c = entry("JointCPG").make().compile(dt=1e-3)
    cpg_fmu = build_fmu(diagram_spec(c.diagram, "JointCPG", compiled=c), 2,
                        cosim_out / "fmi2" / "JointCPG.fmu")
    H = 0.01
    d = _wave(square_wave_fmu, H)
    d.add("cpg", FmuUnit(cpg_fmu, period=H))
    d.connect("sq.level", "cpg.F")  # an Integer output drives the CPG's real input
    d.expose_input("pos", "cpg.pos_mes")
    d.expose_output("offset", "cpg.offset")
    res = cosimulate(d, 3.0, H, inputs={"amp": 1.0, "on": 1.0, "pos": 0.0})
    # the same CPG fed the closed-form square wave: Gauss-Seidel hands the CPG at t_k the
    # wave's value at t_k + H (the ME unit has already stepped)
    ref_d = Diagram("ref")
    ref_d.add("cpg", FmuUnit(cpg_fmu, period=H))
    ref_d.expose_input("F", "cpg.F")
    ref_d.expose_input("pos", "cpg.pos_mes")
    ref_d.expose_output("offset", "cpg.offset")
    ref = cosimulate(ref_d, 3.0, H, inputs={"F": lambda t: square(t + H, 1.0), "pos": 0.0})
    assert np.max(np.abs(res["offset"][1:] - ref["offset"][1:])) < 1e-12
    assert np.ptp(res["offset"]) > 0.05  # the CPG moves
    # in the scheduler, next to nothing symbolic, the same FMUs run as sampled units
    sched = d.compile().simulate(3.0, H, inputs={"amp": 1.0, "on": 1.0, "pos": 0.0},
                                 backend="python")
    assert np.ptp(sched["offset"]) > 0.05


def test_fmi3_typed_and_array_ports(typed_fmi3_fmu):
    import fmpy.validation

    assert fmpy.validation.validate_fmu(str(typed_fmi3_fmu)) == []
    u = FmuUnit(typed_fmi3_fmu, period=0.1)
    assert [(p.name, p.size) for p in u.inputs] == [
        ("count", 1), ("gain", 1), ("on", 1), ("scale", 1), ("v", 3)]
    assert [(p.name, p.size) for p in u.outputs] == [
        ("total", 1), ("next", 1), ("off", 1), ("half", 1), ("w", 3)]
    d = Diagram("typed")
    d.add("t", u)
    for name in ("count", "gain", "on", "scale"):
        d.expose_input(name, f"t.{name}")
    d.expose_input("v", "t.v", size=3)
    v = np.array([1.0, -2.0, 0.5])
    inputs = {"count": 2.4, "gain": 3.0, "on": 0.9, "scale": 0.1, "v": v}
    res = cosimulate(d, 1.0, 0.1, inputs=inputs)
    scale32 = float(np.float32(0.1))  # Float32 input: single precision
    assert np.array_equal(res["t.w"][-1], v * 3 * scale32)
    assert res["t.total"][-1] == 2 * 10  # Int32: 2.4 rounds to 2, summed over 10 steps
    assert res["t.next"][-1] == 4.0 and res["t.off"][-1] == 0.0
    assert res["t.half"][-1] == float(np.float32(scale32 / 2))
    with pytest.raises(FmuError, match=r"input gain = -1.0 .* outside UInt32's range"):
        cosimulate(d, 0.2, 0.1, inputs={**inputs, "gain": -1.0})
    with pytest.raises(FmuError, match="overflows Float32"):
        cosimulate(d, 0.2, 0.1, inputs={**inputs, "scale": 1e40})


def _lag_closed_form(t, tau: float, omega: float):
    """y(t) of τ dy/dt = sin(ωt) − y, y(0) = 0."""
    wt = omega * tau
    return (np.sin(omega * t) - wt * np.cos(omega * t) + wt * np.exp(-t / tau)) / (1 + wt**2)


@pytest.mark.parametrize("version", [2, 3])
def test_inputs_at_the_rk4_stages_converge_at_fourth_order(cosim_out, version):
    """A model-exchange Lag driven by an external sine: the master sets the input at every RK4
    stage, so the error against the closed form falls as h⁴ (held over the step, as a unit's
    output is, it falls as h)."""
    from cpgblocks.blocks.basic import SineSource
    from cpgblocks.cosim.block_unit import BlockUnit
    from cpgblocks.fmi.export import export_named

    lag = export_named("Lag", version, cosim_out)
    tau, omega, t_end = 0.1, 2 * np.pi * 2.0, 1.0

    def error(h, held=False):
        d = Diagram("lag")
        d.add("lag", FmuUnit(lag, period=h, interface="model-exchange"))
        if held:  # the same sine as a unit's output: known at the communication points only
            d.add("src", BlockUnit(SineSource(), h), SineSource__frequency=2.0)
            d.connect("src.y", "lag.u")
        else:
            d.expose_input("u", "lag.u")
        res = cosimulate(d, t_end, h, inputs={} if held else {"u": lambda t: np.sin(omega * t)})
        return np.max(np.abs(res["lag.y"] - _lag_closed_form(res.time, tau, omega)))

    e1, e2 = error(0.02), error(0.01)
    assert e2 < 1e-6 and 12 < e1 / e2 < 20  # fourth order
    h1, h2 = error(0.02, held=True), error(0.01, held=True)
    assert h2 > 100 * e2 and 1.5 < h1 / h2 < 3  # first order


def _with_clock(fmu, out, causality: str, before: bytes):
    """``fmu`` with a triggered FMI 3 Clock of ``causality`` declared before ``before``."""
    import zipfile

    clock = (f'<Clock name="tick" valueReference="999" causality="{causality}" '
             'variability="discrete" intervalVariability="triggered"/>\n    ').encode()
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                assert before in data
                data = data.replace(before, clock + before, 1)
            zout.writestr(item, data)
    return out


def test_fmi3_clocks_the_unit_cannot_drive_are_refused(typed_fmi3_fmu, oscillator_fmu,
                                                       tmp_path):
    """Co-simulation without event mode: a local clock is the FMU's own business, an input or
    output clock is refused as a port; model exchange: every clock is refused."""
    anchor = b'<Int32 name="count"'
    for causality in ("input", "output"):
        fmu = _with_clock(typed_fmi3_fmu, tmp_path / f"{causality}.fmu", causality, anchor)
        with pytest.raises(FmuError, match=f"{causality} 'tick' has type Clock; allowed: Real"):
            FmuUnit(fmu, period=0.1)
    local = FmuUnit(_with_clock(typed_fmi3_fmu, tmp_path / "local.fmu", "local", anchor),
                    period=0.1)
    assert "tick" not in [p.name for p in local.inputs + local.outputs]
    osc = _with_clock(oscillator_fmu(3), tmp_path / "osc.fmu", "local", b"<Float64")
    assert FmuUnit(osc, period=0.01).interface == "co-simulation"
    with pytest.raises(FmuError, match=r"clock 'tick' \(local\): FMI 3 clocks are not supported "
                                       "in model exchange"):
        FmuUnit(osc, period=0.01, interface="model-exchange")
