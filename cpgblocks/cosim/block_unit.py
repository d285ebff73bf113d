"""A symbolic block, or a diagram of symbolic blocks, as a co-simulation unit without an FMU.

:class:`BlockUnit` is the Python counterpart of an exported FMU in co-simulation: a
:class:`~cpgblocks.core.declaration.SampledBlock` whose update at ``t`` integrates the fused
system from ``t`` to ``t + period`` with classical RK4 at ``internal_step`` (the last internal
step shortened to land on ``t + period``, as the FMUs do), its inputs held, and whose outputs
are then the values at ``t + period``. Time is absolute, so time-dependent blocks (sources) work.
Diagrams with sampled blocks inside are refused: make those units of their own.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import sympy as sp

from cpgblocks.core.declaration import Block, Param, Port, SampledBlock
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import DiagramError, ParameterError, SimulationError
from cpgblocks.fmi.catalog import wrap_block


def _as_diagram(block: Block | Diagram) -> Diagram:
    if isinstance(block, Diagram):
        return block

    return wrap_block(block.type_name.split("[")[0], block)


class BlockUnit(SampledBlock):
    """``block`` (a symbolic block or a diagram of them) stepped every ``period`` s.

    Ports are the diagram's exposed inputs and outputs (a bare block: its own ports). Parameters
    are the fused diagram's, named ``"leaf__param"`` (dots replaced by ``__``); states start
    from their declared start values.
    """

    def __init__(self, block: Block | Diagram, period: float, *, internal_step: float = 1e-3,
                 name: str | None = None):
        super().__init__(period)
        if not (isinstance(internal_step, (int, float)) and math.isfinite(internal_step)
                and internal_step > 0):
            raise ParameterError(f"BlockUnit: internal_step {internal_step!r} must be > 0 s")
        diagram = _as_diagram(block)
        self.name = name or diagram.name
        compiled = diagram.compile()
        sysm = compiled.system
        if sysm.sampled:
            raise DiagramError(
                f"BlockUnit {self.name}: sampled block(s) "
                f"{', '.join(s.path for s in sysm.sampled)} inside; allowed: symbolic blocks "
                "only (add the sampled blocks to the co-simulation as units of their own)")
        self.internal_step = float(internal_step)
        self.inputs = tuple(compiled.flat.ext_inputs.values())
        outs = []
        out_exprs = []
        _, expanded = sysm.expanded
        by_port: dict[str, list] = {}
        for s in sysm.signals:
            by_port.setdefault(s.port, []).append(s)
        for oname, target in sysm.aliases.items():
            sigs = by_port.get(target)
            if not sigs:  # pragma: no cover - every exposed output is a signal
                raise DiagramError(f"BlockUnit {self.name}: output {oname} has no signal")
            outs.append(Port(oname, len(sigs), sigs[0].unit, sigs[0].description))
            out_exprs.extend(expanded.get(s.symbol, s.symbol) for s in sigs)
        self.outputs = tuple(outs)
        self.params = tuple(
            Param(p.name.replace(".", "__"), float(np.asarray(p.value).reshape(-1)[0]),
                  p.spec.unit, p.spec.range, p.spec.description) for p in sysm.params)
        self._pnames = [p.name for p in self.params]
        self._x0 = np.array([s.start for s in sysm.states], dtype=float)
        t = sysm.t
        xs = [s.symbol for s in sysm.states]
        es = [s.symbol for s in sysm.inputs]
        ps = [p.symbol for p in sysm.params]
        derivs, _ = sysm.expanded
        args = (t, xs, es, ps)
        self._f = sp.lambdify(args, derivs or [sp.Integer(0)], modules="numpy", cse=True)
        self._g = sp.lambdify(args, out_exprs or [sp.Integer(0)], modules="numpy", cse=True)
        # batch of one: plain floats through math (numpy's per-call overhead outweighs one value)
        self._f1 = sp.lambdify(args, derivs or [sp.Integer(0)], modules="math", cse=True)
        self._nx = len(xs)
        self._ny = len(out_exprs)

    @property
    def type_name(self) -> str:
        return f"BlockUnit[{self.name}]"

    # -- integration -----------------------------------------------------------------------------
    def _p(self, params: Mapping[str, Any], nb: int) -> list[np.ndarray]:
        return [np.broadcast_to(np.asarray(params.get(n, p.default), dtype=float), (nb,))
                for n, p in zip(self._pnames, self.params, strict=True)]

    def _der(self, t, x, e, p, nb) -> np.ndarray:
        if not self._nx:
            return np.zeros((0, nb))
        return np.stack([np.broadcast_to(np.asarray(v, dtype=float), (nb,))
                         for v in self._f(t, list(x), e, p)])

    def _out(self, t, x, e, p, nb) -> np.ndarray:
        if not self._ny:
            return np.zeros((nb, 0))
        vals = self._g(t, list(x), e, p)
        return np.stack([np.broadcast_to(np.asarray(v, dtype=float), (nb,)) for v in vals], -1)

    def initial_state(self, params: Mapping[str, np.ndarray], batch: int) -> dict:
        x = np.repeat(self._x0[:, None], batch, axis=1)
        e = [np.zeros(batch) for _ in self._input_elems()]
        p = self._p(params, batch)
        return {"t": 0.0, "x": x, "y": self._out(0.0, x, e, p, batch)}

    def _input_elems(self) -> list[tuple[str, int]]:
        return [(port.name, k) for port in self.inputs for k in range(port.size)]

    def update(self, state: dict, u: Mapping[str, np.ndarray], t: float,
               params: Mapping[str, np.ndarray]) -> dict:
        x = state["x"]
        nb = x.shape[1]
        e = [np.asarray(u[name], dtype=float).reshape(nb, -1)[:, k]
             for name, k in self._input_elems()]
        p = self._p(params, nb)
        t_end = t + self.period
        if nb == 1 and self._nx:
            x = self._advance_scalar(x, [float(v[0]) for v in e], [float(v[0]) for v in p],
                                     t, t_end)
            if not np.all(np.isfinite(x)):
                raise SimulationError(f"BlockUnit {self.name}: a state became non-finite by "
                                      f"t = {t_end:.6g} s; reduce internal_step")
            return {"t": t_end, "x": x, "y": self._out(t_end, x, e, p, nb)}
        h0 = self.internal_step
        n = 0
        tc = t
        while t_end - tc > 1e-12 * max(1.0, abs(t_end)):
            t_next = min(t + (n + 1) * h0, t_end)
            if t_end - t_next < 1e-12 * max(1.0, abs(t_end)):
                t_next = t_end
            h = t_next - tc
            k1 = self._der(tc, x, e, p, nb)
            k2 = self._der(tc + h / 2, x + h / 2 * k1, e, p, nb)
            k3 = self._der(tc + h / 2, x + h / 2 * k2, e, p, nb)
            k4 = self._der(tc + h, x + h * k3, e, p, nb)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            tc = t_next
            n += 1
        if not np.all(np.isfinite(x)):
            raise SimulationError(f"BlockUnit {self.name}: a state became non-finite by "
                                  f"t = {t_end:.6g} s; reduce internal_step")
        return {"t": t_end, "x": x, "y": self._out(t_end, x, e, p, nb)}

    def _advance_scalar(self, x: np.ndarray, e: list[float], p: list[float], t: float,
                        t_end: float) -> np.ndarray:
        """The same RK4 grid as :meth:`update`, on Python floats (batch of one)."""
        f = self._f1
        xs = [float(v) for v in x[:, 0]]
        h0 = self.internal_step
        tol = 1e-12 * max(1.0, abs(t_end))
        n, tc = 0, t
        while t_end - tc > tol:
            t_next = min(t + (n + 1) * h0, t_end)
            if t_end - t_next < tol:
                t_next = t_end
            h = t_next - tc
            k1 = f(tc, xs, e, p)
            k2 = f(tc + h / 2, [a + h / 2 * b for a, b in zip(xs, k1, strict=True)], e, p)
            k3 = f(tc + h / 2, [a + h / 2 * b for a, b in zip(xs, k2, strict=True)], e, p)
            k4 = f(tc + h, [a + h * b for a, b in zip(xs, k3, strict=True)], e, p)
            xs = [a + h / 6 * (b + 2 * c + 2 * d + g)
                  for a, b, c, d, g in zip(xs, k1, k2, k3, k4, strict=True)]
            tc = t_next
            n += 1
        return np.array(xs, dtype=float)[:, None]

    def output(self, state: dict, params: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        out, k = {}, 0
        for port in self.outputs:
            out[port.name] = state["y"][:, k:k + port.size]
            k += port.size
        return out
