"""FMI tools no one here wrote: the Open Simulation Platform's libcosim runs the FMI 2 FMUs as
fmpy does, ecos runs two instances of one FMU as fmpy does, and FMU Manipulation Toolbox's
checker (XSD and the standard's semantic rules) passes every FMU of the catalog."""

from __future__ import annotations

import logging
import re
import zipfile

import fmpy
import numpy as np
import pytest

from cpgblocks.fmi.catalog import catalog

NAMES = list(catalog())
H = 0.01
STEPS = 200


@pytest.mark.parametrize("name", ["JointCPG", "PepperLeftArm"])
def test_libcosim_agrees_with_fmpy(fmu, name):
    pytest.importorskip("libcosimpy", reason="libcosimpy (dev extra) is not installed")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    path = str(fmu(name, 2))
    md = fmpy.read_model_description(path)
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    inputs = {v: 0.3 + 0.1 * k for k, v in enumerate(
        v for v in md.modelVariables if v.causality == "input")}
    execution = CosimExecution.from_step_size(round(H * 1e9))  # ns
    slave = execution.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name=name))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    for v, value in inputs.items():
        assert execution.real_initial_value(slave, v.valueReference, value)
    rows = []
    for _ in range(STEPS):
        assert execution.step()
        rows.append(observer.last_real_values(slave, [v.valueReference for v in outputs]))
    osp = np.array(rows)
    ref = fmpy.simulate_fmu(path, fmi_type="CoSimulation", stop_time=STEPS * H,
                            output_interval=H, start_values={v.name: x for v, x in inputs.items()},
                            output=[v.name for v in outputs])
    gap = max(float(np.max(np.abs(osp[:, i] - ref[v.name][1:STEPS + 1])))
              for i, v in enumerate(outputs))
    assert gap <= 1e-12
    assert max(np.ptp(osp[:, i]) for i in range(len(outputs))) > 0.01  # the outputs move


def _fmpy_rows(path, name, inputs, pos, outputs) -> np.ndarray:
    """fmpy's FMI 2 co-simulation of ``path``, inputs set at each communication point."""
    from fmpy.fmi2 import FMU2Slave

    md = fmpy.read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = FMU2Slave(guid=md.guid, unzipDirectory=fmpy.extract(path), instanceName=name,
                  modelIdentifier=md.coSimulation.modelIdentifier)
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.setReal([vr["F"], vr["pos_mes"]], [inputs(0.0), pos])
    f.enterInitializationMode()
    f.exitInitializationMode()
    rows = []
    for k in range(STEPS):
        f.setReal([vr["F"]], [inputs(k * H)])
        f.doStep(k * H, H)
        rows.append(f.getReal([vr[o] for o in outputs]))
    f.terminate()
    f.freeInstance()
    return np.array(rows)


def test_ecos_runs_two_instances_of_one_fmu_as_fmpy_does(fmu):
    """ecos unloads and reloads an FMU's library between the instantiations of its models;
    both instances of one FMU must still answer (the runtime keeps no process-wide list of
    instances that the reload would wipe)."""
    try:
        from ecospy import EcosSimulation, EcosSimulationStructure
    except (ImportError, OSError) as exc:  # OSError: its library's libtbb.so.12 is missing
        pytest.skip(f"ecospy (dev extra) does not load: {exc}")

    path = str(fmu("JointCPG", 2))
    outputs = ("offset", "range", "sigma_s")
    hands = {"a": lambda t: 0.8 * np.sin(2 * np.pi * 0.5 * t),
             "b": lambda t: 0.5 * np.sin(2 * np.pi * 0.3 * t)}
    pos = {"a": 0.1, "b": -0.2}
    structure = EcosSimulationStructure()
    for n in hands:
        structure.add_model(n, path)
    sim = EcosSimulation(structure=structure, step_size=H)
    for n in hands:
        sim.set_real(f"{n}::F", hands[n](0.0))
        sim.set_real(f"{n}::pos_mes", pos[n])
    sim.init()
    rows = {n: [] for n in hands}
    for k in range(STEPS):
        for n in hands:
            sim.set_real(f"{n}::F", hands[n](k * H))
        sim.step()
        for n in hands:
            rows[n].append([sim.get_real(f"{n}::{o}") for o in outputs])
    sim.terminate()
    sim.free()
    for n in hands:
        ref = _fmpy_rows(path, n, hands[n], pos[n], outputs)
        gap = float(np.max(np.abs(np.array(rows[n]) - ref)))
        print(f"ecos vs fmpy, JointCPG instance {n}: {gap:.2e} over {STEPS} steps")
        assert gap <= 1e-12, n
        assert min(np.ptp(ref, axis=0)) > 0.05  # every output moves: a real comparison


def _check(path) -> list[str]:
    """Every error FMU Manipulation Toolbox's checkers log for ``path``."""
    from fmu_manipulation_toolbox.checker import get_checkers
    from fmu_manipulation_toolbox.operations import FMU

    errors: list[str] = []

    class Collect(logging.Handler):
        def emit(self, record):
            if record.levelno >= logging.ERROR:
                errors.append(record.getMessage())

    logger = logging.getLogger("fmu_manipulation_toolbox")
    handler = Collect()
    logger.addHandler(handler)
    try:
        unit = FMU(str(path))
        for checker in get_checkers():
            unit.apply_operation(checker())
    finally:
        logger.removeHandler(handler)
    return errors


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", NAMES)
def test_fmu_manipulation_toolbox_checker_passes(fmu, name, version):
    pytest.importorskip("fmu_manipulation_toolbox",
                        reason="fmu-manipulation-toolbox (dev extra) is not installed")
    assert _check(fmu(name, version)) == []


def test_the_checker_can_fail(fmu, tmp_path):
    pytest.importorskip("fmu_manipulation_toolbox",
                        reason="fmu-manipulation-toolbox (dev extra) is not installed")
    src = fmu("Gain", 2)
    bad = tmp_path / "Gain.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":  # an output no <Outputs> entry lists
                data = re.sub(rb"<Outputs>.*?</Outputs>", b"", data, flags=re.S)
            zout.writestr(item, data)
    assert _check(bad)
