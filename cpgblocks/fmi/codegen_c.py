"""C model code (``model.c``) and the :class:`FmuSpec` of a compiled diagram.

The fused system's ordered assignments become straight-line C: one local per signal, each with
its own common subexpressions eliminated (the C emitter shared with the native loop,
:mod:`cpgblocks.lowering.c_emitter`, in :data:`FMU_STYLE`). ``model_derivatives`` keeps only
the assignments the derivatives need (it runs at every RK4 stage); ``model_evaluate`` computes
everything. The exact Jacobian is generated in forward mode: every assignment's partial
derivatives (sympy) are chained along the assignment order, so no expression is ever expanded.
Declared sampled blocks run the C generated from their declarations
(:mod:`cpgblocks.lowering.discrete_c`)."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np
import sympy as sp

from cpgblocks.core.compile import CompiledDiagram
from cpgblocks.core.discrete import declared
from cpgblocks.core.errors import FmuError
from cpgblocks.fmi.build import SAMPLED_SOURCES
from cpgblocks.fmi.spec import FmuSpec, Variable
from cpgblocks.lowering.c_emitter import (
    Assign,
    Style,
    cse_statement,
    emit_body,
    invariants,
    parameter_hoist,
    statement_cse,
    temporaries,
)
from cpgblocks.lowering.c_printer import CPrinter, c_lines
from cpgblocks.lowering.discrete_c import DiscreteHost, discrete_c


class FmuCPrinter(CPrinter):
    """The shared C printer, strict: every symbol must have a location in the FMU."""

    def unnamed(self, expr):
        raise FmuError(f"symbol {expr} has no value in C")


#: The FMUs' model functions in the shared C emitter: ordered assignments, each with its own CSE
#: (the FMUs' rounding kept), run right after the exp wave they need (``cpg_exp_n``).
FMU_STYLE = Style(cse_per_statement=True, at_level=True, named_exps=False, exp_call="cpg_exp_n")

#: The counting state of FMUs whose derivatives read held values (see ``count_jumps``).
JUMPS_STATE = "heldJumps"


def derivative_unit(unit: str) -> str:
    """The unit of d(unit)/dt."""
    if unit in ("", "1"):
        return "1/s"
    num, _, den = unit.partition("/")
    if not den:
        return f"{num}/s"
    m = re.fullmatch(r"s(\d*)", den)
    if m:
        return f"{num}/s{int(m.group(1) or 1) + 1}"
    return f"{unit}.s-1"


@dataclass
class _Loc:
    """Where a symbol's value is read in C, and whether it has a variable of its own."""

    c: str
    vr: int | None = None


