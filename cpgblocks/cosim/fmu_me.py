"""A model-exchange FMU stepped as a sampled unit: its continuous states advance with the
scheduler's classical RK4 (:data:`cpgblocks.lowering.integrators.TABLEAUX` ``"rk4"``), one step per
communication period. Inputs the host knows as functions of time over the step (in
:func:`cpgblocks.cosim.master.cosimulate`: the diagram's external inputs) are set at every RK4
stage, as the scheduler evaluates the external inputs of its own blocks; the others are held
over the step at their value at its start.

Events (FMI 2.0 §3.1, FMI 3.0 §3.1):

* **time events**: when the FMU announces ``nextEventTime`` inside a step, the step is split
  there: RK4 to the event time, event mode, the discrete-state iteration
  (``fmi2NewDiscreteStates`` / ``fmi3UpdateDiscreteStates``) until no new states are needed,
  continuous-time mode, and RK4 on to the end of the step;
* **state events**: when an event indicator changes sign over an RK4 (sub)step, the crossing is
  located by bisection on the length of an RK4 step from the (sub)step's start, to
  :data:`EVENT_TOLERANCE`; the event is handled at the first time found on the far side of the
  crossing (at most the tolerance late), then the step goes on from there;
* **step events**: ``completedIntegratorStep`` asking for event mode is honoured at once;
* a changed discrete (Integer/Boolean) input is set in event mode, with an event iteration;
* ``valuesOfContinuousStatesChanged``: the states are re-read after every event;
* ``terminateSimulation`` (event iteration or ``completedIntegratorStep``) stops the
  integration where it was asked: :attr:`ModelExchange.terminated` holds that time.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from ctypes import c_double

import numpy as np

from cpgblocks.core.errors import FmuError
from cpgblocks.cosim.fmi_ops import FmiOps, wrap

#: stage offsets and weights of the classical RK4 (the scheduler's default method)
RK4_STAGES = ((0.0, None, 1 / 6), (0.5, 0, 1 / 3), (0.5, 1, 1 / 3), (1.0, 2, 1 / 6))
#: how closely (s) a state event is located inside a step
EVENT_TOLERANCE = 1e-12


class ModelExchange:
    """Integration and event handling for one model-exchange instance: an
    :class:`~cpgblocks.cosim.fmi_ops.FmiOps` adapter, or an instantiated fmpy FMU2Model or
    FMU3Model (then wrapped in the adapter of ``fmi_version``)."""

    def __init__(self, model, fmi_version: int, nx: int, nz: int, name: str):
        self.ops = model if isinstance(model, FmiOps) else wrap(model, fmi_version,
                                                               f"FMU unit {name}")
        self.nx, self.nz, self.name = nx, nz, name
        self._x = (c_double * max(1, nx))()
        self._dx = (c_double * max(1, nx))()
        self._z = (c_double * max(1, nz))()
        self.next_event: float | None = None
        self.x = np.zeros(nx)
        self.z = np.zeros(nz)
        self.t = 0.0
        self.events = {"time": 0, "state": 0, "step": 0, "input": 0}
        #: the latest events handled, as (kind, time)
        self.event_log: deque[tuple[str, float]] = deque(maxlen=1000)
        #: the time at which the model asked to terminate the simulation, else None
        self.terminated: float | None = None

    # -- after initialisation ------------------------------------------------------------------
    def start(self, t: float = 0.0) -> None:
        """Leave initialisation (both FMI 2 and 3 exit it into event mode): event iteration,
        then continuous-time mode."""
        self.t = t
        self._iterate()
        self.ops.enter_continuous_time_mode()
        self._reread()

    def _reread(self) -> None:
        self.x = self._states()
        self.z = self._indicators()

    def _states(self) -> np.ndarray:
        if not self.nx:
            return np.zeros(0)
        self.ops.get_states(self._x, self.nx)
        return np.frombuffer(self._x, dtype=float, count=self.nx).copy()

    def _indicators(self) -> np.ndarray:
        if not self.nz:
            return np.zeros(0)
        self.ops.get_indicators(self._z, self.nz)
        return np.frombuffer(self._z, dtype=float, count=self.nz).copy()

    def _iterate(self) -> None:
        """The discrete-state iteration of event mode."""
        for _ in range(1000):
            res = self.ops.update_discrete()
            if res.terminate:
                self.terminated = self.t
                return
            self.next_event = res.next_time
            if not res.needed:
                return
        raise FmuError(f"FMU unit {self.name}: the event iteration did not settle in 1000 "
                       "rounds")

    def event(self, kind: str) -> None:
        """Event mode at the current time, the iteration, back to continuous time."""
        self.ops.enter_event_mode()
        self._iterate()
        self.events[kind] += 1
        self.event_log.append((kind, self.t))
        if self.terminated is not None:
            return
        self.ops.enter_continuous_time_mode()
        self._reread()

    def discrete_inputs(self, set_them) -> None:
        """Set changed discrete inputs in event mode (``set_them`` does the setting)."""
        self.ops.enter_event_mode()
        set_them()
        self._iterate()
        self.events["input"] += 1
        if self.terminated is not None:
            return
        self.ops.enter_continuous_time_mode()
        self._reread()

    # -- integration ---------------------------------------------------------------------------
    def _set(self, t: float, x: np.ndarray) -> None:
        self.ops.set_time(t)
        if self.nx:
            self._x[:] = x.tolist()
            self.ops.set_states(self._x, self.nx)

    def _derivatives(self, t: float, x: np.ndarray) -> np.ndarray:
        self._set(t, x)
        self.ops.derivatives(self._dx, self.nx)
        return np.frombuffer(self._dx, dtype=float, count=self.nx).copy()

    def _rk4(self, t: float, x0: np.ndarray, h: float,
             stage: Callable[[float], None] | None) -> np.ndarray:
        """One RK4 step from ``(t, x0)``; the FMU is left at ``t + h`` with the new states."""
        x = x0
        if self.nx:
            ks: list[np.ndarray] = []
            acc = np.zeros(self.nx)
            for c, prev, w in RK4_STAGES:
                xs = x0 if prev is None else x0 + (c * h) * ks[prev]
                if stage is not None:
                    stage(t + c * h)
                k = self._derivatives(t + c * h, xs)
                ks.append(k)
                acc += w * k
            x = x0 + h * acc
        elif stage is not None:
            stage(t + h)
        self._set(t + h, x)
        return x

    def _crossed(self, z: np.ndarray) -> bool:
        return bool(np.any((z > 0) != (self.z > 0)))

    def _locate(self, t: float, x0: np.ndarray, h: float,
                stage: Callable[[float], None] | None) -> float:
        """The length of the RK4 step from ``(t, x0)`` that just crosses an indicator (the
        crossing lies within :data:`EVENT_TOLERANCE` before it), found by bisection of ``h``
        (which crosses); the FMU is left at ``t + `` that length."""
        lo, hi = 0.0, h
        while hi - lo > EVENT_TOLERANCE:
            mid = 0.5 * (lo + hi)
            self._rk4(t, x0, mid, stage)
            if self._crossed(self._indicators()):
                hi = mid
            else:
                lo = mid
        self.x = self._rk4(t, x0, hi, stage)
        return hi

    def advance(self, t: float, h: float, stage: Callable[[float], None] | None = None) -> None:
        """From ``t`` to ``t + h``, stopping at time events and handling every event;
        ``stage(τ)``, if given, sets the inputs known at τ before each derivative evaluation
        (the last stage of a (sub)step is its end, so they are set there at its end too).
        Stops early where the model asks to terminate (:attr:`terminated`)."""
        end = t + h
        eps = 1e-12 * max(1.0, abs(end))
        while t < end - eps and self.terminated is None:
            te = end
            if self.next_event is not None and t + eps < self.next_event < end - eps:
                te = self.next_event
            x0 = self.x
            self.x = self._rk4(t, x0, te - t, stage)
            z = self._indicators()
            crossed = self._crossed(z)
            if crossed:
                te = t + self._locate(t, x0, te - t, stage)
                z = self._indicators()
            t = self.t = te
            enter, term = self.ops.completed_integrator_step()
            if term:
                self.terminated = t
                return
            self.z = z
            due = self.next_event is not None and self.next_event <= t + eps
            if due:
                self.event("time")
            elif crossed:
                self.event("state")
            elif enter:
                self.event("step")
