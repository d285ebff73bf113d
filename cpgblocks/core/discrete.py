"""Declared sampled blocks: a discrete state, its update and its output, written once.

A :class:`DiscreteBlock` is a :class:`~cpgblocks.core.declaration.SampledBlock` whose
``period``, discrete state (:class:`Discrete`: scalars and fixed-size arrays, real or integer)
and :meth:`~DiscreteBlock.step` (a :class:`Step`: the new value of each field and each output, as
sympy expressions) are a declaration. Every back end is generated from it: the Python path
(numpy code, here), the native C loop, its batch lanes and the FMUs (``cpgblocks.lowering``).
The checks that a state is one the block can hold (an FMU refuses a deserialized state that
fails one) are derived from it too: every real field finite, every integer field within its
declared range, every declared :class:`Invariant`. Example, a moving average of 5 samples::

    class MovingAverage(DiscreteBlock):
        inputs = (Port("u"),)
        outputs = (Port("y"),)
        discrete = (Discrete("buf", 5), Discrete("head", integer=True, range=(0, 4)))

        def step(self, s):
            d = s.d
            return Step(update={"buf": Store(d.head, s.u.u), "head": sp.Mod(d.head + 1, 5)},
                        out={"y": sum(d.buf[k] for k in range(5)) / 5})

Semantics of one hit: every new value is computed from the inputs and the state before the hit,
then the state is replaced, then the outputs are computed from the new state (an output reads no
input: sampled blocks have no direct feedthrough). A field not in ``update`` keeps its value.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, ClassVar

import numpy as np
import sympy as sp
from sympy.printing.numpy import NumPyPrinter

from cpgblocks.core.declaration import Port, SampledBlock
from cpgblocks.core.errors import DiagramError, SimulationError
from cpgblocks.core.functions import fast_minmax


@dataclass(frozen=True)
class Discrete:
    """A field of the discrete state: a scalar (``size`` 0) or an array of ``size`` values.

    ``start``: its value at t = 0, a number or the name of one of the block's parameters (every
    element starts there). An ``integer`` field needs its inclusive ``range`` (lo, hi): it may
    index an array, so a state outside it is refused."""

    name: str
    size: int = 0
    start: float | str = 0.0
    integer: bool = False
    range: tuple[int, int] | None = None
    description: str = ""


@dataclass(frozen=True)
class Store:
    """An array field's update that writes ``value`` at ``index`` (the other elements kept)."""

    index: Any  # a sympy expression (or a number): which element
    value: Any  # the element's new value, an expression of the old state and the inputs


@dataclass(frozen=True)
class Invariant:
    """A relation every reachable state keeps (a sympy boolean of the fields), and what it
    means in words, for the message naming a state that breaks it."""

    holds: Any
    meaning: str


@dataclass
class Step:
    """What :meth:`DiscreteBlock.step` returns: ``update`` maps a field to its new value (an
    expression; for an array a list of ``size`` expressions or a :class:`Store`), ``out`` maps
    each output port to its expression (a list for a vector port)."""

    update: dict[str, Any]
    out: dict[str, Any]
    invariants: list[Invariant] = field(default_factory=list)


class _Primitive(sp.Function):
    """A function of an array field that the declarations call and C implements in
    ``fmus/sampled/sampled.h``: ``GROUP(buf, n, *args, out)`` fills ``out[SLOT]``, so calls of
    one group with the same arguments are one C call."""

    group: ClassVar[str] = ""
    slot: ClassVar[int] = 0

    def _eval_is_real(self):
        return True


class WindowMax(_Primitive):
    """max of the last ``count`` samples of a ring buffer whose next write is at ``head``
    (``WindowMax(buf, count, head)``); 0 before the first sample."""

    nargs = 3
    group, slot = "cpg_window_extremes", 0


class WindowMin(_Primitive):
    """min of the last ``count`` samples (as :class:`WindowMax`)."""

    nargs = 3
    group, slot = "cpg_window_extremes", 1


