"""Misuse and bad values: an error status and a logged message naming the variable."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from ctypes import POINTER, c_double

import numpy as np
import pytest
from fmi_capture import FMICallException, initialise, open_fmu

VERSIONS = [2, 3]


def _expect_error(call, o, *fragments):
    with pytest.raises(FMICallException) as info:
        call()
    assert info.value.status >= 2  # discard, error or fatal
    msg = o.last()
    for frag in fragments:
        assert frag in msg, msg
    return msg


@pytest.mark.parametrize("version", VERSIONS)
def test_step_before_initialisation(fmu, version):
    o = open_fmu(fmu("Oscillator", version), version)
    _expect_error(lambda: o.fmu.doStep(0.0, 0.01), o, "DoStep", "illegal call", "instantiated")
    o.fmu.freeInstance()


@pytest.mark.parametrize("version", VERSIONS)
def test_fixed_parameter_after_initialisation(fmu, version):
    o = open_fmu(fmu("Oscillator", version), version)
    o.set(["k"], [2.0])  # allowed before
    initialise(o)
    _expect_error(lambda: o.set(["k"], [3.0]), o, '"k"', "fixed", "step mode")
    assert o.get(["k"]) == [2.0]
    o.fmu.freeInstance()


@pytest.mark.parametrize("version", VERSIONS)
def test_bad_value_reference(fmu, version):
    o = open_fmu(fmu("Oscillator", version), version)
    initialise(o)
    get = o.fmu.getReal if version == 2 else o.fmu.getFloat64
    set_ = o.fmu.setReal if version == 2 else o.fmu.setFloat64
    _expect_error(lambda: get([999]), o, "value reference 999")
    _expect_error(lambda: set_([12345], [1.0]), o, "value reference 12345")
    o.fmu.freeInstance()


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("h", [0.0, -0.01, float("nan")])
def test_bad_step(fmu, version, h):
    o = open_fmu(fmu("Oscillator", version), version)
    initialise(o)
    _expect_error(lambda: o.fmu.doStep(0.0, h), o, "communicationStepSize")
    o.fmu.doStep(0.0, 0.01)  # still usable
    o.fmu.freeInstance()


@pytest.mark.parametrize("version", VERSIONS)
def test_wrong_communication_point(fmu, version):
    o = open_fmu(fmu("Oscillator", version), version)
    initialise(o)
    _expect_error(lambda: o.fmu.doStep(5.0, 0.01), o, "currentCommunicationPoint")
    o.fmu.freeInstance()


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_input_is_rejected(fmu, version, value):
    o = open_fmu(fmu("Oscillator", version), version)
    initialise(o)
    _expect_error(lambda: o.set(["F"], [value]), o, '"F"', "not a finite number")
    assert o.get(["F"]) == [0.0]
    o.fmu.freeInstance()


@pytest.mark.parametrize("version", VERSIONS)
def test_out_of_range_parameter(fmu, version):
    o = open_fmu(fmu("Oscillator", version), version)
    _expect_error(lambda: o.set(["k"], [-1.0]), o, '"k"', "-1", "allowed range", "[0")
    _expect_error(lambda: o.set(["internalStepSize"], [0.0]), o, "internalStepSize")
    o.fmu.freeInstance()


@pytest.mark.parametrize("version", VERSIONS)
def test_cross_parameter_check_at_initialisation(fmu, version):
    o = open_fmu(fmu("Oscillator", version), version)
    o.set(["k", "d"], [0.0, 50.0])
    if version == 2:
        o.fmu.setupExperiment(startTime=0.0)
    o.fmu.enterInitializationMode() if version == 2 else o.fmu.enterInitializationMode(0.0)
    _expect_error(o.fmu.exitInitializationMode, o, '"d"', "50")
    o.fmu.freeInstance()


@pytest.mark.parametrize("version", VERSIONS)
def test_outputs_and_time_cannot_be_set(fmu, version):
    o = open_fmu(fmu("Oscillator", version), version)
    initialise(o)
    _expect_error(lambda: o.set(["y"], [1.0]), o, 'output "y"', "cannot be set")
    _expect_error(lambda: o.set(["time"], [1.0]), o, '"time"')
    o.fmu.freeInstance()


@pytest.mark.parametrize("version", VERSIONS)
def test_model_exchange_rejects_bad_states(fmu, version):
    o = open_fmu(fmu("Oscillator", version), version, "me")
    initialise(o)
    (o.fmu.newDiscreteStates if version == 2 else o.fmu.updateDiscreteStates)()
    o.fmu.enterContinuousTimeMode()
    x = np.array([np.nan, 0.0])
    px = x.ctypes.data_as(POINTER(c_double))
    _expect_error(lambda: o.fmu.setContinuousStates(px, 2), o, 'state "x"', "nan")
    _expect_error(lambda: o.fmu.setContinuousStates(px, 3), o, "3 states given")
    _expect_error(lambda: o.fmu.setTime(float("inf")), o, "not finite")
    o.fmu.freeInstance()


@pytest.mark.parametrize("version", VERSIONS)
def test_nonfinite_state_in_step_is_an_error(fmu, spec, version):
    # a 1 ns lag is violently unstable for RK4 at a 1 s internal step: the state blows up
    o = open_fmu(fmu("Lag", version), version)
    o.set(["Lag.tau", "internalStepSize"], [1e-9, 1.0])
    initialise(o)
    o.set(["u"], [1.0])
    with pytest.raises(FMICallException):
        for k in range(200):
            o.fmu.doStep(float(k), 1.0)
    assert "became" in o.last() and "Lag.y" in o.last()
    o.fmu.freeInstance()


_DOUBLE_FREE = textwrap.dedent("""
    import ctypes, sys, fmpy
    path, version = sys.argv[1], int(sys.argv[2])
    md = fmpy.read_model_description(path)
    d = fmpy.extract(path)
    plat = "linux64" if version == 2 else "x86_64-linux"
    lib = ctypes.CDLL(f"{d}/binaries/{plat}/Oscillator.so")
    if version == 2:
        f = lib.fmi2Instantiate
        f.restype = ctypes.c_void_p
        token = md.guid.encode()
        c = f(b"x", 1, token, None, None, 0, 0)  # NULL callbacks: tolerated
        free = lib.fmi2FreeInstance
        step = lib.fmi2DoStep
        step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
    else:
        f = lib.fmi3InstantiateCoSimulation
        f.restype = ctypes.c_void_p
        f.argtypes = [ctypes.c_char_p, ctypes.c_char_p] + [ctypes.c_void_p] * 10
        c = f(b"x", md.guid.encode(), None, None, None, None, None, None, None, None, None, None)
        free = lib.fmi3FreeInstance
    assert c, "instantiate failed"
    free.argtypes = [ctypes.c_void_p]
    free(c)
    free(c)       # double free: ignored
    free(None)    # NULL: ignored
    get = lib.fmi2GetReal if version == 2 else lib.fmi3GetFloat64
    get.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p,
                    ctypes.c_size_t]
    status = get(c, None, 0, None, 0)  # use after free: rejected
    bad = f(b"y", b"{not-the-token}", *([None] * (5 if version == 2 else 10)))
    print("ok", status, bad)
