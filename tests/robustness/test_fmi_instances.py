"""Probes of FMU instances used as a careless or a busy user would: instances of one FMU stepped
interleaved, or from threads at once, give each the numbers it gives alone (no state shared
between instances); a unit's state used after it was closed is one clear error, not a numpy
message."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
import threading

import fmpy
import numpy as np
import pytest
from fmpy.fmi2 import FMU2Slave
from probes import cli_env

from cpgblocks.cli import main
from cpgblocks.core.errors import FmuError
from cpgblocks.cosim.fmu_unit import FmuUnit
from cpgblocks.lowering.c_compiler import find_compiler

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


@pytest.fixture(scope="module")
def lag_fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("lag")
    assert main(["fmu", "build", "Lag", "--out", str(out)]) == 0
    return {v: out / f"fmi{v}" / "Lag.fmu" for v in (2, 3)}


@pytest.mark.timeout_s(60)
@pytest.mark.parametrize("version", [2, 3])
def test_a_closed_state_is_an_fmu_error_naming_it(lag_fmus, version):
    unit = FmuUnit(lag_fmus[version], period=0.01)
    params = {p.name: np.asarray(p.default) for p in unit.params}
    tau = float(params["Lag_tau"])
    state = unit.initial_state(params, 2)
    unit.update(state, {"u": np.ones((2, 1))}, 0.0, params)
    # the lag's step response after one period, 1 − exp(−h/τ), up to the FMU's RK4 error
    assert np.allclose(state.y, 1 - math.exp(-0.01 / tau), atol=1e-9)
    state.close()
    assert state.closed
    calls = {
        "update at t = 0.01 s": lambda: unit.update(state, {"u": np.ones((2, 1))}, 0.01, params),
        "settle at t = 0.01 s": lambda: unit.settle(state, {"u": np.ones((2, 1))}, 0.01, params),
        "reading y": lambda: state.read("y"),
    }
    for what, call in calls.items():
        with pytest.raises(FmuError) as e:
            call()
        msg = str(e.value)
        assert f"FMU unit Lag: {what} after close()" in msg and "instance is closed" in msg
        assert "\n" not in msg and "reshape" not in msg
    state.close()  # closing twice is harmless


@pytest.fixture(scope="module")
def joint_cpg(tmp_path_factory):
    out = tmp_path_factory.mktemp("joint")
    assert main(["fmu", "build", "JointCPG", "--fmi", "2", "--out", str(out)]) == 0
    path = out / "fmi2" / "JointCPG.fmu"
    return path, fmpy.read_model_description(str(path)), fmpy.extract(str(path), str(out / "x"))


class _Instance:
    """One FMI 2 instance of the plastic CPG of one joint, driven by F = a·sin(2π f t)."""

    def __init__(self, fmu, name: str, hz: float, amplitude: float, tau_m: float):
        path, md, unzip = fmu
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.hz, self.amplitude = hz, amplitude
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, instanceName=name,
                             modelIdentifier=md.coSimulation.modelIdentifier)
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.setReal([self.vr["E.tau_m"], self.vr["Fl.tau_m"]], [tau_m, tau_m])
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.out = [self.vr[n] for n in ("range", "offset", "sigma_s")]
        self.trace: list[list[float]] = []

    def step(self, k: int, h: float = 0.001) -> None:
        t = k * h
        self.fmu.setReal([self.vr["F"]], [self.amplitude * math.sin(2 * math.pi * self.hz * t)])
        self.fmu.doStep(t, h)
        self.trace.append(self.fmu.getReal(self.out))

    def close(self) -> np.ndarray:
        self.fmu.terminate()
        self.fmu.freeInstance()
        return np.array(self.trace)


SETS = [(0.5, 1.0, 0.35), (0.9, 0.3, 0.25), (1.3, 0.7, 0.3), (0.2, 1.5, 0.4)]


def _alone(fmu, i: int, steps: int) -> np.ndarray:
    inst = _Instance(fmu, f"alone{i}", *SETS[i])
    for k in range(steps):
        inst.step(k)
    return inst.close()


@pytest.mark.timeout_s(60)
def test_two_instances_stepped_interleaved_match_each_alone(joint_cpg):
    steps = 3000
    want = [_alone(joint_cpg, i, steps) for i in range(2)]
    assert not np.array_equal(want[0], want[1])  # the two runs differ: sharing would show
    a, b = (_Instance(joint_cpg, f"i{i}", *SETS[i]) for i in range(2))
    for k in range(steps):
        a.step(k)
        b.step(k)
    for got, ref in zip((a.close(), b.close()), want, strict=True):
        assert np.array_equal(got, ref)  # bit for bit


@pytest.mark.timeout_s(60)
def test_four_threads_one_instance_each_match_each_alone(joint_cpg):
    steps = 20_000
    want = [_alone(joint_cpg, i, steps) for i in range(4)]
    got: dict[int, np.ndarray] = {}

    def run(i: int) -> None:
        got[i] = _alone(joint_cpg, i, steps)

    threads = [threading.Thread(target=run, args=(i,)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(50)
    assert sorted(got) == [0, 1, 2, 3]
    assert all(np.array_equal(got[i], want[i]) for i in range(4))


#: FMI 2 calls a careless user makes on the lag's FMU, each printed as ``RESULT WHAT ok`` or
#: ``RESULT WHAT error STATUS`` after the FMU's log line (fmpy's logger prints it): run in a
#: process of its own, since a runtime that failed here could crash.
MISUSE = textwrap.dedent("""
    import ctypes, sys
    import fmpy
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave
    path = sys.argv[1]
    md = fmpy.read_model_description(path)
    unzip = fmpy.extract(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}

    def new(name):
        f = FMU2Slave(guid=md.guid, unzipDirectory=unzip, instanceName=name,
                      modelIdentifier=md.coSimulation.modelIdentifier)
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        return f

    def started(f):
        f.enterInitializationMode()
        f.exitInitializationMode()
        return f

    def attempt(what, call):
        try:
            call()
            print("RESULT", what, "ok", flush=True)
        except FMICallException as e:
            print("RESULT", what, "error", e.status, flush=True)

    a = new("a")
    for v in ("nan", "inf", "1e-300"):
        attempt(f"internalStepSize={v}", lambda: a.setReal([vr["internalStepSize"]], [float(v)]))
    for v in ("nan", "inf"):
        attempt(f"Lag.tau={v}", lambda: a.setReal([vr["Lag.tau"]], [float(v)]))
    started(a)
    for v in ("nan", "inf", "-inf"):
        attempt(f"u={v}", lambda: a.setReal([vr["u"]], [float(v)]))
    attempt("step", lambda: a.doStep(0.0, 0.01))
    b = started(new("b"))
    sa = a.getFMUstate()
    attempt("set-foreign-state", lambda: b.setFMUstate(sa))
    attempt("free-via-other", lambda: b.freeFMUstate(sa))
    attempt("set-own-state", lambda: a.setFMUstate(sa))
    a.freeFMUstate(sa)
    attempt("set-freed-state", lambda: a.setFMUstate(sa))
    attempt("step-after", lambda: a.doStep(0.01, 0.01))
    lib, c = b.dll, b.component
    lib.fmi2FreeInstance.argtypes = [ctypes.c_void_p]
    lib.fmi2FreeInstance(c)
    lib.fmi2FreeInstance(c)  # twice: ignored
    get = lib.fmi2GetReal
    get.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
    print("RESULT use-after-free status", get(c, None, 0, None), flush=True)
