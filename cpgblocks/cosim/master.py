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

* **Jacobi with direct feedthrough** (``ordering="jacobi-feedthrough"``): Jacobi, and then, at
  every new point, the units with direct feedthrough (a ``settle`` method and ``feedthrough``
  true: an :class:`~cpgblocks.cosim.fmu_unit.FmuUnit` whose model structure makes an output
  depend on an input) take their inputs at that point and update their outputs, in ``order``,
  passes repeated until nothing changes. An output that depends directly on an input thus
  reaches its readers within the point, with no delay, as OMSimulator's Jacobi master does;
  only units whose outputs depend on their state delay a connection by one step.

``initial="outputs"`` (default) initialises the units in ``order``, each FMU unit with the
inputs known at ``t = 0`` set in Initialization Mode (the external inputs and the outputs of the
units initialised before it; FMI 2.0 §4.2.4, FMI 3.0 §3.2.2), so what an FMU computes there
(a sample hit at ``t = 0``, initial equations) sees them; it then starts the exchange from the
units' outputs, with the direct-feedthrough units settled on the inputs at ``t = 0`` (so a
gain FMU fed 5 outputs 5 at ``t = 0``); ``initial="zero"`` feeds 0 to every connected input in
the first exchange, as fmpy's SSP simulator does (its connectors start at 0). The record at
``t_0 = 0`` holds the outputs after initialisation, the record at ``t_{k+1}`` those after the
exchange at ``t_k``.

A unit whose state has ``terminated`` set (an FMU that asked to end the simulation,
``terminateSimulation``) ends the run: the result stops at that point, an INFO line says so
and ``meta["terminated"]`` names the unit and the time (None when the run went to ``t_end``).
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

ORDERINGS = ("gauss-seidel", "jacobi", "jacobi-feedthrough")
#: passes over the direct-feedthrough units at one point before an algebraic loop is an error
SETTLE_PASSES = 50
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
        for (dst, _), drv in [*flat.drivers.items(), *flat.value_drivers.items()]:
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
    flat = diagram.flatten()
    _check_units(diagram, flat)
    paths = unit_order(diagram, order)
    ex = _Exchange(flat, paths, _external_inputs(flat, inputs), batch or 1, step)
    try:
        ex.start(_overrides(flat, paths, params), initial)
        stopped = ex.run(int(round(t_end / step)), ordering, initial)
    finally:
        ex.close()
    if stopped is not None:
        log.info("co-simulation ended at t = %.6g s: unit %s asked to terminate the simulation",
                 stopped[1], stopped[0])
    cols = ex.columns(batch)
    return SimResult(np.arange(len(ex.rows)) * step, cols, {},
                     {n: f"{p}.{q}" for n, (p, q) in flat.ext_outputs.items()
                      if f"{p}.{q}" in cols or f"{p}.{q}[0]" in cols},
                     {"dt": step, "method": f"cosim-{ordering}", "batch": batch, "order": paths,
                      "initial": initial, "ext_inputs": list(flat.ext_inputs),
                      "terminated": None if stopped is None else
                      {"unit": stopped[0], "time": stopped[1]},
                      "values": ex.value_records(batch)})


def _check_units(diagram: Diagram, flat) -> None:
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
    for (p, q), drv in flat.value_drivers.items():
        kind = flat.leaves[p].block.input_port(q).type
        if drv[0] == "ext" or not callable(getattr(flat.leaves[p].block, "put_values", None)):
            raise DiagramError(
                f"diagram {diagram.name}: {kind} input {p}.{q} is driven by "
                f"{'external input ' + drv[1] if drv[0] == 'ext' else drv[1]}; the master "
                f"exchanges {kind} values between FMU units only; allowed: an FMU unit's {kind} "
                "output, or start_values for a constant")


def _external_inputs(flat, inputs: Mapping[str, Any] | None) -> dict[str, Callable]:
    inputs = dict(inputs or {})
    for name in inputs:
        if name not in flat.ext_inputs:
            raise SimulationError(f"unknown external input {name!r} (inputs: "
                                  f"{', '.join(flat.ext_inputs) or 'none'})")
    return {name: external_input_function(name, inputs.get(name, port.default))
            for name, port in flat.ext_inputs.items()}


