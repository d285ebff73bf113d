"""The fixed-step, multi-rate scheduler.

The fused continuous system advances with RK4 (default), Heun or Euler on the base step ``dt``.
Sampled blocks (and opaque co-simulation units, which are sampled blocks) update at their own
period, an integer multiple of ``dt``, and hold their outputs in between. At a sample hit the
blocks that hit are updated in diagram order, each seeing the signals evaluated after the
previous one updated.
"""

from __future__ import annotations

import logging
import math
import sys
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from cpgblocks.core.codegen_py import METHODS, generate
from cpgblocks.core.compile import CompiledDiagram
from cpgblocks.core.errors import ParameterError, SimulationError
from cpgblocks.core.results import SimResult

log = logging.getLogger(__name__)

InputValue = float | np.ndarray | Callable[[np.ndarray], Any] | tuple


def _batch_size(params, x0, inputs, batch):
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


def _resolve_params(compiled: CompiledDiagram, params: Mapping | None) -> list[np.ndarray]:
    values = {p.name: p.value for p in compiled.system.params}
    specs = {p.name: p.spec for p in compiled.system.params}
    for name, v in (params or {}).items():
        if name not in values:
            raise ParameterError(_unknown("parameter", name, values))
        values[name] = specs[name].check(name.rsplit(".", 1)[0], v)
    return [values[p.name] for p in compiled.system.params]


def _unknown(kind: str, name: str, known) -> str:
    import difflib

    close = difflib.get_close_matches(name, list(known), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    return f"unknown {kind} {name!r}{hint}"


def _resolve_starts(compiled: CompiledDiagram, x0: Mapping | None) -> dict[str, Any]:
    """Start values by state name: the declared ones, overridden by ``x0`` (checked)."""
    starts: dict[str, Any] = {s.name: s.start for s in compiled.system.states}
    for name, v in (x0 or {}).items():
        if name not in starts:
            raise ParameterError(_unknown("state", name, starts))
        a = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"start value of {name} = {v!r} is not finite")
        starts[name] = a
    return starts


def _record_names(sysm, record: list[str] | None) -> list[str]:
    """The recorded column names in result order: states (unless an output of the same name
    carries them), signals, external inputs, held values; ``record`` selects among them."""
    signal_names = {s.name for s in sysm.signals}
    all_names = (
        [s.name for s in sysm.states if s.name not in signal_names]
        + [s.name for s in sysm.signals]
        + [s.name for s in sysm.inputs] + [s.name for s in sysm.held]
    )
    if record is None:
        return all_names
    wanted = set()
    for r in record:
        r = sysm.aliases.get(r, r)
        hits = [n for n in all_names if n == r or n.startswith(r + "[")]
        if not hits:
            raise SimulationError(_unknown("signal to record", r, all_names))
        wanted.update(hits)
    return [n for n in all_names if n in wanted]


def _input_grid(name: str, size: int, value: InputValue, t_half: np.ndarray, batch):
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
        flat = vv.reshape(len(tt), -1)
        arr = np.stack([np.interp(t_half, tt, flat[:, c]) for c in range(flat.shape[1])], -1)
        arr = arr.reshape((len(t_half),) + vv.shape[1:])
    else:
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 0 or (arr.ndim == 1 and arr.shape[0] == size and size > 1) or (
            batch is not None and arr.ndim == 1 and arr.shape[0] == batch
        ):
            arr = np.broadcast_to(arr, t_half.shape + arr.shape)
        else:
            raise SimulationError(
                f"external input {name!r}: an array must come with its times, as (t, values); "
                f"got shape {arr.shape}"
            )
    if not np.all(np.isfinite(arr)):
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


