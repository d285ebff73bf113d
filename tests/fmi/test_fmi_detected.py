"""The ``detected`` input of the fast FMUs (docs/model.md §10): start 1, and a stretch of lost
frames pauses σs in the FMU as in the project's own run (model exchange, fmpy's Euler at the
step of the project's Euler run: both evaluate the inputs at the same instants)."""

from __future__ import annotations

import fmpy
import numpy as np
import pytest

from cpgblocks.fmi.check import simulate_fmu

LOST = (0.4, 0.7)
STEP = 1e-3


def _input(name: str):
    if name == "detected":
        return lambda t: np.where((np.asarray(t) >= LOST[0] - 1e-9)
                                  & (np.asarray(t) < LOST[1] - 1e-9), 0.0, 1.0)
    if name == "pos_mes":
        return lambda t: np.zeros_like(np.asarray(t, float))
    return lambda t: 0.8 * np.sin(2 * np.pi * 0.9 * np.asarray(t, float))


@pytest.mark.parametrize("name, sigma", [("JointCPGFast", "sigma_s"),
                                         ("PepperLeftArmFast", "sigma_s_LShoulderRoll")])
def test_lost_frames_pause_the_fmu_as_the_project(fmu, compiled, name, sigma):
    path = fmu(name, 3)
    md = fmpy.read_model_description(str(path))
    inputs = [v for v in md.modelVariables if v.causality == "input"]
    assert float(next(v for v in inputs if v.name == "detected").start) == 1.0
    grid = np.arange(0.0, 1.0 + STEP / 2, STEP)
    table = np.zeros(len(grid), dtype=[("time", float)] + [(v.name, float) for v in inputs])
    table["time"] = grid
    for v in inputs:
        table[v.name] = _input(v.name)(grid)
    res = simulate_fmu(path, "me", 1.0, STEP, signals=table, model_description=md)
    run = compiled(name).simulate(1.0, STEP, inputs={v.name: _input(v.name) for v in inputs},
                                  method="euler")
    for n in res.dtype.names[1:]:
        assert np.max(np.abs(res[n] - run[n])) <= 1e-9, n
    s, t = res[sigma], res["time"]
    k = (t >= LOST[0] + 0.15) & (t <= LOST[1])  # trust ≤ e^(-15) there
    assert np.ptp(s[k]) <= 1e-6 * abs(s[k][0]) < np.ptp(s[t > LOST[1]])
