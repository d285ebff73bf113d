"""Probes of step sizes that could hang a run: an internal step outside the FMU's declared range
is refused at build and flagged by ``fmu check``; a ``doStep`` needing more internal steps than
the runtime allows returns an error status at once. The FMU calls run in a subprocess with a
timeout (a C loop does not see the test's alarm)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import zipfile

import pytest
from probes import cli_env

from cpgblocks.cli import main
from cpgblocks.fmi.check import check_fmu
from cpgblocks.lowering.c_compiler import find_compiler

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


@pytest.mark.parametrize("step", ["1e-300", "5e-324", "0", "-1e-3", "nan", "inf", "1e4"])
def test_a_step_outside_the_declared_range_is_refused_at_build(tmp_path, capsys, step):
    assert main(["fmu", "build", "Lag", f"--step={step}", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "[1e-09, 1000] s" in err and "Traceback" not in err
    assert not list(tmp_path.rglob("*.fmu"))


@pytest.fixture(scope="module")
def lag_fmu(tmp_path_factory):
    out = tmp_path_factory.mktemp("lag")
    assert main(["fmu", "build", "Lag", "--fmi", "2", "--out", str(out)]) == 0
    return out / "fmi2" / "Lag.fmu"


def test_fmu_check_flags_a_start_step_outside_the_declared_range(lag_fmu, tmp_path):
    forged = tmp_path / "Lag.fmu"
    with zipfile.ZipFile(lag_fmu) as zin, zipfile.ZipFile(forged, "w") as zout:
        for info in zin.infolist():
            data = zin.read(info)
            if info.filename == "modelDescription.xml":
                text = data.decode()
                i = text.index('name="internalStepSize"')
                j = text.index('start="', i) + len('start="')
                data = (text[:j] + "1e-300" + text[text.index('"', j):]).encode()
            zout.writestr(info, data)
    res = subprocess.run([sys.executable, "-c", textwrap.dedent(f"""
        from cpgblocks.fmi.check import check_fmu
        print(check_fmu({str(forged)!r}).problems)""")], env=cli_env(), capture_output=True,
        text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "internalStepSize start 1e-300 is outside its declared range" in res.stdout
    assert check_fmu(lag_fmu, t_end=0.1).ok  # the built one passes


DO_STEP = textwrap.dedent("""
    import sys, time
    import fmpy
    from fmpy.fmi2 import FMU2Slave
    path, h = sys.argv[1], float(sys.argv[2])
    md = fmpy.read_model_description(path)
    unzip = fmpy.extract(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="i")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    t0 = time.monotonic()
    try:
        fmu.doStep(0.0, h)
        print("ok", time.monotonic() - t0)
    except Exception as exc:
        print("error", time.monotonic() - t0, exc)
    fmu.doStep(0.0, 1e-3)  # still usable
    print("usable")
""")


@pytest.mark.parametrize("h", ["1e300", "1e5", "1e30"])
def test_a_do_step_that_would_never_end_is_an_error_status(lag_fmu, h):
    res = subprocess.run([sys.executable, "-c", DO_STEP, str(lag_fmu), h], env=cli_env(),
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    (line,) = [ln for ln in res.stdout.splitlines() if ln.startswith(("ok ", "error "))]
    status, seconds = line.split()[:2]
    assert status == "error" and float(seconds) < 1.0 and "usable" in res.stdout
    assert "internal steps" in res.stdout  # the FMU's log says why


def test_a_long_do_step_within_the_limit_still_runs(lag_fmu):
    res = subprocess.run([sys.executable, "-c", DO_STEP, str(lag_fmu), "100"], env=cli_env(),
                         capture_output=True, text=True, timeout=120)
    assert any(ln.startswith("ok ") for ln in res.stdout.splitlines()), res.stdout + res.stderr


@pytest.mark.parametrize("h", ["-0.01", "0", "nan", "inf", "1e-300", "5e-324"])
def test_a_do_step_of_a_bad_size_is_an_error_status(lag_fmu, h):
    res = subprocess.run([sys.executable, "-c", DO_STEP, str(lag_fmu), h], env=cli_env(),
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    (line,) = [ln for ln in res.stdout.splitlines() if ln.startswith(("ok ", "error "))]
    assert "usable" in res.stdout, res.stdout  # whatever the outcome, the instance steps on
    if float(h) > 0 and h != "inf":
        return  # a positive step, however small, is a legal one (FMI 2.0 §4.2.2)
    assert line.startswith("error "), res.stdout
    assert "communicationStepSize" in res.stdout  # the FMU's log names the argument
