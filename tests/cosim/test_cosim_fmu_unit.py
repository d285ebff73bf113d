"""FmuUnit: ports and parameters from the model description, stepping, batch and errors."""

from __future__ import annotations

import fmpy
import numpy as np
import pytest

from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import FmuError, SimulationError
from cpgblocks.cosim.fmu_unit import FmuUnit, port_name
from cpgblocks.cosim.master import cosimulate


def _osc_diagram(path, period=0.01, **params):
    d = Diagram("osc_sys")
    d.add("osc", FmuUnit(path, period=period), **params)
    d.expose_input("F", "osc.F")
    d.expose_output("y", "osc.y")
    return d


@pytest.mark.parametrize("version", [2, 3])
def test_ports_and_parameters_come_from_the_model_description(oscillator_fmu, version):
    u = FmuUnit(oscillator_fmu(version), period=0.01)
    assert [p.name for p in u.inputs] == ["F"]
    assert [p.name for p in u.outputs] == ["y", "y_held"]
    assert [p.name for p in u.params] == ["internalStepSize", "k", "d"]
    assert u.param("k").default == 4.0
    assert u.param("k").range == (0.0, 1e6)
    assert u.fmi_version == version


@pytest.mark.parametrize("version", [2, 3])
def test_master_matches_fmpy_simulate_fmu(oscillator_fmu, version):
    path = oscillator_fmu(version)
    res = cosimulate(_osc_diagram(path, k=9.0), 2.0, 0.01, inputs={"F": 0.5})
    ref = fmpy.simulate_fmu(str(path), fmi_type="CoSimulation", stop_time=2.0,
                            output_interval=0.01, start_values={"k": 9.0, "F": 0.5},
                            output=["y", "y_held"])
    assert len(res.time) == len(ref) == 201
    np.testing.assert_allclose(res.time, ref["time"], atol=1e-12)
    assert np.max(np.abs(res["y"] - ref["y"])) < 1e-12
    assert np.max(np.abs(res["osc.y_held"] - ref["y_held"])) < 1e-12
    # k = 9 changes the answer (the parameter reached the FMU)
    res4 = cosimulate(_osc_diagram(path), 2.0, 0.01, inputs={"F": 0.5})
    assert np.max(np.abs(res4["y"] - res["y"])) > 0.1


def test_unit_in_the_scheduler_shows_the_step_result_one_period_early(oscillator_fmu):
    path = oscillator_fmu(2)
    d = _osc_diagram(path, period=0.01)
    sched = d.compile().simulate(1.0, 0.01, inputs={"F": 0.0})
    master = cosimulate(d, 1.0, 0.01, inputs={"F": 0.0})
    # scheduler row k holds what the update at t_k returned: the FMU's value at t_{k+1}
    assert np.max(np.abs(sched["osc.y"][:-1] - master["osc.y"][1:])) < 1e-12


def test_batch_gets_one_instance_per_member(oscillator_fmu):
    path = oscillator_fmu(3)
    batch = cosimulate(_osc_diagram(path, k=np.array([4.0, 9.0])), 1.0, 0.01,
                       inputs={"F": 0.0}, batch=2)
    one = cosimulate(_osc_diagram(path, k=9.0), 1.0, 0.01, inputs={"F": 0.0})
    assert batch["y"].shape == (101, 2)
    assert np.max(np.abs(batch["y"][:, 1] - one["y"])) < 1e-14
    assert np.max(np.abs(batch["y"][:, 0] - batch["y"][:, 1])) > 0.1


def test_fixed_internal_step_that_does_not_divide_the_step_is_refused(oscillator_fmu):
    with pytest.raises(FmuError) as e:
        FmuUnit(oscillator_fmu(3), period=0.0015)
    msg = str(e.value)
    assert "Oscillator" in msg and "0.0015" in msg and "fixedInternalStepSize 0.001" in msg
    assert "multiples" in msg
    # FMI 2 declares no fixed step: the runtime shortens its last internal step
    assert FmuUnit(oscillator_fmu(2), period=0.0015).period == 0.0015
    # opting out: this project's FMI 3 FMUs take the step the same way
    loose = Diagram("loose")
    loose.add("osc", FmuUnit(oscillator_fmu(3), period=0.0015, strict_step=False))
    loose.expose_input("F", "osc.F")
    loose.expose_output("y", "osc.y")
    res3 = cosimulate(loose, 0.3, 0.0015, inputs={"F": 0.0})
    res2 = cosimulate(_osc_diagram(oscillator_fmu(2), period=0.0015), 0.3, 0.0015,
                      inputs={"F": 0.0})
    assert np.max(np.abs(res3["y"] - res2["y"])) < 1e-12


def test_a_failing_doStep_names_the_fmu_the_time_and_the_step(oscillator_fmu):
    # RK4 with a 0.1 s internal step on a stiffness of 1e6 diverges: the FMU reports the state
    d = _osc_diagram(oscillator_fmu(2), period=0.1, k=1e6, internalStepSize=0.1)
    with pytest.raises(FmuError) as e:
        cosimulate(d, 100.0, 0.1, inputs={"F": 0.0})
    msg = str(e.value)
    assert "FMU unit Oscillator" in msg and "doStep" in msg and "step = 0.1 s" in msg
    assert "became" in msg  # the FMU's own log message is quoted


