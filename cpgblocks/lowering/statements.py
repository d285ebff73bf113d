"""A generated C function body as data: statements, exp arrays and exp waves, printed later.

The C emitter (:mod:`cpgblocks.lowering.c_emitter`) builds every body as these items and the C
printer (:mod:`cpgblocks.lowering.c_printer`) prints them for one member or, in the native loop,
once more for the SIMD lanes (with a printer that knows which symbols are per lane), so a body
is kept as items rather than as text.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp


@dataclass(frozen=True)
class Statement:
    """``target = expr``; a ``temporary`` is a local declared by the statement."""

    target: str
    expr: sp.Expr
    temporary: bool = False


@dataclass(frozen=True)
class ExpArrays:
    """The arrays ``ea{tag}`` (arguments) and ``ex{tag}`` (values) of a body's ``n`` exps."""

    tag: str
    n: int


@dataclass(frozen=True)
class ExpWave:
    """``ex{tag}[first + i] = exp(ea{tag}[first + i])`` for i < ``count``, one vector call."""

    tag: str
    first: int
    count: int


Item = Statement | ExpArrays | ExpWave
