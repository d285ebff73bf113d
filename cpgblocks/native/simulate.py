"""Native fixed-step simulation: the same contract and results as the Python scheduler.

:func:`simulate_native` runs the generated C loop (:mod:`cpgblocks.native.codegen`) for one
simulation or a batch of parameter sets, with external inputs on the half-step grid, and returns
the same :class:`~cpgblocks.core.results.SimResult` as the Python back end
(:func:`cpgblocks.python_backend.simulate_python`)
(names, guard counts, record selection, decimation). Declared sampled blocks
(:class:`~cpgblocks.core.discrete.DiscreteBlock`) run in C; with a hand-written one, the C loop
runs between sample hits and the blocks update from Python, as in the scheduler.
"""

from __future__ import annotations

import ctypes
import logging
from dataclasses import dataclass
from typing import Any

import numpy as np

from cpgblocks.core.compile import CompiledDiagram
from cpgblocks.core.errors import CpgBlocksError, SimulationError
from cpgblocks.core.results import SimResult
from cpgblocks.core.run import RunSetup, batch_size, check_method, prepare_run, value_places
from cpgblocks.lowering.discrete_c import not_declared
from cpgblocks.native.build import compiler, keep_source, kept_source, library_key, loaded_library
from cpgblocks.native.codegen import METHOD_CODE, generate_c, source_key

log = logging.getLogger(__name__)

SAMPLED_MODES = ("auto", "c", "python")
#: Default progress bar from this many member-steps (on a terminal).
PROGRESS_FROM = 2_000_000


@dataclass
class NativeModel:
    """A loaded native library for one fused system."""

    lib: ctypes.CDLL
    in_c: bool  # the sampled blocks run in C
    mem_size: int
    path: str


def native_model(compiled: CompiledDiagram, sampled: str = "auto",
                 batch: bool = True) -> NativeModel:
    """Generate, build (or find in the cache) and load the library of ``compiled``.

    ``sampled``: ``"c"`` runs sampled blocks in C (from their declarations), ``"python"`` from
    Python between hits, ``"auto"`` in C when every sampled block is declared. ``batch``: the
    library with the batch kernels (two members in lockstep, SIMD lanes); without, the library
    of single runs, quicker to compile (a batch library serves single runs too, with
    the same results to the bit). Raises :class:`SimulationError` if there is no C compiler or
    the build fails.
    """
    if sampled not in SAMPLED_MODES:
        raise SimulationError(f"sampled = {sampled!r} is not one of {', '.join(SAMPLED_MODES)}")
    missing = not_declared(compiled.system)
    if sampled == "c" and missing:
        raise SimulationError(f"native: sampled block(s) {', '.join(missing)} are hand-written "
                              "Python, not declared (DiscreteBlock); use sampled='python'")
    in_c = sampled == "c" or (sampled == "auto" and not missing)
    cache = compiled.__dict__.setdefault("_native_cache", {})
    for key in [(in_c, True)] + ([] if batch else [(in_c, False)]):
        if key in cache and not isinstance(cache[key], Exception):
            return cache[key]
    key = (in_c, batch)
    if isinstance(cache.get(key), Exception):  # a failed build is not retried per call
        raise cache[key]
    try:
        model = _build_model(compiled, in_c, batch)
    except SimulationError as exc:
        if "no C compiler" not in str(exc):  # a compiler may appear later; a bad build won't
            cache[key] = exc
        raise
    cache[key] = model
    return model