""")


@pytest.mark.timeout_s(60)
def test_fmi2_misuse_is_refused_and_the_instance_stays_usable(lag_fmus):
    res = subprocess.run([sys.executable, "-c", MISUSE, str(lag_fmus[2])], env=cli_env(),
                         capture_output=True, text=True, timeout=50)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    results = {ln.split()[1]: (" ".join(ln.split()[2:]), lines[k - 1] if k else "")
               for k, ln in enumerate(lines) if ln.startswith("RESULT ")}
    # bad values: an error status, and the log names the variable and what is allowed
    for what, said in [("internalStepSize=nan", '"internalStepSize" = nan is not a finite'),
                       ("internalStepSize=inf", '"internalStepSize" = inf is not a finite'),
                       ("internalStepSize=1e-300", "outside its allowed range [1"),
                       ("Lag.tau=nan", '"Lag.tau" = nan is not a finite'),
                       ("Lag.tau=inf", '"Lag.tau" = inf is not a finite'),
                       ("u=nan", '"u" = nan is not a finite'), ("u=-inf", '"u" = -inf is not')]:
        outcome, logged = results[what]
        assert outcome == "error 3" and said in logged, (what, outcome, logged)
    # states: another instance's, one freed, or freed through the wrong instance: refused
    for what in ("set-foreign-state", "free-via-other", "set-freed-state"):
        outcome, logged = results[what]
        assert outcome == "error 3" and "not a state of this instance" in logged, what
    assert results["step"][0] == results["set-own-state"][0] == "ok"
    assert results["step-after"][0] == "ok"  # still usable after every refusal
    assert results["use-after-free"][0] == "status 3"  # freed twice, then called: an error
