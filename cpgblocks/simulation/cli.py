"""``cpgblocks simulate MODEL``: run any diagram and write its traces (CSV or NPZ).

MODEL is ``package.module:factory`` or ``file.py:factory`` (:mod:`cpgblocks.core.model_ref`).
Each ``--input NAME=EXPR`` drives an external input with

* a constant (``0.5``; a vector port takes ``1,2,3``),
* ``sin:F[:AMP[:OFFSET]]``: ``OFFSET + AMP·sin(2π F t)`` (F in Hz),
* ``step:T0:V[:V0]``: ``V0`` (default 0) before ``T0`` s, ``V`` from then on,
* ``csv:FILE[:COLUMN]``: a column of a CSV file with a ``time`` column (linear interpolation;
  ``COLUMN`` may be left out when the file has one other column).

Inputs not given are held at 0, which the command says.
"""

from __future__ import annotations

import csv
import logging
import math
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from cpgblocks.core import atomic
from cpgblocks.core import cli_options as opts
from cpgblocks.core.errors import SimulationError, UsageError
from cpgblocks.core.model_ref import FORMS, load_model, parse_settings
from cpgblocks.core.result_views import split_header
from cpgblocks.core.run import METHODS, record_names, remedy
from cpgblocks.simulation import diverged_state

INPUT_FORMS = "a number (or n comma-separated numbers for a vector port), sin:F[:AMP[:OFFSET]], " \
              "step:T0:V[:V0] or csv:FILE[:COLUMN]"


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate", help="simulate a diagram of your own and write its traces",
        description=f"Simulate MODEL ({FORMS}: a function returning a Diagram or a block) on "
                    "the fixed-step scheduler and write every recorded signal to a CSV or NPZ "
                    "file. Inputs: " + INPUT_FORMS + ".")
    p.add_argument("model", metavar="MODEL", help=FORMS)
    opts.add(p, "t_end", required=True)
    opts.add(p, "dt")
    p.add_argument("--method", default="rk4", choices=METHODS, help="integrator")
    opts.add(p, "input", help="EXPR is " + INPUT_FORMS)
    opts.add(p, "set")
    opts.add(p, "record", everything="every signal")
    opts.add(p, "record_every")
    p.add_argument("--backend", default="native", choices=("native", "python", "auto"),
                   help="native: generated C (needs a C compiler); auto: native where "
                        "possible, else Python")
    opts.add(p, "out", required=True, suffixes=(".csv", ".npz"),
             help="its suffix picks the format")
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.set_defaults(func=_run)


def _numbers(text: str, what: str) -> list[float]:
    try:
        vals = [float(v) for v in text.split(",")]
    except ValueError:
        raise UsageError(f"{what}: {text!r} is not a number; expected {INPUT_FORMS}") from None
    if not all(math.isfinite(v) for v in vals):
        raise UsageError(f"{what}: {text!r} is not finite")
    return vals


def _csv_column(path: Path, column: str | None, what: str) -> tuple[np.ndarray, np.ndarray]:
    if not path.is_file():
        raise UsageError(f"{what}: CSV file {path} not found")
    try:
        with path.open(newline="", encoding="utf-8-sig") as fh:  # a BOM is not the header
            rows = list(csv.reader(fh))
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"{what}: cannot read {path}: {exc}") from None
    if len(rows) < 3:
        raise UsageError(f"{what}: {path} needs a header and at least 2 rows")
    header = [split_header(h)[0] for h in rows[0]]  # "lag.y [s]" (SimResult.to_csv) -> "lag.y"
    if "time" not in header:
        raise UsageError(f"{what}: {path} has no 'time' column (columns: {', '.join(header)})")
    others = [h for h in header if h != "time"]
    if column is None:
        if len(others) != 1:
            raise UsageError(f"{what}: {path} has columns {', '.join(others)}; name one as "
                             f"csv:{path}:COLUMN")
        column = others[0]
    if column not in header:
        raise UsageError(f"{what}: {path} has no column {column!r} (columns: "
                         f"{', '.join(others)})")
    ti, ci = header.index("time"), header.index(column)
    try:
        t = np.array([float(r[ti]) for r in rows[1:] if r])
        v = np.array([float(r[ci]) for r in rows[1:] if r])
    except (ValueError, IndexError):
        raise UsageError(f"{what}: {path} has a row that is not numbers in 'time' or "
                         f"{column!r}") from None
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
        raise UsageError(f"{what}: {path} has non-finite values")
    if np.any(np.diff(t) <= 0):
        raise UsageError(f"{what}: the 'time' column of {path} must increase strictly")
    return t, v


def _sine(t, f: float, amp: float, off: float):
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is reported as not finite
        return off + amp * np.sin(2 * np.pi * f * np.asarray(t))


