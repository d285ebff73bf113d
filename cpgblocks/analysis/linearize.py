"""Numeric views of a compiled diagram and its linearisation as a ``control.StateSpace``.

The kernel's :meth:`FusedSystem.jacobians` gives the exact symbolic A, B, C, D of a whole
diagram. :class:`NumericSystem` turns them (and the derivatives and outputs) into numpy
functions of ``(t, x, u, p)`` with sympy's ``lambdify`` (the kernel has no numeric Jacobian
function; this is the analysis-side one). Parameters stay arguments, so one compilation serves a
whole parameter sweep.

``u`` is the vector of every external input followed by every held value (outputs of sampled
blocks, constant between their hits); linearisation inputs and outputs are chosen by name.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import control
import numpy as np
import sympy as sp

from cpgblocks.core.compile import CompiledDiagram
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import DiagramError, ParameterError, SimulationError

log = logging.getLogger(__name__)


def _compiled(diagram: Diagram | CompiledDiagram) -> CompiledDiagram:
    if isinstance(diagram, CompiledDiagram):
        return diagram
    if isinstance(diagram, Diagram):
        return diagram.compile()
    raise DiagramError(f"expected a Diagram or CompiledDiagram, got {type(diagram).__name__}")


def _names_hint(names: Sequence[str]) -> str:
    shown = ", ".join(list(names)[:12])
    return shown + (" …" if len(names) > 12 else "")


def _index(names: Sequence[str], name: str, what: str) -> int:
    try:
        return list(names).index(name)
    except ValueError:
        raise DiagramError(f"no {what} {name!r} ({what}s: {_names_hint(names) or 'none'})") \
            from None


def _vector(value, default: np.ndarray, names: Sequence[str], what: str) -> np.ndarray:
    """``default`` with a mapping's entries set by name, or a whole sequence (length checked)."""
    if value is None:
        return default
    if isinstance(value, Mapping):
        for k, v in value.items():
            default[_index(names, k, what)] = float(v)
        return default
    arr = np.asarray(value, dtype=float).reshape(-1)
    if arr.shape[0] != len(names):
        raise ParameterError(
            f"{what} vector has {arr.shape[0]} entries; the diagram has {len(names)} {what}s "
            f"({_names_hint(names) or 'none'})"
        )
    return arr


def _default(signal) -> float:
    """The value of an input that is not given: its declared default, else 0."""
    return 0.0 if signal.default is None else float(signal.default)