def test_non_finite_input_is_refused(oscillator_fmu):
    d = _osc_diagram(oscillator_fmu(2))
    with pytest.raises(SimulationError, match="input 'F' is not finite at t = 0.05"):
        cosimulate(d, 1.0, 0.01, inputs={"F": lambda t: np.nan if t > 0.045 else 0.0})
    unit = FmuUnit(oscillator_fmu(2), period=0.01)
    params = {p.name: np.asarray(p.default) for p in unit.params}
    state = unit.initial_state(params, 1)
    try:
        with pytest.raises(FmuError, match="Oscillator: input F is not finite at t = 0.02"):
            unit.update(state, {"F": np.array([[np.inf]])}, 0.02, params)
    finally:
        state.close()


def test_bad_files_and_names_are_refused(tmp_path, oscillator_fmu):
    with pytest.raises(FmuError, match="does not exist"):
        FmuUnit(tmp_path / "missing.fmu", period=0.01)
    bad = tmp_path / "bad.fmu"
    bad.write_text("not a zip")
    with pytest.raises(FmuError, match="cannot read the model description"):
        FmuUnit(bad, period=0.01)
    with pytest.raises(FmuError, match="unknown variable 'kk'"):
        FmuUnit(oscillator_fmu(2), period=0.01, start_values={"kk": 1.0})
    with pytest.raises(FmuError, match="communication step -0.01"):
        FmuUnit(oscillator_fmu(2), period=0.01).check_step(-0.01)


def test_port_names_are_identifiers():
    assert port_name("E.tau_m") == "E_tau_m"
    assert port_name("der(x)") == "der_x_"
    assert port_name("y[1]") == "y_1_"
    assert port_name("2x") == "_2x"


def test_someone_elses_fmu_with_structured_names(foreign_fmu):
    unit = FmuUnit(foreign_fmu, period=0.01)
    assert [p.name for p in unit.inputs] == ["body_u"]
    assert [p.name for p in unit.outputs] == ["body_x"]
    assert [(p.name, p.default, p.range) for p in unit.params] == [("gain", 1.0, (0.0, 10.0))]
    d = Diagram("foreign")
    d.add("st", unit, gain=3.0)
    d.expose_input("u", "st.body_u")
    d.expose_output("x", "st.body_x")
    res = cosimulate(d, 0.5, 0.01, inputs={"u": 2.0})
    np.testing.assert_allclose(res["x"], 6.0 * res.time, atol=1e-12)
    # the default step comes from its DefaultExperiment
    assert FmuUnit(foreign_fmu).period == 0.01


def test_a_step_the_foreign_fmu_refuses_is_reported_with_its_own_message(foreign_fmu):
    d = Diagram("foreign")
    d.add("st", FmuUnit(foreign_fmu, period=0.02))
    d.expose_input("u", "st.body_u")
    with pytest.raises(FmuError) as e:
        cosimulate(d, 0.1, 0.02, inputs={"u": 1.0})
    msg = str(e.value)
    assert "FMU unit Stepper" in msg and "doStep(t = 0 s, step = 0.02 s)" in msg
    assert "one constant step (canHandleVariableCommunicationStepSize is false; its " \
           "DefaultExperiment stepSize is 0.01 s)" in msg
    assert "only takes communication steps of 0.01 s" in msg  # the FMU's log, via fmpy's proxy


@pytest.mark.parametrize("version", [2, 3])
def test_model_exchange_only_fmu_runs_with_the_schedulers_rk4(oscillator_fmu, tmp_path,
                                                              version):
    import re
    import zipfile

    src = oscillator_fmu(version)
    dst = tmp_path / "me_only.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = re.sub(rb"<CoSimulation\b[^>]*/>|<CoSimulation\b.*?</CoSimulation>",
                              b"", data, flags=re.S)
            zout.writestr(item, data)
    with pytest.raises(FmuError, match="Oscillator: me_only.fmu has no co-simulation interface"):
        FmuUnit(dst, period=0.01, interface="co-simulation")
    me = FmuUnit(dst, period=0.001)
    assert me.interface == "model-exchange"
    # RK4 at 1 ms in the unit against the FMU's own RK4 at 1 ms behind doStep (a constant
    # input: doStep holds it, the unit would set a time-varying one at every RK4 stage)
    a = cosimulate(_osc_diagram(dst, period=0.001), 1.0, 0.001, inputs={"F": 0.5})
    b = cosimulate(_osc_diagram(src, period=0.001), 1.0, 0.001, inputs={"F": 0.5})
    assert np.ptp(b["y"]) > 0.01
    assert np.max(np.abs(a["y"] - b["y"])) < 1e-12


def test_run_parameters_override_the_diagram_and_are_checked(oscillator_fmu):
    from cpgblocks.core.errors import ParameterError

    path = oscillator_fmu(2)
    a = cosimulate(_osc_diagram(path), 1.0, 0.01, inputs={"F": 0.0}, params={"osc.k": 9.0})
    b = cosimulate(_osc_diagram(path, k=9.0), 1.0, 0.01, inputs={"F": 0.0})
    np.testing.assert_array_equal(a["y"], b["y"])
    with pytest.raises(ParameterError, match=r"osc.k = -1.0 is outside its allowed range"):
        cosimulate(_osc_diagram(path), 1.0, 0.01, inputs={"F": 0.0}, params={"osc.k": -1.0})
    with pytest.raises(ParameterError, match="no parameter 'kk'"):
        cosimulate(_osc_diagram(path), 1.0, 0.01, inputs={"F": 0.0}, params={"osc.kk": 1.0})
    with pytest.raises(SimulationError, match="3 values for a batch of 2"):
        cosimulate(_osc_diagram(path), 1.0, 0.01, inputs={"F": 0.0}, batch=2,
                   params={"osc.k": np.array([1.0, 2.0, 3.0])})
