"""Simulation results: every signal by ``"block.port"``, every state by ``"block.state"``."""

from __future__ import annotations

import csv
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

import numpy as np

from cpgblocks.core import result_views
from cpgblocks.core.atomic import atomic_path
from cpgblocks.core.errors import CpgBlocksError


@dataclass
class SimResult:
    """Time series on the recorded grid.

    ``columns`` maps each scalar signal name to an array of shape ``(T,)`` (single run) or
    ``(T, B)`` (batch). A vector port ``"b.p"`` is also reachable as a whole, shape ``(T, n)``
    or ``(T, B, n)``. ``guards`` counts, per numeric guard, the steps where it engaged
    (summed over the batch); ``guards_first`` gives each engaged guard's first such step as a
    time (s), the earliest member's in a batch.
    """

    time: np.ndarray
    columns: dict[str, np.ndarray]
    guards: dict[str, int] = field(default_factory=dict)
    aliases: dict[str, str] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    #: Each column's unit (as its port or state declares it); ``time`` is in s.
    units: dict[str, str] = field(default_factory=dict)
    #: The time (s) of the first step on which each engaged guard engaged.
    guards_first: dict[str, float] = field(default_factory=dict)

    @property
    def names(self) -> list[str]:
        return list(self.columns)

    def __contains__(self, name: str) -> bool:
        try:
            self[name]
        except KeyError:
            return False
        return True

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        name = self.aliases.get(name, name)
        if name in self.columns:
            return self.columns[name]
        elems = [k for k in self.columns if k.startswith(name + "[")]
        if elems:
            elems.sort(key=lambda k: int(k[len(name) + 1:-1]))
            return np.stack([self.columns[k] for k in elems], axis=-1)
        raise KeyError(
            f"no signal {name!r} in the result; recorded: {', '.join(list(self.columns)[:12])}"
            + (" …" if len(self.columns) > 12 else "")
        )

    def unit(self, name: str) -> str:
        """The unit of signal ``name`` (``"1"`` where none is declared)."""
        if name == "time":
            return "s"
        name = self.aliases.get(name, name)
        if name not in self.units and name not in self.columns:
            first = next((k for k in self.columns if k.startswith(name + "[")), name)
            return self.units.get(first, "1")
        return self.units.get(name, "1")

    def __repr__(self) -> str:
        return result_views.describe(self)

    def _repr_html_(self) -> str:
        return result_views.html_table(self)

    def plot(self, *signals: str, ax=None, member: int | None = None):
        """Plot ``signals`` (default: up to 8 of them) against time on ``ax`` (default: a new
        figure), one axis label per unit; returns the matplotlib axes."""
        return result_views.plot(self, signals, ax, member)

    def to_pandas(self, member: int | None = None):
        """A pandas DataFrame indexed by time, one column per signal (needs the ``pandas``
        extra); its ``attrs["units"]`` maps each column to its unit."""
        if _require is None:  # pragma: no cover - importing cpgblocks installs it
            raise CpgBlocksError("no extras check installed; import cpgblocks.extras")
        return result_views.to_pandas(self, _require("pandas"), member)

    @property
    def guards_engaged(self) -> dict[str, int]:
        """Only the guards that engaged at least once."""
        return {k: v for k, v in self.guards.items() if v}

    def to_structured(self, member: int | None = None) -> np.ndarray:
        """A numpy structured array with a ``time`` field, as fmpy returns.

        For a batch, ``member`` picks one run.
        """
        cols = {}
        for k, v in self.columns.items():
            if v.ndim == 2:
                if member is None:
                    raise ValueError("batch result: pass member=i to pick one run")
                v = v[:, member]
            cols[k] = v
        dtype = [("time", float)] + [(k, float) for k in cols]
        out = np.empty(len(self.time), dtype=dtype)
        out["time"] = self.time
        for k, v in cols.items():
            out[k] = v
        return out

    def to_csv(self, path: str | Path, member: int | None = None, units: bool = True) -> Path:
        """Write one column per signal, ``time`` first; with ``units`` each header cell carries
        its unit in brackets, ``time [s]`` (:func:`~cpgblocks.core.result_views.header_cell`;
        readers split it off with :func:`~cpgblocks.core.result_views.split_header`)."""
        arr = self.to_structured(member)
        path = Path(path)
        with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow([result_views.header_cell(n, self.unit(n)) if units else n
                        for n in arr.dtype.names])
            for row in arr:
                w.writerow([repr(float(v)) for v in row])
        return path


#: The optional extras' check (:func:`cpgblocks.extras.require`), which imports core: it
#: installs itself here on import, as the backend choice installs the simulator in compile.
_require: Callable[[str], ModuleType] | None = None


def use_extras(require: Callable[[str], ModuleType]) -> None:
    """Install the extras' ``require(extra)`` behind :meth:`SimResult.to_pandas`."""
    global _require
    _require = require
