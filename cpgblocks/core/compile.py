"""Compile a diagram: check it, order the direct-feedthrough outputs, fuse the symbolic blocks.

The result is a :class:`CompiledDiagram` whose :class:`FusedSystem` holds one state vector, the
ordered output assignments and the derivatives of every symbolic block, all as sympy expressions
over globally unique symbols. Numeric code (Python here, C for the FMUs and the native path) is
generated from that one fused system.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
import sympy as sp

from cpgblocks.core.declaration import Param, Port, SampledBlock, SymbolicBlock
from cpgblocks.core.errors import CpgBlocksError, DiagramError

if TYPE_CHECKING:  # annotations only: the diagram module imports this one to compile
    from cpgblocks.core.diagram import Diagram, Flat


@dataclass(frozen=True)
class StateInfo:
    name: str  # "block.state"
    symbol: sp.Symbol
    start: float
    unit: str
    description: str


@dataclass(frozen=True)
class ParamInfo:
    name: str  # "block.param"
    symbol: sp.Symbol
    value: np.ndarray
    spec: Param


@dataclass(frozen=True)
class SignalInfo:
    """A scalar signal: one element of a block output, an external input or a held value."""

    name: str  # "block.port" or "block.port[i]"
    symbol: sp.Symbol
    port: str  # "block.port"
    index: int
    unit: str
    description: str
    default: float | None = None  # an external input's value when not given


@dataclass
class SampledInfo:
    """A sampled leaf block: its period and where each input element comes from."""

    path: str
    block: SampledBlock
    params: dict[str, np.ndarray]
    inputs: dict[str, list[sp.Symbol]]  # port -> source symbols (one per element)
    outputs: dict[str, list[sp.Symbol]]  # port -> held symbols


@dataclass
class FusedSystem:
    """One continuous system built from every symbolic block of a diagram.

    Symbols: ``t`` is time; states, params, ``inputs`` (external) and ``held`` (outputs of sampled
    blocks, constant between their hits) are the free symbols; ``assignments`` define every other
    signal in evaluation order, and ``derivatives`` give dx/dt in state order.
    """

    t: sp.Symbol
    states: list[StateInfo]
    params: list[ParamInfo]
    inputs: list[SignalInfo]
    held: list[SignalInfo]
    signals: list[SignalInfo]  # outputs of symbolic blocks, in assignment order
    assignments: list[tuple[sp.Symbol, sp.Expr]]
    derivatives: list[sp.Expr]
    guards: list[tuple[str, sp.Basic]]
    sampled: list[SampledInfo]
    order: list[str]  # symbolic leaf paths in evaluation order
    aliases: dict[str, str] = field(default_factory=dict)  # exposed output -> "leaf.port"

    @cached_property
    def expanded(self) -> tuple[list[sp.Expr], dict[sp.Symbol, sp.Expr]]:
        """Derivatives and signals with every assignment substituted (for Jacobians)."""
        sub: dict[sp.Symbol, sp.Expr] = {}
        for sym, expr in self.assignments:
            sub[sym] = _real(expr.xreplace(sub))
        return [_real(d.xreplace(sub)) for d in self.derivatives], sub

    def jacobians(self, wrt_inputs: list[sp.Symbol] | None = None,
                  outputs: list[sp.Symbol] | None = None) -> dict[str, sp.Matrix]:
        """Exact A, B, C, D of the fused system (inputs default to external + held)."""
        f, sub = self.expanded
        x = [s.symbol for s in self.states]
        u = wrt_inputs if wrt_inputs is not None else [s.symbol for s in self.inputs + self.held]
        ys = outputs if outputs is not None else [s.symbol for s in self.signals]
        g = [sub.get(y, y) for y in ys]
        fm, gm = sp.Matrix(f), sp.Matrix(g)

        def jac(m, v):
            if m.shape[0] == 0 or not v:
                return sp.zeros(m.shape[0], len(v))
            return m.jacobian(sp.Matrix(v))

        return {"A": jac(fm, x), "B": jac(fm, u), "C": jac(gm, x), "D": jac(gm, u)}


def _real(expr: sp.Expr) -> sp.Expr:
    """Drop ``conjugate``: every symbol is real, but re-evaluating ``Abs`` of an expression sympy
    cannot prove real (a division, say) rewrites it as ``sqrt(z·conjugate(z))``."""
    if expr.has(sp.conjugate):
        return expr.replace(sp.conjugate, lambda a: a)
    return expr


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    color: dict[str, int] = {}
    stack: list[str] = []

    def visit(n):
        color[n] = 1
        stack.append(n)
        for m in sorted(graph.get(n, ())):
            if color.get(m, 0) == 1:
                return stack[stack.index(m):] + [m]
            if color.get(m, 0) == 0:
                found = visit(m)
                if found:
                    return found
        stack.pop()
        color[n] = 2
        return None

    for n in sorted(graph):
        if color.get(n, 0) == 0:
            found = visit(n)
            if found:
                return found
    return None


def _toposort(nodes: list[str], deps: dict[str, set[str]]) -> list[str]:
    """Order ``nodes`` so each comes after its ``deps``; stable w.r.t. the given order."""
    order, done = [], set()
    pending = list(nodes)
    while pending:
        progressed = False
        for n in list(pending):
            if deps.get(n, set()) <= done:
                order.append(n)
                done.add(n)
                pending.remove(n)
                progressed = True
        if not progressed:  # pragma: no cover - cycles are rejected before
            raise DiagramError(f"cannot order blocks {pending}")
    return order


def compile_diagram(diagram: Diagram, dt: float | None = None,
                    flat: Flat | None = None) -> CompiledDiagram:
    """Check, order and fuse ``diagram`` (``flat``: its :meth:`~Diagram.flatten`, when the
    caller has it); see the module docstring."""
    flat = flat if flat is not None else diagram.flatten()
    if flat.value_drivers:
        path, port = next(iter(flat.value_drivers))
        raise DiagramError(
            f"diagram {diagram.name}: input {path}.{port} is a "
            f"{flat.leaves[path].block.input_port(port).type} connection, which the scheduler "
            "does not carry; allowed: cosimulate (cpgblocks.cosim.master) for String and Binary "
            "connections, or leave the port unconnected")
    _check_connected(diagram, flat)
    params = _collect_params(flat)
    ports = _PortSymbols.of(flat)
    order = _feedthrough_order(flat)
    fused = _Fused(sp.Symbol("t", real=True))
    psym = {name: info.symbol for name, info in params.items()}
    for path in order:
        fused.add_leaf(path, flat.leaves[path], psym, ports)
    sampled = [
        SampledInfo(path, leaf.block,
                    {p.name: params[f"{path}.{p.name}"].value for p in leaf.block.params},
                    {port.name: ports.source(path, port.name) for port in leaf.block.inputs},
                    {port.name: ports.out[(path, port.name)] for port in leaf.block.outputs})
        for path, leaf in flat.leaves.items() if isinstance(leaf.block, SampledBlock)
    ]
    system = FusedSystem(fused.t, fused.states, list(params.values()), ports.inputs, ports.held,
                         fused.signals, fused.assignments, fused.derivatives, fused.guards,
                         sampled, order, dict(flat.aliases))
    compiled = CompiledDiagram(diagram, flat, system)
    if dt is not None:
        compiled.check_step(dt)
    return compiled


@dataclass
class _PortSymbols:
    """The element symbols of every external input (``e*``) and leaf output (``o*``; ``h*``
    for the held outputs of sampled blocks), and who drives each input."""

    flat: Flat
    ext: dict[str, list[sp.Symbol]]
    out: dict[tuple[str, str], list[sp.Symbol]]
    inputs: list[SignalInfo]
    held: list[SignalInfo]

    @classmethod
    def of(cls, flat: Flat) -> _PortSymbols:
        ext = {n: [sp.Symbol(f"e{i}_{k}", real=True) for k in range(p.size)]
               for i, (n, p) in enumerate(flat.ext_inputs.items())}
        inputs = [SignalInfo(_elem(n, p, k), s, n, k, p.unit, p.description, p.default)
                  for n, p in flat.ext_inputs.items() for k, s in enumerate(ext[n])]
        out: dict[tuple[str, str], list[sp.Symbol]] = {}
        held: list[SignalInfo] = []
        counter = {"o": 0, "h": 0}
        for path, leaf in flat.leaves.items():
            kind = "h" if isinstance(leaf.block, SampledBlock) else "o"
            for port in leaf.block.outputs:
                syms = [sp.Symbol(f"{kind}{counter[kind] + k}", real=True)
                        for k in range(port.size)]
                counter[kind] += port.size
                out[(path, port.name)] = syms
                if kind == "h":
                    held.extend(SignalInfo(_elem(f"{path}.{port.name}", port, k), s,
                                           f"{path}.{port.name}", k, port.unit,
                                           port.description) for k, s in enumerate(syms))
        return cls(flat, ext, out, inputs, held)

    def source(self, path: str, port: str) -> list[sp.Symbol]:
        """The symbols that drive input ``port`` of leaf ``path``."""
        drv = self.flat.drivers[(path, port)]
        return self.ext[drv[1]] if drv[0] == "ext" else self.out[(drv[1], drv[2])]


def _feedthrough_order(flat: Flat) -> list[str]:
    """The symbolic leaves in an order where each direct-feedthrough output is computed after
    the outputs it reads (sampled blocks break the graph); an algebraic loop is an error."""
    leaves = flat.leaves
    symbolic = [p for p, lf in leaves.items() if isinstance(lf.block, SymbolicBlock)]
    deps: dict[str, set[str]] = {}
    for path in symbolic:
        ft = leaves[path].block.output_feedthrough()
        needed = set().union(*ft.values()) if ft else set()
        d = set()
        for port in needed:
            drv = flat.drivers[(path, port)]
            if drv[0] == "leaf" and isinstance(leaves[drv[1]].block, SymbolicBlock):
                d.add(drv[1])
        deps[path] = d
    cycle = _find_cycle(deps)
    if cycle:
        raise DiagramError(
            "algebraic loop through direct-feedthrough outputs: "
            + " -> ".join(reversed(cycle))
            + "; break it with a state or a sampled block"
        )
    return _toposort(symbolic, deps)


@dataclass
class _Fused:
    """The fused system's states, assignments, derivatives, guards and signals, leaf by leaf."""

    t: sp.Symbol
    states: list[StateInfo] = field(default_factory=list)
    assignments: list[tuple[sp.Symbol, sp.Expr]] = field(default_factory=list)
    derivatives: list[sp.Expr] = field(default_factory=list)
    guards: list[tuple[str, sp.Basic]] = field(default_factory=list)
    signals: list[SignalInfo] = field(default_factory=list)

    def add_leaf(self, path: str, leaf, psym: dict[str, sp.Symbol], ports: _PortSymbols):
        """Add symbolic leaf ``path``, its local symbols replaced by the global ones."""
        blk: SymbolicBlock = leaf.block
        loc = blk.symbols
        rep: dict[sp.Symbol, sp.Symbol] = {loc.t: self.t}
        for p in blk.params:
            rep[getattr(loc.p, p.name)] = psym[f"{path}.{p.name}"]
        for st in blk.states:
            gs = sp.Symbol(f"x{len(self.states)}", real=True)
            rep[getattr(loc.x, st.name)] = gs
            start = leaf.starts.get(st.name, st.start)
            self.states.append(StateInfo(f"{path}.{st.name}", gs, float(start), st.unit,
                                         st.description))
        for port in blk.inputs:
            lsym = getattr(loc.u, port.name)
            lsyms = lsym if isinstance(lsym, tuple) else (lsym,)
            for a, b in zip(lsyms, ports.source(path, port.name), strict=True):
                rep[a] = b
        for port in blk.outputs:
            e = blk.eqs.out[port.name]
            exprs = e if isinstance(e, (list, tuple)) else [e]
            for k, (ex, sym) in enumerate(zip(exprs, ports.out[(path, port.name)], strict=True)):
                self.assignments.append((sym, sp.sympify(ex).xreplace(rep)))
                self.signals.append(SignalInfo(_elem(f"{path}.{port.name}", port, k), sym,
                                               f"{path}.{port.name}", k, port.unit,
                                               port.description))
        self.derivatives.extend(d.xreplace(rep) for d in blk.derivative_exprs())
        self.guards.extend((f"{path}.{g}", sp.sympify(c).xreplace(rep))
                           for g, c in blk.eqs.guards.items())


