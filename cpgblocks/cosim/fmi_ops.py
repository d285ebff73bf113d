"""The FMI calls of an imported FMU, one adapter per FMI version.

:class:`Fmi2Ops` and :class:`Fmi3Ops` wrap one fmpy instance (``FMU2Slave``/``FMU2Model``,
``FMU3Slave``/``FMU3Model``) behind the same methods, so the code above them
(:mod:`.fmu_instance`, :mod:`.fmu_me`) has no version branches. Every FMI call goes through
:meth:`FmiOps.call`, the one place where a failing status (fmpy raises on any status other
than OK/warning) becomes an :class:`FmuError` that names the call and quotes the instance's
last log lines (:class:`FmuLog`).
"""

from __future__ import annotations

import contextlib
import logging
import os
import weakref
from collections.abc import Callable, Sequence
from ctypes import byref, c_void_p
from dataclasses import dataclass
from typing import Any

from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    calloc,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
    free,
    printLogMessage,
)
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.logging import addLoggerProxy

from cpgblocks.core.errors import FmuError

log = logging.getLogger(__name__)

STATUS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")
#: FMI 2.0 §4.2.3 fmi2StatusKind values
FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED = 2, 3
FMI2_DISCARD = 2


def _text(msg) -> str:
    return msg.decode("utf-8", "replace") if isinstance(msg, bytes) else str(msg)


class FmuLog:
    """The last messages of one instance; :meth:`error` builds the error quoting them."""

    def __init__(self, label: str, keep: int = 20):
        self.label = label
        self.keep = keep
        self.messages: list[str] = []

    def record(self, status: int, message: bytes | str) -> None:
        text = _text(message)
        name = STATUS[status] if 0 <= status < len(STATUS) else str(status)
        self.messages.append(f"[{name}] {text}")
        del self.messages[:-self.keep]
        log.debug("%s: [%s] %s", self.label, name, text)

    def error(self, what: str, exc: Exception | str) -> FmuError:
        tail = "; FMU log: " + " | ".join(self.messages[-5:]) if self.messages else ""
        return FmuError(f"{self.label}: {what} failed: {exc}{tail}")


#: FMI 2 log routes: componentEnvironment id -> on_message of a live instance. fmpy's logging
#: proxy (it formats the printf arguments) forwards every FMI 2 message in the process to the one
#: Python logger registered last, so that logger is a single dispatcher that lives as long as
#: the process and routes by the environment pointer each instance was given; messages of
#: instances made elsewhere (fmpy's default callbacks) go to fmpy's default printer.
_FMI2_ROUTES: dict[int, Any] = {}
_FMI2_NEXT_ROUTE = [0]
_FMI2_DISPATCH: list = []


def _fmi2_dispatcher():
    if not _FMI2_DISPATCH:
        def dispatch(env, name, status, category, msg):
            route = _FMI2_ROUTES.get(env or 0)
            if route is None:
                printLogMessage(env, name, status, category, msg)
            else:
                route(status, _text(msg))

        _FMI2_DISPATCH.append(fmi2CallbackLoggerTYPE(dispatch))
    return _FMI2_DISPATCH[0]


def instantiate_logged(fmu, fmi_version: int, on_message, logging_on: bool = False) -> None:
    """Instantiate an fmpy FMU object (FMI 2 or 3, co-simulation or model exchange) with a
    logger that passes ``(status, text)`` to ``on_message``; the callbacks stay alive on it."""
    if fmi_version == 2:
        _FMI2_NEXT_ROUTE[0] += 1
        route = _FMI2_NEXT_ROUTE[0]
        _FMI2_ROUTES[route] = on_message
        weakref.finalize(fmu, _FMI2_ROUTES.pop, route, None)
        cb = fmi2CallbackFunctions()
        cb.logger = _fmi2_dispatcher()
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.componentEnvironment = c_void_p(route)
        # the proxy only formats printf arguments: without it messages stay unformatted
        with contextlib.suppress(Exception):
            addLoggerProxy(byref(cb))
        fmu._cpgblocks_callbacks = cb
        fmu.instantiate(callbacks=cb, loggingOn=logging_on)
    else:
        def log3(_env, status, _cat, msg):
            on_message(status, _text(msg))

        fmu._cpgblocks_callbacks = log3
        fmu.instantiate(loggingOn=logging_on, logMessage=log3)


@dataclass(frozen=True)
class StepResult:
    """What a ``doStep`` reported: whether the FMU asked to end the simulation, and when it
    stopped (the step's end unless it stopped early)."""

    terminate: bool
    time: float


@dataclass(frozen=True)
class DiscreteUpdate:
    """One round of the event iteration (FMI 2.0 §3.2.2 ``fmi2EventInfo``, FMI 3.0 §3.2.3)."""

    needed: bool
    terminate: bool
    next_time: float | None


