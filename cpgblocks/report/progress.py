"""Progress of a long part of the main job as lines with a count, the time so far and an ETA
(tqdm's meter), so that lines of parts running in parallel interleave readably."""

from __future__ import annotations

import time
from collections.abc import Callable

from tqdm import tqdm

METER = "{n_fmt}/{total_fmt} done, {elapsed} so far, ETA {remaining}"


class Steps:
    """``steps(label)`` says ``label`` as the next of ``total`` steps starts, with the meter of
    the steps done so far (the ETA is their average pace times the steps left)."""

    def __init__(self, say: Callable[[str], None], total: int):
        self.say, self.total, self.done = say, total, 0
        self.t0 = time.perf_counter()

    def __call__(self, label: str) -> None:
        elapsed = time.perf_counter() - self.t0
        meter = tqdm.format_meter(self.done, self.total, elapsed, bar_format=METER)
        self.say(f"    {label} ({meter})")
        self.done += 1
