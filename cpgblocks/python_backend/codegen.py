"""Python code generation from a :class:`FusedSystem`.

Two flavours come from the same expressions: ``scalar`` (``math`` functions on floats, for one
simulation) and ``numpy`` (ufuncs over a leading batch axis). Each flavour generates

* ``advance(...)``: the whole fixed-step loop between two sample hits, with every RK4/Heun/Euler
  stage inlined, common subexpressions eliminated and, in stages after the first, only the
  assignments the derivatives need;
* ``evaluate(...)``: every signal at one instant (used at sample hits and for the last sample).
"""

from __future__ import annotations

import sympy as sp

from cpgblocks.core.compile import FusedSystem
from cpgblocks.lowering.hoisting import ParameterHoist, cse_statements, substitute
from cpgblocks.lowering.integrators import TABLEAUX
from cpgblocks.lowering.python_printer import python_namespace, python_printer

IND = "        "  # the loop body's indent, inside ``for k in range(k0, k1):``


def generate(system: FusedSystem, method: str, flavour: str, rec_syms: tuple | None = None) -> dict:
    """Compile ``advance`` and ``evaluate`` for ``method`` and ``flavour``.

    ``rec_syms`` names the symbols recorded per step (default: states, signals, inputs, held).
    """
    printer = python_printer(flavour)
    xs = [s.symbol.name for s in system.states]
    rec = list(rec_syms if rec_syms is not None else xs + [
        s.symbol.name for group in (system.signals, system.inputs, system.held) for s in group])
    hoist = ParameterHoist({p.symbol for p in system.params})
    body, hoisted, invariant_guards = _loop_body(system, method, flavour, printer, hoist, rec)
    code = _advance_source(system, flavour, printer, hoist, body, hoisted, invariant_guards)
    ns = python_namespace(flavour)
    exec(compile(code, f"<cpgblocks-{method}-{flavour}>", "exec"), ns)
    return {"advance": ns["advance"], "evaluate": _LazyEvaluate(system, flavour),
            "source": code}


def _loop_body(system: FusedSystem, method: str, flavour: str, printer, hoist: ParameterHoist,
               rec: list[str]) -> tuple[list[str], list[str], list[tuple[int, sp.Expr]]]:
    """One step's lines (every stage inlined), the lines computed once per call (the stages'
    weights times ``dt``) and the parameter-only guards (index, expression)."""
    xs = [s.symbol.name for s in system.states]
    es = [s.symbol.name for s in system.inputs]
    stages, weights = TABLEAUX[method]
    derivs, expanded = system.expanded
    rec_set = set(rec)
    sig_finals = [(s.symbol.name, expanded[s.symbol]) for s in system.signals
                  if s.symbol.name in rec_set]
    hoisted: list[str] = []
    body: list[str] = []
    uses_t = any(system.t in e.free_symbols for e in
                 derivs + [g for _, g in system.guards] + [e for _, e in sig_finals])
    stage_lines = None
    rec_main = [f"X{xs.index(r)}" if r in xs else r for r in rec]
    last_j = None
    invariant_guards: list[tuple[int, sp.Expr]] = []
    for si, (c, incs) in enumerate(stages):
        if uses_t:
            body.append(f"{IND}t = (k + {c}) * dt")
        j = int(round(2 * c))
        if j != last_j:
            body += [f"{IND}{e} = E{i}[2 * k + {j}]" for i, e in enumerate(es)]
            last_j = j
        if si == 0:
            body += _first_stage(system, flavour, printer, hoist, sig_finals, rec_main, uses_t,
                                 invariant_guards)
        else:
            for i, x in enumerate(xs):
                inc = " + ".join(f"w{s}_{si} * d{s}_{i}" for s, w in incs)
                hoisted += [f"w{s}_{si} = dt * {w!r}" for s, w in incs]
                body.append(f"{IND}{x} = X{i} + {inc}")
            if stage_lines is None:  # every later stage evaluates the same derivative code
                stage_lines = cse_statements([(f"dS_{i}", d) for i, d in enumerate(derivs)],
                                             printer, "s", hoist=hoist)
            body += [IND + ln.replace("dS_", f"d{si}_") for ln in stage_lines]
    hoisted += [f"b{s} = dt * {w!r}" for s, w in enumerate(weights)]
    for i in range(len(xs)):
        acc = " + ".join(f"b{s} * d{s}_{i}" for s in range(len(weights)))
        body.append(f"{IND}X{i} = X{i} + {acc}")
    return body, hoisted, invariant_guards


