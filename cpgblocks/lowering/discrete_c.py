"""C of declared sampled blocks (:mod:`cpgblocks.core.discrete`), for the FMUs and the native loop.

From a block's declaration: the fields of its discrete state (``double sI_buf[n];``,
``int sI_head;`` in the C struct ``DiscreteState``), its init lines (start values, then the
outputs), its update lines (every new value from the state before the hit, then the state
replaced, then the outputs) and the checks a state must pass (every real field finite, every
integer field in its declared range, every declared invariant; nonzero with a message in ``msg``
when one fails). The FMU runtime runs the checks on every state it did not compute itself (a
deserialized FMU state), because the updates index arrays with that state. The C calls only the
primitives of ``fmus/sampled/sampled.h``. Where a value lives in C is the back end's business,
passed down as a :class:`DiscreteHost`; the discrete state is ``m->d`` in both back ends.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import sympy as sp

from cpgblocks.core.compile import FusedSystem, SampledInfo
from cpgblocks.core.discrete import Discrete, Lowered, declared
from cpgblocks.core.errors import CpgBlocksError
from cpgblocks.lowering.c_printer import CPrinter


@dataclass(frozen=True)
class DiscreteHost:
    """Where the back end that builds the C keeps the values a block reads, passed down as
    data: ``values`` by symbol (inputs, held outputs, states, signals), ``params`` by full name
    (``"cpg1.hold.n"``), each location followed by ``lane`` (``"[l]"``: the lane arrays of the
    native batch kernels); ``owner`` names the back end in an error raised as ``error``."""

    values: dict[sp.Symbol, str]
    params: dict[str, str]
    error: type[CpgBlocksError]
    owner: str
    lane: str = ""

    def read(self, sym: sp.Symbol) -> str:
        """The C location of ``sym``'s value."""
        return self.values[sym] + self.lane

    def param_c(self, info: SampledInfo, pname: str) -> str:
        """The C location of parameter ``pname`` of the sampled block ``info``."""
        full = f"{info.path}.{pname}"
        if full not in self.params:
            raise self.error(f"{self.owner}: no parameter {full} for a sampled block")
        return self.params[full] + self.lane


@dataclass
class DiscreteC:
    """The C of one declared sampled block (see the module docstring)."""

    fields: list[str] = field(default_factory=list)
    init: list[str] = field(default_factory=list)
    update: list[str] = field(default_factory=list)
    checks: list[str] = field(default_factory=list)


def not_declared(system: FusedSystem) -> list[str]:
    """Paths of the sampled blocks that are hand-written Python (no C from a declaration)."""
    return [s.path for s in system.sampled if not declared(s.block)]


class _DiscretePrinter(CPrinter):
    """The shared C printer; an array read ``buf[i]`` with its index clamped into the array
    unless it is a constant inside it."""

    def _print_Indexed(self, expr):
        (n,) = expr.base.shape
        (i,) = expr.indices
        base = self._print(expr.base.label)
        if i.is_Integer and 0 <= int(i) < int(n):
            return f"{base}[{int(i)}]"
        return f"{base}[cpg_index({self._print(i)}, {int(n)})]"


def _c_type(f: Discrete) -> str:
    return "int" if f.integer else "double"


def _literal(value: float | int, integer: bool) -> str:
    return str(int(value)) if integer else repr(float(value))


