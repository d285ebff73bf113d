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
from cpgblocks.lowering.hoisting import ParameterHoist, cse_statements
from cpgblocks.lowering.integrators import TABLEAUX
from cpgblocks.lowering.python_printer import python_namespace, python_printer


def generate(system: FusedSystem, method: str, flavour: str, rec_syms: tuple | None = None) -> dict:
    """Compile ``advance`` and ``evaluate`` for ``method`` and ``flavour``.

    ``rec_syms`` names the symbols recorded per step (default: states, signals, inputs, held).
    """
    printer = python_printer(flavour)
    xs = [s.symbol.name for s in system.states]
    ps = [p.symbol.name for p in system.params]
    es = [s.symbol.name for s in system.inputs]
    hs = [s.symbol.name for s in system.held]
    sig = [s.symbol.name for s in system.signals]
    n, ng = len(xs), len(system.guards)
    stages, weights = TABLEAUX[method]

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

    hoist = ParameterHoist(invariant)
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
            first = cse_statements(sfin + finals + gfin, printer, "0", hoist=hoist)
            body += [ind + ln for ln in first]
            body.append(f"{ind}if k % rec_every == 0:")
            if not uses_t:
                body.append(f"{ind}    t = k * dt")
            body.append(f"{ind}    rec_append(({', '.join(['t'] + rec_main)},))")
            # G: the counts, then each guard's first step + 1 (RunSetup.guard_counters)
            for name, _ in gfin:
                i, f = int(name[2:]), ng + int(name[2:])
                if flavour == "scalar":
                    body += [f"{ind}if {name}:", f"{ind}    G[{i}] += 1"]
                else:
                    body += [f"{ind}c_{i} = count_engaged({name}, members)",
                             f"{ind}if c_{i}:", f"{ind}    G[{i}] += c_{i}"]
                body += [f"{ind}    if not G[{f}]:", f"{ind}        G[{f}] = k + 1"]
        else:
            for i, x in enumerate(xs):
                inc = " + ".join(f"w{s}_{si} * d{s}_{i}" for s, w in incs)
                hoisted += [f"w{s}_{si} = dt * {w!r}" for s, w in incs]
                body.append(f"{ind}{x} = X{i} + {inc}")
            if stage_lines is None:  # every later stage evaluates the same derivative code
                stage_lines = cse_statements([(f"dS_{i}", d) for i, d in enumerate(derivs)],
                                             printer, "s", hoist=hoist)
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

    code = "\n".join(src) + "\n"
    ns = python_namespace(flavour)
    exec(compile(code, f"<cpgblocks-{method}-{flavour}>", "exec"), ns)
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
