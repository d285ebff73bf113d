"""Block declarations: parameters, states, ports and equations, written once.

A :class:`SymbolicBlock` declares its equations as sympy expressions in :meth:`equations`.
Everything else (vectorised numpy code, C code, Jacobians, LaTeX) is derived from that one
declaration. A :class:`SampledBlock` is hand-written: a period, a discrete state and an update.

Example::

    class Lag(SymbolicBlock):
        '''First-order lag  tau dy/dt = u - y.'''
        params = (Param("tau", 0.1, "s", (1e-6, 1e3), "time constant"),)
        states = (State("y", 0.0),)
        inputs = (Port("u"),)
        outputs = (Port("y"),)

        def equations(self, s):
            return Equations(der={"y": (s.u.u - s.x.y) / s.p.tau}, out={"y": s.x.y})
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np
import sympy as sp

from cpgblocks.core.errors import DiagramError, ParameterError
from cpgblocks.core.functions import fast_minmax


@dataclass(frozen=True)
class Param:
    """A tunable parameter: default, unit, closed valid range and description."""

    name: str
    default: float
    unit: str = "1"
    range: tuple[float, float] = (-math.inf, math.inf)
    description: str = ""

    def check(self, owner: str, value: Any) -> np.ndarray:
        """Return ``value`` as a float array, or raise naming ``owner.name`` and the range."""
        if isinstance(value, (bool, np.bool_)) or (
                isinstance(value, (list, tuple)) and any(isinstance(v, bool) for v in value)):
            raise ParameterError(f"parameter {owner}.{self.name}: value {value!r} is a boolean, "
                                 "not a number")
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(
                f"parameter {owner}.{self.name}: value {value!r} is not a number"
            ) from None
        if arr.ndim > 1:
            raise ParameterError(
                f"parameter {owner}.{self.name}: shape {arr.shape} not allowed "
                "(a scalar, or one value per batch member)"
            )
        lo, hi = self.range
        bad = ~np.isfinite(arr) | (arr < lo) | (arr > hi)
        if np.any(bad):
            shown = arr if arr.ndim == 0 else arr[bad][0]
            raise ParameterError(
                f"parameter {owner}.{self.name} = {float(shown)!r} is outside its allowed range "
                f"[{lo}, {hi}] ({self.unit})"
            )
        return arr


@dataclass(frozen=True)
class State:
    """A continuous state. ``start`` is its value at t = 0 unless the diagram
    (:meth:`~cpgblocks.core.diagram.Diagram.set_start`) or a run (``x0``) gives another;
    ``unit`` and ``description`` document it, in an FMU's modelDescription.xml too."""

    name: str
    start: float = 0.0
    unit: str = "1"
    description: str = ""


@dataclass(frozen=True)
class Port:
    """An input or output port: scalar (``size`` 1) or a fixed-size vector. A vector input of
    size n is the symbols ``name_0 … name_{n-1}`` in :meth:`SymbolicBlock.equations`, a vector
    output a list of n expressions. ``default``: the value an exposed diagram input takes when
    nothing drives it (None: it must be driven). ``type`` is ``"Real"`` for every signal
    (numbers); ``"String"`` or ``"Binary"`` for a value port of a co-simulation unit
    (:attr:`Block.value_inputs`), which only the co-simulation master exchanges."""

    name: str
    size: int = 1
    unit: str = "1"
    description: str = ""
    default: float | None = None
    type: str = "Real"


@dataclass
class Equations:
    """What :meth:`SymbolicBlock.equations` returns.

    ``der`` maps each state name to dx/dt; ``out`` maps each output name to its expression (a list
    for a vector port); ``guards`` maps a guard name to a sympy relational that is true while the
    guard is engaged (a numeric safeguard such as ``r < r_min``), so runs can report it
    (one count per integration step).
    """

    der: dict[str, sp.Expr]
    out: dict[str, sp.Expr | list[sp.Expr]]
    guards: dict[str, sp.Basic] = field(default_factory=dict)


