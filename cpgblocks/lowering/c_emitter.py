"""The C emitter of the generated model code, for the native loop and the FMUs alike.

A function body is a list of :class:`Assign` (``target = expr``). :func:`emit_body` turns it
into items (:mod:`cpgblocks.lowering.statements`): parameter-only subexpressions hoisted when a
:class:`~cpgblocks.lowering.hoisting.ParameterHoist` is given, every ``exp`` batched into waves
(:mod:`cpgblocks.lowering.exp_batch`), common subexpressions eliminated (``sympy.cse``);
the C printer prints them (:func:`~cpgblocks.lowering.c_printer.c_lines` for one member,
:func:`~cpgblocks.lowering.c_printer.lane_lines` over ``LANES`` SIMD lanes). What differs
between the back ends is a :class:`Style` (docs/architecture.md, "One C emitter"):

- the native stage functions' expressions are fully expanded, already hoisted and written over
  their C locations; their exps are named in place (``ex0[2]``) before one CSE per block, and
  every statement follows the last wave (``cpg_exp_v``, the exp the SIMD lanes use);
- the FMUs' model functions are ordered assignments read by later ones; each statement has its
  own CSE (their rounding was always so) and runs right after the wave it needs, and every
  location is the printer's (``names``), the exps' too (``cpg_exp_n``).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from cpgblocks.lowering.exp_batch import ExpBatch
from cpgblocks.lowering.hoisting import ParameterHoist, cse_pairs
from cpgblocks.lowering.statements import ExpArrays, ExpWave, Item, Statement


@dataclass(frozen=True)
class Assign:
    """``target = expr``; later statements read ``symbol`` (if any) as ``target``. ``tag``
    names the statement's own CSE temporaries (``{tag}_N``, per-statement CSE only)."""

    target: str
    expr: sp.Expr
    symbol: sp.Symbol | None = None
    tag: str = ""


@dataclass(frozen=True)
class Style:
    """How a back end's bodies differ (see the module docstring)."""

    cse_per_statement: bool  # else one CSE per block (each wave's arguments, the statements)
    at_level: bool  # each statement right after the wave it needs; else all after the last
    named_exps: bool  # exps as C-named symbols before CSE; else through the printer's names
    exp_call: str  # the vector exp of a wave (fmus/runtime/cpg_math.h)


@dataclass
class Body:
    """A body's items and the C names of its own values (exps, assigned symbols, CSE
    temporaries), for a printer whose every symbol needs a location."""

    items: list[Item]
    names: dict[sp.Symbol, str]


def parameter_hoist(params, prefix: str = "q", constants: bool = True) -> ParameterHoist:
    """The hoist of a generated model's parameter-only subexpressions: ``params`` (entries
    with a ``symbol``) are the invariants, the hoisted symbols ``{prefix}N``
    (:class:`~cpgblocks.lowering.hoisting.ParameterHoist`)."""
    return ParameterHoist({p.symbol for p in params}, prefix=prefix, constants=constants)


def statement_cse(expr: sp.Expr, tag: str) -> tuple[list[tuple[sp.Symbol, sp.Expr]], sp.Expr]:
    """One expression's own common subexpressions, as ``(temporary, expr)`` pairs named
    ``{tag}_N``, and what is left of it."""
    reps, (red,) = cse_pairs([expr], f"{tag}_")
    return reps, red


def cse_statement(a: Assign, hoist: ParameterHoist | None = None) -> list[Statement]:
    """``a`` with its own common subexpressions first, as temporaries ``{a.tag}_N``; its
    parameter-only parts go to ``hoist`` first when given."""
    reps, red = statement_cse(a.expr if hoist is None else hoist(sp.sympify(a.expr)), a.tag)
    return [Statement(str(sym), e, True) for sym, e in reps] + [Statement(a.target, red)]


def cse_items(finals: list[tuple[str, sp.Expr]], tag: str) -> list[Statement]:
    """``finals`` with their common subexpressions first, as temporaries ``c{tag}_N``."""
    reps, reduced = cse_pairs([e for _, e in finals], f"c{tag}_")
    return ([Statement(str(sym), e, True) for sym, e in reps]
            + [Statement(name, e) for (name, _), e in zip(finals, reduced, strict=True)])


def invariants(hoist: ParameterHoist, array: str, rep: dict | None = None) -> list[Statement]:
    """``{array}[i] = ...`` for each hoisted parameter-only subexpression, in order (``rep``:
    symbols replaced first), computed once per run or parameter change, outside the loop."""
    return [Statement(f"{array}[{i}]", e.xreplace(rep or {})) for i, e in enumerate(hoist.defs)]


def temporaries(items: list[Item]) -> dict[sp.Symbol, str]:
    """The C names of the CSE temporaries that ``items`` declare."""
    return {sp.Symbol(it.target): it.target for it in items
            if isinstance(it, Statement) and it.temporary}


def emit_body(assigns: list[Assign], style: Style, tag: str = "",
              hoist: ParameterHoist | None = None) -> Body:
    """The items computing ``assigns`` in ``style``; the exp arrays are ``ea{tag}``/``ex{tag}``
    and ``hoist`` (if any) is applied to every expression and exp argument."""
    prep = (lambda e: hoist(sp.sympify(e))) if hoist is not None else sp.sympify
    batch = ExpBatch()
    levelled = []
    for a in assigns:
        e, lv = batch.extract(prep(a.expr))
        if a.symbol is not None:
            batch.assign(a.symbol, lv)
        levelled.append((lv, Assign(a.target, e, a.symbol, a.tag)))
    waves, pos = batch.waves()
    ren, names = {}, {}
    for k, j in pos.items():
        if style.named_exps:
            ren[batch.symbols[k]] = sp.Symbol(f"ex{tag}[{j}]", real=True)
        else:
            names[batch.symbols[k]] = f"ex{tag}[{j}]"
    out: list[Item] = [ExpArrays(tag, len(pos))] if pos else []
    for level in range(len(waves) + 1):
        if level:
            wave = waves[level - 1]
            args = [Assign(f"ea{tag}[{pos[k]}]", prep(batch.args[k]).xreplace(ren),
                           tag=f"e{tag}{k}") for k in wave]
            out += _cse(args, style, f"{tag}w{level - 1}")
            out.append(ExpWave(tag, pos[wave[0]], len(wave)))
        if style.at_level:
            out += _cse([_renamed(a, ren) for lv, a in levelled if lv == level], style, tag)
    if not style.at_level:
        out += _cse([_renamed(a, ren) for _, a in levelled], style, tag)
    names.update({a.symbol: a.target for _, a in levelled if a.symbol is not None})
    names.update(temporaries(out))
    return Body(out, names)


def _renamed(a: Assign, ren: dict) -> Assign:
    return Assign(a.target, a.expr.xreplace(ren), a.symbol, a.tag) if ren else a


def _cse(assigns: list[Assign], style: Style, block: str) -> list[Statement]:
    if style.cse_per_statement:
        return [st for a in assigns for st in cse_statement(a)]
    return cse_items([(a.target, a.expr) for a in assigns], block)
