"""``FmuSpec.layout``: what config.h and modelDescription.xml read of a spec, derived once, on a
spec written here (value references are positions: 0 time, 1 internalStepSize, then the
variables in order; ``initial`` as FMI 2.0 §2.2.7 and FMI 3.0 §2.4.7.5 give it)."""

from __future__ import annotations

import pytest

from cpgblocks.core.errors import FmuError
from cpgblocks.fmi.spec import FmuSpec, Variable


def _spec(**kw) -> FmuSpec:
    variables = [Variable("k", "parameter", "fixed", 2.0),
                 Variable("u", "input", "continuous", 0.0),
                 Variable("x", "local", "continuous", 1.0),
                 Variable("der(x)", "local", "continuous", derivative_of="x"),
                 Variable("y", "output", "continuous")]
    return FmuSpec.make("Tiny", "a spec written in the test", variables, states=["x"],
                        outputs=["y"], model_c="", **kw)


def test_layout_of_a_small_spec():
    spec = _spec(dependencies={"y": ["x", "u"], "der(x)": ["x"]})
    layout = spec.layout()
    assert layout.vr == {"time": 0, "internalStepSize": 1, "k": 2, "u": 3, "x": 4,
                         "der(x)": 5, "y": 6}
    assert layout.derivatives == ["der(x)"]
    assert layout.jac_rows == ["der(x)", "y"] and layout.jac_cols == ["x", "u"]
    # independent and input: none; parameter or a start value: exact; else calculated
    assert layout.initial == [None, "exact", "exact", None, "exact", "calculated", "calculated"]
    assert layout.token == spec.token


def test_a_dependency_on_an_unknown_variable_is_named():
    with pytest.raises(FmuError, match="FMU Tiny has no variable 'z'"):
        _spec(dependencies={"y": ["x", "z"]}).layout()