class FmiOps:
    """The calls common to FMI 2 and 3 (same names in fmpy); subclasses add the others."""

    version = 0
    slave_class: type
    model_class: type

    def __init__(self, fmu, log: FmuLog | None = None):
        self.fmu = fmu
        self.log = log or FmuLog("FMU")
        self.live = False

    @classmethod
    def create(cls, md, unzipdir: str, model_exchange: bool, instance_name: str,
               log: FmuLog) -> FmiOps:
        """A new (not yet instantiated) instance of the FMU with model description ``md``."""
        iface = md.modelExchange if model_exchange else md.coSimulation
        kind = cls.model_class if model_exchange else cls.slave_class
        ops = cls(None, log)
        cwd = os.getcwd()
        try:
            ops.fmu = ops.call("instantiation", kind, guid=md.guid, unzipDirectory=unzipdir,
                               modelIdentifier=iface.modelIdentifier,
                               instanceName=instance_name)
        finally:
            # fmpy loads the binary from inside its folder and stays there when the load
            # fails; that folder is removed with the unit, leaving the process nowhere
            os.chdir(cwd)
        return ops

    def call(self, what: str, fn: Callable, *args, **kwargs):
        """``fn(*args, **kwargs)``; any failure becomes the :class:`FmuError` quoting the log."""
        try:
            return fn(*args, **kwargs)
        except FmuError:
            raise
        except Exception as exc:
            raise self.log.error(what, exc) from None

    def instantiate(self, logging_on: bool = False) -> None:
        self.call("instantiation", instantiate_logged, self.fmu, self.version, self.log.record,
                  logging_on)
        self.live = True

    def exit_initialization(self) -> None:
        self.call("initialisation", self.fmu.exitInitializationMode)

    # -- values ---------------------------------------------------------------------------------
    def set_values(self, type_name: str, vrs: Sequence[int], values: list, what: str) -> None:
        self.call(what, self.setter(type_name), list(vrs), values)

    def get_values(self, type_name: str, vrs: Sequence[int], n: int, what: str) -> list:
        raise NotImplementedError

    def setter(self, type_name: str) -> Callable:
        raise NotImplementedError

    # -- model exchange -------------------------------------------------------------------------
    def enter_event_mode(self) -> None:
        self.call("entering event mode", self.fmu.enterEventMode)

    def enter_continuous_time_mode(self) -> None:
        self.call("entering continuous-time mode", self.fmu.enterContinuousTimeMode)

    def completed_integrator_step(self) -> tuple[bool, bool]:
        """(enter event mode, terminate simulation)."""
        res = self.call("completedIntegratorStep", self.fmu.completedIntegratorStep)
        return bool(res[0]), bool(res[1])

    def set_time(self, t: float) -> None:
        self.call(f"setTime({t:.9g})", self.fmu.setTime, t)

    def get_states(self, buf, n: int) -> None:
        self.call("getContinuousStates", self.fmu.getContinuousStates, buf, n)

    def set_states(self, buf, n: int) -> None:
        self.call("setContinuousStates", self.fmu.setContinuousStates, buf, n)

    def get_indicators(self, buf, n: int) -> None:
        self.call("getEventIndicators", self.fmu.getEventIndicators, buf, n)

    # -- end ------------------------------------------------------------------------------------
    def free(self) -> None:
        """Terminate (if live) and free; failures here are ignored, the instance is gone."""
        if self.fmu is None:
            return
        if self.live:
            with contextlib.suppress(Exception):  # free even after a failed terminate
                self.fmu.terminate()
        with contextlib.suppress(Exception):
            self.fmu.freeInstance()
        self.fmu = None
        self.live = False


