"""A sweep's checkpoint folder: its manifest and one file per finished chunk, each carrying
the sweep's key and its range of points so that a torn, foreign or moved chunk is recomputed."""

from __future__ import annotations

import hashlib
import json
import logging
from pathlib import Path

import numpy as np

from cpgblocks.core.atomic import atomic_path
from cpgblocks.core.errors import ParameterError

log = logging.getLogger(__name__)


def digest(obj, h) -> None:
    """Feed ``obj`` (nested tuples/lists/dicts of numbers, strings and arrays) into ``h``."""
    if isinstance(obj, np.ndarray):
        h.update(f"a{obj.dtype}{obj.shape}".encode())
        h.update(np.ascontiguousarray(obj).tobytes())
    elif isinstance(obj, (list, tuple)):
        h.update(f"l{len(obj)}".encode())
        for o in obj:
            digest(o, h)
    elif isinstance(obj, dict):
        digest(sorted(obj.items(), key=lambda kv: str(kv[0])), h)
    else:
        h.update(repr(obj).encode() + b"\0")


def sweep_key(job, points: list[dict], chunks) -> str:
    h = hashlib.sha256()
    digest([job.model.key(), job.t_end, job.dt, job.method, job.record, job.record_every,
             job.inputs, job.const_inputs, job.metrics, job.backend, points, chunks], h)
    return h.hexdigest()[:24]


#: Keys of a chunk file that identify it: the sweep's key and the chunk's point range [a, b).
CHUNK_KEY, CHUNK_RANGE = "_sweep_key", "_point_range"


def save_chunk(folder: Path, index: int, data: dict, key: str, span: tuple[int, int]) -> None:
    with atomic_path(folder / f"chunk-{index:05d}.npz") as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **data, **{CHUNK_KEY: np.array(key),
                                CHUNK_RANGE: np.array(span, dtype=np.int64)})


def load_chunk(folder: Path, index: int, key: str, span: tuple[int, int],
               quiet: bool = False) -> dict | None:
    """The chunk's arrays, or None (with a warning) if the file is missing, torn, from another
    sweep or holds another range of points: that chunk is then recomputed (``quiet``: no
    warning, for counting what is kept)."""
    warn = log.debug if quiet else log.warning
    path = folder / f"chunk-{index:05d}.npz"
    if not path.exists():
        return None
    try:
        with np.load(path) as z:
            data = {k: z[k] for k in z.files}
    except Exception as exc:  # any unreadable file (BadZipFile, zlib, …) is torn
        warn("sweep checkpoint %s is torn or unreadable (%s); recomputing it", path,
                    type(exc).__name__)
        return None
    got_key = data.pop(CHUNK_KEY, None)
    got_span = data.pop(CHUNK_RANGE, None)
    if got_key is None or str(got_key) != key:
        warn("sweep checkpoint %s belongs to another sweep (key %s, this one %s); "
                    "recomputing it", path, None if got_key is None else str(got_key), key)
        return None
    if got_span is None or tuple(int(v) for v in got_span) != tuple(span):
        warn("sweep checkpoint %s holds points %s, chunk %d is points %s (a duplicated "
                    "or moved chunk); recomputing it", path,
                    None if got_span is None else list(map(int, got_span)), index, list(span))
        return None
    rows = span[1] - span[0]
    bad = [k for k, v in data.items() if k not in ("time", "guards", "guard_names") and
           (v.ndim == 0 or v.shape[0] != rows)]
    if bad:
        warn("sweep checkpoint %s: %s do not have %d rows; recomputing it", path,
                    ", ".join(bad), rows)
        return None
    return data


def read_manifest(manifest: Path) -> dict:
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
