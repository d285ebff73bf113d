"""Python code generation from a :class:`FusedSystem`.

Two flavours come from the same expressions: ``scalar`` (``math`` functions on floats, for one
simulation) and ``numpy`` (ufuncs over a leading batch axis). Each flavour generates

* ``advance(...)``: the whole fixed-step loop between two sample hits, with every RK4/Heun/Euler
  stage inlined, common subexpressions eliminated and, in stages after the first, only the
  assignments the derivatives need;
* ``evaluate(...)``: every signal at one instant (used at sample hits and for the last sample).
"""

from __future__ import annotations

import math

import numpy as np
import sympy as sp
from sympy.printing.numpy import NumPyPrinter
from sympy.printing.pycode import PythonCodePrinter

from cpgblocks.core.compile import FusedSystem

METHODS = ("rk4", "heun", "euler")

#: (stage time offset in steps, state increment as [(stage index, weight)]) per method.
_TABLEAUX = {
    "euler": ([(0.0, [])], [1.0]),
    "heun": ([(0.0, []), (1.0, [(0, 1.0)])], [0.5, 0.5]),
    "rk4": (
        [(0.0, []), (0.5, [(0, 0.5)]), (0.5, [(1, 0.5)]), (1.0, [(2, 1.0)])],
        [1 / 6, 1 / 3, 1 / 3, 1 / 6],
    ),
}


class _ScalarPrinter(PythonCodePrinter):
    def __init__(self):
        super().__init__({"fully_qualified_modules": False})

    def _print_Max(self, expr):
        args = [self._print(a) for a in expr.args]
        out = args[0]
        for a in args[1:]:
            out = f"max({out}, {a})"
        return out

    def _print_Min(self, expr):
        args = [self._print(a) for a in expr.args]
        out = args[0]
        for a in args[1:]:
            out = f"min({out}, {a})"
        return out


class _VectorPrinter(NumPyPrinter):
    def __init__(self):
        super().__init__({"fully_qualified_modules": False})

    def _nest(self, fn, expr):
        args = [self._print(a) for a in expr.args]
        out = args[0]
        for a in args[1:]:
            out = f"{fn}({out}, {a})"
        return out

    def _print_Max(self, expr):
        return self._nest("maximum", expr)

    def _print_Min(self, expr):
        return self._nest("minimum", expr)

    def _print_Piecewise(self, expr):
        *pairs, (last, cond) = expr.args
        out = self._print(last)
        for e, c in reversed(pairs):
            out = f"where({self._print(c)}, {self._print(e)}, {out})"
        return out

    def _print_Pow(self, expr, rational=False):
        if expr.exp == -1:
            return f"(1.0/({self._print(expr.base)}))"
        return super()._print_Pow(expr, rational)


def _namespace(flavour: str) -> dict:
    if flavour == "scalar":
        ns = {n: getattr(math, n) for n in dir(math) if not n.startswith("_")}
        ns.update(abs=abs, max=max, min=min)
        return ns
    names = ["tanh", "exp", "log", "sqrt", "sin", "cos", "tan", "arctan", "arctan2", "arcsin",
             "arccos", "sinh", "cosh", "maximum", "minimum", "where", "less", "greater",
             "less_equal", "greater_equal", "equal", "not_equal", "logical_and", "logical_or",
             "logical_not", "select", "abs", "absolute", "sign", "heaviside", "pi", "nan",
             "count_nonzero", "floor", "ceil", "mod", "hypot", "amax", "amin"]
    ns = {n: getattr(np, n) for n in names}
    ns["abs"] = np.abs
    ns["np"] = np
    return ns