class _Builder:
    def __init__(self, compiled: CompiledDiagram, name: str, description: str,
                 default_step: float):
        self.compiled = compiled
        self.sys = compiled.system
        self.name = name
        self.description = description
        self.default_step = default_step
        self.variables: list[Variable] = []
        self.loc: dict[sp.Symbol, _Loc] = {}
        self.printer = FmuCPrinter()
        self.vr_base = 2  # time, internalStepSize
        self.signal_vars: dict[sp.Symbol, int] = {}
        self.output_vr: dict[str, int] = {}
        # parameter-only subexpressions, computed once per parameter change in model_prepare
        # (ModelData.c), like the Python code's hoisted lines
        self.hoist = parameter_hoist(self.sys.params, prefix="_k", constants=False)
        self.jumps_symbol = sp.Symbol(f"_{JUMPS_STATE}", real=True)

    # -- variables -----------------------------------------------------------------------------
    def add(self, var: Variable, sym: sp.Symbol | None = None) -> int:
        vr = self.vr_base + len(self.variables)
        self.variables.append(var)
        if sym is not None:
            self.loc[sym] = _Loc(f"v[{vr}]", vr)
        return vr

    def build_variables(self) -> None:
        """Every variable of the FMU, in value-reference order, and where each symbol is."""
        self.loc[self.sys.t] = _Loc("v[0]", 0)
        self.add_params()
        self.add_states()
        self.input_names = []
        for e in self.sys.inputs:
            start = 0.0 if e.default is None else e.default  # an unconnected input's value
            self.add(Variable(e.name, "input", "continuous", start, e.unit, e.description),
                     e.symbol)
            self.input_names.append(e.name)
        taken = {v.name for v in self.variables}
        self.add_guards_and_held(taken)
        self.add_signals(taken)
        self.add_outputs()

    def add_params(self) -> None:
        for p in self.sys.params:
            lo, hi = p.spec.range
            value = np.asarray(p.value, dtype=float)
            if value.ndim:
                raise FmuError(f"FMU {self.name}: parameter {p.name} has a batch of values; "
                               "export one parameter set")
            self.add(Variable(p.name, "parameter", "fixed", float(value), p.spec.unit,
                              p.spec.description, lo, hi), p.symbol)

    def add_states(self) -> None:
        s = self.sys
        self.state_names = []
        self.der_vrs = []
        # States, then their derivatives, each a contiguous block (RK4 runs on them in place).
        for st in s.states:
            self.add(Variable(st.name, "local", "continuous", st.start, st.unit, st.description),
                     st.symbol)
            self.state_names.append(st.name)
        # Held values the derivatives read: a hit that changes one is a discontinuity of the
        # right-hand side, signalled through a counting state (docs/fmus.md, Model exchange).
        self.rhs_held = self.held_read_by(list(s.derivatives))
        self.jumps_vr = None
        if self.rhs_held:
            self.jumps_vr = self.add(Variable(
                JUMPS_STATE, "local", "continuous", 0.0, "1",
                "sample hits so far that changed a held value the derivatives read (its "
                "derivative is 0; it jumps so that model-exchange importers restart there)"),
                self.jumps_symbol)
            self.state_names.append(JUMPS_STATE)
        for st in s.states:
            self.der_vrs.append(self.add(Variable(
                f"der({st.name})", "local", "continuous", None, derivative_unit(st.unit),
                f"derivative of {st.name}", derivative_of=st.name)))
        if self.rhs_held:
            self.jumps_der_vr = self.add(Variable(
                f"der({JUMPS_STATE})", "local", "continuous", None, "1/s",
                f"derivative of {JUMPS_STATE} (always 0)", derivative_of=JUMPS_STATE))

    def add_guards_and_held(self, taken: set[str]) -> None:
        # Guard counters: co-simulation steps on which each numeric guard engaged.
        self.guard_names = []
        for gname, _ in self.sys.guards:
            name = f"guard.{gname}"
            self.add(Variable(name, "local", "discrete", None, "1",
                              f"co-simulation steps on which the guard {gname} engaged"))
            self.guard_names.append(name)
            taken.add(name)
        # Outputs of sampled blocks: discrete, held between hits.
        for h in self.sys.held:
            self.add(Variable(h.name, "local", "discrete", None, h.unit, h.description),
                     h.symbol)
            taken.add(h.name)

    def add_signals(self, taken: set[str]) -> None:
        # Signals: a local each, unless the signal is just another symbol (an alias).
        assigned = dict(self.sys.assignments)
        for sig in self.sys.signals:
            expr = assigned[sig.symbol]
            if isinstance(expr, sp.Symbol) and expr in self.loc:
                self.loc[sig.symbol] = self.loc[expr]
                continue
            name = sig.name if sig.name not in taken else f"{sig.name}_out"
            self.signal_vars[sig.symbol] = self.add(
                Variable(name, "local", "continuous", None, sig.unit, sig.description),
                sig.symbol)
            taken.add(name)

    def add_outputs(self) -> None:
        """The exposed outputs; a subsystem's (``cpg1.offset``) is a local probe."""
        s = self.sys
        by_port: dict[str, list] = {}
        for sig in s.signals + s.held:
            by_port.setdefault(sig.port, []).append(sig)
        self.outputs: list[tuple[str, sp.Symbol]] = []
        self.probes: list[tuple[int, sp.Symbol]] = []
        exposed = s.aliases or {}
        if not any("." not in n for n in exposed):
            raise FmuError(f"FMU {self.name}: the diagram exposes no outputs")
        for out_name, ref in exposed.items():
            elems = sorted(by_port.get(ref, []), key=lambda q: q.index)
            if not elems:
                raise FmuError(f"FMU {self.name}: exposed output {out_name} -> {ref} not found")
            # A subsystem's exposed output ("cpg1.offset") is not the FMU's interface: a local
            # under that name, so tools can still record it.
            nested = "." in out_name
            for sig in elems:
                oname = out_name if len(elems) == 1 else f"{out_name}[{sig.index}]"
                held = sig.symbol in {h.symbol for h in s.held}
                vr = self.add(Variable(oname, "local" if nested else "output",
                                       "discrete" if held else "continuous",
                                       None, sig.unit, sig.description))
                if nested:
                    self.probes.append((vr, sig.symbol))
                    continue
                self.outputs.append((oname, sig.symbol))
                self.output_vr[oname] = vr

    def held_read_by(self, roots: list[sp.Expr]) -> list[sp.Symbol]:
        """The held values (outputs of sampled blocks) that ``roots`` depend on."""
        held = {h.symbol for h in self.sys.held}
        used: set[sp.Symbol] = set()
        for r in roots:
            used |= sp.sympify(r).free_symbols
        for _, e in self.needed_assignments(roots):
            used |= sp.sympify(e).free_symbols
        return [h.symbol for h in self.sys.held if h.symbol in held & used]

    # -- C expressions -------------------------------------------------------------------------
    @property
    def consts(self) -> list[sp.Expr]:
        return list(self.hoist.defs)

    def names(self, local: dict[sp.Symbol, str]) -> dict[sp.Symbol, str]:
        """Every symbol's C location: the variables, the hoisted constants, then ``local``."""
        names = {sym: loc.c for sym, loc in self.loc.items()}
        names.update({sym: f"m->c[{i}]" for i, sym in enumerate(self.hoist.defs.values())})
        names.update(local)
        return names

    def c_expr(self, expr: sp.Expr, local: dict[sp.Symbol, str]) -> str:
        self.printer.names = self.names(local)
        return self.printer.doprint(expr)

    def emit(self, target: str, expr: sp.Expr, local: dict[sp.Symbol, str], tag: str,
             lines: list[str]) -> None:
        """``target = expr;`` with the expression's own common subexpressions hoisted."""
        items = cse_statement(Assign(target, expr, tag=tag), self.hoist)
        self.printer.names = self.names({**local, **temporaries(items)})
        lines += c_lines(items, self.printer, FMU_STYLE.exp_call)

    def needed_assignments(self, roots: list[sp.Expr]) -> list[tuple[sp.Symbol, sp.Expr]]:
        assigned = dict(self.sys.assignments)
        need: set[sp.Symbol] = set()
        stack = [sym for r in roots for sym in sp.sympify(r).free_symbols]
        while stack:
            sym = stack.pop()
            if sym in assigned and sym not in need:
                need.add(sym)
                stack.extend(assigned[sym].free_symbols)
        return [(s, e) for s, e in self.sys.assignments if s in need]

    def body(self, assignments, write_signals: bool, with_outputs: bool,
             with_derivatives: bool = True) -> list[str]:
        """Statements of one model function (the shared C emitter, :data:`FMU_STYLE`)."""
        assigns = []
        for i, (sym, expr) in enumerate(assignments):
            assigns.append(Assign(f"s{i}", expr, sym, f"c{i}"))
            if write_signals and sym in self.signal_vars:
                assigns.append(Assign(f"v[{self.signal_vars[sym]}]", sym))
        for k, d in enumerate(self.sys.derivatives if with_derivatives else []):
            assigns.append(Assign(f"v[{self.der_vrs[k]}]", d, tag=f"d{k}"))
        # Each guard's flag at this point (1 while it engages): counted by the runtime.
        for k, (_, g) in enumerate(self.sys.guards if with_derivatives else []):
            flag = sp.Piecewise((sp.Float(1.0), sp.sympify(g)), (sp.Float(0.0), True))
            assigns.append(Assign(f"m->g[{k}]", flag, tag=f"g{k}"))
        body = emit_body(assigns, FMU_STYLE, hoist=self.hoist)
        lines: list[str] = [f"    double s{i};" for i in range(len(assignments))]
        if with_derivatives and self.jumps_vr is not None:
            lines.append(f"    v[{self.jumps_der_vr}] = 0.0;")
        self.printer.names = self.names(body.names)
        lines += c_lines(body.items, self.printer, FMU_STYLE.exp_call)
        local = {sym: f"s{i}" for i, (sym, _) in enumerate(assignments)}
        if with_outputs:
            for oname, sym in self.outputs:
                src = local.get(sym) or self.loc[sym].c
                lines.append(f"    v[{self.output_vr[oname]}] = {src}; /* {oname} */")
        if write_signals:
            for vr, sym in self.probes:
                src = local.get(sym) or self.loc[sym].c
                lines.append(f"    v[{vr}] = {src}; /* {self.variables[vr - self.vr_base].name} */")
        # A signal that nothing reads in this function (an output of a block that is neither
        # connected nor exposed) would warn as set-but-unused.
        lines += [f"    (void)s{i};" for i in range(len(assignments))]
        return lines

    # -- Jacobian, forward mode ----------------------------------------------------------------
    def jacobian(self) -> tuple[list[str], dict[str, list[str]]]:
        """C lines filling ``jac`` and the structural dependencies of each row."""
        s = self.sys
        jumps = [self.jumps_symbol] if self.jumps_vr is not None else []
        cols = [st.symbol for st in s.states] + jumps + [e.symbol for e in s.inputs]
        ncols = len(cols)
        # dvec[sym] = {col index: C expression of d sym / d col}
        dvec: dict[sp.Symbol, dict[int, str]] = {c: {j: "1.0"} for j, c in enumerate(cols)}
        lines: list[str] = []
        local: dict[sp.Symbol, str] = {}
        roots = list(s.derivatives) + [sym for _, sym in self.outputs]
        assignments = self.needed_assignments(roots)
        counter = [0]

        def chain(expr: sp.Expr, tag: str) -> dict[int, str]:
            out: dict[int, list[str]] = {}
            for a in sorted(expr.free_symbols, key=str):
                if not dvec.get(a):
                    continue  # parameters, time, held values: constant
                part = sp.diff(expr, a)
                if part == 0:
                    continue
                pname = f"{tag}_p{counter[0]}"
                counter[0] += 1
                lines.append(f"    double {pname};")
                self.emit(pname, part, local, f"{pname}c", lines)
                for j, dj in dvec[a].items():
                    out.setdefault(j, []).append(pname if dj == "1.0" else f"{pname} * {dj}")
            result = {}
            for j, terms in out.items():
                dname = f"{tag}_d{j}"
                lines.append(f"    const double {dname} = {' + '.join(terms)};")
                result[j] = dname
            return result

        def pieces(expr: sp.Expr, tag: str) -> sp.Expr:
            """Common subexpressions as C temporaries with their own derivatives (small
            pieces keep sympy's differentiation cheap); returns the reduced expression."""
            reps, red = statement_cse(sp.sympify(expr), tag)
            for sym, e in reps:
                lines.append(f"    const double {sym} = {self.c_expr(e, local)};")
                lines.append(f"    (void){sym};")
                local[sym] = str(sym)
                dvec[sym] = chain(e, str(sym))
            return red

        for i, (sym, expr) in enumerate(assignments):
            cname = f"s{i}"
            red = pieces(expr, f"c{i}")
            lines.append(f"    const double {cname} = {self.c_expr(red, local)};")
            lines.append(f"    (void){cname};")
            local[sym] = cname
            dvec[sym] = chain(red, f"a{i}")
        deps: dict[str, list[str]] = {}
        col_names = self.state_names + self.input_names
        rows = [(f"der({n})", d) for n, d in
                zip(self.state_names, list(s.derivatives) + [sp.Integer(0)] * len(jumps),
                    strict=True)]
        rows += [(oname, sym) for oname, sym in self.outputs]
        lines.append(f"    for (int i = 0; i < {len(rows) * ncols}; i++) jac[i] = 0.0;")
        for r, (rname, expr) in enumerate(rows):
            dr = chain(pieces(expr, f"q{r}"), f"r{r}")
            for j, dname in sorted(dr.items()):
                lines.append(f"    jac[{r * ncols + j}] = {dname};")
            deps[rname] = [col_names[j] for j in sorted(dr)]
        return lines, deps

    # -- sampled parts -------------------------------------------------------------------------
    def sampled(self) -> tuple[list[str], list[str], list[str], list[str], list[float]]:
        """DiscreteState fields, init lines, update cases, invariant checks, periods."""
        fields, init, update, checks, periods = [], [], [], [], []
        host = DiscreteHost({sym: loc.c for sym, loc in self.loc.items()},
                            {p.name: self.loc[p.symbol].c for p in self.sys.params},
                            FmuError, f"FMU {self.name}")
        for i, info in enumerate(self.sys.sampled):
            key = info.block.type_name
            if not declared(info.block):
                raise FmuError(
                    f"FMU {self.name}: sampled block {info.path} ({key}) is hand-written Python; "
                    "an FMU needs C, generated from a declared sampled block (DiscreteBlock, "
                    "docs/blocks.md)"
                )
            code = discrete_c(host, i, info)
            fields += code.fields
            checks += code.checks
            init += code.init
            update.append(f"    case {i}: /* {info.path} ({key}) */")
            update += code.update
            update.append("        break;")
            periods.append(float(info.block.period))
        return fields, init, update, checks, periods

    def count_jumps(self) -> tuple[list[str], list[str]]:
        """Lines of model_sample before and after its switch: count the hit in the jumps
        state when it changed a held value the derivatives read."""
        if self.jumps_vr is None:
            return [], []
        before = [f"    const double before[{len(self.rhs_held)}] = {{"
                  f"{', '.join(self.read(h) for h in self.rhs_held)}}};"]
        changed = " || ".join(f"{self.read(h)} != before[{k}]"
                              for k, h in enumerate(self.rhs_held))
        return before, [f"    if ({changed}) v[{self.jumps_vr}] += 1.0;"]

    def read(self, sym: sp.Symbol) -> str:
        return self.loc[sym].c


