"""Typed FMU ports as real diagram signals, with explicit conversions.

A diagram signal is a float. An FMU port of another type converts at the boundary:

* **integers** (FMI 2 ``Integer``/``Enumeration``; FMI 3 ``Int8`` … ``UInt64``): an input is
  rounded to the nearest integer (ties to even, :func:`numpy.rint`) and must lie in the type's
  range, else :class:`FmuError` names the value and the range; an output becomes its float
  value (exact up to 2⁵³);
* **Boolean**: an input is true when ≥ 0.5; an output is 1.0 or 0.0;
* **Float32** (FMI 3): an input is rounded to single precision and must be finite in it;
* **arrays** (FMI 3): a port of size n (the product of the dimensions, fixed ones or the start
  of their structural parameter), elements in row-major order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from cpgblocks.core.errors import FmuError

REAL = ("Real", "Float64")
INT_RANGE = {"Integer": (-2**31, 2**31 - 1), "Enumeration": (-2**31, 2**31 - 1),
             "Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1),
             "Int16": (-2**15, 2**15 - 1), "UInt16": (0, 2**16 - 1),
             "Int32": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
             "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1)}
FLOAT32_MAX = float(np.finfo(np.float32).max)
SUPPORTED = REAL + ("Float32", "Boolean") + tuple(INT_RANGE)


@dataclass(frozen=True)
class TypedPort:
    """One FMU variable behind a diagram port."""

    var: Any  # fmpy ModelVariable
    size: int

    @property
    def type(self) -> str:
        return self.var.type


def variable_size(var, by_vr: dict[int, Any], unit: str) -> int:
    """The number of scalars of ``var`` (1 for a scalar, the product of an array's dims)."""
    dims = getattr(var, "dimensions", None) or []
    n = 1
    for d in dims:
        if d.start not in (None, ""):
            k = int(d.start)
        else:
            ref = d.variable or by_vr.get(d.valueReference)
            if ref is None or ref.start in (None, ""):
                raise FmuError(f"FMU unit {unit}: array {var.name!r} has a dimension without a "
                               "fixed size or a structural parameter with a start value")
            k = int(ref.start)
        n *= k
    return n


def check_type(var, causality: str, unit: str) -> None:
    if var.type not in SUPPORTED:
        raise FmuError(f"FMU unit {unit}: {causality} {var.name!r} has type {var.type}; "
                       f"allowed: {', '.join(SUPPORTED)}")


def to_fmu(port: TypedPort, values: np.ndarray, unit: str, t: float) -> list:
    """The FMU values for ``values`` (floats) fed to ``port``."""
    v = port.var
    if not np.all(np.isfinite(values)):
        raise FmuError(f"FMU unit {unit}: input {v.name} = {values.tolist()} is not finite at "
                       f"t = {t:.6g} s")
    if v.type in REAL:
        return [float(x) for x in values]
    if v.type == "Float32":
        if np.any(np.abs(values) > FLOAT32_MAX):
            raise FmuError(f"FMU unit {unit}: input {v.name} = {values.tolist()} at "
                           f"t = {t:.6g} s overflows Float32 (|x| ≤ {FLOAT32_MAX:.6g})")
        return [float(np.float32(x)) for x in values]
    if v.type == "Boolean":
        return [bool(x >= 0.5) for x in values]
    lo, hi = INT_RANGE[v.type]
    out = []
    for x in values:
        n = int(np.rint(x))
        if not lo <= n <= hi:
            raise FmuError(f"FMU unit {unit}: input {v.name} = {float(x)!r} at t = {t:.6g} s is "
                           f"outside {v.type}'s range [{lo}, {hi}]")
        out.append(n)
    return out


def enumeration_value(var, value: Any, unit: str) -> int:
    """The integer of an Enumeration ``var`` given as an integer or as one of its item names
    (SSP parameter sets give item names)."""
    items = getattr(getattr(var, "declaredType", None), "items", None) or []
    if isinstance(value, str):
        for item in items:
            if item.name == value:
                return int(item.value)
        try:
            return int(value)
        except ValueError:
            raise FmuError(f"FMU unit {unit}: {var.name} = {value!r} is not an item of its "
                           f"enumeration; allowed: {', '.join(i.name for i in items)}") from None
    return int(value)


def enumeration_item(var, value: Any) -> str:
    """The item name of Enumeration ``var``'s integer ``value`` (the integer's text if it has
    no such item)."""
    items = getattr(getattr(var, "declaredType", None), "items", None) or []
    n = enumeration_value(var, value, "")
    return next((i.name for i in items if int(i.value) == n), str(n))


def setter(slave, fmi_version: int, type_name: str):
    if fmi_version == 2:
        return {"Real": slave.setReal, "Boolean": slave.setBoolean}.get(type_name,
                                                                       slave.setInteger)
    return getattr(slave, f"set{'Int64' if type_name == 'Enumeration' else type_name}")


def getter(slave, fmi_version: int, type_name: str):
    if fmi_version == 2:
        return {"Real": slave.getReal, "Boolean": slave.getBoolean}.get(type_name,
                                                                       slave.getInteger)
    return getattr(slave, f"get{'Int64' if type_name == 'Enumeration' else type_name}")


def write(slave, fmi_version: int, port: TypedPort, values: list) -> None:
    setter(slave, fmi_version, port.type)([port.var.valueReference], values)


def read(slave, fmi_version: int, port: TypedPort) -> list[float]:
    get = getter(slave, fmi_version, port.type)
    vr = [port.var.valueReference]
    raw = get(vr, nValues=port.size) if fmi_version == 3 else get(vr)
    return [float(x) for x in raw]


def is_plain_real(ports: list[TypedPort]) -> bool:
    """Whether every port is a real scalar (the fast path)."""
    return all(p.type in REAL and p.size == 1 for p in ports)
