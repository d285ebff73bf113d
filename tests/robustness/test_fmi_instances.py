"""Probes of FMU instances used as a careless user would: a unit's state used after it was
closed is one clear error, not a numpy message."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpgblocks.cli import main
from cpgblocks.core.errors import FmuError
from cpgblocks.cosim.fmu_unit import FmuUnit
from cpgblocks.lowering.c_compiler import find_compiler

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")


@pytest.fixture(scope="module")
def lag_fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("lag")
    assert main(["fmu", "build", "Lag", "--out", str(out)]) == 0
    return {v: out / f"fmi{v}" / "Lag.fmu" for v in (2, 3)}


@pytest.mark.timeout_s(60)
@pytest.mark.parametrize("version", [2, 3])
def test_a_closed_state_is_an_fmu_error_naming_it(lag_fmus, version):
    unit = FmuUnit(lag_fmus[version], period=0.01)
    params = {p.name: np.asarray(p.default) for p in unit.params}
    tau = float(params["Lag_tau"])
    state = unit.initial_state(params, 2)
    unit.update(state, {"u": np.ones((2, 1))}, 0.0, params)
    # the lag's step response after one period, 1 − exp(−h/τ), up to the FMU's RK4 error
    assert np.allclose(state.y, 1 - math.exp(-0.01 / tau), atol=1e-9)
    state.close()
    assert state.closed
    calls = {
        "update at t = 0.01 s": lambda: unit.update(state, {"u": np.ones((2, 1))}, 0.01, params),
        "settle at t = 0.01 s": lambda: unit.settle(state, {"u": np.ones((2, 1))}, 0.01, params),
        "reading y": lambda: state.read("y"),
    }
    for what, call in calls.items():
        with pytest.raises(FmuError) as e:
            call()
        msg = str(e.value)
        assert f"FMU unit Lag: {what} after close()" in msg and "instance is closed" in msg
        assert "\n" not in msg and "reshape" not in msg
    state.close()  # closing twice is harmless
