"""The C emitter of the generated model code, for the native loop and the FMUs alike.

A function body is a list of :class:`Assign` (``target = expr``). :func:`emit_body` turns it
into items (:mod:`cpgblocks.lowering.statements`): parameter-only subexpressions hoisted when a
:class:`~cpgblocks.lowering.hoisting.ParameterHoist` is given, every ``exp`` batched into waves
(:mod:`cpgblocks.lowering.exp_batch`), common subexpressions eliminated (``sympy.cse``);
:func:`c_lines` prints them for one member, :func:`lane_lines` over ``LANES`` SIMD lanes. What
differs between the back ends is a :class:`Style` (docs/architecture.md, "One C emitter"):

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

from cpgblocks.lowering.c_printer import CPrinter, LanePrinter
from cpgblocks.lowering.exp_batch import ExpBatch
from cpgblocks.lowering.hoisting import ParameterHoist, cse_pairs
from cpgblocks.lowering.statements import ExpArrays, ExpWave, Item, Statement, cse_items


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


def cse_statement(a: Assign) -> list[Statement]:
    """``a`` with its own common subexpressions first, as temporaries ``{a.tag}_N``."""
    reps, (red,) = cse_pairs([a.expr], f"{a.tag}_")
    return [Statement(str(sym), e, True) for sym, e in reps] + [Statement(a.target, red)]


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


def c_lines(items: list[Item], printer: CPrinter, exp_call: str) -> list[str]:
    """The body for one member, each wave one ``exp_call``."""
    out = []
    for it in items:
        if isinstance(it, ExpArrays):
            out.append(f"    double ea{it.tag}[{it.n}], ex{it.tag}[{it.n}];")
        elif isinstance(it, ExpWave):
            out.append(f"    {exp_call}(ea{it.tag} + {it.first}, ex{it.tag} + {it.first}, "
                       f"{it.count});")
        elif it.temporary:
            out.append(f"    const double {it.target} = {printer.doprint(it.expr)};")
        else:
            out.append(f"    {it.target} = {printer.doprint(it.expr)};")
    return out


def _segments(items: list[Item]) -> list[list[Item]]:
    """The statements between two exp waves (a wave alone in its segment)."""
    segments: list[list[Item]] = [[]]
    for it in items:
        if isinstance(it, ExpWave):
            segments += [[it], []]
        elif isinstance(it, Statement):
            segments[-1].append(it)
    return [seg for seg in segments if seg]


def _shared(segments: list[list[Item]]) -> set[str]:
    """The temporaries read by a loop other than the one defining them."""
    defined: dict[str, int] = {}
    shared: set[str] = set()
    for i, seg in enumerate(segments):
        for st in seg:
            if isinstance(st, Statement):
                shared |= {s.name for s in st.expr.free_symbols if defined.get(s.name, i) != i}
                if st.temporary:
                    defined[st.target] = i
    return shared


def lane_lines(items: list[Item]) -> list[str]:
    """The body over ``LANES`` lanes (a body of C-named symbols, as the native loop's): every
    exp wave one ``exp_x`` call over every lane, the statements between two waves one
    ``for (l…)`` loop."""
    out = [f"    double ea{it.tag}[{it.n}][LANES], ex{it.tag}[{it.n}][LANES];"
           for it in items if isinstance(it, ExpArrays)]
    segments = _segments(items)
    printer = LanePrinter(_shared(segments))
    for seg in segments:
        if isinstance(seg[0], ExpWave):
            w = seg[0]
            out.append(f"    exp_x(&ea{w.tag}[{w.first}][0], &ex{w.tag}[{w.first}][0], "
                       f"{w.count} * LANES);")
            continue
        body = []
        for st in seg:
            expr = printer.doprint(st.expr)
            if st.temporary and st.target in printer.shared:
                out.append(f"    double {st.target}[LANES];")
                body.append(f"{st.target}[l] = {expr};")
            elif st.temporary:
                body.append(f"double {st.target} = {expr};")
            else:
                body.append(f"{printer.unnamed(sp.Symbol(st.target))} = {expr};")
        out.append("    for (int l = 0; l < LANES; l++) {")
        out += [f"        {st}" for st in body]
        out.append("    }")
    return out