def _overrides(flat, paths: Sequence[str], params: Mapping[str, Any] | None
               ) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {p: {} for p in paths}
    for ref, value in (params or {}).items():
        upath, _, pname = str(ref).rpartition(".")
        if upath not in out:
            raise SimulationError(f"parameter {ref!r}: no unit {upath!r} (units: "
                                  f"{', '.join(paths)})")
        flat.leaves[upath].block.param(pname)  # raises naming the known parameters
        out[upath][pname] = value
    return out


class _Exchange:
    """The data exchange of one run: the units' states, latest outputs (``Y``) and records."""

    def __init__(self, flat, paths: Sequence[str], ext: Mapping[str, Callable], nb: int,
                 step: float):
        self.flat, self.paths, self.ext, self.nb, self.step = flat, list(paths), ext, nb, step
        self.blocks = {p: flat.leaves[p].block for p in self.paths}
        self.every = {p: self._every(p) for p in self.paths}
        self.values: dict[str, dict[str, np.ndarray]] = {}
        self.states: dict[str, Any] = {}
        self.Y: dict[str, dict[str, np.ndarray]] = {}
        self.along: dict[str, Callable | None] = {}
        self.out_ports = [(p, port.name) for p in self.paths for port in self.blocks[p].outputs]
        self.rows: list[list[np.ndarray]] = []
        #: String/Binary values: each unit's connected inputs (port, driver unit, its port),
        #: the outputs read (those that drive one or are exposed), their latest values, records
        self.value_in = {p: [] for p in self.paths}
        for (p, q), drv in flat.value_drivers.items():
            self.value_in[p].append((q, drv[1], drv[2]))
        read = {(u, q) for ins in self.value_in.values() for _, u, q in ins}
        read |= {pq for pq in flat.ext_outputs.values()
                 if self.blocks[pq[0]].output_port(pq[1]).type != "Real"}
        self.value_out = {p: sorted(q for u, q in read if u == p) for p in self.paths}
        self.V: dict[str, dict[str, list]] = {}
        self.value_rows: list[dict[str, list]] = []
        self.ext_rows: list[dict[str, np.ndarray]] = []

    def _every(self, p: str) -> int:
        """Unit ``p`` updates every this many points (its period over the step)."""
        ratio = self.blocks[p].period / self.step
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise SimulationError(
                f"unit {p}: its period {self.blocks[p].period:g} s is not a positive integer "
                f"multiple of the communication step {self.step:g} s; allowed: "
                "step = period / n")
        return int(round(ratio))

    # -- start ----------------------------------------------------------------------------------
    def start(self, overrides: Mapping[str, Mapping[str, Any]], initial: str) -> None:
        """Every unit initialised, in order; under ``initial="outputs"`` a unit that takes them
        (``inputs_at_init``: an FMU unit) gets the inputs known at t = 0 at its initialisation."""
        for p in self.paths:
            leaf, blk = self.flat.leaves[p], self.blocks[p]
            given = {**leaf.values, **overrides[p]}
            self.values[p] = {q.name: q.check(p, given.get(q.name, q.default))
                              for q in blk.params}
            for q, v in self.values[p].items():
                if v.ndim == 1 and v.shape[0] != self.nb:
                    raise SimulationError(f"parameter {p}.{q} has {v.shape[0]} values for a "
                                          f"batch of {self.nb}")
            if initial == "outputs" and getattr(blk, "inputs_at_init", False):
                self.states[p] = blk.initial_state(self.values[p], self.nb,
                                                   inputs=self.known_at_start(p))
            else:
                self.states[p] = blk.initial_state(self.values[p], self.nb)
            self.Y[p] = self._read(p)
            self.V[p] = self._read_values(p)
            self.along[p] = self._along(p)

    def known_at_start(self, p: str) -> dict[str, np.ndarray]:
        """Unit ``p``'s inputs at t = 0 known before its initialisation: the external ones and
        those of units initialised before it (a driver later in the order, which a feedback
        loop has, is not yet known: that input keeps its start value)."""
        u = {}
        for port in self.blocks[p].inputs:
            drv = self.flat.drivers[(p, port.name)]
            if drv[0] == "ext":
                u[port.name] = self.ext_value(drv[1], 0.0)
            elif drv[1] in self.Y:
                u[port.name] = self.Y[drv[1]][drv[2]]
        return u

    def _along(self, p: str) -> Callable | None:
        """For a unit that reads inputs along its step (a model-exchange FMU): the external
        inputs it is given, as functions of time, wherever in the step it asks."""
        blk = self.blocks[p]
        known = {q.name: self.flat.drivers[(p, q.name)][1] for q in blk.inputs
                 if self.flat.drivers[(p, q.name)][0] == "ext"}
        if not (known and getattr(blk, "stage_inputs", None)):
            return None
        return lambda tau: {q: self.ext_value(name, tau) for q, name in known.items()}

    # -- values ---------------------------------------------------------------------------------
    def ext_value(self, name: str, t: float) -> np.ndarray:
        size = self.flat.ext_inputs[name].size
        try:
            v = np.asarray(self.ext[name](t), dtype=float)
            v = np.broadcast_to(v.reshape(-1, size) if v.ndim else v, (self.nb, size))
        except ValueError as exc:
            raise SimulationError(f"external input {name!r} at t = {t:.6g} s: shape "
                                  f"{np.shape(self.ext[name](t))} does not fit batch {self.nb} "
                                  f"× size {size}") from exc
        if not np.all(np.isfinite(v)):
            raise SimulationError(f"external input {name!r} is not finite at t = {t:.6g} s")
        return v

    def ext_at(self, t: float) -> dict[str, np.ndarray]:
        return {name: self.ext_value(name, t) for name in self.flat.ext_inputs}

    def gather(self, p: str, view: Mapping[str, Mapping[str, np.ndarray]], ev: Mapping) -> dict:
        u = {}
        for port in self.blocks[p].inputs:
            drv = self.flat.drivers[(p, port.name)]
            u[port.name] = ev[drv[1]] if drv[0] == "ext" else view[drv[1]][drv[2]]
        return u

    def _read_values(self, p: str) -> dict[str, list]:
        if not self.value_out[p]:
            return {}
        return self.blocks[p].read_values(self.states[p], self.value_out[p])

    def put_values(self, p: str, vview: Mapping[str, Mapping[str, list]], t: float) -> None:
        """Unit ``p``'s connected String/Binary inputs from their drivers in ``vview``."""
        if self.value_in[p]:
            self.blocks[p].put_values(self.states[p], {q: vview[u][r]
                                                       for q, u, r in self.value_in[p]}, t)

    def _read(self, p: str) -> dict[str, np.ndarray]:
        blk = self.blocks[p]
        return _outputs(blk, blk.output(self.states[p], self.values[p]), self.nb, p)

    # -- the exchange ---------------------------------------------------------------------------
    def settle(self, t: float, ev: Mapping) -> None:
        """Direct feedthrough within the point ``t``: the units that declare it (a ``settle``
        method and ``feedthrough`` true) take their inputs at ``t`` and update their outputs,
        in order, passes repeated until nothing changes (an algebraic loop that does not settle
        is an error)."""
        units = [p for p in self.paths if _feedthrough(self.blocks[p])]
        for _ in range(SETTLE_PASSES):
            changed = False
            for p in units:
                self.put_values(p, self.V, t)
                self.states[p] = self.blocks[p].settle(self.states[p], self.gather(p, self.Y, ev),
                                                       t, self.values[p])
                new, values = self._read(p), self._read_values(p)
                changed |= any(not np.array_equal(new[q], self.Y[p][q]) for q in new)
                changed |= values != self.V[p]
                self.Y[p], self.V[p] = new, values
            if not changed:
                return
        raise SimulationError(f"the direct-feedthrough outputs of {', '.join(units)} did not "
                              f"settle in {SETTLE_PASSES} passes at t = {t:.6g} s (an "
                              "algebraic loop); allowed: a loop cut by a unit without direct "
                              "feedthrough, or ordering='gauss-seidel'/'jacobi'")

    def update(self, p: str, view: Mapping, vview: Mapping, ev: Mapping, t: float) -> None:
        blk = self.blocks[p]
        u = self.gather(p, view, ev)
        self.put_values(p, vview, t)
        if self.along[p]:
            self.states[p] = blk.update(self.states[p], u, t, self.values[p], along=self.along[p])
        else:
            self.states[p] = blk.update(self.states[p], u, t, self.values[p])
        self.Y[p] = self._read(p)
        self.V[p] = self._read_values(p)

    def run(self, n_steps: int, ordering: str, initial: str) -> tuple[str, float] | None:
        """The exchange at every point; returns (unit, time) if a unit ended the run early."""
        if initial == "outputs":
            self.settle(0.0, self.ext_at(0.0))
        self.record()
        zero = {p: {k: np.zeros_like(v) for k, v in self.Y[p].items()} for p in self.paths}
        stopped = _terminated(self.paths, self.states)
        for k in range(n_steps if stopped is None else 0):
            t = k * self.step
            ev = self.ext_at(t)
            self.ext_rows.append(ev)
            if k == 0 and initial == "zero":
                view = zero
            elif ordering != "gauss-seidel":
                view = {p: dict(self.Y[p]) for p in self.paths}
            else:
                view = self.Y
            # String/Binary values have no zero: the first exchange starts from the outputs
            vview = self.V if ordering == "gauss-seidel" else {p: dict(self.V[p])
                                                               for p in self.paths}
            for p in self.paths:
                if not k % self.every[p]:
                    self.update(p, view, vview, ev, t)
            stopped = _terminated(self.paths, self.states)
            if ordering == "jacobi-feedthrough" and stopped is None:
                self.settle(t + self.step, self.ext_at(t + self.step))
            self.record()
            if stopped is not None:
                break
        self.ext_rows.append(self.ext_at((len(self.rows) - 1) * self.step))
        return stopped

    def record(self) -> None:
        self.rows.append([self.Y[p][q] for p, q in self.out_ports])
        self.value_rows.append({f"{p}.{q}": self.V[p][q] for p in self.paths
                                for q in self.value_out[p]})

    def value_records(self, batch: int | None) -> dict[str, list]:
        """``"unit.port"`` and exposed name -> the String/Binary output at every point (a
        scalar port's value, else its list; with ``batch``, one such per member)."""
        def one(vals: list) -> Any:
            return vals[0] if len(vals) == 1 else list(vals)

        out = {key: [one(r[key][0]) if batch is None else [one(v) for v in r[key]]
                     for r in self.value_rows] for key in (self.value_rows[0] if self.value_rows
                                                           else {})}
        for name, (p, q) in self.flat.ext_outputs.items():
            if f"{p}.{q}" in out:
                out[name] = out[f"{p}.{q}"]
        return out

    def close(self) -> None:
        for st in self.states.values():
            close = getattr(st, "close", None)
            if callable(close):
                close()

    def columns(self, batch: int | None) -> dict[str, np.ndarray]:
        """The recorded unit outputs and external inputs, one column per scalar."""
        cols: dict[str, np.ndarray] = {}
        for j, (p, q) in enumerate(self.out_ports):
            port = self.blocks[p].output_port(q)
            data = np.stack([r[j] for r in self.rows])  # (T, B, size)
            for i in range(port.size):
                name = f"{p}.{q}" if port.size == 1 else f"{p}.{q}[{i}]"
                cols[name] = data[:, 0, i] if batch is None else data[:, :, i]
        for name, port in self.flat.ext_inputs.items():
            data = np.stack([r[name] for r in self.ext_rows])
            for i in range(port.size):
                cname = name if port.size == 1 else f"{name}[{i}]"
                cols[cname] = data[:, 0, i] if batch is None else data[:, :, i]
        return cols


def _feedthrough(block: SampledBlock) -> bool:
    return bool(getattr(block, "feedthrough", False)) and callable(getattr(block, "settle", None))


def _terminated(paths: Sequence[str], states: Mapping[str, Any]) -> tuple[str, float] | None:
    """(unit, time) of the first unit whose state says it asked to end the simulation."""
    asked = [(p, t) for p in paths if (t := getattr(states[p], "terminated", None)) is not None]
    return min(asked, key=lambda a: a[1]) if asked else None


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
