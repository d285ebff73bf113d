"""At least 10,000 random FMI calls per FMU, in a subprocess so that a crash fails the test."""

from __future__ import annotations

import subprocess
import sys
import zlib
from pathlib import Path

import pytest

DRIVER = Path(__file__).with_name("fmi_fuzz_driver.py")
N_CALLS = 10_000


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", ["Oscillator", "PepperJointServo", "JointCPG"])
def test_random_calls_never_crash(fmu, name, version):
    res = subprocess.run([sys.executable, str(DRIVER), str(fmu(name, version)), str(version),
                          str(N_CALLS), str(zlib.crc32(name.encode()) % 1000 + version)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, f"driver died (signal {-res.returncode}): {res.stderr[-2000:]}"
    stats = dict(kv.split("=") for kv in res.stdout.split())
    assert int(stats["calls"]) >= N_CALLS
    assert int(stats["bad_status"]) == 0
    assert int(stats["messages"]) > 0  # misuse was reported through the logger
