"""The fixed-step, multi-rate scheduler of the Python back end.

The fused continuous system advances with RK4 (default), Heun or Euler on the base step ``dt``.
Sampled blocks (and opaque co-simulation units, which are sampled blocks) update at their own
period, an integer multiple of ``dt``, and hold their outputs in between. At a sample hit the
blocks that hit are updated in diagram order, each seeing the signals evaluated after the
previous one updated.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cpgblocks.core.compile import CompiledDiagram
from cpgblocks.core.errors import SimulationError
from cpgblocks.core.results import SimResult
from cpgblocks.core.run import RunSetup, held_dependencies, prepare_run, remedy, value_places
from cpgblocks.python_backend.codegen import generate

#: Steps per call of the generated loop between progress updates and finiteness checks.
SEGMENT = 20_000
#: Default progress bar from this many steps (on a terminal).
PROGRESS_FROM = 200_000


def simulate_python(compiled: CompiledDiagram, t_end: float, dt: float,
                    **run_options: Any) -> SimResult:
    """Simulate ``compiled`` from 0 to ``t_end`` with base step ``dt``, in generated Python.

    ``run_options`` as :func:`cpgblocks.simulation.simulate` (``inputs``, ``params``, ``x0``,
    ``method``, ``batch``, ``record``, ``record_every``, ``progress``).
    """
    # Two extra half steps past t_end let the last sample come from the generated loop.
    setup = prepare_run(compiled, t_end, dt, half_steps_past_end=2, **run_options)
    return _PythonRun(setup).run()


def compiled_code(compiled: CompiledDiagram, method: str, flavour: str, rec_syms: tuple) -> dict:
    """Generated functions for ``method``/``flavour``/recording, cached on ``compiled``."""
    cache = compiled.__dict__.setdefault("_code_cache", {})
    key = (method, flavour, rec_syms)
    if key not in cache:
        cache[key] = generate(compiled.system, method, flavour, rec_syms)
    return cache[key]


@dataclass
class _LoopState:
    """What the generated ``advance`` reads and writes: state, parameter, input and held
    values (floats, or one array per batch member in the numpy flavour), recorded rows and
    guard counts."""

    states: list[Any]
    params: list[Any]
    inputs: list[Any]
    held: list[Any]
    rows: list = field(default_factory=list)
    guards: list[int] = field(default_factory=list)


class _PythonRun:
    def __init__(self, setup: RunSetup):
        self.setup = setup
        system = setup.system
        self.flavour = "scalar" if setup.batch is None else "numpy"
        if self.flavour == "scalar":  # Python floats are much faster than numpy scalars here
            params = [float(p) for p in setup.param_values]
            states = [float(x) for x in setup.start_values]
            inputs = [e.tolist() for e in setup.input_columns]
        else:
            shape = (setup.batch,)
            params = [np.broadcast_to(np.asarray(p, float), shape).copy() if np.ndim(p)
                      else float(p) for p in setup.param_values]
            states = [np.broadcast_to(np.asarray(x, float), shape).copy()
                      for x in setup.start_values]
            inputs = setup.input_columns
        self.loop = _LoopState(states, params, inputs, [0.0] * len(system.held),
                               guards=setup.guard_counters())
        sym_of = {s.name: s.symbol.name
                  for s in system.states + system.signals + system.inputs + system.held}
        code = compiled_code(setup.compiled, setup.method, self.flavour,
                             tuple(sym_of[n] for n in setup.recorded))
        self.advance, self.evaluate = code["advance"], code["evaluate"]  # evaluate: lazy
        self.held_index = {s.symbol: i for i, s in enumerate(system.held)}
        self.where = value_places(system)
        self.sampled = setup.sampled_updates(lambda: self.values_at(0), self.store_held)
        self.depends = held_dependencies(system)

    def store_held(self, unit) -> None:
        for sym, col in unit.held_columns():
            self.loop.held[self.held_index[sym]] = (float(col[0]) if self.flavour == "scalar"
                                                    else col.copy())

    def values_at(self, k: int):
        """``value_of(symbol)``: a value at step ``k``, the signals evaluated now (from the
        states and held values as they are)."""
        loop = self.loop
        inputs = [e[2 * k] for e in loop.inputs]
        values = {"states": loop.states, "held": loop.held, "inputs": inputs,
                  "signals": self.evaluate(loop.states, loop.params, inputs, loop.held,
                                           k * self.setup.dt)}

        def value_of(sym):
            kind, i = self.where[sym]
            return values[kind][i]
        return value_of

    def update_hits(self, k: int) -> None:
        """The sampled blocks that hit at step ``k``, in diagram order."""
        t = k * self.setup.dt
        value_of = None
        changed: set = set()
        for unit, depends in zip(self.sampled, self.depends, strict=True):
            if not unit.hits(k):
                continue
            if value_of is None or depends & changed:
                value_of, changed = self.values_at(k), set()
            unit.update(value_of, t, self.setup.members)
            self.store_held(unit)
            changed |= {sym for syms in unit.info.outputs.values() for sym in syms}

    def run(self) -> SimResult:
        setup, loop = self.setup, self.loop
        n_steps, dt, every = setup.n_steps, setup.dt, setup.record_every
        k = 0
        try:
            with setup.progress_bar(setup.shows_progress(n_steps, PROGRESS_FROM)) as bar:
                while k < n_steps:
                    self.update_hits(k)
                    nxt = min([n_steps, k + SEGMENT] + [u.next_hit(k) for u in self.sampled])
                    loop.states = self.advance(loop.states, loop.params, loop.inputs, loop.held,
                                               k, nxt, dt, loop.rows, loop.guards, every)
                    bar.update(nxt - k)
                    k = nxt
                    self.check_finite(k * dt)
                self.update_hits(n_steps)
                if n_steps % every == 0:  # record t_end: one step whose state is discarded
                    self.advance(loop.states, loop.params, loop.inputs, loop.held, n_steps,
                                 n_steps + 1, dt, loop.rows, [0] * len(loop.guards), every)
        except KeyboardInterrupt as exc:  # what was recorded so far goes with the interrupt
            exc.partial = self.partial()
            raise
        except OverflowError:  # math.exp & co. on floats: a state grew without bound
            sizes = [float(np.max(np.abs(x))) for x in loop.states]
            name = setup.system.states[int(np.argmax(sizes))].name if sizes else "?"
            partial = self.partial()
            last = float(partial.time[-1]) if len(partial.time) else k * dt
            err = SimulationError(
                f"the run overflowed after t = {last:.6g} s (largest state: {name}); the "
                f"simulation diverges with {setup.method} at dt = {dt} s: "
                f"{remedy(setup.method, dt)} (the error's .partial holds the run so far)")
            err.partial = partial
            raise err from None
        time, columns = self.columns()
        return setup.result(time, columns, loop.guards, dt=dt,
                            method=setup.method, batch=setup.batch)

    def partial(self) -> SimResult:
        """What was recorded so far."""
        time, columns = self.columns()
        return self.setup.partial_result(time, columns, self.loop.guards)

    def check_finite(self, t: float) -> None:
        states = self.loop.states
        total = sum(states) if self.flavour == "scalar" else np.sum(states)
        if math.isfinite(total):  # fast path: one sum per segment (an overflow falls through)
            return
        for i, x in enumerate(states):
            if not np.all(np.isfinite(x)):
                time, columns = self.columns()
                partial = self.setup.partial_result(
                    time, columns, self.loop.guards)
                raise self.setup.non_finite(self.setup.system.states[i].name, t, partial)

    def columns(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The recorded time and columns."""
        rows, names = self.loop.rows, self.setup.recorded
        if not rows:
            return np.zeros(0), {n: np.zeros(0) for n in names}
        if self.flavour == "scalar":
            arr = np.array(rows, dtype=float)
            return arr[:, 0], {n: arr[:, i + 1] for i, n in enumerate(names)}
        shape = (self.setup.members,)
        time = np.array([r[0] for r in rows], dtype=float)
        return time, {n: np.stack([np.broadcast_to(r[i + 1], shape) for r in rows]).astype(float)
                      for i, n in enumerate(names)}