def _per_element(fn: Callable[[np.ndarray], np.ndarray], size: int):
    if size == 1:
        return fn
    return lambda t: np.repeat(np.asarray(fn(t))[..., None], size, axis=-1)


def parse_input(item: str, ports: dict) -> tuple[str, object]:
    """``NAME=EXPR`` → (input name, value the scheduler accepts)."""
    name, eq, expr = item.partition("=")
    name, expr = name.strip(), expr.strip()
    what = f"--input {item!r}"
    if not eq or not name or not expr:
        raise UsageError(f"{what}: expected NAME=EXPR with EXPR {INPUT_FORMS}")
    if name not in ports:
        raise UsageError(f"{what}: the model has no input {name!r} (inputs: "
                         f"{', '.join(ports) or 'none'})")
    size = ports[name].size
    kind, _, rest = expr.partition(":")
    args = rest.split(":") if rest else []
    if kind == "sin":
        if not 1 <= len(args) <= 3:
            raise UsageError(f"{what}: expected sin:F[:AMP[:OFFSET]]")
        f, amp, off = (_numbers(a, what)[0] for a in args + ["1", "0"][len(args) - 1:])
        if f < 0:
            raise UsageError(f"{what}: frequency {f} Hz must be ≥ 0")
        return name, _per_element(lambda t: _sine(t, f, amp, off), size)
    if kind == "step":
        if not 2 <= len(args) <= 3:
            raise UsageError(f"{what}: expected step:T0:V[:V0]")
        t0, v, v0 = (_numbers(a, what)[0] for a in [*args, "0"][:3])
        return name, _per_element(lambda t: np.where(np.asarray(t) >= t0, v, v0), size)
    if kind == "csv":
        path, column = _csv_source(rest)
        t, v = _csv_column(path, column, what)
        if size > 1:
            v = np.repeat(v[:, None], size, axis=1)
        return name, (t, v)
    vals = _numbers(expr, what)
    if len(vals) not in (1, size):
        raise UsageError(f"{what}: input {name!r} has {size} elements; give 1 or {size} "
                         f"numbers, got {len(vals)}")
    return name, (vals[0] if len(vals) == 1 else np.array(vals))


def _csv_source(rest: str) -> tuple[Path, str | None]:
    """``FILE[:COLUMN]`` of ``csv:FILE[:COLUMN]`` (a file name may itself hold a colon)."""
    path, column = rest, None
    if not (rest.lower().endswith(".csv") or Path(rest).is_file()) and ":" in rest:
        path, _, column = rest.rpartition(":")
    return Path(path), column or None


def coverage_warnings(items, inputs: dict, t_end: float) -> list[str]:
    """One line for each ``--input NAME=csv:FILE`` of ``items`` (parsed into ``inputs``, name
    -> value) whose times do not cover the run [0, ``t_end``], naming the input, the file, the
    span covered and the run's: outside its times the scheduler holds the first or last value.
    ``simulate`` and ``sweep`` print them."""
    notes = []
    for item in items:
        name, _, expr = item.partition("=")
        kind, _, rest = expr.strip().partition(":")
        if kind == "csv":
            note = table_coverage(name.strip(), inputs[name.strip()], t_end,
                                  _csv_source(rest)[0])
            notes += [note] if note else []
    return notes


def table_coverage(name: str, value, t_end: float, source: Path | None = None) -> str | None:
    """A warning when a table input (a CSV's times and values, read from ``source``) does not
    cover the run [0, ``t_end``]: outside its times the scheduler holds the first or last
    value."""
    if not (isinstance(value, tuple) and len(value) == 2):
        return None
    t = np.asarray(value[0])
    gaps = []
    if t[0] > 0:
        gaps.append(f"before {t[0]:g} s its first value is held")
    if t[-1] < t_end:
        gaps.append(f"after {t[-1]:g} s its last value is held")
    if not gaps:
        return None
    table = f"the table {source}" if source is not None else "the table"
    return (f"warning: input {name!r}: {table} covers t = {t[0]:g} … {t[-1]:g} s of a run "
            f"of 0 … {t_end:g} s; {' and '.join(gaps)}")


def _grid_end(t_end: float, dt: float) -> None:
    n = round(t_end / dt)
    if n < 1 or abs(n * dt - t_end) > 1e-9 * max(1.0, t_end):
        lo = max(1, math.floor(t_end / dt))
        hi = max(lo + 1, math.ceil(t_end / dt))
        raise UsageError(f"--t-end {t_end} is not a whole number of steps of --dt {dt}; "
                         f"the nearest are {lo * dt:.12g} and {hi * dt:.12g}")


