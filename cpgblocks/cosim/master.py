"""A fixed-step co-simulation master for a diagram of units, Gauss–Seidel or Jacobi.

A *unit* is any :class:`~cpgblocks.core.declaration.SampledBlock`: an
:class:`~cpgblocks.cosim.fmu_unit.FmuUnit` (an FMU), or a hand-written sampled block such as
:class:`~cpgblocks.blocks.conditioning.SampleHold` or a robot backend. The units are connected
with an ordinary :class:`~cpgblocks.core.diagram.Diagram` (``add``/``connect``/``expose_*``);
symbolic blocks must first become units: FMUs (:func:`cpgblocks.cosim.per_block.fmu_system`)
or Python :class:`~cpgblocks.cosim.block_unit.BlockUnit` s
(:func:`cpgblocks.cosim.per_block.python_system`).

The master exchanges data at the communication points ``t_k = k·step``. A unit of period
``m·step`` is updated (an FMU: ``doStep(t_k, m·step)``) at every ``m``-th point.

* **Gauss–Seidel** (default, ``ordering="gauss-seidel"``): the units are updated one after the
  other in ``order``; a unit reads the outputs its drivers have *already* produced at this
  point, so a driver updated earlier passes on its new values (at ``t_k + step`` for an FMU)
  and a driver updated later its old ones (at ``t_k``). With the default topological order,
  a feed-forward chain has no delay at all; only a feedback loop is cut, once, where the order
  breaks the cycle. This is also how the project's scheduler hosts sampled units (it updates them
  in diagram order).
* **Jacobi** (``ordering="jacobi"``): every unit reads the outputs of ``t_k`` (a snapshot taken
  before any update), so all units could step in parallel and the order does not matter; every
  connection delays its signal by one communication step. This is what fmpy's SSP simulator
  does.

Why a separate master rather than the scheduler: the scheduler fixes Gauss–Seidel in diagram
order and integrates a fused continuous system between hits; a Jacobi exchange (one snapshot per
point) and records taken at the communication points do not fit its loop. The master has no
continuous part: every unit integrates itself between points.

``initial="outputs"`` (default) starts the exchange from the units' outputs after their
initialisation; ``initial="zero"`` feeds 0 to every connected input in the first exchange, as
fmpy's SSP simulator does (its connectors start at 0). The record at ``t_0 = 0`` holds the
outputs after initialisation, the record at ``t_{k+1}`` those after the exchange at ``t_k``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from cpgblocks.core.declaration import SampledBlock
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import DiagramError, SimulationError, check_choice
from cpgblocks.core.results import SimResult

log = logging.getLogger(__name__)

ORDERINGS = ("gauss-seidel", "jacobi")
INITIAL = ("outputs", "zero")


def unit_order(diagram: Diagram, order: str | Sequence[str] = "topological") -> list[str]:
    """The update order of the units of ``diagram``: ``"topological"`` (drivers before the
    units they drive; a cycle is cut at the first of its units in diagram order),
    ``"diagram"`` (the order the units were added) or an explicit list of unit paths."""
    flat = diagram.flatten()
    paths = list(flat.leaves)
    if isinstance(order, str):
        if order == "diagram":
            return paths
        if order != "topological":
            raise SimulationError(f"order {order!r} is not 'topological', 'diagram' or a list of "
                                  f"unit paths")
        deps: dict[str, set[str]] = {p: set() for p in paths}
        for (dst, _), drv in flat.drivers.items():
            if drv[0] == "leaf" and drv[1] != dst:
                deps[dst].add(drv[1])
        done: list[str] = []
        remaining = list(paths)
        while remaining:
            ready = next((p for p in remaining if deps[p] <= set(done)), remaining[0])
            done.append(ready)
            remaining.remove(ready)
        return done
    given = list(order)
    if sorted(given) != sorted(paths):
        missing = sorted(set(paths) - set(given))
        extra = sorted(set(given) - set(paths))
        raise SimulationError(f"order must list every unit once; missing {missing}, unknown "
                              f"{extra}")
    return given


def external_input_function(name: str, value: Any) -> Callable[[float], np.ndarray]:
    """``value`` (a constant, a callable of t, or a (times, values) table) as a function of t;
    a clear :class:`SimulationError` naming input ``name`` when it is missing or malformed."""
    if value is None:
        raise SimulationError(f"external input {name!r} is not given; pass inputs={{{name!r}: …}}")
    if callable(value):
        return lambda t: np.asarray(value(t), dtype=float)
    if isinstance(value, tuple) and len(value) == 2:
        tt, vv = (np.asarray(a, dtype=float) for a in value)
        if tt.ndim != 1 or tt.shape[0] != vv.shape[0] or tt.shape[0] < 2 or np.any(
                np.diff(tt) <= 0):
            raise SimulationError(f"external input {name!r}: (times, values) need strictly "
                                  f"increasing times and matching lengths ≥ 2")
        flat = vv.reshape(len(tt), -1)
        return lambda t: np.array([np.interp(t, tt, flat[:, c]) for c in range(flat.shape[1])])
    arr = np.asarray(value, dtype=float)
    return lambda t: arr


def cosimulate(
    diagram: Diagram,
    t_end: float,
    step: float,
    *,
    ordering: str = "gauss-seidel",
    order: str | Sequence[str] = "topological",
    inputs: Mapping[str, Any] | None = None,
    initial: str = "outputs",
    params: Mapping[str, Any] | None = None,
    batch: int | None = None,
) -> SimResult:
    """Co-simulate the units of ``diagram`` from 0 to ``t_end`` with communication step ``step``.

    ``inputs`` maps each exposed input to a constant, a callable of time or ``(times, values)``
    (linear in between), sampled at the communication points; a model-exchange FMU unit reads
    the ones it is given at every stage of its RK4 step. Returns a :class:`SimResult` on the
    communication grid with every unit output (``"unit.port"``), the exposed outputs as aliases
    and the external inputs. ``params`` overrides parameters (``"unit.param"``; a 1-D array
    gives one value per batch member); ``batch`` runs that many copies (one FMU instance each).
    """
    check_choice("ordering", ordering, ORDERINGS, SimulationError)
    check_choice("initial", initial, INITIAL, SimulationError)
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise SimulationError(f"communication step {step!r} must be a positive number of s")
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end >= step):
        raise SimulationError(f"t_end = {t_end!r} must be a finite time ≥ step = {step}")
    if batch is not None and not (isinstance(batch, int) and batch >= 1):
        raise SimulationError(f"batch = {batch!r} must be a positive integer")
    nb = batch or 1
    flat = diagram.flatten()
    symbolic = [p for p, leaf in flat.leaves.items() if not isinstance(leaf.block, SampledBlock)]
    if symbolic:
        raise DiagramError(
            f"diagram {diagram.name}: {', '.join(symbolic[:5])}{' …' if len(symbolic) > 5 else ''}"
            " are not co-simulation units (sampled blocks, FMUs, BlockUnits); make them units "
            "(cpgblocks.cosim.per_block.fmu_system or python_system) or simulate the diagram "
            "with the scheduler")
    missing = [f"{p}.{port.name}" for p, leaf in flat.leaves.items()
               for port in leaf.block.inputs if (p, port.name) not in flat.drivers]
    if missing:
        raise DiagramError(f"diagram {diagram.name}: unconnected input(s) {', '.join(missing)}")
    n_steps = int(round(t_end / step))
    paths = unit_order(diagram, order)

    # Periods: integer multiples of the communication step.
    every = {}
    for p in paths:
        blk = flat.leaves[p].block
        ratio = blk.period / step
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise SimulationError(
                f"unit {p}: its period {blk.period:g} s is not a positive integer multiple of "
                f"the communication step {step:g} s; allowed: step = period / n")
        every[p] = int(round(ratio))

    # External inputs.
    inputs = dict(inputs or {})
    for name in inputs:
        if name not in flat.ext_inputs:
            raise SimulationError(f"unknown external input {name!r} (inputs: "
                                  f"{', '.join(flat.ext_inputs) or 'none'})")
    ext = {name: external_input_function(name, inputs.get(name)) for name in flat.ext_inputs}

    # Parameters and initial states.
    overrides: dict[str, dict[str, Any]] = {p: {} for p in paths}
    for ref, value in (params or {}).items():
        upath, _, pname = str(ref).rpartition(".")
        if upath not in overrides:
            raise SimulationError(f"parameter {ref!r}: no unit {upath!r} (units: "
                                  f"{', '.join(paths)})")
        flat.leaves[upath].block.param(pname)  # raises naming the known parameters
        overrides[upath][pname] = value
    values: dict[str, dict[str, np.ndarray]] = {}
    states: dict[str, Any] = {}
    Y: dict[str, dict[str, np.ndarray]] = {}
    try:
        for p in paths:
            leaf = flat.leaves[p]
            given = {**leaf.values, **overrides[p]}
            values[p] = {q.name: q.check(p, given.get(q.name, q.default))
                         for q in leaf.block.params}
            for q, v in values[p].items():
                if v.ndim == 1 and v.shape[0] != nb:
                    raise SimulationError(f"parameter {p}.{q} has {v.shape[0]} values for a "
                                          f"batch of {nb}")
            states[p] = leaf.block.initial_state(values[p], nb)
            Y[p] = _outputs(leaf.block, leaf.block.output(states[p], values[p]), nb, p)

        def ext_value(name: str, t: float) -> np.ndarray:
            size = flat.ext_inputs[name].size
            try:
                v = np.asarray(ext[name](t), dtype=float)
                v = np.broadcast_to(v.reshape(-1, size) if v.ndim else v, (nb, size))
            except ValueError as exc:
                raise SimulationError(f"external input {name!r} at t = {t:.6g} s: shape "
                                      f"{np.shape(ext[name](t))} does not fit batch {nb} × size "
                                      f"{size}") from exc
            if not np.all(np.isfinite(v)):
                raise SimulationError(f"external input {name!r} is not finite at t = {t:.6g} s")
            return v

        def gather(p: str, view: Mapping[str, Mapping[str, np.ndarray]], ev: Mapping) -> dict:
            u = {}
            for port in flat.leaves[p].block.inputs:
                drv = flat.drivers[(p, port.name)]
                u[port.name] = ev[drv[1]] if drv[0] == "ext" else view[drv[1]][drv[2]]
            return u

        # Units that read inputs along their step (model-exchange FMUs): the external inputs
        # they are given as functions of time, wherever in the step they ask.
        along: dict[str, Callable | None] = {}
        for p in paths:
            blk = flat.leaves[p].block
            known = {q.name: flat.drivers[(p, q.name)][1] for q in blk.inputs
                     if flat.drivers[(p, q.name)][0] == "ext"}
            along[p] = None
            if known and getattr(blk, "stage_inputs", None):
                def at(tau, known=known):
                    return {q: ext_value(name, tau) for q, name in known.items()}
                along[p] = at

        out_ports = [(p, port.name) for p in paths for port in flat.leaves[p].block.outputs]
        rows: list[list[np.ndarray]] = [[Y[p][q] for p, q in out_ports]]
        ext_rows: list[dict[str, np.ndarray]] = []
        zero = {p: {k: np.zeros_like(v) for k, v in Y[p].items()} for p in paths}
        for k in range(n_steps):
            t = k * step
            ev = {name: ext_value(name, t) for name in flat.ext_inputs}
            ext_rows.append(ev)
            if k == 0 and initial == "zero":
                view = zero
            elif ordering == "jacobi":
                view = {p: dict(Y[p]) for p in paths}
            else:
                view = Y
            for p in paths:
                if k % every[p]:
                    continue
                blk = flat.leaves[p].block
                u = gather(p, view, ev)
                if along[p]:
                    states[p] = blk.update(states[p], u, t, values[p], along=along[p])
                else:
                    states[p] = blk.update(states[p], u, t, values[p])
                Y[p] = _outputs(blk, blk.output(states[p], values[p]), nb, p)
            rows.append([Y[p][q] for p, q in out_ports])
        ext_rows.append({name: ext_value(name, n_steps * step) for name in flat.ext_inputs})
    finally:
        for st in states.values():
            close = getattr(st, "close", None)
            if callable(close):
                close()

    time = np.arange(n_steps + 1) * step
    cols: dict[str, np.ndarray] = {}
    for j, (p, q) in enumerate(out_ports):
        port = flat.leaves[p].block.output_port(q)
        data = np.stack([r[j] for r in rows])  # (T, B, size)
        for i in range(port.size):
            name = f"{p}.{q}" if port.size == 1 else f"{p}.{q}[{i}]"
            cols[name] = data[:, 0, i] if batch is None else data[:, :, i]
    for name, port in flat.ext_inputs.items():
        data = np.stack([r[name] for r in ext_rows])
        for i in range(port.size):
            cname = name if port.size == 1 else f"{name}[{i}]"
            cols[cname] = data[:, 0, i] if batch is None else data[:, :, i]
    aliases = {n: f"{p}.{q}" for n, (p, q) in flat.ext_outputs.items()}
    return SimResult(time, cols, {}, aliases,
                     {"dt": step, "method": f"cosim-{ordering}", "batch": batch, "order": paths,
                      "initial": initial, "ext_inputs": list(flat.ext_inputs)})


def _outputs(block: SampledBlock, out: Mapping[str, Any], nb: int, path: str
             ) -> dict[str, np.ndarray]:
    res = {}
    for port in block.outputs:
        if port.name not in out:
            raise SimulationError(f"unit {path}: output() returned no value for port "
                                  f"{port.name!r}")
        v = np.array(out[port.name], dtype=float).reshape(nb, -1)
        if v.shape[1] != port.size:
            raise SimulationError(f"unit {path}: output {port.name} has {v.shape[1]} elements, "
                                  f"declared size {port.size}")
        res[port.name] = v
    return res
