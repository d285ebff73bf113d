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

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any
from xml.etree import ElementTree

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
#: types that are not diagram signals: such ports are left alone (start values may set them)
NON_NUMERIC = ("String", "Binary")


@dataclass(frozen=True)
class TypedPort:
    """One FMU variable behind a diagram port."""

    var: Any  # fmpy ModelVariable
    size: int

    @property
    def type(self) -> str:
        return self.var.type


def dimensions(var, by_vr: dict[int, Any], unit: str,
               starts: Mapping[str, Any] | None = None,
               bounds: Mapping[str, tuple[int | None, int | None]] | None = None) -> list[int]:
    """The dimensions of ``var`` (``[]`` for a scalar): fixed ones, or the value of their
    structural parameter (its entry in ``starts`` if there is one, else its start), within
    that parameter's ``bounds`` (name -> (min, max)) where given."""
    out = []
    for d in getattr(var, "dimensions", None) or []:
        if d.start not in (None, ""):
            out.append(int(d.start))
            continue
        ref = d.variable or by_vr.get(d.valueReference)
        given = (starts or {}).get(ref.name) if ref is not None else None
        value = given if given is not None else (ref.start if ref is not None else None)
        if value in (None, ""):
            raise FmuError(f"FMU unit {unit}: array {var.name!r} has a dimension without a "
                           "fixed size or a structural parameter with a start value")
        try:
            k = int(value)
        except (TypeError, ValueError):
            raise FmuError(f"FMU unit {unit}: structural parameter {ref.name} = {value!r} is "
                           "not an integer; allowed: a positive integer") from None
        lo, hi = (bounds or {}).get(ref.name, (None, None))
        lo = max(1, lo if lo is not None else 1)
        if k != float(value) or k < lo or (hi is not None and k > hi):
            allowed = f"an integer from {lo} to {hi}" if hi is not None else \
                f"an integer ≥ {lo}"
            raise FmuError(f"FMU unit {unit}: structural parameter {ref.name} = {value!r} "
                           f"cannot size array {var.name!r}; allowed: {allowed}")
        out.append(k)
    return out


def variable_size(var, by_vr: dict[int, Any], unit: str,
                  starts: Mapping[str, Any] | None = None,
                  bounds: Mapping[str, tuple[int | None, int | None]] | None = None) -> int:
    """The number of scalars of ``var`` (1 for a scalar, the product of an array's dims)."""
    return math.prod(dimensions(var, by_vr, unit, starts, bounds))


def structural_bounds(xml: bytes) -> dict[str, tuple[int | None, int | None]]:
    """name -> (min, max) of the FMI 3 structural parameters in a ``modelDescription.xml``
    (fmpy 0.3 does not keep the bounds of integer variables)."""
    out = {}
    for el in ElementTree.fromstring(xml).iter():
        if el.get("causality") == "structuralParameter":
            lo, hi = el.get("min"), el.get("max")
            out[el.get("name")] = (int(lo) if lo else None, int(hi) if hi else None)
    return out


def start_items(var, value: Any, size: int, unit: str) -> list:
    """The FMU values (one per scalar, row-major) of start value ``value`` for ``var``: a
    scalar, or for an array of ``size`` scalars a flat or nested sequence of that many."""
    if var.type in NON_NUMERIC:
        seq = value if isinstance(value, (list, tuple)) else [value]
        if var.type == "Binary":
            return [bytes.fromhex(x) if isinstance(x, str) else bytes(x) for x in seq]
        return [str(x) for x in seq]
    if var.type == "Enumeration":
        return [enumeration_value(var, value, unit)]
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        what = "not a number" if _numbers(value) is None else "a ragged nested sequence"
        raise FmuError(f"FMU unit {unit}: {var.name} = {value!r} is {what}; allowed: "
                       f"{_expected(var, size)}") from None
    if arr.size != size:
        raise FmuError(f"FMU unit {unit}: {var.name} = {value!r} has {arr.size} value(s); "
                       f"allowed: {_expected(var, size)}")
    if var.type in REAL or var.type == "Float32":
        return [float(x) for x in arr]
    if var.type == "Boolean":
        return [bool(x) for x in arr]
    lo, hi = INT_RANGE.get(var.type, (-math.inf, math.inf))
    if not all(x == int(x) and lo <= x <= hi for x in arr):
        raise FmuError(f"FMU unit {unit}: {var.name} = {value!r} is not an integer in "
                       f"{var.type}'s range [{lo}, {hi}]")
    return [int(x) for x in arr]


def _numbers(value: Any) -> list[float] | None:
    """Every number of a nested sequence, depth-first (None if one item is not a number)."""
    if isinstance(value, (list, tuple, np.ndarray)):
        out: list[float] = []
        for item in value:
            inner = _numbers(item)
            if inner is None:
                return None
            out += inner
        return out
    try:
        return [float(value)]
    except (TypeError, ValueError):
        return None


def _expected(var, size: int) -> str:
    kind = "a number" if size == 1 else f"{size} numbers (flat or nested, row-major)"
    return f"{kind} of type {var.type}"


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


def is_plain_real(ports: list[TypedPort]) -> bool:
    """Whether every port is a real scalar (the fast path)."""
    return all(p.type in REAL and p.size == 1 for p in ports)