def check_record(compiled, record: list[str] | None) -> None:
    """Every ``--record`` name is a signal of the model: a usage error listing them if not."""
    try:
        record_names(compiled.system, list(record) if record else None)
    except SimulationError as exc:
        names = record_names(compiled.system, None)
        shown = ", ".join(names[:16]) + (f", … ({len(names)} in all)" if len(names) > 16 else "")
        raise UsageError(f"--record: {exc} (signals: {shown})") from None


#: A state beyond this many times (1 + |its start|) makes the command fail: a fixed-step
#: integrator outside its stability region multiplies the error by a constant factor every
#: step, so it passes 10¹² within tens of steps, while a model's states, declared with start
#: values of their own order, stay many decades below it (the library's warning, at 10⁶,
#: leaves the result to the caller).
DIVERGED_ERROR = 1e12


class _HeldWarnings(logging.Filter):
    """Holds back the library's warnings of a run until the command knows whether the run
    failed (its one-line error then says it all)."""

    def __init__(self):
        super().__init__()
        self.records: list[logging.LogRecord] = []

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno == logging.WARNING:
            self.records.append(record)
            return False
        return True


def partial_name(out: Path) -> Path:
    """Where a failed run's partial result goes: ``run.partial.csv`` beside ``run.csv``."""
    return out.with_name(f"{out.stem}.partial{out.suffix}")


def _fail_with_partial(partial, out: Path, message: str) -> SimulationError:
    if partial is not None and len(partial.time):
        where = write_result(partial, partial_name(out))
        return SimulationError(f"{message}; the run up to t = {partial.time[-1]:g} s is in "
                               f"{where}")
    return SimulationError(f"{message}; nothing was recorded before it")


def _diverged(res, compiled, args, out: Path) -> SimulationError | None:
    found = diverged_state(res, [s.name for s in compiled.system.states], DIVERGED_ERROR)
    if found is None:
        return None
    name, t = found
    k = int(np.searchsorted(res.time, t, side="right"))
    partial = replace(res, time=res.time[:k], columns={n: v[:k] for n, v in res.columns.items()})
    return _fail_with_partial(
        partial, out, f"the run diverges: state {name} passed {DIVERGED_ERROR:g} times "
        f"(1 + |its start|) by t = {t:g} s with {args.method} at --dt {args.dt:g}; "
        + remedy(args.method, args.dt).replace("dt", "--dt", 1))


def write_result(res, out: Path) -> Path:
    """Write ``res`` as CSV (one column per signal) or NPZ (``time`` plus one array each)."""
    suffix = out.suffix.lower()
    if suffix not in (".csv", ".npz"):
        raise UsageError(f"--out {out}: the suffix must be .csv or .npz")
    with atomic.atomic_path(out) as tmp:
        if suffix == ".csv":
            res.to_csv(tmp)
        else:
            np.savez(tmp, time=res.time, **res.columns)
    return out


def _run(args) -> int:
    _grid_end(args.t_end, args.dt)
    out = Path(args.out)
    diagram = load_model(args.model, parse_settings(args.set))
    ports = {p.name: p for p in diagram.inputs}
    inputs = dict(parse_input(item, ports) for item in args.input)
    for note in coverage_warnings(args.input, inputs, args.t_end):
        print(f"cpgblocks simulate: {note}", file=sys.stderr)
    held = [n for n in ports if n not in inputs]
    if held:
        print(f"cpgblocks simulate: inputs held at 0: {', '.join(held)}", file=sys.stderr)
        inputs.update({n: 0.0 for n in held})
    compiled = diagram.compile(dt=args.dt)
    record = args.record or None
    check_record(compiled, record)
    held_back = _HeldWarnings()
    library = logging.getLogger("cpgblocks.simulation")
    library.addFilter(held_back)
    try:
        res = compiled.simulate(args.t_end, args.dt, inputs=inputs, method=args.method,
                                record=record, record_every=args.record_every,
                                backend=args.backend,
                                progress=False if args.no_progress else None)
    except SimulationError as exc:
        if not hasattr(exc, "partial"):
            raise
        message = str(exc).replace(" (the error's .partial holds the run so far)", "")
        raise _fail_with_partial(exc.partial, out, message) from None
    finally:
        library.removeFilter(held_back)
    failure = _diverged(res, compiled, args, out)
    if failure is not None:
        raise failure  # one line: the library's divergence warning is part of it
    for record_ in held_back.records:
        library.handle(record_)
    write_result(res, out)
    print(f"{out}: {len(res.time)} samples of {len(res.columns)} signals, t = 0 … "
          f"{res.time[-1]:g} s ({res.meta.get('backend', 'python')} backend)")
    return 0
