"""Shared fixtures: per-block FMUs are built once per session (and cached across sessions by the
export's content-hash caches)."""

from __future__ import annotations

import functools

import pytest

from cpgblocks.blocks.basic import Gain, SineSource
from cpgblocks.blocks.output import JointCommand
from cpgblocks.blocks.servo_simple import simple_servo_for
from cpgblocks.controllers.joint_cpg import close_joint_loop, joint_cpg
from cpgblocks.controllers.pepper_left_arm import pepper_left_arm
from cpgblocks.core.diagram import Diagram
from cpgblocks.cosim.per_block import DEFAULT_DIR, leaf_fmus
from cpgblocks.fmi.build import build_fmu
from cpgblocks.fmi.testmodels import oscillator

OUT = DEFAULT_DIR / "tests"


def cpg_loop() -> Diagram:
    """A closed loop: sine → gain → one plastic CPG → joint command → servo → CPG's SN."""
    d = Diagram("cpg_loop", "one plastic CPG driving a joint servo")
    d.add("src", SineSource(), frequency=0.5, amplitude=0.8)
    d.add("gain", Gain(), k=1.0)
    d.add("cpg", joint_cpg("cpg"))
    d.add("cmd", JointCommand(), rest=1.0, lower=-2.0, upper=2.0)
    d.add("servo", simple_servo_for("LShoulderPitch"))
    d.connect("src.y", "gain.u")
    d.connect("gain.y", "cpg.F")
    close_joint_loop(d, "cpg", "cmd", "servo.cmd", "servo.pos")
    d.expose_output("pos", "servo.pos")
    d.expose_output("offset", "cpg.offset")
    return d


@functools.cache
def _oscillator(version: int):
    return build_fmu(oscillator(), version, OUT / f"fmi{version}" / "Oscillator.fmu")


@pytest.fixture(scope="session")
def oscillator_fmu():
    """``oscillator_fmu(version)`` -> the hand-written runtime test model (FMI 2 or 3)."""
    return _oscillator


@pytest.fixture(scope="session")
def arm():
    """The three-joint controller diagram and its per-block FMI 2 FMUs."""
    d = pepper_left_arm()
    return d, leaf_fmus(d, 2, OUT)


@pytest.fixture(scope="session")
def loop():
    d = cpg_loop()
    return d, leaf_fmus(d, 2, OUT)


@pytest.fixture(scope="session")
def cosim_out():
    """Where the tests' per-block FMUs go."""
    return OUT


def _hand_written_fmu(folder: str, source: str | list[str], identifier: str, fmu_name: str,
                      tmp, version: int = 2):
    import shutil
    import subprocess
    import zipfile
    from pathlib import Path

    from cpgblocks.paths import fmi_headers_dir

    here = Path(__file__).parent / folder
    so = tmp / f"{identifier}.so"
    cc = shutil.which("gcc") or "cc"
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-fPIC", "-shared", "-I",
                    str(fmi_headers_dir(version)), "-o", str(so),
                    *[str(here / f) for f in ([source] if isinstance(source, str) else source)]],
                   check=True)
    fmu = tmp / f"{fmu_name}.fmu"
    with zipfile.ZipFile(fmu, "w") as zf:
        zf.write(here / "modelDescription.xml", "modelDescription.xml")
        platform = "linux64" if version == 2 else "x86_64-linux"
        zf.write(so, f"binaries/{platform}/{identifier}.so")
    return fmu


@pytest.fixture(scope="session")
def foreign_fmu(tmp_path_factory):
    """A hand-written FMI 2 CS FMU independent of the project's runtime (``foreign/``)."""
    return _hand_written_fmu("foreign", "stepper.c", "stepper", "Stepper",
                             tmp_path_factory.mktemp("foreign"))


@pytest.fixture(scope="session")
def square_wave_fmu(tmp_path_factory):
    """A hand-written FMI 2 model-exchange-only FMU with Integer and Boolean ports, time and
    state events (``foreign_me/``)."""
    return _hand_written_fmu("foreign_me", "squarewave.c", "squarewave", "SquareWave",
                             tmp_path_factory.mktemp("foreign_me"))


@pytest.fixture(scope="session")
def typed_fmi3_fmu(tmp_path_factory):
    """A hand-written FMI 3 CS FMU with Int32, UInt32, Boolean, Float32 and array ports
    (``foreign_fmi3/``)."""
    return _hand_written_fmu("foreign_fmi3", ["typed.c", "unsupported.c"], "typed", "Typed",
                             tmp_path_factory.mktemp("foreign_fmi3"), version=3)
