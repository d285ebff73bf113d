"""The wheel: every package listed, the C sources and data files inside it, and an installed
copy exporting an FMU and running the native path away from the repository."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_is_listed():
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for p in (ROOT / "cpgblocks").rglob("__init__.py")}
    assert found <= set(conf["packages"])
    assert conf["package-dir"] == {"cpgblocks._fmus": "fmus", "cpgblocks._models": "models"}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                          "-q", "-w", str(out), str(ROOT)], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr[-3000:]
    (whl,) = out.glob("cpgblocks-*.whl")
    return whl


def test_wheel_carries_sources_and_data(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for f in ("runtime/instance.c", "runtime/fmi2Functions.c", "runtime/fmi3Functions.c",
              "runtime/model.h", "third_party/fmi3/fmi3Functions.h",
              "third_party/fmi2/fmi2Functions.h", "third_party/README.md",
              "sampled/sampled.h", "native/loop.h", "native/lanes.h", "native/dispatch.h",
              "tests_models/oscillator/model.c"):
        assert f"cpgblocks/_fmus/{f}" in names, f
    assert "cpgblocks/_models/pepper_left_arm_joints.json" in names
    modules = {p.relative_to(ROOT).as_posix() for p in (ROOT / "cpgblocks").rglob("*.py")}
    assert modules <= names


_OUTSIDE = textwrap.dedent("""
    import sys
    from pathlib import Path
    import fmpy
    import cpgblocks
    from cpgblocks import paths
    site = Path(sys.argv[1]).resolve()
    assert Path(cpgblocks.__file__).resolve().is_relative_to(site), cpgblocks.__file__
    assert not paths.IN_CHECKOUT and paths.FMUS_DIR.is_relative_to(site)
    from cpgblocks.fmi.build import DEFAULT_CACHE
    assert DEFAULT_CACHE.is_relative_to(Path(sys.argv[2]))
    from cpgblocks.fmi.export import export_named
    fmu = export_named("RSCell", 3, "out")
    res = fmpy.simulate_fmu(str(fmu), stop_time=0.1, output_interval=0.01)
    assert len(res) == 11
    from cpgblocks.controllers.reference import forced_rs_pair
    r = forced_rs_pair().compile().simulate(0.1, 1e-3, inputs={"F": 0.5}, progress=False)
    assert r.meta["backend"] == "native", r.meta
    from cpgblocks.robot.joints import load_joint_table
    assert load_joint_table()
    print("ok")
""")


def test_installed_wheel_works_outside_the_repository(wheel, tmp_path):
    site = tmp_path / "site"
    with zipfile.ZipFile(wheel) as z:  # a pure-Python wheel installs by unpacking
        z.extractall(site)
    cache = tmp_path / "cache"
    env = {**os.environ, "PYTHONPATH": str(site), "CPGBLOCKS_CACHE": str(cache)}
    res = subprocess.run([sys.executable, "-c", _OUTSIDE, str(site), str(cache)], cwd=tmp_path,
                         env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-4000:]
    assert res.stdout.strip().endswith("ok")
