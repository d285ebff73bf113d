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
* **state events**: the event indicators are compared at the end of each RK4 (sub)step; a sign
  change starts the event iteration at that point. The crossing is detected, not located: the
  event is handled at the step boundary, up to one step late;
* **step events**: ``completedIntegratorStep`` asking for event mode is honoured at once;
* a changed discrete (Integer/Boolean) input is set in event mode, with an event iteration;
* ``valuesOfContinuousStatesChanged`` re-reads the states; ``terminateSimulation`` is an error.
"""

from __future__ import annotations

from collections.abc import Callable
from ctypes import c_double

import numpy as np

from cpgblocks.core.errors import FmuError

#: stage offsets and weights of the classical RK4 (the scheduler's default method)
RK4_STAGES = ((0.0, None, 1 / 6), (0.5, 0, 1 / 3), (0.5, 1, 1 / 3), (1.0, 2, 1 / 6))


class ModelExchange:
    """Integration and event handling for one model-exchange instance (fmpy FMU2Model or
    FMU3Model, instantiated)."""

    def __init__(self, model, fmi_version: int, nx: int, nz: int, name: str):
        self.model, self.v, self.nx, self.nz, self.name = model, fmi_version, nx, nz, name
        self._x = (c_double * max(1, nx))()
        self._dx = (c_double * max(1, nx))()
        self._z = (c_double * max(1, nz))()
        self.next_event: float | None = None
        self.x = np.zeros(nx)
        self.z = np.zeros(nz)
        self.events = {"time": 0, "state": 0, "step": 0, "input": 0}

    # -- after initialisation ------------------------------------------------------------------
    def start(self) -> None:
        """Leave initialisation (both FMI 2 and 3 exit it into event mode): event iteration,
        then continuous-time mode."""
        self._iterate()
        self.model.enterContinuousTimeMode()
        self.x = self._states()
        self.z = self._indicators()

    def _states(self) -> np.ndarray:
        if not self.nx:
            return np.zeros(0)
        self.model.getContinuousStates(self._x, self.nx)
        return np.frombuffer(self._x, dtype=float, count=self.nx).copy()

    def _indicators(self) -> np.ndarray:
        if not self.nz:
            return np.zeros(0)
        self.model.getEventIndicators(self._z, self.nz)
        return np.frombuffer(self._z, dtype=float, count=self.nz).copy()

    def _iterate(self) -> None:
        """The discrete-state iteration of event mode."""
        for _ in range(1000):
            if self.v == 2:
                need, term, _, changed, defined, tnext = self.model.newDiscreteStates()
            else:
                need, term, _, changed, defined, tnext = self.model.updateDiscreteStates()
            if term:
                raise FmuError(f"FMU unit {self.name}: the model asked to terminate the "
                               "simulation during event iteration")
            self.next_event = float(tnext) if defined else None
            if not need:
                return
        raise FmuError(f"FMU unit {self.name}: the event iteration did not settle in 1000 "
                       "rounds")

    def event(self, kind: str) -> None:
        """Event mode at the current time, the iteration, back to continuous time."""
        self.model.enterEventMode()
        self._iterate()
        self.model.enterContinuousTimeMode()
        self.events[kind] += 1
        self.x = self._states()
        self.z = self._indicators()

    def discrete_inputs(self, set_them) -> None:
        """Set changed discrete inputs in event mode (``set_them`` does the setting)."""
        self.model.enterEventMode()
        set_them()
        self._iterate()
        self.model.enterContinuousTimeMode()
        self.events["input"] += 1
        self.x = self._states()
        self.z = self._indicators()

    # -- integration ---------------------------------------------------------------------------
    def _set(self, t: float, x: np.ndarray) -> None:
        self.model.setTime(t)
        if self.nx:
            self._x[:] = x.tolist()
            self.model.setContinuousStates(self._x, self.nx)

    def _derivatives(self, t: float, x: np.ndarray) -> np.ndarray:
        self._set(t, x)
        if self.v == 2:
            self.model.getDerivatives(self._dx, self.nx)
        else:
            self.model.getContinuousStateDerivatives(self._dx, self.nx)
        return np.frombuffer(self._dx, dtype=float, count=self.nx).copy()

    def _rk4(self, t: float, h: float, stage: Callable[[float], None] | None) -> None:
        x0 = self.x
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
            self.x = x0 + h * acc
        elif stage is not None:
            stage(t + h)
        self._set(t + h, self.x)

    def advance(self, t: float, h: float, stage: Callable[[float], None] | None = None) -> None:
        """From ``t`` to ``t + h``, stopping at time events and handling every event;
        ``stage(τ)``, if given, sets the inputs known at τ before each derivative evaluation
        (the last stage of a (sub)step is its end, so they are set there at its end too)."""
        end = t + h
        eps = 1e-12 * max(1.0, abs(end))
        while t < end - eps:
            te = end
            if self.next_event is not None and t + eps < self.next_event < end - eps:
                te = self.next_event
            self._rk4(t, te - t, stage)
            t = te
            enter, term = self.model.completedIntegratorStep()
            if term:
                raise FmuError(f"FMU unit {self.name}: the model asked to terminate the "
                               f"simulation at t = {t:.6g} s")
            z = self._indicators()
            crossed = bool(np.any((z > 0) != (self.z > 0)))
            self.z = z
            due = self.next_event is not None and self.next_event <= t + eps
            if due:
                self.event("time")
            elif crossed:
                self.event("state")
            elif enter:
                self.event("step")
