"""One chunk of a sweep: how a worker builds the model and runs its points as one batch."""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from cpgblocks.core.errors import ParameterError
from cpgblocks.core.model_ref import Settings, load_model, resolve_callable
from cpgblocks.sweep.inputs import expression_inputs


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


def resolve_builder(ref: str, what: str) -> Callable:
    """The input builder or metrics function ``ref``, found as every command finds a model."""
    return resolve_callable(ref)


@lru_cache(maxsize=4)
def compiled_model(spec: ModelSpec, dt: float):
    """One compiled diagram per worker process and model (the native library loads once)."""
    return spec.build().compile(dt=dt)


@dataclass(frozen=True)
class Job:
    """What every chunk of one sweep shares (pickled to each worker; hashed into its key)."""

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


def run_chunk(job: Job, points: list[dict]) -> dict[str, np.ndarray]:
    """Simulate ``points`` as one batch; arrays with a leading axis of ``len(points)``."""
    compiled = compiled_model(job.model, job.dt)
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
        inputs = resolve_builder(job.inputs, "inputs")(points, job.t_end, job.dt)
    else:
        inputs = expression_inputs(compiled.diagram, dict(job.const_inputs))
    res = compiled.simulate(job.t_end, job.dt, inputs=inputs, params=params or None,
                            x0=x0 or None, method=job.method, batch=B,
                            record=list(job.record) or None, record_every=job.record_every,
                            progress=False, backend=job.backend)
    if job.metrics:
        out = resolve_builder(job.metrics, "metrics")(res, points)
        return {k: np.asarray(v) for k, v in out.items()}
    out = {"time": res.time}
    for name in job.record or res.names:
        out[name] = np.moveaxis(np.asarray(res[name]), 1, 0)  # (B, T, ...)
    out["guards"] = np.array([res.guards[g] for g in sorted(res.guards)], dtype=np.int64)
    out["guard_names"] = np.array(sorted(res.guards), dtype=str)
    return out


@dataclass(frozen=True)
class ChunkPoints:
    """A chunk's points as one opaque task argument (Dask would walk every point's dict
    looking for futures)."""

    points: list[dict]


def chunk_task(job: Job, points: list[dict] | ChunkPoints, index: int) -> tuple[int, dict]:
    if isinstance(points, ChunkPoints):
        points = points.points
    return index, run_chunk(job, points)