def _elem(name: str, port: Port, k: int) -> str:
    return name if port.size == 1 else f"{name}[{k}]"


def _check_connected(diagram: Diagram, flat: Flat) -> None:
    missing = [
        f"{path}.{port.name}"
        for path, leaf in flat.leaves.items()
        for port in leaf.block.inputs
        if (path, port.name) not in flat.drivers
    ]
    if missing:
        raise DiagramError(
            f"diagram {diagram.name}: unconnected input{'s' if len(missing) > 1 else ''} "
            + ", ".join(missing)
            + "; connect a block output or expose it as a diagram input"
        )


def _collect_params(flat: Flat) -> dict[str, ParamInfo]:
    out = {}
    for path, leaf in flat.leaves.items():
        for p in leaf.block.params:
            name = f"{path}.{p.name}"
            value = p.check(path, leaf.values.get(p.name, p.default))
            out[name] = ParamInfo(name, sp.Symbol(f"p{len(out)}", real=True), value, p)
    return out


@dataclass
class CompiledDiagram:
    """A checked, ordered and fused diagram, ready to simulate, linearise or export."""

    diagram: Diagram
    flat: Flat
    system: FusedSystem

    def check_step(self, dt: float) -> None:
        """Reject a base step that is not positive, or that does not divide a sample period."""
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise DiagramError(f"base step dt = {dt!r} must be a positive number of seconds")
        for s in self.system.sampled:
            ratio = s.block.period / dt
            if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
                raise DiagramError(
                    f"sampled block {s.path}: period {s.block.period} s is not an integer "
                    f"multiple of the base step dt = {dt} s"
                )

    @property
    def state_names(self) -> list[str]:
        return [s.name for s in self.system.states]

    def __repr__(self) -> str:
        sysm, flat = self.system, self.flat
        sampled = ", ".join(f"{s.path} every {s.block.period:g} s" for s in sysm.sampled)
        ins = ", ".join(f"{n}{f'({p.size})' if p.size > 1 else ''}"
                        for n, p in flat.ext_inputs.items()) or "none"
        return (f"CompiledDiagram({self.diagram.name!r}: {len(flat.leaves)} leaf blocks, "
                f"{len(sysm.states)} states, {len(sysm.params)} parameters, "
                f"{len(sysm.signals)} signals, {len(sysm.guards)} guards; inputs {ins}; "
                f"outputs {', '.join(flat.ext_outputs) or 'none'}"
                + (f"; sampled {sampled}" if sampled else "") + ")")

    @property
    def param_names(self) -> list[str]:
        return [p.name for p in self.system.params]

    def simulate(self, t_end: float, dt: float, **options):
        """Fixed-step simulation; see :func:`cpgblocks.simulation.simulate`."""
        if _simulator is None:  # pragma: no cover - importing cpgblocks installs it
            raise CpgBlocksError("no simulator installed; import cpgblocks.simulation")
        return _simulator(self, t_end, dt, **options)


#: The simulation entry point: the backend choice, which sits above the back ends (and they
#: above core), so core holds it as a value instead of importing it.
_simulator: Callable[..., object] | None = None


def use_simulator(simulate: Callable[..., object]) -> None:
    """Install ``simulate(compiled, t_end, dt, **options)`` behind
    :meth:`CompiledDiagram.simulate` (done by :mod:`cpgblocks.simulation` on import)."""
    global _simulator
    _simulator = simulate
