"""Parameter and scenario sweeps: locally over processes, or on a Dask cluster.

A sweep is a list of points. Each point is a dict whose keys are

* parameter names (``"cpg1.E.tau_m"``): the value overrides that parameter;
* ``"x0:<state>"``: a start value;
* ``"scenario"`` and ``"scenario.<option>"``: the hand-motion scenario of
  :mod:`cpgblocks.experiments.scenarios` and its :class:`ScenarioOptions` fields, turned into the
  inputs ``F_H``/``F_V`` by :func:`scenario_inputs` (or any other input builder);
* ``"forcing.hz"``/``"forcing.amplitude"``: the sine forcing of :func:`forcing_inputs`.

The points are cut into chunks; each chunk runs as one vectorised batch (the native path where a
C compiler is present) in a worker process, or as a task on a Dask cluster. Every finished chunk
is written to the checkpoint folder at once (``chunk-NNNNN.npz``, atomically), so a killed sweep
resumes where it stopped and recomputes nothing. Each chunk file carries the sweep's key (a hash
of the model, options, points and chunking) and its range of points; on resume a torn file, a
chunk of another sweep or one holding another range is recomputed with a warning. Results do not
depend on where or how the chunks ran. Local workers ignore SIGINT (the parent stops them) and
die with the parent (:mod:`cpgblocks.core.workers`). The result's memory is estimated before
anything runs (:func:`check_memory`).

    >>> pts = grid({"cpg1.E.tau_m": [0.3, 0.35], "scenario": ["frequency", "amplitude"]})
    >>> res = run_sweep(ModelSpec("cpgblocks.controllers.pepper_left_arm:pepper_left_arm",
    ...                           {"servo_factory": "simple"}), pts, t_end=30, dt=0.01,
    ...                 record=["pos_LShoulderRoll"], record_every=10)  # doctest: +SKIP
    >>> res["pos_LShoulderRoll"].shape  # (points, samples)  # doctest: +SKIP
"""

from __future__ import annotations

import hashlib
import itertools
import json
import logging
import math
import multiprocessing as mp
import os
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cpgblocks.core.atomic import atomic_path, write_text
from cpgblocks.core.errors import ParameterError
from cpgblocks.core.model_ref import Settings, load_model, resolve_callable
from cpgblocks.core.run import record_names
from cpgblocks.core.workers import init_worker, stop_new_workers
from cpgblocks.experiments.scenarios import ScenarioOptions, hand_trajectories
from cpgblocks.extras import require
from cpgblocks.native.simulate import native_model

log = logging.getLogger(__name__)

__all__ = ["ModelSpec", "SweepResult", "check_memory", "forcing_inputs", "grid", "random_points",
           "recorded_values", "run_chunk", "run_sweep", "scenario_inputs"]


@dataclass(frozen=True)
class ModelSpec:
    """How a worker builds the diagram: ``"module:function"`` and its keyword arguments.

    Keyword values must be plain data (numbers, strings, tuples) so the spec pickles to any
    worker and hashes into the checkpoint key.
    """

    factory: str
    kwargs: Mapping[str, Any] = field(default_factory=dict)

    def key(self) -> str:
        return json.dumps([self.factory, sorted(dict(self.kwargs).items())], default=repr)

    def __hash__(self):
        return hash(self.key())

    def build(self):
        return load_model(self.factory, Settings(options=dict(self.kwargs)))


def _resolve(ref: str, what: str) -> Callable:
    """The input builder or metrics function ``ref``, found as every command finds a model."""
    return resolve_callable(ref)


@lru_cache(maxsize=4)
def _compiled(spec: ModelSpec, dt: float):
    """One compiled diagram per worker process and model (the native library loads once)."""
    return spec.build().compile(dt=dt)


# -- points ------------------------------------------------------------------------------------