def simulate(
    compiled: CompiledDiagram,
    t_end: float,
    dt: float,
    *,
    inputs: Mapping[str, InputValue] | None = None,
    params: Mapping[str, Any] | None = None,
    x0: Mapping[str, Any] | None = None,
    method: str = "rk4",
    batch: int | None = None,
    record: list[str] | None = None,
    record_every: int = 1,
    progress: bool | None = None,
    backend: str = "auto",
) -> SimResult:
    """Simulate ``compiled`` from 0 to ``t_end`` with base step ``dt``.

    ``inputs`` maps each external input to a constant, a callable of time (vectorised or
    scalar), or ``(times, values)`` (linear interpolation). ``params``/``x0`` override
    parameters (``"block.param"``) and start values (``"block.state"``); a 1-D array gives one
    value per batch member. ``record`` limits the recorded signals; ``record_every`` decimates.
    ``backend``: ``"native"`` (generated C, :mod:`cpgblocks.native`), ``"python"``, or
    ``"auto"`` (native where a C compiler is present and the diagram is supported).
    """
    if backend != "python":
        from cpgblocks.native.simulate import simulate_native

        res = simulate_native(compiled, t_end, dt, backend=backend, inputs=inputs,
                              params=params, x0=x0, method=method, batch=batch, record=record,
                              record_every=record_every, progress=progress)
        if res is not None:
            return res
    sysm = compiled.system
    if method not in METHODS:
        raise SimulationError(f"method {method!r} is not one of {', '.join(METHODS)}")
    compiled.check_step(dt)
    if not (isinstance(t_end, (int, float)) and math.isfinite(t_end) and t_end >= dt):
        raise SimulationError(f"t_end = {t_end!r} must be a finite time ≥ dt = {dt}")
    if not (isinstance(record_every, int) and record_every >= 1):
        raise SimulationError(f"record_every = {record_every!r} must be a positive integer")
    n_steps = int(round(t_end / dt))
    B = _batch_size(params, x0, None, batch)
    flavour = "scalar" if B is None else "numpy"

    P = _resolve_params(compiled, params)
    P_by_name = {p.name: v for p, v in zip(sysm.params, P, strict=True)}
    starts = _resolve_starts(compiled, x0)
    X = [starts[s.name] for s in sysm.states]

    if flavour == "scalar":
        P = [float(p) for p in P]
        X = [float(x) for x in X]
    else:
        P = [np.broadcast_to(np.asarray(p, float), (B,)).copy() if np.ndim(p) else float(p)
             for p in P]
        X = [np.broadcast_to(np.asarray(x, float), (B,)).copy() for x in X]

    # External inputs on the half-step grid.
    inputs = dict(inputs or {})
    for name in inputs:
        if name not in compiled.flat.ext_inputs:
            raise SimulationError(_unknown("external input", name, compiled.flat.ext_inputs))
    # Two extra half steps past t_end let the last sample come from the generated loop.
    t_half = np.arange(2 * n_steps + 3) * (0.5 * dt)
    E: list[np.ndarray] = []
    for name, port in compiled.flat.ext_inputs.items():
        E.extend(_input_grid(name, port.size, inputs.get(name), t_half, B))

    # What to record.
    rec_names = _record_names(sysm, record)
    sym_of = {s.name: s.symbol.name for s in sysm.states + sysm.signals + sysm.inputs + sysm.held}
    rec_syms = tuple(sym_of[n] for n in rec_names)

    if flavour == "scalar":  # Python floats are much faster than numpy scalars here
        E = [e.tolist() for e in E]
    code = compiled_code(compiled, method, flavour, rec_syms)
    advance, evaluate = code["advance"], code["evaluate"]  # evaluate: lazy

    # Sampled blocks.
    held_index = {s.symbol: i for i, s in enumerate(sysm.held)}
    H: list[Any] = [0.0] * len(sysm.held)
    nb = 1 if B is None else B
    sampled = []
    for s in sysm.sampled:
        sp_ = {p.name: P_by_name[f"{s.path}.{p.name}"] for p in s.block.params}
        state = s.block.initial_state(sp_, nb)
        sampled.append([s, int(round(s.block.period / dt)), state, sp_])
        _store_held(s, s.block.output(state, sp_), H, held_index, flavour)

    x_index = {s.symbol: i for i, s in enumerate(sysm.states)}
    sig_index = {s.symbol: i for i, s in enumerate(sysm.signals)}
    e_index = {s.symbol: i for i, s in enumerate(sysm.inputs)}

    # Which held outputs each sampled block's inputs depend on (directly or through
    # direct-feedthrough signals): it needs a fresh evaluation only if one of those changed.
    _, expanded = sysm.expanded
    held_syms = set(held_index)
    depends = []
    for s in sysm.sampled:
        dep = set()
        for syms in s.inputs.values():
            for sym in syms:
                dep |= expanded[sym].free_symbols & held_syms if sym in expanded else (
                    {sym} & held_syms)
        depends.append(dep)

    def update_hits(k: int):
        t = k * dt
        ev = None
        changed: set = set()
        for idx, entry in enumerate(sampled):
            s, m, state, _ = entry
            if k % m:
                continue
            if ev is None or depends[idx] & changed:
                ev = [e[2 * k] for e in E]
                sig = evaluate(X, P, ev, H, t)
                changed = set()
            u = {}
            for port, syms in s.inputs.items():
                cols = []
                for sym in syms:
                    if sym in sig_index:
                        v = sig[sig_index[sym]]
                    elif sym in held_index:
                        v = H[held_index[sym]]
                    elif sym in e_index:
                        v = ev[e_index[sym]]
                    else:  # pragma: no cover
                        v = X[x_index[sym]]
                    cols.append(np.broadcast_to(np.asarray(v, float), (nb,)))
                u[port] = np.stack(cols, axis=-1)
            entry[2] = s.block.update(state, u, t, entry[3])
            _store_held(s, s.block.output(entry[2], entry[3]), H, held_index, flavour)
            changed |= {sym for syms in s.outputs.values() for sym in syms}

    REC: list = []
    G = [0] * len(sysm.guards)
    show = progress if progress is not None else (n_steps >= 200_000 and sys.stderr.isatty())
    bar = None
    if show:
        from tqdm import tqdm

        bar = tqdm(total=n_steps, unit="step", desc=compiled.diagram.name, leave=False)
    chunk = 20_000
    k = 0
    try:
        while k < n_steps:
            update_hits(k)
            nxt = min([n_steps, k + chunk] + [((k // m) + 1) * m for _, m, _, _ in sampled])
            X = advance(X, P, E, H, k, nxt, dt, REC, G, record_every)
            if bar is not None:
                bar.update(nxt - k)
            k = nxt
            _check_finite(X, sysm, k * dt, REC, rec_names, G, compiled, flavour)
        update_hits(n_steps)
        if n_steps % record_every == 0:  # record t_end: one step whose state is discarded
            advance(X, P, E, H, n_steps, n_steps + 1, dt, REC, [0] * len(G), record_every)
    finally:
        if bar is not None:
            bar.close()
    return _result(REC, rec_names, G, compiled, flavour, dt, method, B)


def _store_held(s, outputs: dict, H, held_index, flavour):
    for port, syms in s.outputs.items():
        val = np.asarray(outputs[port], dtype=float)
        val = val.reshape(val.shape[0], -1)
        for k, sym in enumerate(syms):
            col = val[:, k]
            H[held_index[sym]] = float(col[0]) if flavour == "scalar" else col.copy()


def _check_finite(X, sysm, t, REC, rec_names, G, compiled, flavour):
    total = sum(X) if flavour == "scalar" else np.sum(X)
    if math.isfinite(total):  # fast path: one sum per segment (an overflow falls through)
        return
    for i, x in enumerate(X):
        if not np.all(np.isfinite(x)):
            partial = _result(REC, rec_names, G, compiled, flavour, None, None, None)
            err = SimulationError(
                f"state {sysm.states[i].name} became non-finite by t = {t:.6g} s; "
                "reduce dt or check the inputs and parameters (partial result in .partial)"
            )
            err.partial = partial
            raise err


def _result(REC, rec_names, G, compiled, flavour, dt, method, B) -> SimResult:
    sysm = compiled.system
    if not REC:
        time = np.zeros(0)
        cols = {n: np.zeros(0) for n in rec_names}
    elif flavour == "scalar":
        arr = np.array(REC, dtype=float)
        time = arr[:, 0]
        cols = {n: arr[:, i + 1] for i, n in enumerate(rec_names)}
    else:
        time = np.array([r[0] for r in REC], dtype=float)
        cols = {}
        for i, n in enumerate(rec_names):
            cols[n] = np.stack([np.broadcast_to(r[i + 1], (B,)) for r in REC]).astype(float)
    guards = {name: int(c) for (name, _), c in zip(sysm.guards, G, strict=True)}
    return SimResult(time, cols, guards, dict(sysm.aliases),
                     {"dt": dt, "method": method, "batch": B})


def compiled_code(compiled: CompiledDiagram, method: str, flavour: str, rec_syms: tuple) -> dict:
    """Generated functions for ``method``/``flavour``/recording, cached on ``compiled``."""
    cache = compiled.__dict__.setdefault("_code_cache", {})
    key = (method, flavour, rec_syms)
    if key not in cache:
        cache[key] = generate(compiled.system, method, flavour, rec_syms)
    return cache[key]
