"""Parameter hoisting and common-subexpression emission, for every generated loop.

Parameters are constant over a run, so each maximal parameter-only subexpression is computed
once, before the loop (:class:`ParameterHoist`); what is left is emitted as straight-line
statements with its common subexpressions eliminated by ``sympy.cse`` (:func:`cse_statements`).
"""

from __future__ import annotations

import sympy as sp

PYTHON_STATEMENT = "{name} = {expr}"

INEQUALITIES = (sp.StrictLessThan, sp.LessThan, sp.StrictGreaterThan, sp.GreaterThan)


def rebuilt(e: sp.Basic, args: list) -> sp.Basic:
    """``e`` with new ``args``; an inequality unevaluated: evaluating one asks sympy whether each
    side is real, which for the tanh of a large expanded sum (the robust entrainment's gates)
    runs for minutes and decides nothing the generated code needs."""
    return e.func(*args, evaluate=False) if isinstance(e, INEQUALITIES) else e.func(*args)


def substitute(e: sp.Basic, mapping: dict) -> sp.Basic:
    """``e.xreplace(mapping)``, its inequalities rebuilt unevaluated (:func:`rebuilt`) and each
    shared subtree rebuilt once."""
    memo: dict = {}

    def walk(x):
        if x in mapping:
            return mapping[x]
        if not x.args:
            return x
        if x not in memo:
            args = [walk(a) for a in x.args]
            memo[x] = x if all(a is b for a, b in zip(args, x.args, strict=True)) \
                else rebuilt(x, args)
        return memo[x]

    return walk(e)


class ParameterHoist:
    """Loop-invariant code motion: parameter-only subexpressions become named symbols.

    ``hoist(e)`` returns ``e`` with every maximal invariant subexpression replaced by a symbol
    ``{prefix}{i}``; in a sum or product the invariant terms are grouped into one. ``defs``
    maps each hoisted expression to its symbol, in creation order. With ``constants=False``
    an expression of numbers alone (``sqrt(2)``) stays where it is: only what depends on a
    parameter is hoisted."""

    def __init__(self, invariant: set, prefix: str = "q", constants: bool = True):
        self.invariant = set(invariant)
        self.prefix = prefix
        self.constants = constants
        self.defs: dict[sp.Expr, sp.Symbol] = {}
        self.memo: dict[sp.Expr, sp.Expr] = {}

    def hoistable(self, e: sp.Expr) -> bool:
        free = e.free_symbols
        return free <= self.invariant and (self.constants or bool(free))

    def symbol_of(self, e: sp.Expr) -> sp.Symbol:
        """The hoisted symbol of the invariant ``e`` (a new one on first sight)."""
        if e not in self.defs:
            self.defs[e] = sp.Symbol(f"{self.prefix}{len(self.defs)}", real=True)
        return self.defs[e]

    def __call__(self, e: sp.Expr) -> sp.Expr:
        if e in self.memo:
            return self.memo[e]
        if e.is_Atom:
            out = e
        elif self.hoistable(e):
            out = self.symbol_of(e)
        else:
            out = None
            if isinstance(e, (sp.Add, sp.Mul)):
                fixed = [a for a in e.args if self.hoistable(a) or a.is_Number]
                if any(self.hoistable(a) for a in fixed) and (len(fixed) > 1
                                                             or not fixed[0].is_Atom):
                    group = self.symbol_of(e.func(*fixed))
                    out = e.func(group, *[self(a) for a in e.args if a not in fixed])
            if out is None:
                out = rebuilt(e, [self(a) for a in e.args])
        self.memo[e] = out
        return out

    def statements(self, printer, form: str = PYTHON_STATEMENT) -> list[str]:
        """One statement per hoisted definition, in order."""
        return [form.format(name=s, expr=printer.doprint(e)) for e, s in self.defs.items()]


def cse_statements(finals: list[tuple[str, sp.Expr]], printer, tag: str, *,
                   hoist: ParameterHoist | None = None, temporary: str = PYTHON_STATEMENT,
                   final: str = PYTHON_STATEMENT) -> list[str]:
    """``name = expr`` for each of ``finals``, common subexpressions first as temporaries
    ``c{tag}_N``; the parameter-only parts go to ``hoist`` first when given. ``temporary`` and
    ``final`` are the statement forms (``{name}``, ``{expr}``) of the target language."""
    exprs = [e for _, e in finals]
    if hoist is not None:
        exprs = [hoist(e) for e in exprs]
    reps, reduced = cse_pairs(exprs, f"c{tag}_")
    out = [temporary.format(name=sym, expr=printer.doprint(e)) for sym, e in reps]
    out += [final.format(name=name, expr=printer.doprint(e))
            for (name, _), e in zip(finals, reduced, strict=True)]
    return out


def cse_pairs(exprs: list[sp.Expr], prefix: str) -> tuple[list[tuple[sp.Symbol, sp.Expr]],
                                                          list[sp.Expr]]:
    """``sympy.cse`` of ``exprs`` as every generator runs it: temporaries ``{prefix}N`` and no
    further optimisation (their order, and so the rounding, is the printed code's)."""
    return sp.cse(exprs, symbols=sp.numbered_symbols(prefix), optimizations=None)
