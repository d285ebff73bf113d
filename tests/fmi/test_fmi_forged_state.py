"""Forged serialized states: a sampled block's discrete state that breaks its declared
invariants (ring-buffer head or count out of range, non-finite samples) is refused with an
error status and a logged message naming the block, the field and the value; valid states are
still accepted."""

from __future__ import annotations

import ctypes as C
import math

import pytest
from fmi_capture import FMICallException, initialise, open_fmu
from fmu_state_layout import StateLayout

T_END, H = 0.1, 0.01


def _serialize(o):
    f = o.fmu
    if o.version == 3:
        return f.serializeFMUState(f.getFMUState())
    return f.serializeFMUstate(f.getFMUstate())


def _deserialize(o, blob):
    f = o.fmu
    return f.deserializeFMUState(blob) if o.version == 3 else f.deSerializeFMUstate(blob)


def _restore(o, state):
    (o.fmu.setFMUState if o.version == 3 else o.fmu.setFMUstate)(state)


def _refused(o, blob, *fragments):
    n_before = len(o.messages)
    with pytest.raises(FMICallException) as info:
        _deserialize(o, blob)
    assert info.value.status >= 3  # fmiError
    assert len(o.messages) > n_before, "refused without a logged message"
    msg = o.last()
    assert "refused" in msg, msg
    for frag in fragments:
        assert frag in msg, msg
    return msg


def _stepped(name, version, fmu):
    o = open_fmu(fmu(name, version), version)
    initialise(o)
    for k in range(round(T_END / H)):
        o.fmu.doStep(k * H, H)
    return o


@pytest.mark.parametrize("version", [2, 3])
@pytest.mark.parametrize("name", ["JointCPG", "PepperLeftArm"])
def test_forged_ring_buffer_is_refused(fmu, name, version):
    layout = StateLayout.of_fmu(fmu(name, version))
    o = _stepped(name, version, fmu)
    blob = _serialize(o)
    assert len(blob) == layout.size  # the mirror of the C structs is exact
    m = layout.decode(blob)
    # The mirror reads what the FMU holds: time and every variable as getFloat64 returns them.
    vrs = list(range(len(m.v)))
    get = o.fmu.getReal if version == 2 else o.fmu.getFloat64
    assert list(m.v) == list(get(vrs))
    assert math.isclose(m.v[0], T_END)
    windows = layout.windows()
    assert windows
    for prefix, n in windows:
        d = m.d
        # hits at 0, 0.02, …, 0.1 s (the windows sample every 20 ms): 6 samples so far
        assert getattr(d, f"{prefix}_count") == getattr(d, f"{prefix}_head") == 6
        for head in (n, -1, n + 1000, -(2**31)):
            forged = layout.decode(blob)
            setattr(forged.d, f"{prefix}_head", head)
            _refused(o, layout.encode(blob, forged), f"head = {head} outside [0, {n - 1}]")
        for count in (n + 1, -1):
            forged = layout.decode(blob)
            setattr(forged.d, f"{prefix}_count", count)
            _refused(o, layout.encode(blob, forged), f"count = {count} outside [0, {n}]")
        forged = layout.decode(blob)
        setattr(forged.d, f"{prefix}_head", 3)  # not full (count 6) but head elsewhere
        _refused(o, layout.encode(blob, forged), "count = 6, head = 3 breaks the invariant")
        forged = layout.decode(blob)
        getattr(forged.d, f"{prefix}_buf")[n - 1] = math.nan
        _refused(o, layout.encode(blob, forged), f"buf[{n - 1}] = nan")
        # A full buffer may have its head anywhere: accepted, restored and stepped.
        full = layout.decode(blob)
        setattr(full.d, f"{prefix}_count", n)
        setattr(full.d, f"{prefix}_head", n - 1)
        state = _deserialize(o, layout.encode(blob, full))
        _restore(o, state)
        o.fmu.doStep(T_END, H)
        _restore(o, _deserialize(o, blob))
    o.fmu.doStep(T_END, H)  # the instance is unharmed by the refusals
    o.fmu.freeInstance()


@pytest.mark.parametrize("version", [2, 3])
def test_forged_held_value_is_refused(fmu, version):
    layout = StateLayout.of_fmu(fmu("PepperLeftArm", version))
    o = _stepped("PepperLeftArm", version, fmu)
    blob = _serialize(o)
    holds = [f for f in layout.discrete_fields(C.c_double) if f[0].endswith("_held")]
    assert holds
    for field, _offset, _n in holds:
        forged = layout.decode(blob)
        getattr(forged.d, field)[0] = math.inf
        _refused(o, layout.encode(blob, forged), "held[0] = inf")
    o.fmu.freeInstance()