def grid(axes: Mapping[str, Sequence]) -> list[dict]:
    """Every combination of the values of ``axes`` (the last axis varies fastest)."""
    names = list(axes)
    for n in names:
        if len(axes[n]) == 0:
            raise ParameterError(f"sweep grid axis {n!r} has no values")
    return [dict(zip(names, combo, strict=True))
            for combo in itertools.product(*(list(axes[n]) for n in names))]


def random_points(n: int, ranges: Mapping[str, tuple[float, float]], seed: int = 0,
                  fixed: Mapping[str, Any] | None = None) -> list[dict]:
    """``n`` points drawn uniformly from ``ranges`` (``name: (lo, hi)``), plus ``fixed`` keys."""
    if not (isinstance(n, int) and n >= 1):
        raise ParameterError(f"sweep: number of random points {n!r} must be a positive integer")
    rng = np.random.default_rng(seed)
    cols = {}
    for name, (lo, hi) in ranges.items():
        if not (math.isfinite(lo) and math.isfinite(hi) and hi >= lo):
            raise ParameterError(f"sweep range of {name!r} = ({lo}, {hi}) must be finite, lo ≤ hi")
        cols[name] = rng.uniform(lo, hi, n)
    return [{**(fixed or {}), **{k: float(v[i]) for k, v in cols.items()}} for i in range(n)]


# -- inputs ------------------------------------------------------------------------------------

def scenario_inputs(points: Sequence[dict], t_end: float, dt: float) -> dict:
    """``F_H``/``F_V`` of each point's scenario (default ``"frequency"``) on the step grid.

    Options come from ``"scenario.<field>"`` keys (:class:`ScenarioOptions`); the duration is
    ``t_end``. Returns ``(t, values)`` inputs with a batch axis when the points' motions differ;
    a column is :func:`~cpgblocks.scenarios.hand_trajectory` of its point, built for the whole
    chunk at once (:func:`~cpgblocks.scenarios.hand_trajectories`).
    """
    t = np.arange(int(round(t_end / dt)) + 2) * dt
    names, options = [], []
    for pt in points:
        opts = {k.split(".", 1)[1]: v for k, v in pt.items() if k.startswith("scenario.")}
        opts.setdefault("duration", float(t_end))
        names.append(pt.get("scenario", "frequency"))
        options.append(ScenarioOptions(**opts))
    if all(n == names[0] and o == options[0] for n, o in zip(names, options, strict=True)):
        # one motion for every point (a grid of model parameters): no batch axis
        fh, fv = hand_trajectories(names[:1], t, options[:1])
        return {"F_H": (t, fh[:, 0]), "F_V": (t, fv[:, 0])}
    fh, fv = hand_trajectories(names, t, options)
    h = (t, fh)
    if all(n == "frequency" for n in names):  # F_V = F_H: one input, gridded and stored once
        return {"F_H": h, "F_V": h}
    return {"F_H": h, "F_V": (t, fv)}


def forcing_inputs(points: Sequence[dict], t_end: float, dt: float) -> dict:
    """``F = amplitude·sin(2π·hz·t)`` per point (keys ``"forcing.hz"``, default 0.5 Hz, and
    ``"forcing.amplitude"``, default 1): the forced RS pair's input, e.g. for Arnold tongues."""
    t = np.arange(int(round(t_end / dt)) + 2) * dt
    cols = [pt.get("forcing.amplitude", 1.0) * np.sin(2 * np.pi * pt.get("forcing.hz", 0.5) * t)
            for pt in points]
    return {"F": (t, cols[0] if len(points) == 1 else np.stack(cols, -1))}


# -- one chunk ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Job:
    model: ModelSpec
    t_end: float
    dt: float
    method: str
    record: tuple[str, ...]
    record_every: int
    inputs: str | None  # "module:function" builder, or None
    const_inputs: tuple  # ((name, value), ...) used when no builder
    backend: str
    metrics: str | None  # "module:function"(SimResult, points) -> {name: (B, ...)}


