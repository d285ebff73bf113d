"""The hand-written runtime, through the hand-written oscillator test model."""

from __future__ import annotations

import ctypes

import fmpy
import fmpy.validation
import numpy as np
import pytest
from fmi_capture import open_fmu


def _rk4_reference(t_end, h, k=4.0, d=0.5, F=0.3, x0=(1.0, 0.0)):
    def f(x):
        return np.array([x[1], -k * x[0] - d * x[1] + F])

    x = np.array(x0, float)
    out = [x[0]]
    for _ in range(int(round(t_end / h))):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x[0])
    return np.array(out)


@pytest.mark.parametrize("version", [2, 3])
def test_oscillator_validates(fmu, version):
    assert fmpy.validation.validate_fmu(str(fmu("Oscillator", version))) == []


@pytest.mark.parametrize("version", [2, 3])
def test_cosimulation_is_rk4_at_the_internal_step(fmu, version):
    # communication step 10 ms, internal step 1 ms: ten RK4 steps per doStep
    res = fmpy.simulate_fmu(str(fmu("Oscillator", version)), fmi_type="CoSimulation",
                            stop_time=2.0, output_interval=0.01, start_values={"F": 0.3})
    ref = _rk4_reference(2.0, 1e-3)[::10]
    assert res["y"].shape == ref.shape
    assert np.max(np.abs(res["y"] - ref)) < 1e-12


@pytest.mark.parametrize("version", [2, 3])
def test_internal_step_is_a_parameter(fmu, version):
    res = fmpy.simulate_fmu(str(fmu("Oscillator", version)), fmi_type="CoSimulation",
                            stop_time=1.0, output_interval=0.1,
                            start_values={"F": 0.3, "internalStepSize": 0.05})
    ref = _rk4_reference(1.0, 0.05)[::2]
    assert np.max(np.abs(res["y"] - ref)) < 1e-12


@pytest.mark.parametrize("version", [2, 3])
def test_model_exchange_euler_and_sample_hold(fmu, version):
    h = 1e-3
    res = fmpy.simulate_fmu(str(fmu("Oscillator", version)), fmi_type="ModelExchange",
                            solver="Euler", step_size=h, output_interval=h, stop_time=1.0,
                            record_events=False, start_values={"F": 0.3})
    x, v, ys = 1.0, 0.0, []
    for _ in range(1000):
        x, v = x + h * v, v + h * (-4.0 * x - 0.5 * v + 0.3)
        ys.append(x)
    assert np.max(np.abs(res["y"][1:] - ys)) < 1e-12
    # y_held is y at the last 0.1 s sample hit
    held = res["y_held"]
    for k in range(len(res)):
        last = (k // 100) * 100
        assert held[k] == pytest.approx(res["y"][last], abs=1e-15)


def _instantiate(path, version, kind, name="inst"):
    o = open_fmu(path, version, kind, name)
    return o.fmu, o.vr


def _init(f, version):
    if version == 2:
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
    else:
        f.enterInitializationMode(startTime=0.0)
    f.exitInitializationMode()


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_state_roundtrip_and_serialisation(fmu, version):
    f, vr = _instantiate(fmu("Oscillator", version), version, "cs")
    get = f.getReal if version == 2 else f.getFloat64
    _init(f, version)
    t = 0.0
    for _ in range(50):
        f.doStep(t, 0.01)
        t += 0.01
    state = f.getFMUState() if version == 3 else f.getFMUstate()
    ser = f.serializeFMUState(state) if version == 3 else f.serializeFMUstate(state)
    y_mid, t_mid = get([vr["y"]])[0], t
    for _ in range(30):
        f.doStep(t, 0.01)
        t += 0.01
    y_end = get([vr["y"]])[0]
    if version == 3:
        f.setFMUState(state)
    else:
        f.setFMUstate(state)
    assert get([vr["y"]])[0] == y_mid
    t = t_mid
    for _ in range(30):
        f.doStep(t, 0.01)
        t += 0.01
    assert get([vr["y"]])[0] == y_end
    restored = f.deserializeFMUState(ser) if version == 3 else f.deSerializeFMUstate(ser)
    if version == 3:
        f.setFMUState(restored)
        f.freeFMUState(restored)
        f.freeFMUState(state)
    else:
        f.setFMUstate(restored)
        f.freeFMUstate(restored)
        f.freeFMUstate(state)
    assert get([vr["y"]])[0] == y_mid
    f.terminate()
    f.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
def test_directional_derivatives_of_the_oscillator(fmu, version):
    f, vr = _instantiate(fmu("Oscillator", version), version, "me")
    _init(f, version)
    unknowns = [vr["der(x)"], vr["der(v)"], vr["y"], vr["y_held"]]
    cols = {}
    for name in ("x", "v", "F"):
        cols[name] = f.getDirectionalDerivative(unknowns, [vr[name]], [1.0])
    J = np.array([cols["x"], cols["v"], cols["F"]]).T
    np.testing.assert_array_equal(J, [[0, 1, 0], [-4, -0.5, 1], [1, 0, 0], [0, 0, 0]])
    f.terminate()
    f.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
def test_instances_are_independent(fmu, version):
    path = fmu("Oscillator", version)
    a, vr = _instantiate(path, version, "cs", "a")
    b, _ = _instantiate(path, version, "cs", "b")
    (a.setReal if version == 2 else a.setFloat64)([vr["k"]], [1.0])
    (b.setReal if version == 2 else b.setFloat64)([vr["k"]], [9.0])
    for f in (a, b):
        _init(f, version)
    for i in range(100):
        a.doStep(i * 0.01, 0.01)
        b.doStep(i * 0.01, 0.01)
    ya = (a.getReal if version == 2 else a.getFloat64)([vr["y"]])[0]
    yb = (b.getReal if version == 2 else b.getFloat64)([vr["y"]])[0]
    ra = _rk4_reference(1.0, 1e-3, k=1.0, F=0.0)[-1]
    rb = _rk4_reference(1.0, 1e-3, k=9.0, F=0.0)[-1]
    assert ya == pytest.approx(ra, abs=1e-12)
    assert yb == pytest.approx(rb, abs=1e-12)
    for f in (a, b):
        f.terminate()
        f.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
def test_load_unload_reload(fmu, version):
    path = str(fmu("Oscillator", version))
    finals = []
    for _ in range(5):
        res = fmpy.simulate_fmu(path, fmi_type="CoSimulation", stop_time=0.5,
                                output_interval=0.05, start_values={"F": 0.3})
        finals.append(res["y"][-1])
    assert len(set(finals)) == 1
    assert finals[0] == pytest.approx(_rk4_reference(0.5, 1e-3)[-1], abs=1e-12)


def test_binary_exports_only_fmi_symbols(fmu):
    unzip = fmpy.extract(str(fmu("Oscillator", 3)))
    lib = ctypes.CDLL(f"{unzip}/binaries/x86_64-linux/Oscillator.so")
    assert hasattr(lib, "fmi3DoStep")
    assert not hasattr(lib, "inst_do_step")  # the runtime stays hidden
    assert not hasattr(lib, "model_evaluate")