def _build_model(compiled: CompiledDiagram, in_c: bool, batch: bool) -> NativeModel:
    cc = compiler()
    source = source_key(compiled.system, in_c)
    text = kept_source(source)
    if text is None:  # generated here, not by a callback from the build (docs/architecture.md)
        text = generate_c(compiled.system, in_c=in_c).text
        keep_source(source, text)
    key = library_key(text, cc, single=not batch)
    lib, path = loaded_library(text, key, cc, single=not batch)
    model = NativeModel(lib, in_c and bool(compiled.system.sampled), int(lib.cpg_mem_size()),
                        str(path))
    sizes = (ctypes.c_int * 8)()
    lib.cpg_sizes(ctypes.cast(sizes, ctypes.c_void_p))
    s = compiled.system
    expect = [len(s.states), len(s.params), len(s.inputs), len(s.held), len(s.signals),
              len(s.guards), len(s.sampled)]
    if list(sizes)[:7] != expect:  # pragma: no cover - the key check keeps foreign ones out
        raise SimulationError(f"native: library {path} does not match the diagram; delete "
                              f"{path.parent} to rebuild it")
    return model


def simulate_native(compiled: CompiledDiagram, t_end: float, dt: float, *,
                    backend: str = "native", sampled: str = "auto",
                    **run_options: Any) -> SimResult:
    """Simulate natively; :class:`SimulationError` when the native path cannot run.

    ``run_options`` as :func:`cpgblocks.simulation.simulate`; ``backend`` is ``"native"``
    (the choice with a fallback, ``"auto"``, is :func:`cpgblocks.simulation.simulate`'s).
    ``sampled`` as :func:`native_model`.
    """
    if backend != "native":
        raise SimulationError(f"simulate_native runs backend 'native', not {backend!r}; "
                              "cpgblocks.simulation.simulate chooses between back ends")
    check_method(run_options.get("method", "rk4"))  # before any code generation
    try:
        model = native_model(compiled, sampled, batch=is_batch(run_options))
    except SimulationError:
        raise
    except CpgBlocksError as exc:  # e.g. an expression the C printer cannot print
        raise SimulationError(f"native: {exc}") from exc
    return run_native(model, compiled, t_end, dt, **run_options)


def is_batch(run_options: dict[str, Any]) -> bool:
    """Whether a run with ``run_options`` (as :func:`cpgblocks.simulation.simulate`) has more
    than one member: it then runs on the batch kernels."""
    try:
        members = batch_size(run_options.get("params"), run_options.get("x0"),
                             run_options.get("batch"))
    except SimulationError:  # prepare_run reports it
        return False
    return (members or 1) > 1


def run_native(model: NativeModel, compiled: CompiledDiagram, t_end: float, dt: float,
               **run_options: Any) -> SimResult:
    """Run the loaded ``model`` of ``compiled`` (``run_options`` as
    :func:`cpgblocks.simulation.simulate`)."""
    return _NativeRun(model, prepare_run(compiled, t_end, dt, **run_options)).run()


def _rows(n_steps: int, record_every: int) -> int:
    """Recorded rows: every ``record_every``-th step before the end, and the end if it falls
    on the grid."""
    return (n_steps - 1) // record_every + 1 + (1 if n_steps % record_every == 0 else 0)


@dataclass
class _InputArrays:
    """The half-step input grid as the C loop reads it: every element's values in one array,
    with its offset, its stride per half step and whether it has a batch axis."""

    values: np.ndarray
    offsets: np.ndarray
    strides: np.ndarray
    batched: np.ndarray

    @classmethod
    def of(cls, columns: list[np.ndarray]) -> _InputArrays:
        """Pack ``columns``; a column given twice (the same array) is stored once."""
        offsets, strides, batched, chunks, off = [], [], [], [], 0
        stored: dict[int, int] = {}
        for e in columns:
            strides.append(e.shape[1] if e.ndim == 2 else 1)
            batched.append(1 if e.ndim == 2 else 0)
            if id(e) in stored:
                offsets.append(stored[id(e)])
                continue
            stored[id(e)] = off
            offsets.append(off)
            off += e.size
            chunks.append(e.reshape(-1))
        if len(chunks) == 1:  # one input: read in place (a copy costs its fresh pages)
            values = np.ascontiguousarray(chunks[0], dtype=float)
        else:
            values = np.concatenate(chunks) if chunks else np.zeros(1)
        return cls(values, *(np.array(v or [0], dtype=np.int_)
                             for v in (offsets, strides, batched)))

    def at(self, j: int, k: int, members: int) -> np.ndarray:
        """Element ``j`` at step ``k`` (its batch members, or its one value)."""
        start = self.offsets[j] + 2 * k * self.strides[j]
        return self.values[start: start + (members if self.batched[j] else 1)]


