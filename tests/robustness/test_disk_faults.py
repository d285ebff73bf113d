"""Fault injection on a small tmpfs: the sweep (``--out`` and ``--checkpoint``), ``fmu build``
(catalog and ``--model``), ``experiment`` and ``ssp export`` write a first result, then run
again on the disk filled to within a few KiB (beyond 90 %) and on the disk remounted read-only.
Each later run stops with one line naming the path (exit 1, or 2 where the destination is
refused before any work), and leaves every previous output byte for byte and no temporary
file. Mounting needs root (and a kernel that lets the test mount); elsewhere the test skips and
says so."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from probes import cli_env

from cpgblocks.lowering.c_compiler import find_compiler

SIZE = "16m"

pytestmark = [pytest.mark.skipif(find_compiler() is None, reason="no C compiler"),
              pytest.mark.timeout_s(900)]


def _mount(*args) -> subprocess.CompletedProcess:
    return subprocess.run(["mount", *args], capture_output=True, text=True)


@pytest.fixture(scope="module")
def disk(tmp_path_factory):
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    where = tmp_path_factory.mktemp("disk")
    res = _mount("-t", "tmpfs", "-o", f"size={SIZE}", "tmpfs", str(where))
    if res.returncode != 0:
        pytest.skip(f"mounting a tmpfs is not permitted here: {res.stderr.strip()}")
    yield where
    subprocess.run(["umount", "-l", str(where)], check=False)


def run(*args, timeout=600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cpgblocks.cli", *map(str, args)],
                          env=cli_env(), capture_output=True, text=True, timeout=timeout,
                          cwd=Path(__file__).parent)


def commands(d: Path) -> dict[str, list]:
    sweep = ["sweep", "--model", "rs_pair", "--param", "E.tau_m=0.3:0.4:6", "--t-end", "0.2",
             "--dt", "0.001", "--workers", "2", "--chunk-size", "1", "--no-progress"]
    return {
        "sweep --out": [*sweep, "--out", d / "s.npz"],
        "sweep --checkpoint": [*sweep, "--out", d / "c.npz", "--checkpoint", d / "ck"],
        "fmu build (catalog)": ["fmu", "build", "Gain", "--fmi", "2", "--out", d / "fmus"],
        "fmu build --model": ["fmu", "build", "--model", "user_lag:user_lag", "--name", "UL",
                              "--fmi", "2", "--out", d / "fmus"],
        "experiment": ["experiment", "frequency", "--duration", "2", "--out", d / "exp",
                       "--no-progress"],
        "ssp export": ["ssp", "export", "SineSource", "--out", d / "ssp", "--step", "0.05"],
    }


def snapshot(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*"))
            if p.is_file() and p.name != "filler"}


def leftovers(d: Path) -> list[str]:
    marks = (".part", ".staging", ".old-", "cpgblocks-", ".previous-")
    return [str(p) for p in d.rglob("*") if any(m in p.name for m in marks)]


def fill(d: Path, keep: int) -> None:
    st = os.statvfs(d)
    free = st.f_bavail * st.f_frsize
    with open(d / "filler", "ab") as f:
        f.write(bytes(max(0, free - keep)))


def test_full_and_read_only_disks_keep_every_previous_output(disk):
    for what, args in commands(disk).items():
        res = run(*args)
        assert res.returncode == 0, f"{what}: {res.stderr}"
    before = snapshot(disk)
    assert before and not leftovers(disk)
    fill(disk, keep=8 * 1024)
    st = os.statvfs(disk)
    assert 1 - st.f_bavail / st.f_blocks > 0.9
    for what, args in commands(disk).items():
        res = run(*args)
        err = res.stderr.strip()
        assert res.returncode in (1, 2), f"{what}: exit {res.returncode}: {err}"
        assert "Traceback" not in err and str(disk) in err, f"{what}: {err}"
        assert "No space left" in err or "not writable" in err, f"{what}: {err}"
        assert snapshot(disk) == before, f"{what} changed a previous output"
        assert not leftovers(disk), f"{what} left {leftovers(disk)}"
    (disk / "filler").unlink()
    assert _mount("-o", "remount,ro", str(disk)).returncode == 0
    try:
        for what, args in commands(disk).items():
            res = run(*args)
            err = res.stderr.strip()
            assert res.returncode in (1, 2), f"{what} (read-only): {err}"
            assert "Traceback" not in err and str(disk) in err, f"{what} (read-only): {err}"
            assert snapshot(disk) == before
    finally:
        _mount("-o", "remount,rw", str(disk))


@pytest.fixture
def small_disk(tmp_path):
    """A tmpfs of its own (1 MiB), unmounted after the test."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    where = tmp_path / "small"
    where.mkdir()
    res = _mount("-t", "tmpfs", "-o", "size=1m", "tmpfs", str(where))
    if res.returncode != 0:
        pytest.skip(f"mounting a tmpfs is not permitted here: {res.stderr.strip()}")
    yield where
    subprocess.run(["umount", "-l", str(where)], check=False)


@pytest.mark.timeout_s(30)
def test_a_report_written_on_a_full_disk_keeps_the_old_one(small_disk):
    from cpgblocks.report.html import Section, write_report

    path = small_disk / "report.html"
    write_report(path, "First", "the old report", [Section("a", "A").text("kept")])
    before = path.read_bytes()
    fill(small_disk, keep=4 * 1024)
    big = Section("b", "B").text("x" * 200_000)  # more than the space left
    with pytest.raises(OSError) as e:
        write_report(path, "Second", "the new report", [big])
    assert str(path) in str(e.value) and "\n" not in str(e.value)
    assert path.read_bytes() == before
    assert not leftovers(small_disk)


@pytest.mark.timeout_s(60)
def test_resuming_a_sweep_whose_checkpoint_is_read_only_is_one_line(small_disk, tmp_path):
    sweep = ["sweep", "--model", "rs_pair", "--param", "E.tau_m=0.3:0.4:3", "--t-end", "0.1",
             "--dt", "0.001", "--workers", "1", "--chunk-size", "1", "--no-progress",
             "--checkpoint", small_disk / "ck"]
    assert run(*sweep, "--out", tmp_path / "a.npz", timeout=50).returncode == 0
    before = snapshot(small_disk)
    assert _mount("-o", "remount,ro", str(small_disk)).returncode == 0
    try:
        res = run(*sweep, "--out", tmp_path / "b.npz", timeout=50)
    finally:
        _mount("-o", "remount,rw", str(small_disk))
    err = res.stderr.strip()
    assert res.returncode == 2 and len(err.splitlines()) == 1, err
    assert str(small_disk / "ck") in err and "not writable" in err, err
    assert snapshot(small_disk) == before and not (tmp_path / "b.npz").exists()
