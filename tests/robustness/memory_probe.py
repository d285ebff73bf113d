"""Long runs and many instances in a process of their own, printing its resident memory (MiB)
at regular points: ``python memory_probe.py KIND N [FMU]``, one ``MiB`` value a line, then
``done SECONDS``.

KIND is ``rs``/``pepper`` (N native runs at 1 ms of the forced RS pair, 300 s, or of Pepper's
arm, 120 s), ``steps`` (N doSteps of 1 ms through an FMU in fmpy), ``load`` (N fmpy load /
instantiate / step / free cycles), ``raw`` (N fmi2Instantiate / fmi2FreeInstance on one loaded
library) or ``unit`` (N FmuUnit create / simulate / close cycles, also printing how many entries
``$TMPDIR`` holds)."""

from __future__ import annotations

import gc
import os
import pathlib
import sys
import tempfile
import time
from ctypes import byref

import numpy as np

DT = 0.001


def rss_mib() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2 ** 20


def native(kind: str, runs: int) -> None:
    from cpgblocks.controllers.pepper_left_arm import pepper_left_arm
    from cpgblocks.controllers.reference import forced_rs_pair
    from cpgblocks.sweep.inputs import forcing_inputs, scenario_inputs

    t_end = 300.0 if kind == "rs" else 120.0
    if kind == "rs":
        compiled, inputs = forced_rs_pair().compile(dt=DT), forcing_inputs([{}], t_end, DT)
        record = ["VE"]
    else:
        compiled = pepper_left_arm(servo_factory="simple").compile(dt=DT)
        inputs, record = scenario_inputs([{}], t_end, DT), ["pos_LShoulderRoll"]
    for _ in range(runs):
        res = compiled.simulate(t_end, DT, inputs=inputs, backend="native", record=record,
                                progress=False)
        assert len(res.time) == round(t_end / DT) + 1
        del res
        gc.collect()
        print(f"{rss_mib():.3f}", flush=True)


def fmpy_cycles(kind: str, n: int, path: str) -> None:
    import fmpy
    from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CoSimulation

    md = fmpy.read_model_description(path)
    unzip = fmpy.extract(path, unzipdir=tempfile.mkdtemp(prefix="memory-probe-"))
    every = max(1, n // 8)

    def slave():
        return FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                         modelIdentifier=md.coSimulation.modelIdentifier, instanceName="i")

    def started():
        fmu = slave()
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        return fmu

    vr = {v.name: v.valueReference for v in md.modelVariables}
    if kind == "steps":
        fmu = started()
        for k in range(n):
            fmu.setReal([vr["F"]], [float(np.sin(2 * np.pi * 0.5 * k * DT))])
            fmu.doStep(k * DT, DT)
            if k % every == 0:
                print(f"{rss_mib():.3f}", flush=True)
        assert np.isfinite(fmu.getReal([vr["sigma_s"]])[0])
    elif kind == "load":
        for k in range(n):
            fmu = started()
            fmu.doStep(0.0, DT)
            fmu.terminate()
            fmu.freeInstance()  # also unloads the library (fmpy)
            del fmu
            if k % every == 0:
                gc.collect()
                print(f"{rss_mib():.3f}", flush=True)
    else:  # raw
        fmu = slave()
        where = pathlib.Path(unzip, "resources").as_uri().encode()
        for k in range(n):
            c = fmu.fmi2Instantiate(b"i", fmi2CoSimulation, md.guid.encode(), where,
                                    byref(defaultCallbacks), 0, 0)
            assert c
            fmu.fmi2FreeInstance(c)
            if k % every == 0:
                print(f"{rss_mib():.3f}", flush=True)


def unit_cycles(n: int, path: str) -> None:
    from cpgblocks.cosim.fmu_unit import FmuUnit

    for k in range(n):
        unit = FmuUnit(path, period=0.01)
        params = {p.name: np.asarray(p.default) for p in unit.params}
        state = unit.initial_state(params, 1)
        for j in range(50):
            unit.update(state, {"F": np.array([[np.sin(0.1 * j)]]), "pos_mes": np.zeros((1, 1))},
                        0.01 * j, params)
        assert np.all(np.isfinite(state.y))
        state.close()
        del unit, state
        gc.collect()
        if k % max(1, n // 8) == 0:
            print(f"{rss_mib():.3f} {len(os.listdir(tempfile.gettempdir()))}", flush=True)


if __name__ == "__main__":
    kind, n = sys.argv[1], int(sys.argv[2])
    t0 = time.monotonic()
    if kind in ("rs", "pepper"):
        native(kind, n)
    elif kind == "unit":
        unit_cycles(n, sys.argv[3])
    else:
        fmpy_cycles(kind, n, sys.argv[3])
    print(f"done {time.monotonic() - t0:.2f}", flush=True)
