"""A generated C function body as data: statements, exp arrays and exp waves, printed later.

The C emitter (:mod:`cpgblocks.lowering.c_emitter`) builds every body as these items and prints
them for one member or, in the native loop, once more for the SIMD lanes (with a printer that
knows which symbols are per lane), so a body is kept as items rather than as text.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from cpgblocks.lowering.hoisting import cse_pairs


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


def cse_items(finals: list[tuple[str, sp.Expr]], tag: str) -> list[Statement]:
    """``finals`` with their common subexpressions first, as temporaries ``c{tag}_N``."""
    reps, reduced = cse_pairs([e for _, e in finals], f"c{tag}_")
    return ([Statement(str(sym), e, True) for sym, e in reps]
            + [Statement(name, e) for (name, _), e in zip(finals, reduced, strict=True)])
