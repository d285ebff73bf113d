"""Sweep points: a grid over axes, or uniform random draws over ranges."""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cpgblocks.core.errors import ParameterError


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