def run_chunk(job: _Job, points: list[dict]) -> dict[str, np.ndarray]:
    """Simulate ``points`` as one batch; arrays with a leading axis of ``len(points)``."""
    compiled = _compiled(job.model, job.dt)
    B = len(points)
    params: dict[str, np.ndarray] = {}
    x0: dict[str, np.ndarray] = {}
    keys = sorted({k for pt in points for k in pt})
    for k in keys:
        if k == "scenario" or k.startswith(("scenario.", "forcing.")):
            continue
        vals = [pt.get(k, np.nan) for pt in points]
        if any(isinstance(v, float) and math.isnan(v) for v in vals):
            raise ParameterError(f"sweep: key {k!r} is missing from some points of a chunk")
        arr = np.asarray(vals, dtype=float)
        if k.startswith("x0:"):
            x0[k[3:]] = arr
        else:
            params[k] = arr
    if job.inputs:
        inputs = _resolve(job.inputs, "inputs")(points, job.t_end, job.dt)
    else:
        inputs = dict(job.const_inputs)
    res = compiled.simulate(job.t_end, job.dt, inputs=inputs, params=params or None,
                            x0=x0 or None, method=job.method, batch=B,
                            record=list(job.record) or None, record_every=job.record_every,
                            progress=False, backend=job.backend)
    if job.metrics:
        out = _resolve(job.metrics, "metrics")(res, points)
        return {k: np.asarray(v) for k, v in out.items()}
    out = {"time": res.time}
    for name in job.record or res.names:
        out[name] = np.moveaxis(np.asarray(res[name]), 1, 0)  # (B, T, ...)
    out["guards"] = np.array([res.guards[g] for g in sorted(res.guards)], dtype=np.int64)
    return out


@dataclass(frozen=True)
class _Points:
    """A chunk's points as one opaque task argument (Dask would walk every point's dict
    looking for futures)."""

    points: list[dict]


def _chunk_task(job: _Job, points: list[dict] | _Points, index: int) -> tuple[int, dict]:
    if isinstance(points, _Points):
        points = points.points
    return index, run_chunk(job, points)


# -- results and checkpoints -------------------------------------------------------------------

@dataclass
class SweepResult:
    """The points and, per output name, an array whose first axis runs over the points.

    ``time`` is the recorded time grid (when traces were recorded); ``computed`` lists the
    chunk indices run by this call (the rest came from the checkpoint).
    """

    points: list[dict]
    values: dict[str, np.ndarray]
    time: np.ndarray | None
    computed: list[int]
    chunks: list[tuple[int, int]]

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.values[name]
        except KeyError:
            raise KeyError(f"no output {name!r} in the sweep; have {', '.join(self.values)}") \
                from None

    def save(self, path: str | Path) -> Path:
        """Write the result to ``path`` exactly (no suffix added), atomically."""
        path = Path(path)
        extra = {"time": self.time} if self.time is not None else {}
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, points=np.array(json.dumps(self.points)), **extra, **self.values)
        return path


def _digest(obj, h) -> None:
    """Feed ``obj`` (nested tuples/lists/dicts of numbers, strings and arrays) into ``h``."""
    if isinstance(obj, np.ndarray):
        h.update(f"a{obj.dtype}{obj.shape}".encode())
        h.update(np.ascontiguousarray(obj).tobytes())
    elif isinstance(obj, (list, tuple)):
        h.update(f"l{len(obj)}".encode())
        for o in obj:
            _digest(o, h)
    elif isinstance(obj, dict):
        _digest(sorted(obj.items(), key=lambda kv: str(kv[0])), h)
    else:
        h.update(repr(obj).encode() + b"\0")


def _sweep_key(job: _Job, points: list[dict], chunks) -> str:
    h = hashlib.sha256()
    _digest([job.model.key(), job.t_end, job.dt, job.method, job.record, job.record_every,
             job.inputs, job.const_inputs, job.metrics, job.backend, points, chunks], h)
    return h.hexdigest()[:24]


#: Keys of a chunk file that identify it: the sweep's key and the chunk's point range [a, b).
CHUNK_KEY, CHUNK_RANGE = "_sweep_key", "_point_range"