def _member_rows(values: list[Any], members: int) -> np.ndarray:
    """``values`` (a number, or one per member) as columns of a (members, len) array: the
    numbers in one row assignment, the per-member arrays one column each."""
    out = np.empty((members, max(len(values), 1)))
    single = [j for j, v in enumerate(values) if np.ndim(v) == 0]
    if single:
        out[:, single] = np.array([values[j] for j in single], dtype=float)
    for j, v in enumerate(values):
        if np.ndim(v) != 0:
            out[:, j] = np.broadcast_to(np.asarray(v, float), (members,))
    return out


class _NativeRun:
    """The arrays of one run and the calls into the library that step them."""

    def __init__(self, model: NativeModel, setup: RunSetup):
        self.model, self.setup = model, setup
        system, nb = setup.system, setup.members
        self.params = _member_rows(setup.param_values, nb)
        self.states = _member_rows(setup.start_values, nb)
        self.inputs = _InputArrays.of(setup.input_columns)
        # The C record() layout of one point: states, signals, external inputs, held values.
        layout = [s.name for s in system.states + system.signals + system.inputs + system.held]
        position = {name: i for i, name in enumerate(layout)}  # a signal over its state
        self.record_index = np.array([position[n] for n in setup.recorded] or [0],
                                     dtype=np.intc)
        self.n_rows = _rows(setup.n_steps, setup.record_every)
        self.recorded = np.zeros((max(len(setup.recorded), 1), self.n_rows, nb))
        self.held = np.zeros((nb, max(len(system.held), 1)))
        self.memory = np.zeros(max(model.mem_size, 8) * nb, dtype=np.uint8)
        self.guards = np.array(setup.guard_counters() or [0], dtype=np.int64)
        self.failed_at = np.zeros(nb, dtype=np.int_)  # step + 1 where a member became non-finite
        self.periods = np.array([int(round(s.block.period / setup.dt)) for s in system.sampled]
                                or [1], dtype=np.int_)
        self.sampled = []  # sampled blocks updated from Python (hand-written ones)
        self.signals = None
        if model.in_c:
            model.lib.cpg_init(nb, self.params.ctypes.data, self.held.ctypes.data,
                               self.memory.ctypes.data)
        else:
            self.held_index = {s.symbol: i for i, s in enumerate(system.held)}
            self.signals = np.zeros((nb, max(len(system.signals), 1)))
            self.where = value_places(system)
            self.sampled = setup.sampled_updates(lambda: self.values_at(0), self.store_held)

    def store_held(self, unit) -> None:
        for sym, col in unit.held_columns():
            self.held[:, self.held_index[sym]] = col

    def step(self, k0: int, k1: int, n_total: int) -> int:
        """Steps ``k0``..``k1 - 1`` of every member in C (at ``k1 == n_total`` also the final
        hits and row; ``n_total = -1``: never); the number of members that failed."""
        s, inp = self.setup, self.inputs
        return self.model.lib.cpg_run(
            METHOD_CODE[s.method], s.members, k0, k1, n_total, float(s.dt),
            self.states.ctypes.data, self.params.ctypes.data, self.held.ctypes.data,
            self.memory.ctypes.data, inp.values.ctypes.data, inp.offsets.ctypes.data,
            inp.strides.ctypes.data, inp.batched.ctypes.data,
            self.periods.ctypes.data if self.model.in_c else None,
            self.recorded.ctypes.data, self.n_rows, len(s.recorded),
            self.record_index.ctypes.data, s.record_every, self.guards.ctypes.data,
            self.failed_at.ctypes.data)

    def values_at(self, k: int):
        """``value_of(symbol)``: a value at step ``k``, the signals evaluated now in C (from
        the states and held values as they are)."""
        s, inp, nb = self.setup, self.inputs, self.setup.members
        self.model.lib.cpg_evaluate(
            nb, k, float(s.dt), self.states.ctypes.data, self.params.ctypes.data,
            self.held.ctypes.data, inp.values.ctypes.data, inp.offsets.ctypes.data,
            inp.strides.ctypes.data, inp.batched.ctypes.data, self.signals.ctypes.data)
        arrays = {"states": self.states, "signals": self.signals, "held": self.held}

        def value_of(sym):
            kind, i = self.where[sym]
            return inp.at(i, k, nb) if kind == "inputs" else arrays[kind][:, i]
        return value_of

    def update_hits(self, k: int) -> None:
        """The sampled blocks (run from Python) that hit at step ``k``, in diagram order."""
        for unit in self.sampled:
            if not unit.hits(k):
                continue
            # Always evaluating is exact: evaluation is pure (the Python back end skips
            # unchanged ones).
            unit.update(self.values_at(k), k * self.setup.dt, self.setup.members)
            self.store_held(unit)

    def run(self) -> SimResult:
        setup = self.setup
        n_steps = setup.n_steps
        failed = 0
        shown = setup.shows_progress(n_steps * setup.members, PROGRESS_FROM)
        # with a bar, segments of PROGRESS_FROM member-steps; without, one call to the end
        segment = max(1, PROGRESS_FROM // setup.members) if shown else n_steps
        k = 0
        try:
            failed = self.loop(k, n_steps, segment, shown)
        except KeyboardInterrupt as exc:  # what was recorded so far goes with the interrupt
            done = getattr(self, "done", 0)
            rows = (done - 1) // setup.record_every + 1 if done > 0 else 0
            exc.partial = setup.partial_result(*self.columns(rows), self.guards)
            raise
        system = setup.system
        guards = self.guards
        if failed:
            first = int(self.failed_at[self.failed_at > 0].min())  # steps done + 1
            rows = (first - 1) // setup.record_every + 1 if first > 1 else 0
            partial = setup.partial_result(*self.columns(rows), guards)
            b = int(np.argmax(self.failed_at == first))
            state = next((s.name for i, s in enumerate(system.states)
                          if not np.isfinite(self.states[b, i])), system.states[0].name)
            raise setup.non_finite(state, first * setup.dt, partial)
        sampled = ("c" if self.model.in_c else "python") if system.sampled else None
        return setup.result(*self.columns(self.n_rows), guards, dt=setup.dt,
                            method=setup.method, batch=setup.batch, backend="native",
                            sampled=sampled)

    def loop(self, k: int, n_steps: int, segment: int, shown: bool) -> int:
        """Steps ``k`` to the end (``self.done`` counts the finished ones); non-zero if a
        member became non-finite."""
        failed = 0
        self.done = k
        with self.setup.progress_bar(shown) as bar:
            if not self.sampled:  # sampled blocks in C, or none: C runs to the end
                while k < n_steps and not failed:
                    nxt = min(n_steps, k + segment)
                    failed = self.step(k, nxt, n_steps)
                    bar.update(nxt - k)
                    k = self.done = nxt
            else:  # as the Python back end: C between hits, sampled blocks from Python
                while k < n_steps and not failed:
                    self.update_hits(k)
                    nxt = min([n_steps, k + segment] + [u.next_hit(k) for u in self.sampled])
                    failed = self.step(k, nxt, -1)
                    bar.update(nxt - k)
                    k = self.done = nxt
                if not failed:
                    self.update_hits(n_steps)
                    self.step(n_steps, n_steps, n_steps)  # only the last row
        return failed

    def columns(self, rows: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The first ``rows`` recorded rows: time and columns."""
        every = self.setup.record_every
        time = np.arange(0, rows * every, every, dtype=float)  # k·every exactly, one array
        time *= self.setup.dt
        single = self.setup.batch is None
        return time, {n: (self.recorded[i, :rows][:, 0] if single else self.recorded[i, :rows])
                      for i, n in enumerate(self.setup.recorded)}
