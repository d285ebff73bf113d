"""Unit strings as the blocks declare them (``rad``, ``rad/s2``, ``1/s``, ``N.m``, ``deg``):
their SI base-unit exponents, and whether two ports carry the same unit.

The exponents are those of FMI's ``BaseUnit`` (FMI 2.0 §2.2.2, FMI 3.0 §2.4.3) and of SSP 1.0's
``ssc:BaseUnit``, which keep ``rad`` as a base unit of its own: an angle (``rad``) and a pure
number (``1``) are different units there, so they are here too.
"""

from __future__ import annotations

import math
import re

#: SI base-unit exponents of the unit names the blocks use; ``deg`` adds a factor.
BASE = {"s": {"s": 1}, "rad": {"rad": 1}, "m": {"m": 1}, "kg": {"kg": 1}, "A": {"A": 1},
        "K": {"K": 1}, "Hz": {"s": -1}, "N": {"kg": 1, "m": 1, "s": -2}, "1": {}}
FACTOR = {"deg": (math.pi / 180.0, {"rad": 1})}


def base_unit(unit: str) -> tuple[float, dict[str, int]] | None:
    """(factor, exponents) of a unit such as ``rad/s``, ``1/s``, ``N.m`` or ``deg``; None if
    the unit is not understood (it is then declared without a base unit)."""
    if unit in FACTOR:
        f, e = FACTOR[unit]
        return f, dict(e)
    num, _, den = unit.partition("/")
    factor, exps = 1.0, {}
    for part, sign in ((num, 1), (den, -1)):
        if not part:
            continue
        for tok in re.split(r"[.*]", part):
            m = re.fullmatch(r"([A-Za-z]+|1)(\d*)", tok)
            if not m:
                return None
            name, power = m.group(1), int(m.group(2) or 1)
            if name in FACTOR:
                f, e = FACTOR[name]
                factor *= f ** (sign * power)
            elif name in BASE:
                e = BASE[name]
            else:
                return None
            for k, v in e.items():
                exps[k] = exps.get(k, 0) + sign * power * v
    return factor, {k: v for k, v in exps.items() if v}


def same_unit(a: str | None, b: str | None) -> bool:
    """True when ``a`` and ``b`` name one unit: the same exponents and factor (``Hz`` and
    ``1/s``), or, for units :func:`base_unit` does not understand, the same text. An empty
    unit is ``1``."""
    a, b = a or "1", b or "1"
    if a == b:
        return True
    ua, ub = base_unit(a), base_unit(b)
    if ua is None or ub is None:
        return False
    return ua[1] == ub[1] and math.isclose(ua[0], ub[0], rel_tol=1e-12)