class _Invariants:
    """Loop-invariant code motion: parameter-only subexpressions become hoisted ``q`` names."""

    def __init__(self, invariant: set):
        self.invariant = set(invariant)
        self.defs: dict[sp.Expr, sp.Symbol] = {}
        self.memo: dict[sp.Expr, sp.Expr] = {}

    def _inv(self, e) -> bool:
        return e.free_symbols <= self.invariant

    def _name(self, e) -> sp.Symbol:
        if e not in self.defs:
            self.defs[e] = sp.Symbol(f"q{len(self.defs)}", real=True)
        return self.defs[e]

    def __call__(self, e: sp.Expr) -> sp.Expr:
        if e in self.memo:
            return self.memo[e]
        if e.is_Atom:
            out = e
        elif self._inv(e):
            out = self._name(e)
        elif isinstance(e, (sp.Add, sp.Mul)):
            inv = [a for a in e.args if self._inv(a)]
            var = [self(a) for a in e.args if not self._inv(a)]
            if len(inv) > 1 or (inv and not inv[0].is_Atom):
                inv = [self._name(e.func(*inv))]
            out = e.func(*(inv + var))
        else:
            out = e.func(*[self(a) for a in e.args])
        self.memo[e] = out
        return out

    def lines(self, printer) -> list[str]:
        return [f"{s} = {printer.doprint(e)}" for e, s in self.defs.items()]


def _lines(finals: list[tuple[str, sp.Expr]], printer, tag: str,
           hoist: _Invariants | None = None) -> list[str]:
    """CSE over fully expanded ``finals``, after hoisting parameter-only parts into ``hoist``."""
    exprs = [e for _, e in finals]
    if hoist is not None:
        exprs = [hoist(e) for e in exprs]
    gen = sp.numbered_symbols(f"c{tag}_")
    reps, reduced = sp.cse(exprs, symbols=gen, optimizations=None)
    out = [f"{sym} = {printer.doprint(e)}" for sym, e in reps]
    out += [f"{name} = {printer.doprint(e)}" for (name, _), e in
            zip(finals, reduced, strict=True)]
    return out


