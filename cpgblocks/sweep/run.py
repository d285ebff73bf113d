"""The sweep driver: chunks run locally over processes or on a Dask cluster, checkpointed."""

from __future__ import annotations

import json
import logging
import math
import multiprocessing as mp
import os
import sys
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from cpgblocks.core.atomic import DISK_ERRORS, atomic_path, write_text
from cpgblocks.core.errors import ParameterError, WriteError
from cpgblocks.core.workers import init_worker, stop_new_workers
from cpgblocks.extras import require
from cpgblocks.native.simulate import native_model
from cpgblocks.sweep.checkpoint import load_chunk, read_manifest, save_chunk, sweep_key
from cpgblocks.sweep.chunk import ChunkPoints, Job, ModelSpec, chunk_task, compiled_model, run_chunk
from cpgblocks.sweep.memory import check_memory, recorded_values, samples_of

log = logging.getLogger(__name__)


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
            np.savez(fh, points=np.array(json.dumps(self.points)), **point_arrays(self.points),
                     **extra, **self.values)
        return path


def point_arrays(points: Sequence[dict]) -> dict[str, np.ndarray]:
    """The points as arrays: ``point_names`` (the numeric keys) and ``point_values`` (points ×
    names, NaN where a point lacks a key), and ``point_scenario`` when the points have one;
    ``points`` itself stays the JSON text of the list of points."""
    names = sorted({k for p in points for k, v in p.items() if not isinstance(v, str)})
    out = {"point_names": np.array(names, dtype=str),
           "point_values": np.array([[float(p.get(k, np.nan)) for k in names] for p in points],
                                    dtype=float).reshape(len(points), len(names))}
    if any("scenario" in p for p in points):
        out["point_scenario"] = np.array([str(p.get("scenario", "")) for p in points])
    return out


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
    _positive_int("record_every", record_every)
    nproc = workers if workers is not None else (os.cpu_count() or 1)
    _positive_int("workers", nproc, workers)
    builder = inputs if isinstance(inputs, str) else None
    const = tuple(sorted((inputs or {}).items())) if not isinstance(inputs, str) else ()
    job = Job(model, float(t_end), float(dt), method, tuple(record or ()), record_every,
              builder, const, backend, metrics)
    chunks = chunk_spans(len(points), chunk_size, nproc if scheduler is None else 8)
    if metrics is None:
        check_memory(len(points), len({k for p in points for k in p}),
                     recorded_values(model, job.dt, job.record),
                     samples_of(job.t_end, job.dt, record_every))
    folder = Path(checkpoint) if checkpoint is not None else None
    key = sweep_key(job, points, chunks)
    done = _resume(folder, key, job, chunks) if folder is not None else {}
    todo = [i for i in range(len(chunks)) if i not in done]
    show = progress if progress is not None else sys.stderr.isatty()
    bar = None
    if show and todo:
        bar = tqdm(total=len(points), initial=len(points) - sum(chunks[i][1] - chunks[i][0]
                                                                 for i in todo),
                   unit="sim", desc="sweep")

    def finished(i: int, data: dict) -> None:
        done[i] = data
        if folder is not None:
            save_chunk(folder, i, data, key, chunks[i])
        if bar is not None:
            bar.update(chunks[i][1] - chunks[i][0])

    try:
        _run_chunks(scheduler, nproc, job, points, chunks, todo, finished, key)
    except OSError as exc:
        error = _checkpoint_error(exc, folder, key, chunks)
        if error is None:
            raise
        raise error from exc
    except KeyboardInterrupt as exc:  # SIGINT/SIGTERM: say what is kept on disk
        exc.kept = (f"{_on_disk(folder, key, chunks) if folder is not None else 0} of "
                    f"{len(chunks)} sweep chunks kept in {folder} "
                    "(run the same sweep again to resume)" if folder is not None else
                    "nothing kept (no checkpoint folder; --checkpoint DIR makes sweeps "
                    "resumable)")
        raise
    finally:
        if bar is not None:
            bar.close()
    return _assemble(points, chunks, done, todo)


def _checkpoint_error(exc: OSError, folder: Path | None, key: str, chunks) -> WriteError | None:
    """The error of a checkpoint that could not be written (a full disk), saying what is kept;
    None for another error (raised as it is)."""
    if folder is None or (not isinstance(exc, WriteError) and exc.errno not in DISK_ERRORS):
        return None
    return WriteError(f"sweep: cannot write the checkpoint in {folder}: "
                      f"{getattr(exc.__cause__, 'strerror', None) or exc}; "
                      f"{_on_disk(folder, key, chunks)} of {len(chunks)} chunks kept there "
                      "(free space and run the same sweep again to resume)")


def _on_disk(folder: Path, key: str, chunks) -> int:
    """How many chunks of this sweep the checkpoint folder holds whole (read back, not
    counted in memory: a save that failed kept nothing)."""
    return sum(load_chunk(folder, i, key, chunks[i], quiet=True) is not None
               for i in range(len(chunks)))


