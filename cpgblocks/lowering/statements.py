"""A generated C function body as data: statements, exp arrays and exp waves, printed later.

The native loop prints one body twice, for one member (:func:`scalar_lines`) and for the SIMD
lanes (:func:`cpgblocks.native.lanes.lane_body`, with a printer that knows which symbols are per
lane), so the body is kept as these items rather than as text.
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


def scalar_lines(items: list[Item], printer) -> list[str]:
    """The body for one member (``cpg_exp_v`` for each wave)."""
    out = []
    for it in items:
        if isinstance(it, ExpArrays):
            out.append(f"    double ea{it.tag}[{it.n}], ex{it.tag}[{it.n}];")
        elif isinstance(it, ExpWave):
            out.append(f"    cpg_exp_v(ea{it.tag} + {it.first}, ex{it.tag} + {it.first}, "
                       f"{it.count});")
        elif it.temporary:
            out.append(f"    const double {it.target} = {printer.doprint(it.expr)};")
        else:
            out.append(f"    {it.target} = {printer.doprint(it.expr)};")
    return out