def fmu_spec(compiled: CompiledDiagram, name: str, description: str = "",
             default_step: float = 1e-3) -> FmuSpec:
    """The :class:`FmuSpec` (variables and generated ``model.c``) of ``compiled``."""
    if not (math.isfinite(default_step) and default_step > 0):
        raise FmuError(f"FMU {name}: internal step {default_step!r} must be > 0")
    b = _Builder(compiled, name, description, default_step)
    b.build_variables()
    fields, init, update, checks, periods = b.sampled()
    jumps_before, jumps_after = b.count_jumps()
    roots = list(b.sys.derivatives) + [g for _, g in b.sys.guards]
    deriv_body = b.body(b.needed_assignments(roots), write_signals=False, with_outputs=False)
    eval_body = b.body(b.sys.assignments, write_signals=True, with_outputs=True)
    out_body = b.body(b.needed_assignments([sym for _, sym in b.outputs]), write_signals=False,
                      with_outputs=True, with_derivatives=False)
    jac_lines, deps = b.jacobian()
    b.printer.names = b.names({})
    prep = c_lines(invariants(b.hoist, "m->c"), b.printer, FMU_STYLE.exp_call)
    head = [
        f"/* model.c of {name}: generated by cpgblocks from the symbolic declaration. */",
        "/* Value references: " + ", ".join(
            f"{i + 2} {v.name}" for i, v in enumerate(b.variables)) + " */",
        "#include <math.h>",
        "#include <stdio.h>",
        "",
        '#include "model.h"',
        '#include "sampled.h"',
        "",
        '#include "cpg_math.h"',
        "",
    ]
    src = head + ["void model_prepare(ModelData *m) {", "    const double *v = m->v;",
                  "    (void)v;", *prep, "}", "",
                  "void model_init_discrete(ModelData *m) {", "    double *v = m->v;",
                  "    (void)v;", *init, "}", "",
                  "void model_derivatives(ModelData *m) {", "    double *v = m->v;",
                  "    (void)v;", *deriv_body, "}", "",
                  "void model_outputs(ModelData *m) {", "    double *v = m->v;",
                  "    (void)v;", *out_body, "}", "",
                  "void model_evaluate(ModelData *m) {", "    double *v = m->v;", "    (void)v;",
                  *eval_body, "}", "",
                  "void model_sample(ModelData *m, int i) {", "    double *v = m->v;",
                  "    (void)v;", *jumps_before, "    switch (i) {", *update, "    default:",
                  "        break;", "    }", *jumps_after, "}", "",
                  "int model_check(const ModelData *m, char *msg, size_t size) {",
                  "    (void)m;", "    (void)msg;", "    (void)size;", "    return 0;", "}", "",
                  "int model_check_discrete(const ModelData *m, char *msg, size_t size) {",
                  "    const double *v = m->v;", "    (void)v;", "    (void)msg;",
                  "    (void)size;", *checks,
                  "    return 0;", "}", "",
                  "void model_jacobian(const ModelData *m, double *jac) {",
                  "    const double *v = m->v;", "    (void)v;", *jac_lines, "}", ""]
    sources = list(SAMPLED_SOURCES)
    outputs = [o for o, _ in b.outputs]
    return FmuSpec.make(
        name, description or compiled.diagram.description or name, b.variables,
        states=b.state_names, outputs=outputs, model_c="\n".join(src) + "\n",
        discrete_state="\n".join(fields) or "double unused;", sample_periods=periods,
        dependencies=deps, sources=sources, default_step=default_step,
        n_consts=len(b.consts), guards=b.guard_names,
    )


__all__ = ["fmu_spec", "derivative_unit"]
