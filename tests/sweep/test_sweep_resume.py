"""Kill a sweep midway (a subprocess) and resume it: nothing recomputed, nothing lost."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from cpgblocks.sweep import ModelSpec, grid, run_sweep

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
SCRIPT = """
import sys
sys.path.insert(0, {here!r})
from cpgblocks.sweep import ModelSpec, grid, run_sweep
pts = grid({{"E.tau_m": [0.25 + 0.01 * i for i in range(16)]}})
run_sweep(ModelSpec("cpgblocks.controllers.reference:forced_rs_pair"), pts, t_end=1.0,
          dt=1e-3, inputs={{"F": 0.3}}, metrics="tests_sweep_metrics:slow_peak_to_peak",
          chunk_size=1, workers=1, checkpoint={ckpt!r}, progress=False)
"""


def _points():
    return grid({"E.tau_m": [0.25 + 0.01 * i for i in range(16)]})


def _resume(ckpt):
    sys.path.insert(0, str(HERE))
    return run_sweep(ModelSpec("cpgblocks.controllers.reference:forced_rs_pair"), _points(),
                     t_end=1.0, dt=1e-3, inputs={"F": 0.3},
                     metrics="tests_sweep_metrics:slow_peak_to_peak", chunk_size=1,
                     workers=1, checkpoint=ckpt, progress=False)


def test_killed_sweep_resumes_without_recomputing(tmp_path):
    ckpt = tmp_path / "ckpt"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-c", SCRIPT.format(here=str(HERE),
                                                                 ckpt=str(ckpt))],
                            env=env, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if len(list(ckpt.glob("chunk-*.npz"))) >= 3:
                break
            if proc.poll() is not None:
                raise AssertionError(f"the sweep ended early (code {proc.returncode})")
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:  # pragma: no cover
            os.killpg(proc.pid, signal.SIGKILL)
    before = {p.name: p.stat().st_mtime_ns for p in ckpt.glob("chunk-*.npz")}
    assert 3 <= len(before) < 16
    res = _resume(ckpt)
    done_before = {int(n[6:11]) for n in before}
    assert set(res.computed) == set(range(16)) - done_before
    for name, mtime in before.items():  # the finished chunks were not rewritten
        assert (ckpt / name).stat().st_mtime_ns == mtime
    assert res["ptp"].shape == (16,)
    # identical to an uninterrupted run, and a second resume computes nothing
    fresh = _resume(tmp_path / "fresh")
    np.testing.assert_array_equal(res["ptp"], fresh["ptp"])
    again = _resume(ckpt)
    assert again.computed == []
    np.testing.assert_array_equal(again["ptp"], fresh["ptp"])