""")


@pytest.mark.parametrize("version", VERSIONS)
def test_double_free_and_use_after_free_do_not_crash(fmu, version):
    res = subprocess.run([sys.executable, "-c", _DOUBLE_FREE, str(fmu("Oscillator", version)),
                          str(version)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["ok", "3", "None"]  # fmiError, and no instance for a bad token


@pytest.mark.parametrize("version", VERSIONS)
def test_corrupt_serialized_state_is_rejected(fmu, version):
    o = open_fmu(fmu("Oscillator", version), version)
    initialise(o)
    o.fmu.doStep(0.0, 0.01)
    if version == 3:
        state = o.fmu.getFMUState()
        data = bytearray(o.fmu.serializeFMUState(state))
    else:
        state = o.fmu.getFMUstate()
        data = bytearray(o.fmu.serializeFMUstate(state))
    data[96:160] = b"\xff" * 64  # NaNs in the body (after the 96-byte header)
    deserialize = o.fmu.deserializeFMUState if version == 3 else o.fmu.deSerializeFMUstate
    _expect_error(lambda: deserialize(bytes(data)), o, "corrupt")
    data2 = bytearray(data)
    data2[:8] = b"garbage!"
    _expect_error(lambda: deserialize(bytes(data2)), o, "not a serialized state")
    o.fmu.freeInstance()
