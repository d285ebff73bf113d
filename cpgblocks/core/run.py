"""Run set-up shared by every back end: argument checks, the input grid, record names, parameter
and start values, sampled-block bookkeeping, progress, result assembly and the non-finite error.

A simulating back end (:mod:`cpgblocks.python_backend`, :mod:`cpgblocks.native`) calls
:func:`prepare_run` and adds only its stepping, so every back end accepts the same arguments,
rejects the same bad ones with the same message and returns the same
:class:`~cpgblocks.core.results.SimResult`.
"""

from __future__ import annotations

import contextlib
import difflib
import logging
import math
import sys
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp
from tqdm import tqdm

from cpgblocks.core.compile import CompiledDiagram, FusedSystem, SampledInfo
from cpgblocks.core.errors import ParameterError, SimulationError
from cpgblocks.core.results import SimResult

log = logging.getLogger(__name__)

#: Integration methods, in the order of the native loop's integer method code.
METHODS = ("rk4", "heun", "euler")

#: ``backend=`` of a simulation: native where it can run, else Python; or one of them.
BACKENDS = ("auto", "python", "native")

InputValue = float | np.ndarray | Callable[[np.ndarray], Any] | tuple


def batch_size(params: Mapping | None, x0: Mapping | None, batch: int | None) -> int | None:
    """The run's batch size (None: one simulation), from 1-D ``params``/``x0`` and ``batch``."""
    sizes = set()
    for src in (params or {}, x0 or {}):
        for v in src.values():
            a = np.asarray(v)
            if a.ndim == 1:
                sizes.add(a.shape[0])
    if batch is not None:
        if not (isinstance(batch, int) and batch >= 1):
            raise SimulationError(f"batch = {batch!r} must be a positive integer")
        sizes.add(batch)
    if len(sizes) > 1:
        raise SimulationError(f"inconsistent batch sizes {sorted(sizes)} in params/x0/batch")
    return sizes.pop() if sizes else None


def resolve_params(compiled: CompiledDiagram, params: Mapping | None) -> list[np.ndarray]:
    """Every parameter's value in ``system.params`` order, with ``params`` overrides checked."""
    values = {p.name: p.value for p in compiled.system.params}
    specs = {p.name: p.spec for p in compiled.system.params}
    for name, v in (params or {}).items():
        if name not in values:
            raise ParameterError(unknown_name("parameter", name, values))
        values[name] = specs[name].check(name.rsplit(".", 1)[0], v)
    return [values[p.name] for p in compiled.system.params]


def unknown_name(kind: str, name: str, known) -> str:
    """The message for an unknown ``name`` of ``kind``, with the closest known names. A bare
    name close to none is compared with the last dotted component of each: the names ending
    in it (``a``: ``osc.a``), else up to three whose ending is close (``yy``: ``osc.y2,
    osc.y1``)."""
    known = list(known)
    close = difflib.get_close_matches(name, known, n=3)
    if not close and "." not in name:
        ends: dict[str, list[str]] = {}
        for k in known:
            if "." in k:
                ends.setdefault(k.rsplit(".", 1)[1], []).append(k)
        if name in ends:
            close = ends[name]
        else:  # cutoff 0.5: one slip in a two-letter name ('yy', 'y1') keeps half its letters
            near = difflib.get_close_matches(name, list(ends), n=3, cutoff=0.5)
            close = [k for e in near for k in ends[e]][:3]
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return f"unknown {kind} {name!r}{hint}"


def resolve_starts(compiled: CompiledDiagram, x0: Mapping | None) -> dict[str, Any]:
    """Start values by state name: the declared ones, overridden by ``x0`` (checked)."""
    starts: dict[str, Any] = {s.name: s.start for s in compiled.system.states}
    for name, v in (x0 or {}).items():
        if name not in starts:
            raise ParameterError(unknown_name("state", name, starts))
        a = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"start value of {name} = {v!r} is not finite")
        starts[name] = a
    return starts


def record_names(system: FusedSystem, record: list[str] | None) -> list[str]:
    """The recorded column names in result order: states (unless an output of the same name
    carries them), signals, external inputs, held values; ``record`` selects among them."""
    signal_names = {s.name for s in system.signals}
    all_names = (
        [s.name for s in system.states if s.name not in signal_names]
        + [s.name for s in system.signals]
        + [s.name for s in system.inputs] + [s.name for s in system.held]
    )
    if record is None:
        return all_names
    wanted = set()
    for r in record:
        r = system.aliases.get(r, r)
        hits = [n for n in all_names if n == r or n.startswith(r + "[")]
        if not hits:
            raise SimulationError(unknown_name("signal to record", r, all_names))
        wanted.update(hits)
    return [n for n in all_names if n in wanted]


