"""A user's sampled blocks declared once (``user_discrete.py``, outside the package): the Python
path, the native loop, its batch lanes and the FMUs (FMI 2 and 3, CS and ME) all run from the
declaration and agree; the FMU refuses a state that breaks a declared invariant."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmi_capture import FMICallException, initialise, open_fmu
from fmu_state_layout import StateLayout
from user_discrete import DiscretePI, MovingAverage5, pi_loop

from cpgblocks.core.declaration import Port
from cpgblocks.core.discrete import Discrete, DiscreteBlock, Step, declared
from cpgblocks.core.errors import DiagramError, FmuError
from cpgblocks.fmi.check import agreement, simulate_fmu
from cpgblocks.fmi.export import export_diagram
from cpgblocks.fmi.spec import FMUS_DIR
from cpgblocks.native.simulate import native_model

OUT = FMUS_DIR / "build" / "tests" / "declared"
T, DT, T_END = 0.01, 1e-3, 1.0


@pytest.fixture(scope="module")
def compiled():
    return pi_loop(T).compile(dt=DT)


@pytest.fixture(scope="module")
def python_run(compiled):
    return compiled.simulate(T_END, DT, backend="python")


def _max_diff(a, b, names) -> float:
    return max(float(np.max(np.abs(np.asarray(a[n]) - np.asarray(b[n])))) for n in names)


def test_python_path_follows_the_declared_recursions(python_run):
    # the PI and the average recomputed here by plain loops over the hits' samples
    r = python_run
    hits = np.arange(0, len(r.time), round(T / DT))
    p = {"kp": 2.0, "ki": 8.0, "kaw": 20.0, "lo": -0.5, "hi": 0.5}
    integ, u, ring = 0.0, [], []
    for k in hits:
        e = float(r["err.y"][k])
        v = p["kp"] * e + integ
        us = min(max(v, p["lo"]), p["hi"])
        integ += T * (p["ki"] * e + p["kaw"] * (us - v))
        u.append(us)
        ring = (ring + [float(r["plant.y"][k])])[-5:]
        assert r["avg.y"][k] == pytest.approx(sum(ring) / 5, abs=1e-15)
    np.testing.assert_allclose(r["pi.u"][hits], u, rtol=0, atol=1e-15)
    # the limits engage (the anti-windup matters) and the loop moves
    assert np.max(r["pi.u"]) == 0.5 and np.min(r["pi.u"]) == -0.5
    assert np.ptp(r["plant.y"]) > 0.3 and np.ptp(r["avg.y"]) > 0.3


def test_native_single_and_lanes_agree_with_python(compiled, python_run):
    nat = compiled.simulate(T_END, DT, backend="native")
    assert nat.meta["sampled"] == "c"  # in C, from the declaration
    assert _max_diff(nat, python_run, python_run.names) <= 1e-12
    # a lane group, a pair and a member alone
    n = native_model(compiled).lib.cpg_lanes() + 3
    kw = dict(params={"pi.kp": np.linspace(0.5, 3.0, n)})
    py = compiled.simulate(T_END, DT, backend="python", **kw)
    batch = compiled.simulate(T_END, DT, backend="native", **kw)
    assert batch.meta["sampled"] == "c"
    assert _max_diff(batch, py, py.names) <= 1e-12
    assert np.max(np.ptp(np.asarray(batch["pi.u"]), axis=1)) > 0.05  # the members differ


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("mode", ["cs", "me"])
def test_fmus_agree_with_python(compiled, version, mode):
    path = export_diagram(pi_loop(T), version, OUT / f"fmi{version}" / "PiLoop.fmu")
    assert agreement(path, compiled, mode, t_end=T_END) <= 1e-12
    res = simulate_fmu(path, mode, T_END, DT)
    assert np.ptp(res["u"]) == pytest.approx(1.0) and np.ptp(res["y_avg"]) > 0.3


def _serialize(o):
    f = o.fmu
    return f.serializeFMUState(f.getFMUState()) if o.version == 3 else \
        f.serializeFMUstate(f.getFMUstate())


def _deserialize(o, blob):
    f = o.fmu
    return f.deserializeFMUState(blob) if o.version == 3 else f.deSerializeFMUstate(blob)


def _field(layout, suffix: str) -> str:
    (name,) = [n for n, _ in layout.discrete._fields_ if n.endswith(suffix)]
    return name


@pytest.mark.parametrize("version", [2, 3])
def test_fmu_refuses_states_that_break_the_declaration(version):
    path = export_diagram(pi_loop(T), version, OUT / f"fmi{version}" / "PiLoop.fmu")
    layout = StateLayout.of_fmu(path)
    o = open_fmu(path, version)
    initialise(o)
    for k in range(10):
        o.fmu.doStep(k * 0.01, 0.01)
    blob = _serialize(o)
    head, u, integ = (_field(layout, s) for s in ("_head", "_u", "_integ"))
    forgeries = [(head, 5, "head = 5 outside [0, 4]"), (head, -1, "head = -1 outside [0, 4]"),
                 (u, 0.75, "breaks the invariant: the command is within [lo, hi]"),
                 (integ, math.nan, "integ = nan is not finite")]
    for name, value, fragment in forgeries:
        forged = layout.decode(blob)
        setattr(forged.d, name, value)
        with pytest.raises(FMICallException) as info:
            _deserialize(o, layout.encode(blob, forged))
        assert info.value.status >= 3  # fmiError
        assert "refused" in o.last() and fragment in o.last(), o.last()
    ok = layout.decode(blob)
    setattr(ok.d, head, 4)  # any head in range is a state the ring buffer can hold
    state = _deserialize(o, layout.encode(blob, ok))
    (o.fmu.setFMUState if version == 3 else o.fmu.setFMUstate)(state)
    o.fmu.doStep(0.1, 0.01)
    o.fmu.freeInstance()


class _NoRange(DiscreteBlock):
    outputs = (Port("y"),)
    discrete = (Discrete("k", integer=True),)

    def step(self, s):
        return Step(update={"k": s.d.k + 1}, out={"y": s.d.k})


class _Feedthrough(MovingAverage5):
    def step(self, s):
        return Step(update={}, out={"y": s.u.u})


class _Unknown(MovingAverage5):
    def step(self, s):
        return Step(update={"bufr": 0}, out={"y": 0})


class _Overridden(MovingAverage5):
    def update(self, state, u, t, params):
        return super().update(state, u, t, params)


@pytest.mark.parametrize("block, message", [
    (_NoRange(), r"integer field k needs its range \(lo, hi\)"),
    (_Feedthrough(), "output y reads input u; a sampled block's outputs depend on its state"),
    (_Unknown(), "update of bufr, not a discrete field .fields: buf, head"),
])
def test_declaration_errors_name_what_is_wrong(block, message):
    with pytest.raises(DiagramError, match=message):
        _ = block.lowered


def test_a_subclass_with_python_methods_is_hand_written(tmp_path):
    assert declared(MovingAverage5()) and declared(DiscretePI)
    assert not declared(_Overridden())
    d = pi_loop(T)
    d.add("avg2", _Overridden(T))
    d.connect("plant.y", "avg2.u")
    c = d.compile(dt=DT)
    assert c.simulate(0.1, DT, backend="native").meta["sampled"] == "python"
    with pytest.raises(FmuError, match=r"avg2 \(_Overridden\) is hand-written Python"):
        export_diagram(d, 2, tmp_path / "x.fmu")
