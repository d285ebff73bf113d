"""The backend choice: one ``simulate`` over the Python and native back ends.

``backend="auto"`` (the default) runs the native loop where a C compiler is present and the
diagram lowers to C, else the Python loop, with the reason logged once per compiled diagram;
``"native"`` and ``"python"`` force one. This module sits above the back ends, which never
import each other; :meth:`CompiledDiagram.simulate` reaches it through the entry point it
installs in core (:func:`cpgblocks.core.compile.use_simulator`).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import numpy as np

from cpgblocks.core.compile import CompiledDiagram, use_simulator
from cpgblocks.core.errors import CpgBlocksError, SimulationError
from cpgblocks.core.results import SimResult
from cpgblocks.core.run import BACKENDS, InputValue, check_method, remedy
from cpgblocks.native.simulate import is_batch, native_model, run_native, simulate_native
from cpgblocks.python_backend.simulate import simulate_python

log = logging.getLogger(__name__)


def simulate(
    compiled: CompiledDiagram,
    t_end: float,
    dt: float,
    *,
    inputs: Mapping[str, InputValue] | None = None,
    params: Mapping[str, Any] | None = None,
    x0: Mapping[str, Any] | None = None,
    method: str = "rk4",
    batch: int | None = None,
    record: list[str] | None = None,
    record_every: int = 1,
    progress: bool | None = None,
    backend: str = "auto",
) -> SimResult:
    """Simulate ``compiled`` from 0 to ``t_end`` with base step ``dt``.

    ``inputs`` maps each external input to a constant, a callable of time (vectorised or
    scalar), or ``(times, values)`` (linear interpolation). ``params``/``x0`` override
    parameters (``"block.param"``) and start values (``"block.state"``); a 1-D array gives one
    value per batch member. ``record`` limits the recorded signals; ``record_every`` decimates.
    ``backend``: ``"native"`` (generated C, :mod:`cpgblocks.native`), ``"python"``
    (:mod:`cpgblocks.python_backend`), or ``"auto"`` (native where a C compiler is present and
    the diagram is supported). A run in which a recorded state grew beyond :data:`DIVERGED` ×
    (1 + its start value) logs a warning naming the state and sets ``result.meta["diverged"]``.
    """
    res = _simulate(compiled, t_end, dt, inputs=inputs, params=params, x0=x0, method=method,
                    batch=batch, record=record, record_every=record_every, progress=progress,
                    backend=backend)
    found = diverged_state(res, [s.name for s in compiled.system.states])
    if found is not None:
        name, t = found
        res.meta["diverged"] = {"state": name, "t_s": t}
        log.warning("state %s diverged (|x| above %.0e times its start) by t = %.6g s with %s "
                    "at dt = %g s; %s", name, DIVERGED, t, method, dt, remedy(method, dt))
    return res


#: A state above this many times (1 + |start|) counts as diverged: the project's states are
#: of order 1 (normalised voltages, radians), a growth by 10⁶ is a numerical blow-up.
DIVERGED = 1e6


def diverged_state(result: SimResult, states: list[str], factor: float = DIVERGED
                   ) -> tuple[str, float] | None:
    """The first recorded state (and the time) that grew past ``factor`` × (1 + |start|)."""
    first = None
    for name in states:
        v = result.columns.get(name)
        if v is None or len(v) == 0:
            continue
        k = _first_row_over(v, factor * (1.0 + np.abs(v[0])))
        if k is not None and (first is None or k < first[2]):
            first = (name, float(result.time[k]), k)
    return None if first is None else first[:2]


def _first_row_over(v: np.ndarray, limit) -> int | None:
    """The first row of ``v`` with a value beyond ``±limit`` (NaN is not), scanned in blocks of
    about a million values: a batch's trace can be hundreds of MB, and a temporary of its size
    costs more than the scan."""
    rows = max(1, (1 << 20) // max(1, v[0].size))
    for start in range(0, len(v), rows):
        block = v[start:start + rows]
        over = (block > limit) | (block < -limit)
        if over.ndim > 1:
            over = over.reshape(len(block), -1).any(axis=1)
        if over.any():
            return start + int(np.argmax(over))
    return None


def _simulate(compiled, t_end, dt, *, inputs, params, x0, method, batch, record, record_every,
              progress, backend) -> SimResult:
    if backend not in BACKENDS:
        raise SimulationError(f"backend {backend!r} is not one of {', '.join(BACKENDS)}")
    run = dict(inputs=inputs, params=params, x0=x0, method=method, batch=batch, record=record,
               record_every=record_every, progress=progress)
    if backend == "python":
        return simulate_python(compiled, t_end, dt, **run)
    if backend == "native":
        return simulate_native(compiled, t_end, dt, **run)
    check_method(method)  # before any code generation
    try:
        model = native_model(compiled, batch=is_batch(run))
    except SimulationError as exc:
        _log_fallback_once(compiled, f"{exc}; simulating {compiled.diagram.name} with the "
                                     "Python/numpy path instead")
        return simulate_python(compiled, t_end, dt, **run)
    except CpgBlocksError as exc:  # e.g. an expression the C printer cannot print
        log.warning("native code generation failed (%s); using the Python/numpy path", exc)
        return simulate_python(compiled, t_end, dt, **run)
    return run_native(model, compiled, t_end, dt, **run)


def _log_fallback_once(compiled: CompiledDiagram, message: str) -> None:
    logged = compiled.__dict__.setdefault("_native_fallback_logged", set())
    if message not in logged:
        logged.add(message)
        log.warning("%s", message)


use_simulator(simulate)
