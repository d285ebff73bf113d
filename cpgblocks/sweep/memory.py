"""A sweep's memory, estimated before anything runs, and the refusal of one that would not fit."""

from __future__ import annotations

import os
from collections.abc import Iterable

from cpgblocks.core.errors import ParameterError
from cpgblocks.core.run import record_names
from cpgblocks.sweep.chunk import ModelSpec, compiled_model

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
    return len(record_names(compiled_model(model, dt).system, list(record or ()) or None))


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
