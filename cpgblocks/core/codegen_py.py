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


def _lines(finals: list[tuple[str, sp.Expr]], printer, tag: str,
           invariant: set) -> tuple[list[str], list[str]]:
    """CSE over fully expanded ``finals``; returns (loop-invariant lines, per-step lines).

    A temporary whose free symbols are all in ``invariant`` (parameters) is hoisted.
    """
    gen = sp.numbered_symbols(f"c{tag}_")
    reps, reduced = sp.cse([e for _, e in finals], symbols=gen, optimizations=None)
    hoisted_syms = set(invariant)
    hoist, step = [], []
    for sym, e in reps:
        line = f"{sym} = {printer.doprint(e)}"
        if e.free_symbols <= hoisted_syms:
            hoist.append(line)
            hoisted_syms.add(sym)
        else:
            step.append(line)
    for (name, _), e in zip(finals, reduced, strict=True):
        line = f"{name} = {printer.doprint(e)}"
        (hoist if e.free_symbols <= hoisted_syms else step).append(line)
    return hoist, step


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

    hoisted: list[str] = []
    body: list[str] = []
    uses_t = any(system.t in e.free_symbols for e in
                 derivs + [g for _, g in system.guards] + [e for _, e in sig_finals])
    ind = "        "
    for si, (c, incs) in enumerate(stages):
        if uses_t:
            body.append(f"{ind}t = (k + {c}) * dt")
        body += [f"{ind}{e} = E{i}[2 * k + {int(round(2 * c))}]" for i, e in enumerate(es)]
        for i, x in enumerate(xs):
            inc = " + ".join(f"w{s}_{si} * d{s}_{i}" for s, w in incs)
            hoisted += [f"w{s}_{si} = dt * {w!r}" for s, w in incs]
            body.append(f"{ind}{x} = X{i}" + (f" + {inc}" if inc else ""))
        finals = [(f"d{si}_{i}", d) for i, d in enumerate(derivs)]
        if si == 0:
            gfin = [(f"g_{i}", g.xreplace(expanded)) for i, (_, g) in enumerate(system.guards)]
            h, st = _lines(sig_finals + finals + gfin, printer, str(si), invariant)
            hoisted += h
            body += [ind + ln for ln in st]
            if not uses_t:
                body.append(f"{ind}t = k * dt")
            body.append(f"{ind}if k % rec_every == 0:")
            body.append(f"{ind}    rec_append(({', '.join(['t'] + rec)},))")
            for i in range(len(system.guards)):
                if flavour == "scalar":
                    body += [f"{ind}if g_{i}:", f"{ind}    G[{i}] += 1"]
                else:
                    body.append(f"{ind}G[{i}] += count_nonzero(g_{i})")
        else:
            h, st = _lines(finals, printer, str(si), invariant)
            hoisted += h
            body += [ind + ln for ln in st]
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
    src += ["    " + ln for ln in dict.fromkeys(hoisted)]
    src.append("    for k in range(k0, k1):")
    src += body if body else ["        pass"]
    src.append(f"    return [{', '.join(f'X{i}' for i in range(n))}]")

    # evaluate(): every signal at one instant.
    ev = ["def evaluate(X, P, EV, H, t):"]
    ev += unpack(xs, "X", "    ")
    ev += unpack(ps, "P", "    ")
    ev += unpack(es, "EV", "    ")
    ev += unpack(hs, "H", "    ")
    h, st = _lines([(s.symbol.name, expanded[s.symbol]) for s in system.signals], printer, "e",
                   invariant)
    ev += ["    " + ln for ln in h + st]
    ev.append(f"    return [{', '.join(sig)}]")

    code = "\n".join(src) + "\n\n" + "\n".join(ev) + "\n"
    ns = _namespace(flavour)
    exec(compile(code, f"<cpgblocks-{method}-{flavour}>", "exec"), ns)  # noqa: S102
    return {"advance": ns["advance"], "evaluate": ns["evaluate"], "source": code}
