"""Ways to look at a :class:`~cpgblocks.core.results.SimResult`: a one-line summary, an HTML
table for Jupyter, a matplotlib plot, a pandas DataFrame and the CSV header's unit cells.

matplotlib is imported on first use: every command imports this module, few of them plot,
and pyplot is slow to import. pandas (the ``pandas`` extra) comes checked by
:func:`cpgblocks.extras.require`, through :meth:`SimResult.to_pandas`.
"""

from __future__ import annotations

import html
import importlib
import re
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: the results module imports this one
    from cpgblocks.core.results import SimResult

#: Signals plotted when ``plot()`` is given none, and rows of the HTML table.
DEFAULT_PLOTTED = 8
HTML_ROWS = 40

#: ``name [unit]``: a signal name never holds a space, so ``b.p[0]`` (an element) is no unit.
_HEADER = re.compile(r"^(\S+) \[([^\[\]]*)\]$")


def header_cell(name: str, unit: str) -> str:
    """The CSV header cell of a column: ``lag.y [s]``."""
    return f"{name} [{unit}]"


def split_header(cell: str) -> tuple[str, str | None]:
    """``"lag.y [s]"`` -> ``("lag.y", "s")``; a cell without a unit -> ``(cell, None)``."""
    m = _HEADER.match(cell.strip())
    return (m.group(1), m.group(2)) if m else (cell.strip(), None)


def _batch(res: SimResult) -> int | None:
    first = next(iter(res.columns.values()), None)
    return first.shape[1] if first is not None and first.ndim == 2 else None


def _span(res: SimResult) -> str:
    t = res.time
    span = f"{len(t)} samples, t = {t[0]:g}…{t[-1]:g} s" if len(t) else "no samples"
    batch = _batch(res)
    return span + (f", batch {batch}" if batch else "")


def describe(res: SimResult) -> str:
    """``SimResult(1001 samples, t = 0…2 s, 5 signals: lag.y [s], …)``."""
    names = res.names
    shown = ", ".join(f"{n} [{res.unit(n)}]" for n in names[:6]) + (" …" if len(names) > 6
                                                                    else "")
    parts = [_span(res), f"{len(names)} signals: {shown}" if names else "no signals"]
    if res.guards_engaged:
        first = res.guards_first
        parts.append("guards engaged: " + ", ".join(
            f"{k} ({v}" + (f", first at t = {first[k]:g} s)" if k in first else ")")
            for k, v in res.guards_engaged.items()))
    return f"SimResult({', '.join(parts)})"


def _num(v: float) -> str:
    return f"{v:.4g}" if np.isfinite(v) else str(v)


def _row(res: SimResult, name: str) -> list[str]:
    v = np.asarray(res.columns[name], dtype=float)
    stats = ["–"] * 3
    if v.size:
        last = v[-1] if v.ndim == 1 else v[-1].mean()
        stats = [_num(float(x)) for x in (last, np.nanmin(v), np.nanmax(v))]
    return [html.escape(name), html.escape(res.unit(name))] + stats


def html_table(res: SimResult) -> str:
    """A small table of the signals: name, unit, final value, min and max."""
    rows = ["<tr>" + "".join(f"<td>{c}</td>" for c in _row(res, n)) + "</tr>"
            for n in res.names[:HTML_ROWS]]
    more = len(res.names) - HTML_ROWS
    if more > 0:
        rows.append(f"<tr><td colspan='5'>… {more} more</td></tr>")
    last = "final (batch mean)" if _batch(res) else "final"
    head = "".join(f"<th>{h}</th>" for h in ("signal", "unit", last, "min", "max"))
    return (f"<div><p>SimResult: {html.escape(_span(res))}</p><table><thead><tr>{head}</tr>"
            f"</thead><tbody>{''.join(rows)}</tbody></table></div>")


def plot(res: SimResult, signals: tuple[str, ...], ax=None, member: int | None = None):
    """Every signal against time on one axes; the y label names the units plotted."""
    names = list(signals) or res.names[:DEFAULT_PLOTTED]
    if ax is None:
        pyplot = importlib.import_module("matplotlib.pyplot")  # a required dependency, deferred
        _, ax = pyplot.subplots(figsize=(7, 3), layout="constrained")
    units = []
    for name in names:
        y = np.asarray(res[name], dtype=float)  # KeyError names the recorded signals
        unit = res.unit(name)
        units.append(unit)
        if y.ndim == 2 and member is not None:
            y = y[:, member]
        lines = ax.plot(res.time, y)
        lines[0].set_label(f"{name} [{unit}]")
        for line in lines[1:]:
            line.set_color(lines[0].get_color())
    ax.set_xlabel("time [s]")
    units = list(dict.fromkeys(units))
    ax.set_ylabel(units[0] if len(units) == 1 else "value [" + ", ".join(units) + "]")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", frameon=False)
    return ax


def to_pandas(res: SimResult, pd, member: int | None = None):
    """A DataFrame (of pandas module ``pd``) indexed by ``time`` (s); ``attrs["units"]`` gives
    each column's unit."""
    arr = res.to_structured(member)
    frame = pd.DataFrame({n: arr[n] for n in arr.dtype.names[1:]},
                         index=pd.Index(arr["time"], name="time"))
    frame.attrs["units"] = {n: res.unit(n) for n in frame.columns}
    return frame
