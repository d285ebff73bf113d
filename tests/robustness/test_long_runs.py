"""Probes of long runs and many instances, scaled from the probes' hours to seconds while
asserting the same property: the process's resident memory stays flat (a leak of one run's
traces, or of one FMU instance, per cycle would show as megabytes over the cycles), and nothing
is left in ``$TMPDIR``. Each runs in a process of its own (``memory_probe.py``), so its memory
is its own."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from probes import HERE, cli_env

from cpgblocks.cli import main
from cpgblocks.lowering.c_compiler import find_compiler

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


@pytest.fixture(scope="module")
def joint_cpg(tmp_path_factory):
    out = tmp_path_factory.mktemp("joint")
    assert main(["fmu", "build", "JointCPG", "--fmi", "2", "--out", str(out)]) == 0
    return out / "fmi2" / "JointCPG.fmu"


def probe(tmp_path: Path, kind: str, n: int, fmu: Path | None = None) -> list[list[float]]:
    """The rows ``memory_probe.py`` printed (MiB first), after checking it ended well."""
    tmpdir = tmp_path / "TMPDIR"
    tmpdir.mkdir(exist_ok=True)
    res = subprocess.run([sys.executable, str(HERE / "memory_probe.py"), kind, str(n),
                          *([str(fmu)] if fmu else [])], env=cli_env(TMPDIR=str(tmpdir)),
                         capture_output=True, text=True, timeout=100)
    assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr
    lines = res.stdout.split("\n")
    assert lines[-2].startswith("done "), res.stdout
    return [[float(x) for x in ln.split()] for ln in lines[:-2]]


def growth(rows: list[list[float]]) -> float:
    """MiB gained after the first reading (which includes building, loading and warming)."""
    rss = [r[0] for r in rows]
    return max(rss[1:]) - rss[0]


@pytest.mark.timeout_s(120)
@pytest.mark.parametrize("kind,runs", [("rs", 6), ("pepper", 4)])
def test_native_runs_in_one_process_keep_memory_flat(tmp_path, kind, runs):
    # at 1 ms, 300 s a run of the pair, 120 s of the arm (the probes: 1 h): 2.4 / 1 MB of
    # traces each, which a leak would keep
    rows = probe(tmp_path, kind, runs)
    assert len(rows) == runs and growth(rows) < 1.0, rows


@pytest.mark.timeout_s(120)
def test_a_long_fmu_run_in_fmpy_keeps_memory_flat(tmp_path, joint_cpg):
    rows = probe(tmp_path, "steps", 300_000, joint_cpg)  # 5 min at 1 ms (the probe: 1 h)
    assert len(rows) >= 8 and growth(rows) < 1.0, rows


@pytest.mark.timeout_s(120)
@pytest.mark.parametrize("kind,cycles", [("load", 1000), ("raw", 3000)])
def test_fmu_load_and_instance_cycles_keep_memory_flat(tmp_path, joint_cpg, kind, cycles):
    rows = probe(tmp_path, kind, cycles, joint_cpg)
    assert len(rows) >= 8 and growth(rows) < 2.0, rows


@pytest.mark.timeout_s(120)
def test_fmu_unit_cycles_keep_memory_flat_and_leave_no_folder(tmp_path, joint_cpg):
    rows = probe(tmp_path, "unit", 24, joint_cpg)  # the probe: 300
    assert len(rows) >= 8 and growth(rows) < 2.0, rows
    assert all(r[1] == 0 for r in rows)  # each unit's extraction gone with it
    assert list((tmp_path / "TMPDIR").iterdir()) == []