def _save_chunk(folder: Path, index: int, data: dict, key: str, span: tuple[int, int]) -> None:
    with atomic_path(folder / f"chunk-{index:05d}.npz") as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **data, **{CHUNK_KEY: np.array(key),
                                CHUNK_RANGE: np.array(span, dtype=np.int64)})


def _load_chunk(folder: Path, index: int, key: str, span: tuple[int, int]) -> dict | None:
    """The chunk's arrays, or None (with a warning) if the file is missing, torn, from another
    sweep or holds another range of points: that chunk is then recomputed."""
    path = folder / f"chunk-{index:05d}.npz"
    if not path.exists():
        return None
    try:
        with np.load(path) as z:
            data = {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - any unreadable file (BadZipFile, zlib, …) is torn
        log.warning("sweep checkpoint %s is torn or unreadable (%s); recomputing it", path,
                    type(exc).__name__)
        return None
    got_key = data.pop(CHUNK_KEY, None)
    got_span = data.pop(CHUNK_RANGE, None)
    if got_key is None or str(got_key) != key:
        log.warning("sweep checkpoint %s belongs to another sweep (key %s, this one %s); "
                    "recomputing it", path, None if got_key is None else str(got_key), key)
        return None
    if got_span is None or tuple(int(v) for v in got_span) != tuple(span):
        log.warning("sweep checkpoint %s holds points %s, chunk %d is points %s (a duplicated "
                    "or moved chunk); recomputing it", path,
                    None if got_span is None else list(map(int, got_span)), index, list(span))
        return None
    rows = span[1] - span[0]
    bad = [k for k, v in data.items() if k not in ("time", "guards") and
           (v.ndim == 0 or v.shape[0] != rows)]
    if bad:
        log.warning("sweep checkpoint %s: %s do not have %d rows; recomputing it", path,
                    ", ".join(bad), rows)
        return None
    return data


def _read_manifest(manifest: Path) -> dict:
    fix = (f"delete {manifest} (the chunks carry their own identity and are checked again) "
           "or use another checkpoint folder")
    try:
        old = json.loads(manifest.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ParameterError(f"sweep checkpoint manifest {manifest} is unreadable ({exc}); "
                             f"{fix}") from None
    if not isinstance(old, dict) or not isinstance(old.get("key"), str):
        raise ParameterError(f"sweep checkpoint manifest {manifest} is not a sweep manifest "
                             f"(expected an object with a \"key\", got {str(old)[:60]}); {fix}")
    return old


# -- memory ------------------------------------------------------------------------------------

#: Bytes a point costs in Python (a dict) per key, and per point.
POINT_BYTES, POINT_KEY_BYTES = 250, 120


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux MemAvailable), or None."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def recorded_values(model: ModelSpec, dt: float, record: Iterable[str] | None) -> int:
    """Values one run records per sample: one per element of each signal in ``record`` (a
    vector signal counts its elements), or every column when ``record`` is empty."""
    return len(record_names(_compiled(model, dt).system, list(record or ()) or None))


def estimate_bytes(n_points: int, n_keys: int, n_signals: int, n_samples: int) -> int:
    """Peak memory of a sweep's points and result: the points, plus the traces twice (the
    chunks and their concatenation); ``n_signals`` counts recorded values (signal elements,
    :func:`recorded_values`)."""
    return (n_points * (POINT_BYTES + POINT_KEY_BYTES * n_keys)
            + 2 * 8 * n_points * n_signals * n_samples)


def check_memory(n_points: int, n_keys: int, n_signals: int, n_samples: int,
                 available: int | None = None) -> int:
    """Refuse (ParameterError naming the size and what reduces it) a sweep that would not fit
    in 80 % of the available memory; returns the estimate in bytes."""
    need = estimate_bytes(n_points, n_keys, n_signals, n_samples)
    have = available_memory() if available is None else available
    if have is not None and need > 0.8 * have:
        raise ParameterError(
            f"sweep: {n_points} points × {n_signals} recorded values × {n_samples} samples "
            f"need about {_gib(need)} of memory, {_gib(have)} is available; reduce it with "
            "--record (fewer signals), --record-every (fewer samples), a metrics function "
            "(metrics=, one number per point) or fewer points"
        )
    return need


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB" if n >= 2**27 else f"{n / 2**20:.3g} MiB"


def samples_of(t_end: float, dt: float, record_every: int) -> int:
    """Number of recorded samples of a run (t = 0 included)."""
    return int(round(t_end / dt)) // record_every + 1


# -- the driver --------------------------------------------------------------------------------

#: Default chunk bounds: at most MAX_CHUNK points (a chunk's inputs and traces are in memory at
#: once), at least MIN_CHUNK (below that a task's fixed costs, a process or a Dask round trip,
#: outweigh its simulations).
MAX_CHUNK, MIN_CHUNK = 250, 16


def run_sweep(
    model: ModelSpec | str,
    points: Sequence[dict],
    *,
    t_end: float,
    dt: float,
    method: str = "rk4",
    record: Iterable[str] | None = None,
    record_every: int = 1,
    inputs: str | Mapping[str, Any] | None = "cpgblocks.sweep:scenario_inputs",
    metrics: str | None = None,
    chunk_size: int | None = None,
    workers: int | None = None,
    scheduler: str | Any | None = None,
    checkpoint: str | Path | None = None,
    progress: bool | None = None,
    backend: str = "auto",
) -> SweepResult:
    """Run every point; see the module docstring.

    ``inputs``: an input builder ``"module:function"(points, t_end, dt)`` or one mapping for all
    points. ``metrics``: ``"module:function"(SimResult, points) -> {name: array (B, ...)}``
    reduces each batch (default: the recorded traces, shape (points, samples)). ``workers``
    local processes (default: the CPU count; 1 runs in this process). ``scheduler``: a Dask
    scheduler address or a ``distributed.Client``; the chunks then run on that cluster.
    ``checkpoint``: a folder; finished chunks are kept there and reused on the next call.
    """
    if isinstance(model, str):
        model = ModelSpec(model)
    points = [dict(p) for p in points]
    if not points:
        raise ParameterError("sweep: no points to run")
    if not (isinstance(record_every, int) and record_every >= 1):
        raise ParameterError(f"sweep: record_every = {record_every!r} must be a positive integer")
    n = len(points)
    nproc = workers if workers is not None else (os.cpu_count() or 1)
    if not (isinstance(nproc, int) and nproc >= 1):
        raise ParameterError(f"sweep: workers = {workers!r} must be a positive integer")
    if chunk_size is None:  # two chunks per worker (a Dask cluster counts as 8), bounded
        lanes = nproc if scheduler is None else 8
        chunk_size = min(MAX_CHUNK, max(MIN_CHUNK, math.ceil(n / (2 * lanes))))
    if not (isinstance(chunk_size, int) and chunk_size >= 1):
        raise ParameterError(f"sweep: chunk_size = {chunk_size!r} must be a positive integer")
    builder = inputs if isinstance(inputs, str) else None
    const = tuple(sorted((inputs or {}).items())) if not isinstance(inputs, str) else ()
    job = _Job(model, float(t_end), float(dt), method, tuple(record or ()), record_every,
               builder, const, backend, metrics)
    chunks = [(i, min(i + chunk_size, n)) for i in range(0, n, chunk_size)]
    if metrics is None:
        check_memory(n, len({k for p in points for k in p}),
                     recorded_values(model, job.dt, job.record),
                     samples_of(job.t_end, job.dt, record_every))

    folder = Path(checkpoint) if checkpoint is not None else None
    done: dict[int, dict] = {}
    key = _sweep_key(job, points, chunks)
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
        manifest = folder / "sweep.json"
        if manifest.exists():
            old = _read_manifest(manifest)
            if old.get("key") != key:
                raise ParameterError(
                    f"checkpoint folder {folder} holds another sweep (key {old.get('key')}, "
                    f"this one {key}); use another folder or delete it"
                )
        else:
            write_text(manifest, json.dumps({"key": key, "points": n, "chunks": chunks,
                                             "t_end": t_end, "dt": dt, "model": model.key()}))
        for i in range(len(chunks)):
            data = _load_chunk(folder, i, key, chunks[i])
            if data is not None:
                done[i] = data
        if done:
            log.info("sweep: %d of %d chunks from the checkpoint %s", len(done), len(chunks),
                     folder)
    todo = [i for i in range(len(chunks)) if i not in done]
    show = progress if progress is not None else sys.stderr.isatty()
    bar = None
    if show and todo:
        bar = tqdm(total=n, initial=n - sum(chunks[i][1] - chunks[i][0] for i in todo),
                   unit="sim", desc="sweep")

    def finished(i: int, data: dict) -> None:
        done[i] = data
        if folder is not None:
            _save_chunk(folder, i, data, key, chunks[i])
        if bar is not None:
            bar.update(chunks[i][1] - chunks[i][0])

    try:
        if not todo:
            pass
        elif scheduler is not None:
            _run_dask(scheduler, job, points, chunks, todo, finished, key)
        elif nproc == 1 or len(todo) == 1:
            for i in todo:
                a, b = chunks[i]
                finished(i, run_chunk(job, points[a:b]))
        else:
            _run_local(nproc, job, points, chunks, todo, finished)
    except KeyboardInterrupt as exc:  # SIGINT/SIGTERM: say what is kept on disk
        exc.kept = (f"{len(done)} of {len(chunks)} sweep chunks kept in {folder} "
                    "(run the same sweep again to resume)" if folder is not None else
                    "nothing kept (no checkpoint folder; --checkpoint DIR makes sweeps "
                    "resumable)")
        raise
    finally:
        if bar is not None:
            bar.close()
    return _assemble(points, chunks, done, todo)


def _run_local(nproc, job, points, chunks, todo, finished) -> None:
    # fork shares the parent's imports; each worker compiles the diagram once (lru_cache)
    fork = "fork" in mp.get_all_start_methods()
    ctx = mp.get_context("fork" if fork else "spawn")
    if fork:  # compile (and build the native library) once, before the workers start
        compiled = _compiled(job.model, job.dt)
        if job.backend != "python":
            try:
                native_model(compiled)
            except Exception as exc:  # noqa: BLE001 - the workers fall back and log it
                log.info("sweep: no native library (%s)", exc)
    with ProcessPoolExecutor(max_workers=min(nproc, len(todo)), mp_context=ctx,
                             initializer=init_worker, initargs=(os.getpid(),)) as pool, \
            stop_new_workers():  # an interrupt stops the workers now, not after their chunk
        pending = {pool.submit(_chunk_task, job, points[chunks[i][0]:chunks[i][1]], i)
                   for i in todo}
        while pending:
            ready, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in ready:
                i, data = f.result()
                finished(i, data)


def _run_dask(scheduler, job, points, chunks, todo, finished, key: str) -> None:
    distributed = require("dask", "distributed")
    Client, as_completed = distributed.Client, distributed.as_completed
    own = not hasattr(scheduler, "submit")
    client = Client(scheduler) if own else scheduler
    try:
        futures = [client.submit(_chunk_task, job, _Points(points[chunks[i][0]:chunks[i][1]]), i,
                                 key=f"cpgblocks-sweep-{key}-{i}",
                                 pure=False)
                   for i in todo]
        for fut in as_completed(futures):
            i, data = fut.result()
            finished(i, data)
    finally:
        if own:
            client.close()


def _assemble(points, chunks, done, todo) -> SweepResult:
    names = list(done[0])
    time = done[0].get("time")
    values = {}
    for name in names:
        if name in ("time", "guards"):
            continue
        values[name] = np.concatenate([done[i][name] for i in range(len(chunks))], axis=0)
    if "guards" in done[0]:
        values["guards"] = np.sum([done[i]["guards"] for i in range(len(chunks))], axis=0)
    return SweepResult(points, values, time, sorted(todo), chunks)