def window_extremes(buf: np.ndarray, count, head) -> tuple[np.ndarray, np.ndarray]:
    """numpy twin of ``cpg_window_extremes``: per member, max and min of the last ``count``
    samples of ``buf`` (batch, n) ending before ``head``; (0, 0) for ``count`` 0."""
    batch, n = buf.shape
    count, head = np.asarray(count, dtype=np.int64), np.asarray(head, dtype=np.int64)
    if count.size == 1 and head.size == 1:  # one window for every member: no grouping
        return _extremes(buf, count.item(), head.item(), n, batch)
    count, head = np.broadcast_to(count, (batch,)), np.broadcast_to(head, (batch,))
    hi, lo = np.zeros(batch), np.zeros(batch)
    for c, h in {(int(c), int(h)) for c, h in zip(count, head, strict=True)}:
        rows = (count == c) & (head == h)
        hi[rows], lo[rows] = _extremes(buf[rows], c, h, n, int(rows.sum()))
    return hi, lo


def _extremes(buf: np.ndarray, c: int, h: int, n: int, batch: int):
    # max and min are exact: any grouping of the members gives the same values
    c = min(c, n)
    if c <= 0:
        return np.zeros(batch), np.zeros(batch)
    seen = buf if c == n else buf[:, [(h - 1 - k) % n for k in range(c)]]
    return seen.max(axis=1), seen.min(axis=1)


def _take(buf: np.ndarray, index) -> np.ndarray:
    index = np.asarray(index).astype(np.int64)
    if index.ndim == 0:  # one index for every member (a constant): a column, no gather
        _check_index(index, buf.shape[1])
        return buf[:, int(index)]
    index = np.broadcast_to(index, buf.shape[:1])
    _check_index(index, buf.shape[1])
    return buf[np.arange(buf.shape[0]), index]


def _check_index(index: np.ndarray, n: int) -> None:
    # numpy would wrap a negative index; the C code clamps: neither is the declaration's intent
    if index.size == 1:  # one member or one index for all: no array of flags
        if 0 <= index.item() < n:
            return
    elif not np.any(bad := (index < 0) | (index >= n)):
        return
    first = index.item() if index.size == 1 else int(index[bad][0])
    raise SimulationError(f"sampled block: array index {first} outside "
                          f"[0, {n - 1}] in a declared update or output")


class _Take(sp.Function):
    nargs = 2


class _NumpyPrinter(NumPyPrinter):
    def __init__(self):
        super().__init__({"fully_qualified_modules": False, "allow_unknown_functions": True})

    def _print_Piecewise(self, expr):
        *pairs, (last, _) = expr.args
        out = self._print(last)
        for e, c in reversed(pairs):
            out = f"where({self._print(c)}, {self._print(e)}, {out})"
        return out

    def _print__Primitive(self, expr):  # pragma: no cover - replaced before printing
        raise NotImplementedError


#: What the numpy code of a declaration calls: a primitive by its group (a tuple of its slots).
_NAMESPACE = {"_Take": _take, "_Slot": lambda values, k: values[k],
              "cpg_window_extremes": window_extremes, "where": np.where}


@dataclass
class Lowered:
    """A checked declaration in flat form, what every back end reads.

    ``fields`` in declaration order with their symbols (a Symbol, or an IndexedBase for an
    array); ``update`` maps a field name to a list of (index or None, expression): None with
    one expression per element for a whole array (or one for a scalar), an index for a
    :class:`Store`; ``out`` maps each output port to its element expressions."""

    fields: list[Discrete]
    symbols: dict[str, sp.Basic]
    params: dict[str, sp.Symbol]
    inputs: dict[str, list[sp.Symbol]]
    update: dict[str, tuple[Any, list[sp.Expr]]]
    out: dict[str, list[sp.Expr]]
    invariants: list[Invariant]

    def text(self) -> str:
        """The declaration as text: what generated code depends on (for caches)."""
        return repr(([(f.name, f.size, f.start, f.integer, f.range) for f in self.fields],
                     sorted((k, str(v)) for k, v in self.update.items()),
                     sorted((k, str(v)) for k, v in self.out.items()),
                     [(str(i.holds), i.meaning) for i in self.invariants]))