class Block:
    """Common base: parameters, ports and identification of every block."""

    params: ClassVar[tuple[Param, ...]] = ()
    inputs: ClassVar[tuple[Port, ...]] = ()
    outputs: ClassVar[tuple[Port, ...]] = ()
    #: ports that carry values other than numbers (an FMU's String and Binary variables): they
    #: connect like signals, only to ports of their type, and need no driver
    value_inputs: ClassVar[tuple[Port, ...]] = ()
    value_outputs: ClassVar[tuple[Port, ...]] = ()

    @property
    def type_name(self) -> str:
        return type(self).__name__

    def param(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        allowed = ", ".join(p.name for p in self.params) or "none"
        raise ParameterError(
            f"block type {self.type_name} has no parameter {name!r} (parameters: {allowed})"
        )

    def input_port(self, name: str) -> Port:
        return _find_port(self.inputs + self.value_inputs, name, self.type_name, "input")

    def __repr__(self) -> str:
        def ports(ps):
            return ", ".join(f"{p.name}{f'({p.size})' if p.size > 1 else ''} [{p.unit}]"
                             for p in ps) or "none"

        params = ", ".join(f"{p.name}={p.default:g} {p.unit}" for p in self.params) or "none"
        states = ", ".join(x.name for x in getattr(self, "states", ()))
        period = getattr(self, "period", None) if isinstance(self, SampledBlock) else None
        extra = (f"; states {states}" if states else "") + (
            f"; every {period:g} s" if period is not None else "")
        return (f"{self.type_name}(inputs {ports(self.inputs)}; outputs {ports(self.outputs)}"
                f"; params {params}{extra})")

    def output_port(self, name: str) -> Port:
        return _find_port(self.outputs + self.value_outputs, name, self.type_name, "output")


def _find_port(ports: tuple[Port, ...], name: str, owner: str, kind: str) -> Port:
    for p in ports:
        if p.name == name:
            return p
    allowed = ", ".join(p.name for p in ports) or "none"
    raise DiagramError(f"block {owner} has no {kind} port {name!r} ({kind}s: {allowed})")


class SymbolicBlock(Block):
    """A continuous-time block whose equations are sympy expressions.

    Subclasses set ``params``, ``states``, ``inputs``, ``outputs`` (class attributes, or instance
    attributes set in ``__init__`` for configurable blocks) and implement :meth:`equations`.
    """

    states: ClassVar[tuple[State, ...]] = ()

    def equations(self, s: SimpleNamespace) -> Equations:  # pragma: no cover - abstract
        """Return the block's :class:`Equations` in terms of ``s.p``, ``s.x``, ``s.u``, ``s.t``."""
        raise NotImplementedError

    # -- symbols -------------------------------------------------------------------------------
    @cached_property
    def symbols(self) -> SimpleNamespace:
        """Local sympy symbols: ``p`` (params), ``x`` (states), ``u`` (inputs), ``t`` (time).

        A vector input of size n is a tuple of n symbols ``name_0 … name_{n-1}``.
        """

        def port_symbols(port: Port):
            if port.size == 1:
                return sp.Symbol(port.name, real=True)
            return tuple(sp.Symbol(f"{port.name}_{i}", real=True) for i in range(port.size))

        return SimpleNamespace(
            p=SimpleNamespace(**{p.name: sp.Symbol(p.name, real=True) for p in self.params}),
            x=SimpleNamespace(**{x.name: sp.Symbol(x.name, real=True) for x in self.states}),
            u=SimpleNamespace(**{u.name: port_symbols(u) for u in self.inputs}),
            t=sp.Symbol("t", real=True),
        )

    @cached_property
    def eqs(self) -> Equations:
        """The validated equations (cached)."""
        e = self.equations(self.symbols)
        e = Equations(
            der={k: fast_minmax(sp.sympify(v)) for k, v in e.der.items()},
            out={k: [fast_minmax(sp.sympify(x)) for x in v] if isinstance(v, (list, tuple))
                 else fast_minmax(sp.sympify(v)) for k, v in e.out.items()},
            guards={k: fast_minmax(sp.sympify(v)) for k, v in e.guards.items()},
        )
        names = {x.name for x in self.states}
        if set(e.der) != names:
            raise DiagramError(
                f"block {self.type_name}: derivatives given for {sorted(e.der)}, "
                f"states declared {sorted(names)}"
            )
        outs = {o.name: o for o in self.outputs}
        if set(e.out) != set(outs):
            raise DiagramError(
                f"block {self.type_name}: outputs given for {sorted(e.out)}, "
                f"declared {sorted(outs)}"
            )
        for name, expr in e.out.items():
            if name in names and sp.sympify(expr) != getattr(self.symbols.x, name):
                raise DiagramError(
                    f"block {self.type_name}: output {name!r} shares its name with a state "
                    "but is not that state; rename one of them"
                )
            n = len(expr) if isinstance(expr, (list, tuple)) else 1
            if n != outs[name].size:
                raise DiagramError(
                    f"block {self.type_name}: output {name} has {n} expressions, "
                    f"declared size {outs[name].size}"
                )
        return e

    # -- flat views ------------------------------------------------------------------------------
    def input_symbols(self) -> list[sp.Symbol]:
        out = []
        for port in self.inputs:
            sym = getattr(self.symbols.u, port.name)
            out.extend(sym if isinstance(sym, tuple) else (sym,))
        return out

    def output_exprs(self) -> list[sp.Expr]:
        out = []
        for port in self.outputs:
            e = self.eqs.out[port.name]
            out.extend(e if isinstance(e, (list, tuple)) else (e,))
        return [sp.sympify(v) for v in out]

    def state_symbols(self) -> list[sp.Symbol]:
        return [getattr(self.symbols.x, x.name) for x in self.states]

    def derivative_exprs(self) -> list[sp.Expr]:
        return [sp.sympify(self.eqs.der[x.name]) for x in self.states]

    def output_feedthrough(self) -> dict[str, set[str]]:
        """For each output port, the input ports it depends on directly (direct feedthrough)."""
        sym_to_port: dict[sp.Symbol, str] = {}
        for port in self.inputs:
            sym = getattr(self.symbols.u, port.name)
            for s in sym if isinstance(sym, tuple) else (sym,):
                sym_to_port[s] = port.name
        deps = {}
        for port in self.outputs:
            e = self.eqs.out[port.name]
            free: set = set()
            for ei in e if isinstance(e, (list, tuple)) else (e,):
                free |= sp.sympify(ei).free_symbols
            deps[port.name] = {sym_to_port[s] for s in free if s in sym_to_port}
        return deps

    # -- derived artefacts ---------------------------------------------------------------------
    def jacobians(self) -> dict[str, sp.Matrix]:
        """Exact Jacobians ``A = ∂f/∂x``, ``B = ∂f/∂u``, ``C = ∂g/∂x``, ``D = ∂g/∂u``."""
        f = sp.Matrix(self.derivative_exprs())
        g = sp.Matrix(self.output_exprs())
        x = sp.Matrix(self.state_symbols())
        u = sp.Matrix(self.input_symbols())

        def jac(m, v):
            if m.shape[0] == 0 or v.shape[0] == 0:
                return sp.zeros(m.shape[0], v.shape[0])
            return m.jacobian(v)

        return {"A": jac(f, x), "B": jac(f, u), "C": jac(g, x), "D": jac(g, u)}

    def latex(self) -> list[str]:
        r"""The block's equations as LaTeX lines (``\dot{x} = …`` and ``y = …``)."""
        lines = []
        for st in self.states:
            sym = getattr(self.symbols.x, st.name)
            lines.append(rf"\dot{{{sp.latex(sym)}}} = {sp.latex(self.eqs.der[st.name])}")
        for port in self.outputs:
            e = self.eqs.out[port.name]
            rhs = (
                sp.latex(sp.Matrix(e)) if isinstance(e, (list, tuple)) else sp.latex(e)
            )
            name = sp.latex(sp.Symbol(port.name))
            lines.append(rf"\mathrm{{out}}_{{{name}}} = {rhs}")
        return lines


class SampledBlock(Block):
    """A hand-written discrete block updated every ``period`` seconds, held in between.

    The outputs depend only on the discrete state (no direct feedthrough between hits). At a
    sample hit the scheduler calls :meth:`update` with the current inputs, then reads
    :meth:`output`. Values are numpy arrays with a leading batch axis of length ``batch``.
    """

    period: float = 0.01
    #: Whether :meth:`initial_state` takes ``inputs=`` (port -> (batch, size)), the inputs
    #: known at t = 0, which the scheduler and the co-simulation master then give it (an FMU
    #: unit sets them in Initialization Mode).
    inputs_at_init: bool = False

    def __init__(self, period: float | None = None):
        if period is not None:
            if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
                raise ParameterError(
                    f"block {self.type_name}: period {period!r} must be a positive number of s"
                )
            self.period = float(period)

    def initial_state(self, params: dict[str, np.ndarray], batch: int) -> Any:
        """The discrete state at t = 0 for ``batch`` members."""
        raise NotImplementedError

    def update(
        self, state: Any, u: dict[str, np.ndarray], t: float, params: dict[str, np.ndarray]
    ) -> Any:
        """Advance the discrete state at a sample hit; ``u`` maps input names to (batch, size)."""
        raise NotImplementedError

    def output(self, state: Any, params: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Outputs as arrays of shape (batch, size)."""
        raise NotImplementedError