def _positive_int(name: str, value, given=None) -> None:
    if not (isinstance(value, int) and value >= 1):
        raise ParameterError(f"sweep: {name} = {value if given is None else given!r} must be a "
                             "positive integer")


def chunk_spans(n: int, chunk_size: int | None, lanes: int) -> list[tuple[int, int]]:
    """The [a, b) point ranges of the chunks: ``chunk_size`` points each, or by default two
    chunks per lane (a worker; a Dask cluster counts as 8), within MIN_CHUNK..MAX_CHUNK."""
    if chunk_size is None:
        chunk_size = min(MAX_CHUNK, max(MIN_CHUNK, math.ceil(n / (2 * lanes))))
    _positive_int("chunk_size", chunk_size)
    return [(i, min(i + chunk_size, n)) for i in range(0, n, chunk_size)]


def _resume(folder: Path, key: str, job: Job, chunks) -> dict[int, dict]:
    """The chunks the checkpoint ``folder`` already holds for this sweep (its manifest written
    on the first run, checked on the next)."""
    folder.mkdir(parents=True, exist_ok=True)
    manifest = folder / "sweep.json"
    if manifest.exists():
        old = read_manifest(manifest)
        if old.get("key") != key:
            raise ParameterError(
                f"checkpoint folder {folder} holds another sweep (key {old.get('key')}, "
                f"this one {key}); use another folder or delete it"
            )
    else:
        write_text(manifest, json.dumps({"key": key, "points": chunks[-1][1], "chunks": chunks,
                                         "t_end": job.t_end, "dt": job.dt,
                                         "model": job.model.key()}))
    done = {}
    for i in range(len(chunks)):
        data = load_chunk(folder, i, key, chunks[i])
        if data is not None:
            done[i] = data
    if done:
        log.info("sweep: %d of %d chunks from the checkpoint %s", len(done), len(chunks), folder)
    return done


def _run_chunks(scheduler, nproc, job, points, chunks, todo, finished, key) -> None:
    """Run the ``todo`` chunks on a Dask cluster, in this process or over local workers."""
    if not todo:
        return
    if scheduler is not None:
        _run_dask(scheduler, job, points, chunks, todo, finished, key)
    elif nproc == 1 or len(todo) == 1:
        for i in todo:
            a, b = chunks[i]
            finished(i, run_chunk(job, points[a:b]))
    else:
        _run_local(nproc, job, points, chunks, todo, finished)


def _run_local(nproc, job, points, chunks, todo, finished) -> None:
    # fork shares the parent's imports; each worker compiles the diagram once (lru_cache)
    fork = "fork" in mp.get_all_start_methods()
    ctx = mp.get_context("fork" if fork else "spawn")
    if fork:  # compile (and build the native library) once, before the workers start
        compiled = compiled_model(job.model, job.dt)
        if job.backend != "python":
            try:
                native_model(compiled)
            except Exception as exc:  # the workers fall back and log it
                log.info("sweep: no native library (%s)", exc)
    with ProcessPoolExecutor(max_workers=min(nproc, len(todo)), mp_context=ctx,
                             initializer=init_worker, initargs=(os.getpid(),)) as pool, \
            stop_new_workers():  # an interrupt stops the workers now, not after their chunk
        pending = {pool.submit(chunk_task, job, points[chunks[i][0]:chunks[i][1]], i)
                   for i in todo}
        failed = None
        while pending:
            ready, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in ready:
                if f.cancelled() or failed is not None:
                    continue
                i, data = f.result()
                try:
                    finished(i, data)
                except OSError as exc:
                    # A checkpoint that cannot be written (a full disk): start no more chunks
                    # and let the running ones end, so the pool shuts down cleanly; killing
                    # workers mid-write can leave its queues blocked for ever.
                    failed = exc
                    for other in pending:
                        other.cancel()
    if failed is not None:
        raise failed


def _run_dask(scheduler, job, points, chunks, todo, finished, key: str) -> None:
    distributed = require("dask", "distributed")
    Client, as_completed = distributed.Client, distributed.as_completed
    own = not hasattr(scheduler, "submit")
    client = Client(scheduler) if own else scheduler
    try:
        futures = [client.submit(chunk_task, job, ChunkPoints(points[chunks[i][0]:chunks[i][1]]), i,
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
        if name in ("time", "guards", "guard_names"):
            continue
        values[name] = np.concatenate([done[i][name] for i in range(len(chunks))], axis=0)
    if "guards" in done[0]:
        values["guards"] = np.sum([done[i]["guards"] for i in range(len(chunks))], axis=0)
        if "guard_names" in done[0]:  # chunks checkpointed before the names were kept lack them
            values["guard_names"] = done[0]["guard_names"]
    return SweepResult(points, values, time, sorted(todo), chunks)