def generate(system: FusedSystem, method: str, flavour: str, rec_syms: tuple | None = None) -> dict:
    """Compile ``advance`` and ``evaluate`` for ``method`` and ``flavour``.

    ``rec_syms`` names the symbols recorded per step (default: states, signals, inputs, held).
    """
    printer = _ScalarPrinter() if flavour == "scalar" else _VectorPrinter()
    xs = [s.symbol.name for s in system.states]
    ps = [p.symbol.name for p in system.params]
    es = [s.symbol.name for s in system.inputs]
    hs = [s.symbol.name for s in system.held]
    sig = [s.symbol.name for s in system.signals]
    n = len(xs)
    stages, weights = _TABLEAUX[method]

    def unpack(names, src, indent):
        if not names:
            return []
        return [f"{indent}{', '.join(names)}, = {src}"]

    derivs, expanded = system.expanded
    invariant = {p.symbol for p in system.params}
    rec = list(rec_syms if rec_syms is not None else xs + sig + es + hs)
    rec_set = set(rec)
    sig_finals = [(s.symbol.name, expanded[s.symbol]) for s in system.signals
                  if s.symbol.name in rec_set]

    hoist = _Invariants(invariant)
    ind = "        "
    hoisted: list[str] = []
    body: list[str] = []
    uses_t = any(system.t in e.free_symbols for e in
                 derivs + [g for _, g in system.guards] + [e for _, e in sig_finals])
    stage_lines = None
    main = {s.symbol: sp.Symbol(f"X{i}", real=True) for i, s in enumerate(system.states)}
    rec_main = [f"X{xs.index(r)}" if r in xs else r for r in rec]
    last_j = None
    invariant_guards = []
    for si, (c, incs) in enumerate(stages):
        if uses_t:
            body.append(f"{ind}t = (k + {c}) * dt")
        j = int(round(2 * c))
        if j != last_j:
            body += [f"{ind}{e} = E{i}[2 * k + {j}]" for i, e in enumerate(es)]
            last_j = j
        if si == 0:
            # The first stage reads the step's state X directly.
            finals = [(f"d0_{i}", d.xreplace(main)) for i, d in enumerate(derivs)]
            sfin = [(n, e.xreplace(main)) for n, e in sig_finals]
            gfin = []
            for i, (_, g) in enumerate(system.guards):
                ge = g.xreplace(expanded).xreplace(main)
                if ge.free_symbols <= invariant:
                    invariant_guards.append((i, ge))
                else:
                    gfin.append((f"g_{i}", ge))
            body += [ind + ln for ln in _lines(sfin + finals + gfin, printer, "0", hoist)]
            body.append(f"{ind}if k % rec_every == 0:")
            if not uses_t:
                body.append(f"{ind}    t = k * dt")
            body.append(f"{ind}    rec_append(({', '.join(['t'] + rec_main)},))")
            for name, _ in gfin:
                i = name[2:]
                if flavour == "scalar":
                    body += [f"{ind}if {name}:", f"{ind}    G[{i}] += 1"]
                else:
                    body.append(f"{ind}G[{i}] += count_nonzero({name})")
        else:
            for i, x in enumerate(xs):
                inc = " + ".join(f"w{s}_{si} * d{s}_{i}" for s, w in incs)
                hoisted += [f"w{s}_{si} = dt * {w!r}" for s, w in incs]
                body.append(f"{ind}{x} = X{i} + {inc}")
            if stage_lines is None:  # every later stage evaluates the same derivative code
                stage_lines = _lines([(f"dS_{i}", d) for i, d in enumerate(derivs)], printer,
                                     "s", hoist)
            body += [ind + ln.replace("dS_", f"d{si}_") for ln in stage_lines]
    hoisted += [f"b{s} = dt * {w!r}" for s, w in enumerate(weights)]
    for i in range(n):
        acc = " + ".join(f"b{s} * d{s}_{i}" for s in range(len(weights)))
        body.append(f"{ind}X{i} = X{i} + {acc}")

    src = ["def advance(X, P, E, H, k0, k1, dt, REC, G, rec_every):"]
    src.append("    rec_append = REC.append")
    src += unpack([f"X{i}" for i in range(n)], "X", "    ")
    src += unpack(ps, "P", "    ")
    src += unpack([f"E{i}" for i in range(len(es))], "E", "    ")
    src += unpack(hs, "H", "    ")
    src += ["    " + ln for ln in dict.fromkeys(hoist.lines(printer) + hoisted)]
    src.append("    for k in range(k0, k1):")
    src += body if body else ["        pass"]
    for i, ge in invariant_guards:  # parameter-only guards: engaged on every step or none
        cnt = "bool" if flavour == "scalar" else "count_nonzero"
        src.append(f"    G[{i}] += (k1 - k0) * int({cnt}({printer.doprint(ge)}))")
    src.append(f"    return [{', '.join(f'X{i}' for i in range(n))}]")

    code = "\n".join(src) + "\n"
    ns = _namespace(flavour)
    exec(compile(code, f"<cpgblocks-{method}-{flavour}>", "exec"), ns)  # noqa: S102
    return {"advance": ns["advance"], "evaluate": _LazyEvaluate(system, flavour),
            "source": code}


class _LazyEvaluate:
    """``evaluate(X, P, EV, H, t)``: every signal at one instant, generated on first use
    (only diagrams with sampled blocks need it)."""

    def __init__(self, system: FusedSystem, flavour: str):
        self.system, self.flavour, self.fn = system, flavour, None

    def __call__(self, *args):
        if self.fn is None:
            self.fn = _generate_evaluate(self.system, self.flavour)
        return self.fn(*args)


def _generate_evaluate(system: FusedSystem, flavour: str):
    printer = _ScalarPrinter() if flavour == "scalar" else _VectorPrinter()
    _, expanded = system.expanded

    def unpack(names, src):
        return [f"    {', '.join(names)}, = {src}"] if names else []

    ev = ["def evaluate(X, P, EV, H, t):"]
    ev += unpack([s.symbol.name for s in system.states], "X")
    ev += unpack([p.symbol.name for p in system.params], "P")
    ev += unpack([s.symbol.name for s in system.inputs], "EV")
    ev += unpack([s.symbol.name for s in system.held], "H")
    ev += ["    " + ln for ln in _lines([(s.symbol.name, expanded[s.symbol])
                                         for s in system.signals], printer, "e")]
    ev.append(f"    return [{', '.join(s.symbol.name for s in system.signals)}]")
    ns = _namespace(flavour)
    exec(compile("\n".join(ev) + "\n", f"<cpgblocks-evaluate-{flavour}>", "exec"), ns)  # noqa: S102
    return ns["evaluate"]