def _first_stage(system: FusedSystem, flavour: str, printer, hoist: ParameterHoist,
                 sig_finals: list[tuple[str, sp.Expr]], rec_main: list[str], uses_t: bool,
                 invariant_guards: list[tuple[int, sp.Expr]]) -> list[str]:
    """The first stage's lines: it reads the step's state X directly, records the step and
    counts the guards that engaged; the parameter-only guards go to ``invariant_guards``."""
    derivs, expanded = system.expanded
    ng = len(system.guards)
    invariant = {p.symbol for p in system.params}
    main = {s.symbol: sp.Symbol(f"X{i}", real=True) for i, s in enumerate(system.states)}
    finals = [(f"d0_{i}", d.xreplace(main)) for i, d in enumerate(derivs)]
    sfin = [(n, e.xreplace(main)) for n, e in sig_finals]
    gfin = []
    for i, (_, g) in enumerate(system.guards):
        ge = substitute(substitute(g, expanded), main)
        if ge.free_symbols <= invariant:
            invariant_guards.append((i, ge))
        else:
            gfin.append((f"g_{i}", ge))
    first = cse_statements(sfin + finals + gfin, printer, "0", hoist=hoist)
    lines = [IND + ln for ln in first]
    lines.append(f"{IND}if k % rec_every == 0:")
    if not uses_t:
        lines.append(f"{IND}    t = k * dt")
    lines.append(f"{IND}    rec_append(({', '.join(['t'] + rec_main)},))")
    # G: the counts, then each guard's first step + 1 (RunSetup.guard_counters)
    for name, _ in gfin:
        i, f = int(name[2:]), ng + int(name[2:])
        if flavour == "scalar":
            lines += [f"{IND}if {name}:", f"{IND}    G[{i}] += 1"]
        else:
            lines += [f"{IND}c_{i} = count_engaged({name}, members)",
                      f"{IND}if c_{i}:", f"{IND}    G[{i}] += c_{i}"]
        lines += [f"{IND}    if not G[{f}]:", f"{IND}        G[{f}] = k + 1"]
    return lines


def _unpack(names: list[str], src: str) -> list[str]:
    return [f"    {', '.join(names)}, = {src}"] if names else []


def _advance_source(system: FusedSystem, flavour: str, printer, hoist: ParameterHoist,
                    body: list[str], hoisted: list[str],
                    invariant_guards: list[tuple[int, sp.Expr]]) -> str:
    """The source of ``advance``: unpack the arguments, the lines computed once, the loop."""
    n, ng = len(system.states), len(system.guards)
    src = ["def advance(X, P, E, H, k0, k1, dt, REC, G, rec_every):"]
    src.append("    rec_append = REC.append")
    src += _unpack([f"X{i}" for i in range(n)], "X")
    src += _unpack([p.symbol.name for p in system.params], "P")
    src += _unpack([f"E{i}" for i in range(len(system.inputs))], "E")
    src += _unpack([s.symbol.name for s in system.held], "H")
    if flavour != "scalar":  # the batch size, for guards that read nothing batched
        src.append(f"    members = {'len(X[0])' if n else '1'}")
    src += ["    " + ln for ln in dict.fromkeys(hoist.statements(printer) + hoisted)]
    src.append("    for k in range(k0, k1):")
    src += body if body else ["        pass"]
    for i, ge in invariant_guards:  # parameter-only guards: engaged on every step or none
        flags = printer.doprint(ge)
        cnt = f"bool({flags})" if flavour == "scalar" else f"count_engaged({flags}, members)"
        src += [f"    c_{i} = (k1 - k0) * int({cnt})", f"    if c_{i}:", f"        G[{i}] += c_{i}",
                f"        if not G[{ng + i}]:", f"            G[{ng + i}] = k0 + 1"]
    src.append(f"    return [{', '.join(f'X{i}' for i in range(n))}]")
    return "\n".join(src) + "\n"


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
    printer = python_printer(flavour)
    _, expanded = system.expanded

    def unpack(names, src):
        return [f"    {', '.join(names)}, = {src}"] if names else []

    ev = ["def evaluate(X, P, EV, H, t):"]
    ev += unpack([s.symbol.name for s in system.states], "X")
    ev += unpack([p.symbol.name for p in system.params], "P")
    ev += unpack([s.symbol.name for s in system.inputs], "EV")
    ev += unpack([s.symbol.name for s in system.held], "H")
    ev += ["    " + ln for ln in cse_statements([(s.symbol.name, expanded[s.symbol])
                                                  for s in system.signals], printer, "e")]
    ev.append(f"    return [{', '.join(s.symbol.name for s in system.signals)}]")
    ns = python_namespace(flavour)
    exec(compile("\n".join(ev) + "\n", f"<cpgblocks-evaluate-{flavour}>", "exec"), ns)
    return ns["evaluate"]