class Fmi2Ops(FmiOps):
    """FMI 2.0 calls."""

    version = 2
    slave_class = FMU2Slave
    model_class = FMU2Model

    def setup(self, start: float) -> None:
        self.call("instantiation", self.fmu.setupExperiment, startTime=start)

    def enter_initialization(self, start: float) -> None:
        self.call("initialisation", self.fmu.enterInitializationMode)

    def setter(self, type_name: str) -> Callable:
        f = self.fmu
        return {"Real": f.setReal, "Boolean": f.setBoolean, "String": f.setString}.get(
            type_name, f.setInteger)

    def get_values(self, type_name: str, vrs: Sequence[int], n: int, what: str) -> list:
        f = self.fmu
        get = {"Real": f.getReal, "Boolean": f.getBoolean, "String": f.getString}.get(
            type_name, f.getInteger)
        values = self.call(what, get, list(vrs))
        if type_name == "String":  # fmpy gives FMI 2 strings as bytes, UTF-8 (FMI 2.0 §2.2.7)
            return [x.decode("utf-8") if isinstance(x, bytes) else x for x in values]
        return values

    def set_reals(self, vr, n: int, values) -> None:
        self.call("setting the inputs", self.fmu.fmi2SetReal, self.fmu.component, vr, n, values)

    def get_reals(self, vr, n: int, values) -> None:
        self.call("reading the outputs", self.fmu.fmi2GetReal, self.fmu.component, vr, n,
                  values)

    def do_step(self, t: float, h: float, what: str) -> StepResult:
        try:
            self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        except FMICallException as exc:
            # FMI 2.0 §4.2.3: after fmi2Discard, fmi2Terminated says whether the FMU asks to
            # end the simulation, fmi2LastSuccessfulTime where it stopped
            if exc.status == FMI2_DISCARD and self._terminated():
                last = self._last_successful_time(t + h)
                return StepResult(True, last)
            raise self.log.error(what, exc) from None
        except Exception as exc:
            raise self.log.error(what, exc) from None
        return StepResult(False, t + h)

    def _terminated(self) -> bool:
        try:
            return bool(self.fmu.getBooleanStatus(FMI2_TERMINATED))
        except Exception:
            return False

    def _last_successful_time(self, default: float) -> float:
        try:
            return float(self.fmu.getRealStatus(FMI2_LAST_SUCCESSFUL_TIME))
        except Exception:
            return default

    def update_discrete(self) -> DiscreteUpdate:
        res = self.call("fmi2NewDiscreteStates", self.fmu.newDiscreteStates)
        need, term, _, _, defined, tnext = res
        return DiscreteUpdate(bool(need), bool(term), float(tnext) if defined else None)

    def derivatives(self, buf, n: int) -> None:
        self.call("fmi2GetDerivatives", self.fmu.getDerivatives, buf, n)

    def configure(self, set_them: Callable[[], None], names: list[str]) -> None:
        raise FmuError(f"{self.log.label}: structural parameter(s) {', '.join(names)} need "
                       "Configuration Mode; allowed: FMI 3.0 FMUs only")


class Fmi3Ops(FmiOps):
    """FMI 3.0 calls."""

    version = 3
    slave_class = FMU3Slave
    model_class = FMU3Model

    def setup(self, start: float) -> None:
        """FMI 3 has no ``setupExperiment``: the start time goes to initialisation."""

    def enter_initialization(self, start: float) -> None:
        self.call("initialisation", self.fmu.enterInitializationMode, startTime=start)

    def setter(self, type_name: str) -> Callable:
        return getattr(self.fmu, f"set{'Int64' if type_name == 'Enumeration' else type_name}")

    def get_values(self, type_name: str, vrs: Sequence[int], n: int, what: str) -> list:
        get = getattr(self.fmu, f"get{'Int64' if type_name == 'Enumeration' else type_name}")
        return self.call(what, get, list(vrs), nValues=n)

    def set_reals(self, vr, n: int, values) -> None:
        self.call("setting the inputs", self.fmu.fmi3SetFloat64, self.fmu.component, vr, n,
                  values, n)

    def get_reals(self, vr, n: int, values) -> None:
        self.call("reading the outputs", self.fmu.fmi3GetFloat64, self.fmu.component, vr, n,
                  values, n)

    def do_step(self, t: float, h: float, what: str) -> StepResult:
        res = self.call(what, self.fmu.doStep, currentCommunicationPoint=t,
                        communicationStepSize=h)
        _event, term, early, last = res
        return StepResult(bool(term), float(last) if (term or early) else t + h)

    def update_discrete(self) -> DiscreteUpdate:
        res = self.call("fmi3UpdateDiscreteStates", self.fmu.updateDiscreteStates)
        need, term, _, _, defined, tnext = res
        return DiscreteUpdate(bool(need), bool(term), float(tnext) if defined else None)

    def derivatives(self, buf, n: int) -> None:
        self.call("fmi3GetContinuousStateDerivatives",
                  self.fmu.getContinuousStateDerivatives, buf, n)

    def configure(self, set_them: Callable[[], None], names: list[str]) -> None:
        """Set structural parameters in Configuration Mode (FMI 3.0 §3.2.1)."""
        self.call("entering Configuration Mode", self.fmu.enterConfigurationMode)
        set_them()
        self.call("leaving Configuration Mode", self.fmu.exitConfigurationMode)


def ops_class(fmi_version: int) -> type[FmiOps]:
    """The adapter of FMI ``fmi_version`` (2 or 3)."""
    return {2: Fmi2Ops, 3: Fmi3Ops}[fmi_version]


def wrap(fmu, fmi_version: int, label: str = "FMU") -> FmiOps:
    """An adapter over an fmpy instance made elsewhere (already instantiated)."""
    ops = ops_class(fmi_version)(fmu, FmuLog(label))
    ops.live = True
    return ops
