"""Each engaged guard's first engagement time, on both back ends, single runs and batches.

The model is a ramp x' = rate from x(0) = 0, so x(t) = rate·t (every integrator here is exact
on a constant derivative): the guard ``over`` (x > level) first engages on the first step k
with rate·k·dt > level, k = floor(level / (rate·dt)) + 1, and stays engaged to the end. The
parameter-only guard ``steep`` (rate > 1.5) engages from step 0 or never.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import pytest

import cpgblocks.native.simulate as native_simulate
import cpgblocks.python_backend.simulate as python_simulate
from cpgblocks import Diagram
from cpgblocks.core.declaration import Equations, Param, Port, State, SymbolicBlock

LEVEL, DT, T_END = 0.755, 0.01, 1.0
N_STEPS = 100


class Ramp(SymbolicBlock):
    """x' = rate; guards while x passes a level and while the rate is steep."""

    params = (Param("rate", 1.0, "1/s", (0.0, 10.0), "slope"),
              Param("level", LEVEL, "1", (0.0, 10.0), "the bound"))
    states = (State("x", 0.0, "1"),)
    outputs = (Port("y", unit="1"),)

    def equations(self, s):
        p, x = s.p, s.x
        return Equations(der={"x": p.rate}, out={"y": x.x},
                         guards={"over": x.x > p.level, "steep": p.rate > 1.5,
                                 "never": x.x < -1})


def ramp() -> Diagram:
    d = Diagram("ramp")
    d.add("r", Ramp())
    d.expose_output("y", "r.y")
    return d


def first_step(rate: float) -> int:
    """The first step k with rate·k·dt > LEVEL (LEVEL / (rate·dt) is not an integer here)."""
    return math.floor(LEVEL / (rate * DT)) + 1


def test_first_step_is_not_on_the_grid():
    for rate in (1.0, 2.0):
        assert 0.1 < LEVEL / (rate * DT) % 1 < 0.9


@pytest.mark.parametrize("method", ["rk4", "euler"])
def test_single_run_first_time_and_count(backend, method, caplog):
    with caplog.at_level(logging.INFO, logger="cpgblocks"):
        res = ramp().compile().simulate(T_END, DT, params={"r.rate": 2.0},
                                        method=method, backend=backend)
    k = first_step(2.0)  # 38: t = 0.38 s
    assert res.guards_engaged == {"r.over": N_STEPS - k, "r.steep": N_STEPS}
    assert res.guards_first == pytest.approx({"r.over": k * DT, "r.steep": 0.0})
    assert res.guards["r.never"] == 0 and "r.never" not in res.guards_first
    lines = [r.getMessage() for r in caplog.records if "guards engaged" in r.getMessage()]
    assert len(lines) == 1
    assert f"r.over {N_STEPS - k} (first at t = {k * DT:g} s)" in lines[0]
    assert "r.steep 100 (first at t = 0 s)" in lines[0]
    assert f"r.over ({N_STEPS - k}, first at t = {k * DT:g} s)" in repr(res)


@pytest.mark.parametrize("fast", [0, 7, 9, 10])
def test_batch_first_time_is_the_earliest_member(backend, fast):
    """Eleven members (native, eight SIMD lanes: a lane group, a pair and one alone; fewer
    lanes: groups and one alone): one ramps at 2/s, the others at 1/s; the first time is the
    fast member's, wherever it sits."""
    rates = np.ones(11)
    rates[fast] = 2.0
    res = ramp().compile().simulate(T_END, DT, params={"r.rate": rates},
                                    backend=backend)
    k1, k2 = first_step(1.0), first_step(2.0)  # 76 and 38
    assert res.guards["r.over"] == (N_STEPS - k2) + 10 * (N_STEPS - k1)
    assert res.guards_first["r.over"] == pytest.approx(k2 * DT)
    assert res.guards["r.steep"] == N_STEPS and res.guards_first["r.steep"] == 0.0


def test_batch_without_a_fast_member_starts_later(backend):
    res = ramp().compile().simulate(T_END, DT,
                                    params={"r.rate": np.ones(3)}, backend=backend)
    assert res.guards_first == pytest.approx({"r.over": first_step(1.0) * DT})


def test_first_time_survives_a_run_in_segments(backend, monkeypatch):
    """The loop runs in several calls (short segments): the first time is still the first
    step's, not the start of the segment that saw it."""
    monkeypatch.setattr(python_simulate, "SEGMENT", 7)
    monkeypatch.setattr(native_simulate, "PROGRESS_FROM", 7)
    res = ramp().compile().simulate(T_END, DT, params={"r.rate": 2.0},
                                    backend=backend, progress=True)
    k = first_step(2.0)
    assert res.guards_engaged["r.over"] == N_STEPS - k
    assert res.guards_first["r.over"] == pytest.approx(k * DT)
    assert k % 7 != 0  # the engagement falls inside a segment