class _Lowering:
    """One block's C, printed through ``host`` (see :func:`discrete_c`)."""

    def __init__(self, host: DiscreteHost, i: int, info: SampledInfo):
        self.host, self.i, self.info = host, i, info
        self.low: Lowered = info.block.lowered
        self.printer = _DiscretePrinter()
        names: dict[sp.Symbol, str] = {}
        for port, syms in self.low.inputs.items():
            for sym, src in zip(syms, info.inputs[port], strict=True):
                names[sym] = host.read(src)
        for pname, sym in self.low.params.items():
            names[sym] = host.param_c(info, pname)
        for f in self.low.fields:
            sym = self.low.symbols[f.name]
            names[sym.label if f.size else sym] = self.field(f)
        self.printer.names = names

    def field(self, f: Discrete) -> str:
        return f"m->d.s{self.i}_{f.name}"

    def c(self, expr: sp.Basic) -> str:
        return self.printer.doprint(expr)

    def start(self, f: Discrete) -> str:
        if isinstance(f.start, str):
            value = self.host.param_c(self.info, f.start)
            return f"(int)({value})" if f.integer else value
        return _literal(f.start, f.integer)

    def outputs(self, indent: str) -> list[str]:
        """The outputs from the current state; calls of one primitive group with the same
        arguments are one C call."""
        lines, calls = [], {}
        exprs = {p: list(e) for p, e in self.low.out.items()}
        prims = sorted({a for es in exprs.values() for e in es
                        for a in e.atoms(sp.Function) if getattr(a, "group", "")}, key=str)
        for prim in prims:
            key = (prim.group, prim.args)
            if key not in calls:
                name = calls[key] = f"w{self.i}_{len(calls)}"
                buf, *rest = prim.args
                (n,) = buf.shape
                args = [self.c(buf.label), str(int(n)), *(f"(int)({self.c(a)})" for a in rest)]
                lines += [f"{indent}double {name}[2];",
                          f"{indent}{prim.group}({', '.join(args)}, {name});"]
        rep = {p: sp.Symbol(f"{calls[(p.group, p.args)]}[{p.slot}]", real=True) for p in prims}
        for port, es in exprs.items():
            for sym, e in zip(self.info.outputs[port], es, strict=True):
                lines.append(f"{indent}{self.host.read(sym)} = {self.c(e.xreplace(rep))};")
        return lines

    def init(self) -> list[str]:
        lines = [f"    /* {self.info.path} ({self.info.block.type_name}) */", "    {"]
        for f in self.low.fields:
            if f.size:
                lines.append(f"        for (int k = 0; k < {f.size}; k++) {self.field(f)}[k] = "
                             f"{self.start(f)};")
            else:
                lines.append(f"        {self.field(f)} = {self.start(f)};")
        return lines + self.outputs("        ") + ["    }"]

    def update(self) -> list[str]:
        """New values into temporaries ``nI_FIELD[_K]`` first (every one from the state before
        the hit), then stored, then the outputs."""
        compute, store = [], []
        fields = {f.name: f for f in self.low.fields}
        for name, (index, exprs) in self.low.update.items():
            f = fields[name]
            cast = "(int)" if f.integer else ""
            tmp = f"n{self.i}_{name}"
            if index is not None:
                compute += [f"const int {tmp}_at = cpg_index({self.c(index)}, {f.size});",
                            f"const {_c_type(f)} {tmp} = {cast}({self.c(exprs[0])});"]
                store.append(f"{self.field(f)}[{tmp}_at] = {tmp};")
            elif f.size:
                for k, e in enumerate(exprs):
                    compute.append(f"const {_c_type(f)} {tmp}_{k} = {cast}({self.c(e)});")
                    store.append(f"{self.field(f)}[{k}] = {tmp}_{k};")
            else:
                compute.append(f"const {_c_type(f)} {tmp} = {cast}({self.c(exprs[0])});")
                store.append(f"{self.field(f)} = {tmp};")
        return ["        {", *(f"            {ln}" for ln in compute + store),
                *self.outputs("            "), "        }"]

    def checks(self) -> list[str]:
        label = json.dumps(f"{self.info.path} ({self.info.block.type_name})")
        out = []
        for f in self.low.fields:
            where = self.field(f) if f.size else f"&{self.field(f)}"
            name = json.dumps(f.name)
            if f.integer:
                lo, hi = f.range
                out.append(f"cpg_check_range({where}, {f.size}, {lo}, {hi}, {label}, {name}, "
                           "msg, size)")
            else:
                out.append(f"cpg_check_finite({where}, {f.size}, {label}, {name}, msg, size)")
        return [f"    if ({c}) return 1;" for c in out] + self.invariant_checks(label)

    def invariant_checks(self, label: str) -> list[str]:
        fields = {self.low.symbols[f.name]: f for f in self.low.fields if not f.size}
        out = []
        for inv in self.low.invariants:
            cond = sp.sympify(inv.holds)
            shown = [fields[s] for s in sorted(cond.free_symbols, key=str) if s in fields]
            fmt = ", ".join(f"{f.name} = {'%d' if f.integer else '%g'}" for f in shown)
            meaning = inv.meaning.replace("%", "%%")
            text = json.dumps(f"%s: {fmt} breaks the invariant: {meaning}")
            args = ", ".join([label, *(self.field(f) for f in shown)])
            out += [f"    if (!({self.c(cond)})) {{",
                    f"        snprintf(msg, size, {text}, {args});",
                    "        return 1;", "    }"]
        return out


def discrete_c(host: DiscreteHost, i: int, info: SampledInfo) -> DiscreteC:
    """The C of the ``i``-th sampled block ``info`` (a declared one, :func:`declared`)."""
    low = _Lowering(host, i, info)
    fields = [f"{_c_type(f)} s{i}_{f.name}{f'[{f.size}]' if f.size else ''};"
              for f in low.low.fields]
    return DiscreteC(fields, low.init(), low.update(), low.checks())