#: Half-step grids up to this many points are kept (read-only) for the next run of the same
#: length and step: repeated runs then skip the grid's allocation, whose fresh pages cost more
#: than computing it (docs/performance.md).
GRID_CACHE_POINTS = 1 << 20


def half_step_grid(points: int, dt: float) -> np.ndarray:
    """The times ``j·dt/2``, ``j = 0 … points - 1``, read-only (an input callable gets this
    array; one that writes into it falls back to one call per instant)."""
    key = (points, float(dt))
    last_key, last_grid = _last_grid[0]
    if last_key == key:
        return last_grid
    grid = np.arange(points) * (0.5 * dt)
    grid.flags.writeable = False
    if points <= GRID_CACHE_POINTS:
        _last_grid[0] = (key, grid)  # one assignment: threads see a whole pair
    return grid


_last_grid: list[tuple[Any, np.ndarray | None]] = [(None, None)]


def input_grid(name: str, size: int, value: InputValue, t_half: np.ndarray, batch):
    """Sample an external input on the half-step grid: shape (2N+1,) or (2N+1, B) per element."""
    if value is None:
        raise SimulationError(f"external input {name!r} is not given; pass inputs={{{name!r}: …}}")
    if callable(value):
        try:
            arr = np.asarray(value(t_half), dtype=float)
            if arr.shape[:1] != t_half.shape:
                raise ValueError
        except Exception:  # fall back to one call per instant
            try:
                arr = np.asarray([value(float(t)) for t in t_half], dtype=float)
            except Exception as exc:
                raise SimulationError(f"external input {name!r}: the callable failed: {exc}") \
                    from exc
    elif isinstance(value, tuple) and len(value) == 2:
        tt, vv = (np.asarray(a, dtype=float) for a in value)
        if tt.ndim != 1 or tt.shape[0] != vv.shape[0] or tt.shape[0] < 2:
            raise SimulationError(
                f"external input {name!r}: (times, values) need matching first dimensions ≥ 2, "
                f"got {tt.shape} and {vv.shape}"
            )
        if np.any(np.diff(tt) <= 0):
            raise SimulationError(f"external input {name!r}: times must increase strictly")
        arr = interp_columns(t_half, tt, vv.reshape(len(tt), -1))
        arr = arr.reshape((len(t_half),) + vv.shape[1:])
    else:
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 0 and size > 1:  # one constant for every element of a vector port
            arr = np.broadcast_to(arr, t_half.shape + (size,))
        elif arr.ndim == 0 or (arr.ndim == 1 and arr.shape[0] == size and size > 1) or (
            batch is not None and arr.ndim == 1 and arr.shape[0] == batch
        ):
            arr = np.broadcast_to(arr, t_half.shape + arr.shape)
        else:
            raise SimulationError(
                f"external input {name!r}: an array must come with its times, as (t, values); "
                f"got shape {arr.shape}"
            )
    with np.errstate(over="ignore"):  # finite values whose sum overflows: checked one by one
        total = np.sum(arr)
    if not math.isfinite(total) and not np.all(np.isfinite(arr)):  # sum: no temporary
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise SimulationError(
            f"external input {name!r} is not finite at t = {t_half[bad[0]]:.6g} s"
        )
    # Split vector elements: -> list of arrays (2N+1,) or (2N+1, B)
    if size == 1:
        elems = [arr]
    else:
        if arr.shape[-1] != size:
            raise SimulationError(
                f"external input {name!r}: last dimension {arr.shape[-1]} != port size {size}"
            )
        elems = [arr[..., k] for k in range(size)]
    out = []
    for e in elems:
        if e.ndim == 2 and batch is None:
            raise SimulationError(
                f"external input {name!r} has a batch axis of {e.shape[1]} but the run is "
                "not batched; pass batch=…"
            )
        if e.ndim == 2 and e.shape[1] != batch:
            raise SimulationError(
                f"external input {name!r}: batch axis {e.shape[1]} != batch size {batch}"
            )
        out.append(np.ascontiguousarray(e, dtype=float))
    return out



#: Values per block of :func:`interp_columns`; its two scratch blocks are allocated once per
#: call (not per block: where malloc returns freed memory at once, as under Dask's workers,
#: every fresh block would cost new pages).
INTERP_BLOCK = 16384