class DiscreteBlock(SampledBlock):
    """A sampled block declared as data (see the module docstring): ``discrete`` fields and a
    :meth:`step`; :meth:`initial_state`, :meth:`update` and :meth:`output` are derived."""

    discrete: ClassVar[tuple[Discrete, ...]] = ()

    def step(self, s: SimpleNamespace) -> Step:  # pragma: no cover - abstract
        """The :class:`Step` in terms of ``s.p`` (parameters), ``s.u`` (inputs, a tuple of
        symbols for a vector port) and ``s.d`` (fields: a symbol, or for an array an
        ``IndexedBase`` read as ``s.d.buf[k]``)."""
        raise NotImplementedError

    # -- the declaration -----------------------------------------------------------------------
    @property
    def lowered(self) -> Lowered:
        """The checked declaration (computed once per block)."""
        found = _LOWERED.get(self)
        if found is None:
            found = _LOWERED[self] = lower(self)
        return found

    # -- the Python path -----------------------------------------------------------------------
    def initial_state(self, params: dict[str, np.ndarray], batch: int) -> dict[str, np.ndarray]:
        defaults = {p.name: p.default for p in self.params}
        state = {}
        for f in self.lowered.fields:
            start = params.get(f.start, defaults.get(f.start)) if isinstance(f.start, str) \
                else f.start
            value = np.broadcast_to(np.asarray(start, dtype=float), (batch,))
            if f.size:
                value = np.repeat(value[:, None], f.size, axis=1)
            state[f.name] = value.astype(np.int64) if f.integer else value.astype(float)
        return state

    def update(self, state: dict[str, np.ndarray], u: dict[str, np.ndarray], t: float,
               params: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        plan = _plan(self)
        fn, names = plan.update
        env = self._env(state, params, plan)
        for port, syms in plan.inputs:
            cols = np.asarray(u[port], dtype=float).reshape(-1, len(syms))
            for k, name in enumerate(syms):
                env[name] = cols[:, k]
        batch = next(iter(state.values())).shape[0] if state else 1
        values = fn(*[env[n] for n in names])
        out = dict(state)
        i, at = 0, plan.n_values  # the new values, then the store indices
        for name, size, integer, stored, count in plan.fields:
            if stored:
                value = state[name].copy()
                index = _column(values[at], batch).astype(np.int64)
                at += 1
                _check_index(index, size)
                value[np.arange(batch), index] = values[i]
            else:
                value = _columns(values, i, count, batch, size)
            i += count
            out[name] = np.trunc(value).astype(np.int64) if integer else value
        self._check_ranges(out, plan.ranges)
        return out

    def output(self, state: dict[str, np.ndarray], params: dict[str, np.ndarray]
               ) -> dict[str, np.ndarray]:
        plan = _plan(self)
        fn, names = plan.output
        env = self._env(state, params, plan)
        batch = next(iter(state.values())).shape[0] if state else 1
        values = fn(*[env[n] for n in names])
        out, i = {}, 0
        for port, count in plan.out:
            out[port] = _columns(values, i, count, batch, count)
            i += count
        return out

    def _env(self, state: dict[str, np.ndarray], params: dict[str, np.ndarray], plan: _Plan
             ) -> dict[str, Any]:
        env: dict[str, Any] = dict(state)
        for name, default in plan.params:
            env[name] = np.asarray(params.get(name, default), dtype=float)
        return env

    def _check_ranges(self, state: dict[str, np.ndarray], ranges) -> None:
        for name, lo, hi in ranges:
            v = state[name]
            # one member and a scalar field (the common case): no reductions
            low, high = (v.item(), v.item()) if v.size == 1 else (v.min(), v.max())
            if low < lo or high > hi:
                bad = v[(v < lo) | (v > hi)][0]
                raise SimulationError(
                    f"sampled block {self.type_name}: {name} = {bad} after an update, "
                    f"outside its declared range [{lo}, {hi}]")


#: block -> its Lowered: kept out of the block's attributes, which the FMU cache key hashes.
_LOWERED: weakref.WeakKeyDictionary[DiscreteBlock, Lowered] = weakref.WeakKeyDictionary()


def declared(block) -> bool:
    """Whether ``block`` (a block or a block class) runs from its declaration: a
    :class:`DiscreteBlock` whose class does not replace the derived Python methods (a subclass
    that does runs as hand-written)."""
    cls = block if isinstance(block, type) else type(block)
    return issubclass(cls, DiscreteBlock) and all(
        getattr(cls, m) is getattr(DiscreteBlock, m)
        for m in ("initial_state", "update", "output"))


def _symbols(block: DiscreteBlock) -> SimpleNamespace:
    def port_symbols(port: Port):
        if port.size == 1:
            return sp.Symbol(port.name, real=True)
        return tuple(sp.Symbol(f"{port.name}_{i}", real=True) for i in range(port.size))

    def field_symbol(f: Discrete):
        if f.size:
            return sp.IndexedBase(f.name, shape=(f.size,), real=not f.integer,
                                  integer=f.integer)
        return sp.Symbol(f.name, integer=True) if f.integer else sp.Symbol(f.name, real=True)

    return SimpleNamespace(
        p=SimpleNamespace(**{p.name: sp.Symbol(p.name, real=True) for p in block.params}),
        u=SimpleNamespace(**{u.name: port_symbols(u) for u in block.inputs}),
        d=SimpleNamespace(**{f.name: field_symbol(f) for f in block.discrete}),
    )


def _check_fields(block: DiscreteBlock) -> None:
    owner = f"block {block.type_name}"
    params = {p.name for p in block.params}
    names = [f.name for f in block.discrete]
    if not names:
        raise DiagramError(f"{owner}: declares no discrete field")
    for f in block.discrete:
        if names.count(f.name) > 1:
            raise DiagramError(f"{owner}: discrete field {f.name!r} declared twice")
        if not (isinstance(f.size, int) and f.size >= 0):
            raise DiagramError(f"{owner}: field {f.name} has size {f.size!r}; allowed: an "
                               "integer >= 1 for an array, 0 for a scalar")
        if isinstance(f.start, str) and f.start not in params:
            raise DiagramError(f"{owner}: field {f.name} starts at parameter {f.start!r}, "
                               f"which is not one (parameters: {', '.join(sorted(params))})")
        if not isinstance(f.start, str) and not math.isfinite(f.start):
            raise DiagramError(f"{owner}: field {f.name} starts at {f.start!r}, not finite")
        if f.integer and not (f.range and len(f.range) == 2 and f.range[0] <= f.range[1]
                              and all(isinstance(v, int) for v in f.range)):
            raise DiagramError(f"{owner}: integer field {f.name} needs its range (lo, hi) of "
                               f"integers, lo <= hi; got {f.range!r}")
        if f.integer and not isinstance(f.start, str) and not (
                f.range[0] <= f.start <= f.range[1]):
            raise DiagramError(f"{owner}: field {f.name} starts at {f.start!r}, outside its "
                               f"range {list(f.range)}")


def _elements(value, n: int, what: str) -> list[sp.Expr]:
    items = list(value) if isinstance(value, (list, tuple)) else [value]
    if len(items) != n:
        raise DiagramError(f"{what} has {len(items)} expressions, declared size {n}")
    return [fast_minmax(sp.sympify(v)) for v in items]


def lower(block: DiscreteBlock) -> Lowered:
    """Check ``block``'s declaration and put it in :class:`Lowered` form; every problem is a
    :class:`DiagramError` naming the block, the field or port, and what is allowed."""
    _check_fields(block)
    owner = f"block {block.type_name}"
    s = _symbols(block)
    step = block.step(s)
    fields = {f.name: f for f in block.discrete}
    unknown = sorted(set(step.update) - set(fields))
    if unknown:
        raise DiagramError(f"{owner}: update of {', '.join(unknown)}, not a discrete field "
                           f"(fields: {', '.join(fields)})")
    update = {}
    for name, value in step.update.items():
        f = fields[name]
        if isinstance(value, Store):
            if not f.size:
                raise DiagramError(f"{owner}: Store into scalar field {name}; a Store writes "
                                   "one element of an array field")
            update[name] = (fast_minmax(sp.sympify(value.index)),
                            _elements(value.value, 1, f"{owner}: store into {name}"))
        else:
            update[name] = (None, _elements(value, max(f.size, 1), f"{owner}: update of {name}"))
    outs = {p.name: p for p in block.outputs}
    if set(step.out) != set(outs):
        raise DiagramError(f"{owner}: outputs given for {sorted(step.out)}, declared "
                           f"{sorted(outs)}")
    out = {k: _elements(step.out[k], outs[k].size, f"{owner}: output {k}") for k in outs}
    inputs = {p.name: list(v) if isinstance(v, tuple) else [v]
              for p, v in zip(block.inputs, vars(s.u).values(), strict=True)}
    input_syms = {x for v in inputs.values() for x in v}
    for k, exprs in out.items():
        read = set().union(*(e.free_symbols for e in exprs)) & input_syms
        if read:
            raise DiagramError(f"{owner}: output {k} reads input {sorted(map(str, read))[0]}; "
                               "a sampled block's outputs depend on its state only")
    return Lowered(list(block.discrete), vars(s.d).copy(), vars(s.p).copy(), inputs, update,
                   out, list(step.invariants))


class _Slot(sp.Function):
    nargs = 2


def _numeric_form(expr: sp.Basic) -> sp.Basic:
    """``expr`` as numpy code is printed from: array reads as ``_Take(buf, index)``, arrays as
    plain symbols, a primitive as ``_Slot(GROUP(args), slot)`` (so one call serves every slot)."""
    expr = expr.replace(lambda e: isinstance(e, _Primitive),
                        lambda e: _Slot(sp.Function(e.group)(*e.args), e.slot))
    expr = expr.replace(lambda e: isinstance(e, sp.Indexed),
                        lambda e: _Take(sp.Symbol(str(e.base.label)), e.indices[0]))
    return expr.replace(lambda e: isinstance(e, sp.IndexedBase),
                        lambda e: sp.Symbol(str(e.label)))


_CODE: weakref.WeakKeyDictionary[DiscreteBlock, dict[str, Any]] = weakref.WeakKeyDictionary()


def _numpy_function(exprs: list[sp.Basic]):
    """One Python function of the names in ``exprs`` returning their values (numpy over the
    batch axis), common subexpressions computed once; and its argument names."""
    forms = [_numeric_form(sp.sympify(e)) for e in exprs]
    names = sorted({str(s) for f in forms for s in f.free_symbols})
    reps, reduced = sp.cse(forms, symbols=sp.numbered_symbols("_t"), optimizations=None)
    printer = _NumpyPrinter()
    body = [f"    {sym} = {printer.doprint(e)}" for sym, e in reps]
    body.append(f"    return ({''.join(printer.doprint(e) + ', ' for e in reduced)})")
    scope = {**vars(np), **_NAMESPACE}
    exec("\n".join([f"def _f({', '.join(names)}):", *body]), scope)
    return scope["_f"], names


@dataclass
class _Plan:
    """What one hit of the Python path reads, laid out once per block: the update and output
    functions with their argument names, the parameters they read (with defaults), the input
    symbols per port, per updated field (name, size, integer, stored, values), the number of
    new values (the store indices follow them), the integer fields' ranges and per output port
    its number of values."""

    update: tuple[Any, list[str]]
    output: tuple[Any, list[str]]
    params: list[tuple[str, Any]]
    inputs: list[tuple[str, list[str]]]
    fields: list[tuple[str, int, bool, bool, int]]
    n_values: int
    ranges: list[tuple[str, int, int]]
    out: list[tuple[str, int]]


def _plan(block: DiscreteBlock) -> _Plan:
    """``block``'s :class:`_Plan` (made once)."""
    code = _CODE.setdefault(block, {})
    plan = code.get("plan")
    if plan is None:
        low = block.lowered
        fields = {f.name: f for f in low.fields}
        exprs = [e for _, es in low.update.values() for e in es]
        n_values = len(exprs)
        update = _numpy_function(exprs + [i for i, _ in low.update.values() if i is not None])
        output = _numpy_function([e for es in low.out.values() for e in es])
        read = set(update[1]) | set(output[1])
        plan = code["plan"] = _Plan(
            update, output,
            [(name, block.param(name).default) for name in low.params if name in read],
            [(port, [s.name for s in syms]) for port, syms in low.inputs.items()],
            [(name, fields[name].size, fields[name].integer, index is not None, len(es))
             for name, (index, es) in low.update.items()],
            n_values, [(f.name, *f.range) for f in low.fields if f.integer],
            [(port, len(es)) for port, es in low.out.items()])
    return plan


def _column(value, batch: int) -> np.ndarray:
    if isinstance(value, np.ndarray) and value.shape == (batch,):
        return np.array(value, dtype=float)  # never a view of an input or of the old state
    return np.full(batch, value, dtype=float)  # a constant, or a scalar parameter's term


def _columns(values, first: int, count: int, batch: int, size: int) -> np.ndarray:
    """``values[first:first + count]`` as a new float array: (batch,) for a scalar (``size``
    0), else (batch, size) with one column per value (a constant broadcast down its column)."""
    if not size:
        out = np.empty(batch)
        out[:] = values[first]
        return out
    out = np.empty((batch, size))
    for k in range(count):
        out[:, k] = values[first + k]
    return out