class NumericSystem:
    """Numpy functions of a compiled diagram: ``f``, ``g`` and their exact Jacobians.

    ``outputs`` names the signals for ``g`` (exposed output names or ``"block.port"``); the
    default is the exposed outputs, or every signal when none is exposed.
    """

    def __init__(self, diagram: Diagram | CompiledDiagram, outputs: Sequence[str] | None = None):
        self.compiled = _compiled(diagram)
        sysm = self.compiled.system
        self.system = sysm
        self.state_names = [s.name for s in sysm.states]
        self.input_names = [s.name for s in sysm.inputs + sysm.held]
        self.param_names = [p.name for p in sysm.params]
        self._x = [s.symbol for s in sysm.states]
        self._u = [s.symbol for s in sysm.inputs + sysm.held]
        self._p = [p.symbol for p in sysm.params]
        if outputs is None:
            outputs = list(sysm.aliases) or [s.name for s in sysm.signals]
        self.output_names = list(outputs)
        self._y = [self._signal_symbol(n) for n in self.output_names]
        #: How many NaN Jacobian entries were replaced by finite differences (see jacobian()).
        self.nan_fallbacks = 0

    # -- name resolution -----------------------------------------------------------------------
    def _signal_symbol(self, name: str) -> sp.Symbol:
        sysm = self.system
        target = sysm.aliases.get(name, name)
        for s in sysm.signals + sysm.inputs + sysm.held:
            if s.name == target:
                return s.symbol
        for s in sysm.states:
            if s.name == target:
                return s.symbol
        known = list(sysm.aliases) + [s.name for s in sysm.signals]
        raise DiagramError(f"no signal {name!r} to use as an output (signals: "
                           f"{_names_hint(known)})")

    def state_index(self, name: str) -> int:
        """Index of state ``name`` (``"block.state"``) in the state vector."""
        return _index(self.state_names, name, "state")

    def input_index(self, name: str) -> int:
        """Index of input ``name`` (external input or held value) in ``u``."""
        return _index(self.input_names, name, "input")

    def output_index(self, name: str) -> int:
        return _index(self.output_names, name, "output")

    # -- vectors from dictionaries ---------------------------------------------------------------
    def x_vector(self, x: Mapping[str, float] | Sequence[float] | np.ndarray | None) -> np.ndarray:
        """A state vector from a mapping (missing states take their start values) or a sequence."""
        starts = np.array([s.start for s in self.system.states], dtype=float)
        return _vector(x, starts, self.state_names, "state")

    def u_vector(self, u: Mapping[str, float] | Sequence[float] | np.ndarray | None) -> np.ndarray:
        """An input vector from a mapping (missing inputs take their default, else 0) or a
        sequence."""
        return _vector(u, np.array([_default(s) for s in self.system.inputs + self.system.held],
                                   dtype=float), self.input_names, "input")

    def port_inputs(self, values: Mapping[str, Any]) -> dict[str, Any]:
        """Simulation inputs by port from values by input element (``"u"`` or ``"u[k]"``).

        A value is a constant or a callable of time; elements not given take their default
        (else 0). A vector port with any callable element becomes one callable giving
        ``(T, …, size)``.
        """
        ports: dict[str, list] = {}
        for s in self.system.inputs:
            ports.setdefault(s.port, []).append(values.get(s.name, _default(s)))
        out = {}
        for port, elems in ports.items():
            if len(elems) == 1:
                out[port] = elems[0]
            elif not any(callable(e) for e in elems):
                out[port] = np.array(elems, float)
            else:
                out[port] = lambda t, elems=elems: np.stack(np.broadcast_arrays(*[
                    e(t) if callable(e) else np.full(np.shape(t), e) for e in elems]), -1)
        return out

    def p_vector(self, params: Mapping[str, float] | None = None) -> np.ndarray:
        """Parameter vector: the diagram's values, overridden by ``params`` (checked)."""
        out = []
        for info in self.system.params:
            v = info.value
            if np.ndim(v):
                raise ParameterError(f"parameter {info.name} is batched; analysis needs scalars")
            out.append(float(v))
        out = np.array(out, dtype=float)
        for name, v in (params or {}).items():
            if name not in self.param_names:
                raise ParameterError(
                    f"unknown parameter {name!r} (parameters: {_names_hint(self.param_names)})"
                )
            i = self.param_names.index(name)
            spec = self.system.params[i].spec
            out[i] = float(spec.check(name.rsplit(".", 1)[0], v))
        return out

    # -- lambdified functions ------------------------------------------------------------------
    # Two versions of every function: pure-Python ``math`` code (fast on scalars; piecewise
    # derivatives print as conditionals) and numpy code, the fallback when the math version
    # raises (0/0 at a guarded singular point, overflow).
    def _lambdify(self, expr, modules="numpy"):
        args = [self.system.t, self._x, self._u, self._p]
        if modules == "math" and isinstance(expr, sp.MatrixBase):
            expr = expr.tolist()
        return sp.lambdify(args, expr, modules=modules, cse=True)

    @cached_property
    def _f_exprs(self) -> sp.Matrix:
        f, _ = self.system.expanded
        return sp.Matrix(f) if f else sp.zeros(0, 1)

    @cached_property
    def _g_exprs(self) -> sp.Matrix:
        _, sub = self.system.expanded
        return sp.Matrix([sub.get(y, y) for y in self._y]) if self._y else sp.zeros(0, 1)

    @cached_property
    def _fn_cache(self) -> dict:
        return {}

    def _expr(self, key: str) -> sp.Matrix:
        if key == "f":
            return self._f_exprs
        if key == "g":
            return self._g_exprs
        return self.symbolic_jacobians[key]

    def _fns_for(self, key: str):
        if key not in self._fn_cache:
            e = self._expr(key)
            fast = self._lambdify(e, "math") if e.shape[0] and e.shape[1] else None
            self._fn_cache[key] = (fast, e.shape)
        return self._fn_cache[key]

    def _slow(self, key: str):
        k = key + ":numpy"
        if k not in self._fn_cache:
            self._fn_cache[k] = self._lambdify(self._expr(key), "numpy")
        return self._fn_cache[k]

    def f_batch(self, t, X: np.ndarray, U: np.ndarray, P) -> np.ndarray:
        """dx/dt for many points at once: ``X`` (n, N), ``U`` (m, N), ``P`` per-param scalars
        or (N,) arrays; returns (n, N) (numpy code, so singular points give NaN, not errors)."""
        slow, shape = self._slow("f"), self._expr("f").shape
        N = np.shape(X)[1]
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            out = slow(t, list(X), list(U), list(P))
        n = shape[0]
        try:
            arr = np.asarray(out, dtype=float)
        except ValueError:  # ragged: constant rows are scalars
            arr = None
        if arr is not None and arr.size == n * N:
            return arr.reshape(n, N)
        rows = list(out) if not isinstance(out, np.ndarray) or out.dtype == object \
            else list(out.reshape(n, -1))
        return np.array([np.broadcast_to(np.asarray(r, float).reshape(-1), (N,)) for r in rows])

    def _call(self, key: str, t, x, u, p) -> np.ndarray:
        fast, shape = self._fns_for(key)
        if fast is None:
            return np.zeros(shape)
        try:
            return np.array(fast(float(t), list(map(float, x)), list(map(float, u)),
                                 list(map(float, p))), dtype=float).reshape(shape)
        except (ZeroDivisionError, OverflowError, ValueError):
            with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
                return np.asarray(self._slow(key)(t, x, u, p), dtype=float).reshape(shape)

    @cached_property
    def symbolic_jacobians(self) -> dict[str, sp.Matrix]:
        """Exact A, B, C, D (sympy) with respect to every input, for the chosen outputs."""
        return self.system.jacobians(self._u, self._y)

    def f(self, t: float, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
        """dx/dt."""
        return self._call("f", t, x, u, p).reshape(-1)

    def g(self, t: float, x: np.ndarray, u: np.ndarray, p: np.ndarray) -> np.ndarray:
        """The chosen outputs."""
        return self._call("g", t, x, u, p).reshape(-1)

    def jacobian(self, which: str, t: float, x, u, p) -> np.ndarray:
        """Numeric value of the exact Jacobian ``which`` in A, B, C, D.

        Entries that evaluate to NaN (0/0 at a guarded singular point, e.g. r = 0 in eq. (7))
        are replaced by central finite differences; :attr:`nan_fallbacks` counts them.
        """
        M = self._call(which, t, x, u, p)
        bad = ~np.isfinite(M)
        if bad.any():
            self.nan_fallbacks += int(bad.sum())
            log.debug("%s: %d non-finite Jacobian entries in %s replaced by central differences",
                      self.compiled.diagram.name, int(bad.sum()), which)
            fd = finite_difference_jacobians(self, t, np.asarray(x, float),
                                             np.asarray(u, float), p)[which]
            M[bad] = fd[bad]
        return M

    def A(self, t, x, u, p) -> np.ndarray:
        return self.jacobian("A", t, x, u, p)

    def matrices(self, t, x, u, p) -> dict[str, np.ndarray]:
        return {k: self.jacobian(k, t, x, u, p) for k in "ABCD"}


@dataclass
class JacobianCheck:
    """Largest absolute and relative gap between exact and central-difference Jacobians."""

    max_abs: dict[str, float]
    max_rel: float

    def ok(self, tol: float) -> bool:
        return self.max_rel <= tol


def finite_difference_jacobians(num: NumericSystem, t, x, u, p, h: float = 1e-6) -> dict:
    """Central finite differences of ``f`` and ``g`` in ``x`` and ``u`` (relative step ``h``)."""
    x = np.asarray(x, float)
    u = np.asarray(u, float)
    n, m = len(x), len(u)
    ny = len(num.output_names)
    out = {"A": np.zeros((n, n)), "B": np.zeros((n, m)), "C": np.zeros((ny, n)),
           "D": np.zeros((ny, m))}
    for j in range(n):
        dx = np.zeros(n)
        dx[j] = h * max(1.0, abs(x[j]))
        out["A"][:, j] = (num.f(t, x + dx, u, p) - num.f(t, x - dx, u, p)) / (2 * dx[j])
        out["C"][:, j] = (num.g(t, x + dx, u, p) - num.g(t, x - dx, u, p)) / (2 * dx[j])
    for j in range(m):
        du = np.zeros(m)
        du[j] = h * max(1.0, abs(u[j]))
        out["B"][:, j] = (num.f(t, x, u + du, p) - num.f(t, x, u - du, p)) / (2 * du[j])
        out["D"][:, j] = (num.g(t, x, u + du, p) - num.g(t, x, u - du, p)) / (2 * du[j])
    return out


def check_jacobians(num: NumericSystem, t, x, u, p, h: float = 1e-6) -> JacobianCheck:
    """Compare the exact Jacobians with central finite differences at one point."""
    exact = num.matrices(t, x, u, p)
    fd = finite_difference_jacobians(num, t, x, u, p, h)
    max_abs, rel = {}, 0.0
    for k in "ABCD":
        if exact[k].size == 0:
            max_abs[k] = 0.0
            continue
        gap = np.abs(exact[k] - fd[k])
        max_abs[k] = float(gap.max())
        scale = np.maximum(1.0, np.abs(exact[k]))
        rel = max(rel, float((gap / scale).max()))
    return JacobianCheck(max_abs, rel)


def linearize(
    diagram: Diagram | CompiledDiagram | NumericSystem,
    x0: Mapping[str, float] | Sequence[float] | None = None,
    u0: Mapping[str, float] | Sequence[float] | None = None,
    *,
    inputs: Sequence[str] | None = None,
    outputs: Sequence[str] | None = None,
    params: Mapping[str, float] | None = None,
    t: float = 0.0,
    check: bool = True,
    tol: float = 1e-5,
) -> control.StateSpace:
    """Linearise ``diagram`` at ``(x0, u0)`` into a ``control.StateSpace`` (exact Jacobians).

    ``inputs`` picks the external inputs or held values (default: the external inputs);
    ``outputs`` picks exposed outputs or ``"block.port"`` signals (default: exposed outputs).
    With ``check`` the Jacobians are compared with central finite differences and a relative
    gap above ``tol`` raises :class:`SimulationError` (non-smooth points such as a ``Max`` kink
    fail this check on purpose).
    """
    if isinstance(diagram, NumericSystem):
        same = outputs is None or list(outputs) == diagram.output_names
        num = diagram if same else NumericSystem(diagram.compiled, outputs)
    else:
        num = NumericSystem(diagram, outputs)
    x = num.x_vector(x0)
    u = num.u_vector(u0)
    p = num.p_vector(params)
    if inputs is None:
        inputs = [s.name for s in num.system.inputs]
    cols = [num.input_index(n) for n in inputs]
    M = num.matrices(t, x, u, p)
    if check:
        chk = check_jacobians(num, t, x, u, p)
        if not chk.ok(tol):
            raise SimulationError(
                f"exact and finite-difference Jacobians differ by {chk.max_rel:.3g} (relative) "
                f"at this operating point, more than tol = {tol}; per matrix: {chk.max_abs}"
            )
    if not cols:
        # python-control 0.10.2 rejects a state space with no inputs (B of shape (n, 0)).
        raise DiagramError(
            f"diagram {num.compiled.diagram.name}: no linearisation inputs (it has no external "
            "inputs); pass inputs=[…] (a held value) or use NumericSystem.A() for the "
            "autonomous Jacobian"
        )
    B = M["B"][:, cols]
    D = M["D"][:, cols]
    return control.ss(M["A"], B, M["C"], D, states=list(num.state_names),
                      inputs=list(inputs), outputs=list(num.output_names),
                      name=num.compiled.diagram.name)