def interp_columns(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """``np.interp(x, xp, fp[:, c])`` of every column ``c`` of ``fp`` at once, bit for bit
    (the same knot search, slope and ``slope·(x − xp[j]) + fp[j]``; a value on a knot, or
    past either end, is that knot's value). Shape ``(len(x), columns)``."""
    n, cols = fp.shape
    if cols == 1 or n < 2 or not np.all(np.isfinite(fp)):  # np.interp's own non-finite rules
        return np.stack([np.interp(x, xp, fp[:, c]) for c in range(cols)], -1)
    j = np.searchsorted(xp, x, side="right") - 1  # xp[j] <= x < xp[j + 1]
    lo = np.clip(j, 0, n - 2)
    dx = (x - xp[lo])[:, None]
    width = (xp[lo + 1] - xp[lo])[:, None]
    on = np.clip(j, 0, n - 1)
    knot = (j < 0) | (j == n - 1) | (xp[on] == x)
    out = np.empty((x.shape[0], cols))
    step = max(1, INTERP_BLOCK // cols)
    a, b = np.empty((step, cols)), np.empty((step, cols))
    for r in range(0, x.shape[0], step):
        s = slice(r, min(r + step, x.shape[0]))
        m = s.stop - r
        np.take(fp, lo[s], axis=0, out=a[:m])
        np.take(fp, lo[s] + 1, axis=0, out=b[:m])
        np.subtract(b[:m], a[:m], out=b[:m])  # (fp[j+1] - fp[j]) / (xp[j+1] - xp[j]) · dx + fp[j]
        np.divide(b[:m], width[s], out=b[:m])
        np.multiply(b[:m], dx[s], out=b[:m])
        np.add(b[:m], a[:m], out=out[s])
        k = r + np.flatnonzero(knot[s])
        out[k] = fp[on[k]]
    return out


def check_method(method: str) -> None:
    if method not in METHODS:
        raise SimulationError(f"method {method!r} is not one of {', '.join(METHODS)}")


def check_run(compiled: CompiledDiagram, t_end: float, dt: float, method: str,
              record_every: int) -> int:
    """Reject a bad method, step, end time or decimation; the number of steps."""
    check_method(method)
    compiled.check_step(dt)
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end >= dt):
        raise SimulationError(f"t_end = {t_end!r} must be a finite time ≥ dt = {dt}")
    if not (isinstance(record_every, int) and record_every >= 1):
        raise SimulationError(f"record_every = {record_every!r} must be a positive integer")
    n = int(round(t_end / dt))
    problem = off_grid_end(t_end, dt)
    if problem:  # refused, as the command line refuses it: a run ends where it was asked to
        raise SimulationError(f"{problem}; choose one of them, or a dt that divides t_end")
    return n


def remedy(method: str, dt: float) -> str:
    """What to try when a run with ``method`` at step ``dt`` diverges (never the method it
    already uses)."""
    other = "" if method == "rk4" else ", or method rk4 (a larger stability region)"
    return (f"try a smaller dt (e.g. {dt / 10:g} s){other}, or check the inputs and "
            "parameters")


def off_grid_end(t_end: float, dt: float) -> str | None:
    """Why ``t_end`` is not a whole number of steps ``dt`` (naming both and the two nearest
    ends), or None if it is."""
    n = round(t_end / dt)
    if abs(n * dt - t_end) <= 1e-9 * max(1.0, abs(t_end)):
        return None
    lo, hi = math.floor(t_end / dt) * dt, math.ceil(t_end / dt) * dt
    return (f"t_end = {t_end!r} s is not a whole number of steps dt = {dt!r} s (the nearest "
            f"ends are {lo:.12g} and {hi:.12g} s)")


def held_dependencies(system: FusedSystem) -> list[set[sp.Symbol]]:
    """Per sampled block, the held outputs its inputs depend on (directly or through
    direct-feedthrough signals): after a hit, a later block in the same instant needs fresh
    signals only if one of those changed."""
    return [set().union(*ports.values()) for ports in port_held_dependencies(system)]


def port_held_dependencies(system: FusedSystem) -> list[dict[str, set[sp.Symbol]]]:
    """Per sampled block, per input port, the held outputs that port depends on."""
    _, expanded = system.expanded
    held = {s.symbol for s in system.held}
    out = []
    for info in system.sampled:
        ports: dict[str, set[sp.Symbol]] = {}
        for port, syms in info.inputs.items():
            ports[port] = set()
            for sym in syms:
                ports[port] |= (expanded[sym].free_symbols if sym in expanded else {sym}) & held
        out.append(ports)
    return out


def value_places(system: FusedSystem) -> dict[sp.Symbol, tuple[str, int]]:
    """Where each symbol's value is during a run: ``("states" | "signals" | "held" |
    "inputs", index)`` in the system's lists of that name; what a sampled block's input reads."""
    places: dict[sp.Symbol, tuple[str, int]] = {}
    for kind in ("states", "signals", "held", "inputs"):
        for i, s in enumerate(getattr(system, kind)):
            places.setdefault(s.symbol, (kind, i))
    return places


@dataclass
class SampledUpdate:
    """A sampled block during one run: its period in base steps, its parameter values (with the
    run's overrides) and its discrete state."""

    info: SampledInfo
    period_steps: int
    params: dict[str, Any]
    state: Any

    def hits(self, k: int) -> bool:
        return k % self.period_steps == 0

    def next_hit(self, k: int) -> int:
        """The first hit after step ``k``."""
        return (k // self.period_steps + 1) * self.period_steps

    def outputs(self) -> dict[str, Any]:
        return self.info.block.output(self.state, self.params)

    def update(self, value_of: Callable[[sp.Symbol], Any], t: float, members: int) -> None:
        """One hit at ``t``: the inputs gathered through ``value_of(symbol)``."""
        u = self.inputs(self.info.inputs, value_of, members)
        self.state = self.info.block.update(self.state, u, t, self.params)

    @staticmethod
    def inputs(ports: Mapping[str, list[sp.Symbol]], value_of: Callable[[sp.Symbol], Any],
               members: int) -> dict[str, np.ndarray]:
        """The values of ``ports`` (port -> its source symbols), shape (members, size) each."""
        u = {}
        for port, syms in ports.items():
            u[port] = cols = np.empty((members, len(syms)))
            for k, sym in enumerate(syms):
                cols[:, k] = value_of(sym)  # a float, or one value per member
        return u

    def held_columns(self) -> Iterator[tuple[sp.Symbol, np.ndarray]]:
        """Each held output symbol with its current value, one entry per batch member."""
        outputs = self.outputs()
        for port, syms in self.info.outputs.items():
            val = np.asarray(outputs[port], dtype=float)
            val = val.reshape(val.shape[0], -1)
            for k, sym in enumerate(syms):
                yield sym, val[:, k]


class _NoBar:
    def update(self, n: int) -> None:
        pass


@dataclass
class RunSetup:
    """One run's checked arguments and resolved values (see :func:`prepare_run`).

    ``param_values`` and ``start_values`` follow ``system.params`` and ``system.states`` (a
    float, or one value per batch member); ``input_columns`` holds every scalar external input
    element on the half-step grid (shape ``(2N+1+extra,)`` or with a batch axis);
    ``recorded`` names the recorded columns in result order."""

    compiled: CompiledDiagram
    dt: float
    method: str
    n_steps: int
    batch: int | None
    record_every: int
    progress: bool | None
    param_values: list[Any]
    start_values: list[Any]
    input_columns: list[np.ndarray]
    recorded: list[str]

    @property
    def system(self) -> FusedSystem:
        return self.compiled.system

    @property
    def members(self) -> int:
        """Batch members (1 for a single simulation)."""
        return 1 if self.batch is None else self.batch

    def param_value(self, name: str) -> Any:
        for p, v in zip(self.system.params, self.param_values, strict=True):
            if p.name == name:
                return v
        raise KeyError(name)  # pragma: no cover - names come from the compiled system

    def sampled_updates(self, values_at_start: Callable[[], Callable[[sp.Symbol], Any]],
                        store: Callable[[SampledUpdate], None]) -> list[SampledUpdate]:
        """Every sampled block at its initial state, with this run's parameter values,
        initialised in diagram order and handed to ``store`` (its held outputs then reach the
        signals). A block that takes them (``inputs_at_init``: an FMU unit, which sets them in
        Initialization Mode) gets its inputs known at t = 0, as the co-simulation master gives
        them: read through ``values_at_start()(symbol)`` (external inputs, start values, held
        outputs of the blocks initialised before it); an input that depends on a block not yet
        initialised (a feedback loop) keeps its start value."""
        by_name = {p.name: v for p, v in zip(self.system.params, self.param_values, strict=True)}
        pending = {s.symbol for s in self.system.held}
        out = []
        for info, depends in zip(self.system.sampled, port_held_dependencies(self.system),
                                 strict=True):
            params = {p.name: by_name[f"{info.path}.{p.name}"] for p in info.block.params}
            if getattr(info.block, "inputs_at_init", False):
                known = {q: syms for q, syms in info.inputs.items() if not depends[q] & pending}
                u = SampledUpdate.inputs(known, values_at_start(), self.members) if known else {}
                state = info.block.initial_state(params, self.members, inputs=u)
            else:
                state = info.block.initial_state(params, self.members)
            unit = SampledUpdate(info, int(round(info.block.period / self.dt)), params, state)
            store(unit)
            pending -= {sym for syms in info.outputs.values() for sym in syms}
            out.append(unit)
        return out

    def shows_progress(self, work: int, threshold: int) -> bool:
        """Whether to show a progress bar: when asked (``progress=True``), or by default when
        ``work`` reaches ``threshold`` on a terminal."""
        if self.progress is not None:
            return bool(self.progress)
        return work >= threshold and sys.stderr.isatty()

    @contextlib.contextmanager
    def progress_bar(self, show: bool) -> Iterator[Any]:
        """A step counter on stderr (``bar.update(steps)``), or one that shows nothing."""
        if not show:
            yield _NoBar()
            return
        bar = tqdm(total=self.n_steps, unit="step", desc=self.compiled.diagram.name,
                   leave=False)
        try:
            yield bar
        finally:
            bar.close()

    def guard_counters(self) -> list[int]:
        """The back ends' guard counters (:meth:`result` reads them): per guard the steps on
        which it engaged, summed over members, then per guard its first such step + 1 (0:
        never), the earliest of any member."""
        return [0] * (2 * len(self.system.guards))

    def result(self, time: np.ndarray, columns: dict[str, np.ndarray], counters, **meta
               ) -> SimResult:
        names = [name for name, _ in self.system.guards]
        guards = {name: int(c) for name, c in zip(names, counters, strict=False)}
        first = {name: (int(f) - 1) * self.dt
                 for name, f in zip(names, counters[len(names):2 * len(names)], strict=False)
                 if f}
        if first and meta.get("dt") is not None:  # a safeguard at work: information
            log.info("%s: guards engaged (steps of %d): %s", self.compiled.diagram.name,
                     self.n_steps, ", ".join(f"{k} {guards[k]} (first at t = {t:g} s)"
                                             for k, t in first.items()))
        units = {s.name: s.unit for s in self.system.states}
        units.update((s.name, s.unit) for s in
                     self.system.signals + self.system.inputs + self.system.held)
        return SimResult(time, columns, guards, dict(self.system.aliases), meta,
                         {n: units[n] for n in columns if n in units}, first)

    def partial_result(self, time, columns, counters) -> SimResult:
        """What was recorded before a failure (the run's meta left empty)."""
        return self.result(time, columns, counters, dt=None, method=None, batch=None)

    def non_finite(self, state: str, t: float, partial: SimResult) -> SimulationError:
        """The error of a state that became non-finite by ``t``, with the partial result."""
        err = SimulationError(
            f"state {state} became non-finite by t = {t:.6g} s with {self.method} at dt = "
            f"{self.dt:g} s; {remedy(self.method, self.dt)} (the error's .partial holds the "
            "run so far)"
        )
        err.partial = partial
        return err


def prepare_run(compiled: CompiledDiagram, t_end: float, dt: float, *,
                inputs: Mapping[str, InputValue] | None = None,
                params: Mapping[str, Any] | None = None, x0: Mapping[str, Any] | None = None,
                method: str = "rk4", batch: int | None = None, record: list[str] | None = None,
                record_every: int = 1, progress: bool | None = None,
                half_steps_past_end: int = 0) -> RunSetup:
    """Check a run's arguments and resolve its values (arguments as
    :func:`cpgblocks.simulation.simulate`); the input grid runs ``half_steps_past_end`` half
    steps past ``t_end``."""
    n_steps = check_run(compiled, t_end, dt, method, record_every)
    members = batch_size(params, x0, batch)
    param_values = resolve_params(compiled, params)
    starts = resolve_starts(compiled, x0)
    inputs = dict(inputs or {})
    for name in inputs:
        if name not in compiled.flat.ext_inputs:
            raise SimulationError(unknown_name("external input", name, compiled.flat.ext_inputs))
    t_half = half_step_grid(2 * n_steps + 1 + half_steps_past_end, dt)
    columns: list[np.ndarray] = []
    gridded: dict[tuple[int, int], list[np.ndarray]] = {}  # one value given for several inputs
    for name, port in compiled.flat.ext_inputs.items():
        value = inputs.get(name, port.default)
        same = (id(value), port.size)
        if value is None or same not in gridded:
            gridded[same] = input_grid(name, port.size, value, t_half, members)
        columns.extend(gridded[same])
    return RunSetup(compiled, dt, method, n_steps, members, record_every, progress,
                    param_values, [starts[s.name] for s in compiled.system.states], columns,
                    record_names(compiled.system, record))
