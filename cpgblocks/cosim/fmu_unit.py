"""An FMU (FMI 2.0 or 3.0, co-simulation or model exchange, from this project or any tool) as a
diagram unit.

:class:`FmuUnit` is a :class:`~cpgblocks.core.declaration.SampledBlock`: its ports and parameters
come from the FMU's ``modelDescription.xml`` (through fmpy), and each :meth:`~FmuUnit.update` at
a sample hit ``t`` sets the inputs, calls ``doStep(t, period)`` and reads the outputs. The outputs
returned after the update at ``t`` are the FMU's values at ``t + period``:

* in :func:`cpgblocks.cosim.master.cosimulate` they are recorded at ``t + period``;
* in the project's scheduler (:meth:`CompiledDiagram.simulate`) a sampled block holds what it
  returns over ``[t, t + period)``, so an FmuUnit's output shows there one period early.

Variable names are kept for :data:`start_values`; port and parameter names are the FMU names with
every character that is not a letter, digit or ``_`` replaced by ``_`` (``"E.tau_m"`` →
``"E_tau_m"``), since a diagram addresses ports as ``"block.port"``. Batch runs get one FMU
instance per batch member.

Ports of every numeric type are real diagram signals with explicit conversions
(:mod:`cpgblocks.cosim.fmu_io`). A model-exchange FMU is integrated by the unit with the
scheduler's RK4, one step per period, honouring time, state and step events
(:mod:`cpgblocks.cosim.fmu_me`); its continuous inputs that the host gives as functions of time
(``update(..., along=…)``: the master's external inputs) are set at every RK4 stage.
"""

from __future__ import annotations

import contextlib
import logging
import math
import re
import shutil
import weakref
from collections.abc import Callable, Mapping
from ctypes import byref, c_double, c_uint32, c_void_p
from pathlib import Path
from typing import Any

import fmpy
import numpy as np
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

from cpgblocks.core.declaration import Param, Port, SampledBlock
from cpgblocks.core.errors import FmuError
from cpgblocks.cosim.fmu_io import (
    TypedPort,
    check_type,
    enumeration_value,
    is_plain_real,
    read,
    setter,
    to_fmu,
    variable_size,
    write,
)
from cpgblocks.cosim.fmu_me import ModelExchange

log = logging.getLogger(__name__)


def _text(msg) -> str:
    return msg.decode("utf-8", "replace") if isinstance(msg, bytes) else str(msg)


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


_REAL = ("Real", "Float64")


def port_name(variable_name: str) -> str:
    """The diagram name of an FMU variable: non-identifier characters become ``_``."""
    name = re.sub(r"\W", "_", variable_name)
    return f"_{name}" if name[:1].isdigit() else name


def _float(x: Any, default: float) -> float:
    if x is None or x == "":
        return default
    try:
        return float(x)
    except (TypeError, ValueError):
        return default


class FmuUnit(SampledBlock):
    """An FMU stepped at its communication step ``period`` (s) as a sampled unit.

    ``start_values`` (FMU variable names; an Enumeration's value as its integer or item name)
    are set in every instance before initialisation;
    ``name`` labels the unit in messages (default: the model name). ``interface`` picks
    ``"co-simulation"`` or ``"model-exchange"`` (default: co-simulation where the FMU has it).
    Inputs and outputs may be real, integer, Boolean or (FMI 3) Float32 and arrays. An FMI 3
    ``fixedInternalStepSize`` must divide ``period`` unless ``strict_step=False``: the standard
    leaves open what an FMU does with other steps (this project's FMUs shorten their last
    internal step; others may refuse or drift), so the default refuses them up front.
    """

    def __init__(self, path: str | Path, period: float | None = None,
                 start_values: Mapping[str, Any] | None = None, *, name: str | None = None,
                 strict_step: bool = True, logging_on: bool = False,
                 interface: str | None = None):
        self.path = Path(path)
        if not self.path.exists():
            raise FmuError(f"FMU unit: file {str(self.path)!r} does not exist")
        try:
            md = fmpy.read_model_description(str(self.path), validate=False)
        except Exception as exc:
            raise FmuError(f"FMU unit: cannot read the model description of {self.path}: "
                           f"{exc}") from None
        self.md = md
        self.name = name or md.modelName
        self.fmi_version = int(md.fmiVersion.split(".")[0])
        if self.fmi_version not in (2, 3):
            raise FmuError(f"FMU unit {self.name}: FMI {md.fmiVersion} is not supported "
                           "(allowed: FMI 2.0 or 3.0 co-simulation)")
        available = [k for k, kind in (("co-simulation", md.coSimulation),
                                       ("model-exchange", md.modelExchange)) if kind is not None]
        interface = interface or (available[0] if available else "co-simulation")
        if interface not in available:
            raise FmuError(f"FMU unit {self.name}: {self.path.name} has no {interface} interface"
                           f"; allowed: {', '.join(available) or 'none (no interface declared)'}")
        #: "co-simulation" or "model-exchange" (RK4 at ``period``, see :mod:`.fmu_me`)
        self.interface = interface
        self.model_exchange = interface == "model-exchange"
        # A co-simulation instance runs without event mode, so the FMU handles a local clock
        # inside doStep; an input or output clock (refused as a port below) or, in model
        # exchange, any clock would need fmi3GetClock/SetClock in event mode, which the unit
        # never calls (docs/fmus.md, "FMI 3 clocks").
        clocks = [v for v in md.modelVariables if v.type == "Clock"]
        if self.model_exchange and clocks:
            raise FmuError(f"FMU unit {self.name}: clock {clocks[0].name!r} "
                           f"({clocks[0].causality}): FMI 3 clocks are not supported in model "
                           "exchange; allowed: co-simulation of an FMU whose clocks are local")
        if period is None:
            de = md.defaultExperiment
            period = _float(getattr(de, "stepSize", None), math.nan) if de else math.nan
            if not math.isfinite(period):
                raise FmuError(f"FMU unit {self.name}: no communication step given and the "
                               "FMU declares no DefaultExperiment stepSize; pass period=…")
        super().__init__(period)
        self.logging_on = logging_on
        self.strict_step = strict_step
        self.variables = {v.name: v for v in md.modelVariables}
        self.start_values = dict(start_values or {})
        for vname in self.start_values:
            if vname not in self.variables:
                raise FmuError(f"FMU unit {self.name}: start value for unknown variable "
                               f"{vname!r}")

        by_vr = {v.valueReference: v for v in md.modelVariables}

        def ports(causality: str) -> tuple[list[Port], list[Any], list[TypedPort]]:
            out, vars_, typed = [], [], []
            for v in md.modelVariables:
                if v.causality != causality:
                    continue
                check_type(v, causality, self.name)
                size = variable_size(v, by_vr, self.name)
                out.append(Port(port_name(v.name), size, v.unit or "1", v.description or ""))
                vars_.append(v)
                typed.append(TypedPort(v, size))
            return out, vars_, typed

        ins, self._in_vars, self.in_ports = ports("input")
        outs, self._out_vars, self.out_ports = ports("output")
        self.plain_io = is_plain_real(self.in_ports + self.out_ports)
        #: model exchange: the input ports (indices) set at every RK4 stage when the host gives
        #: them over the step; discrete ones change only in event mode, at the hits
        self.stage_inputs = [k for k, p in enumerate(self.in_ports) if self.model_exchange
                             and p.type in ("Real", "Float64", "Float32")
                             and p.var.variability != "discrete"]
        self.inputs = tuple(ins)
        self.outputs = tuple(outs)
        params, self._param_vars = [], []
        for v in md.modelVariables:
            if v.causality != "parameter" or v.type not in _REAL or getattr(v, "dimensions",
                                                                               None):
                continue
            default = _float(self.start_values.get(v.name, v.start), 0.0)
            lo, hi = _float(v.min, -math.inf), _float(v.max, math.inf)
            params.append(Param(port_name(v.name), default, v.unit or "1",
                                (min(lo, default), max(hi, default)), v.description or ""))
            self._param_vars.append(v)
        self.params = tuple(params)
        #: port or parameter name -> the FMU's model variable
        self.port_variables = {item.name: v for item, v in zip(
            ins + outs + params, self._in_vars + self._out_vars + self._param_vars, strict=True)}
        for kind, items in (("port", ins + outs), ("parameter", params)):
            seen: dict[str, str] = {}
            for item in items:
                if item.name in seen:
                    raise FmuError(f"FMU unit {self.name}: two {kind}s map to the name "
                                   f"{item.name!r}; rename a variable of the FMU")
                seen[item.name] = item.name
        self.check_step(self.period)
        self._unzipdir: str | None = None

    @property
    def type_name(self) -> str:
        return f"FmuUnit[{self.name}]"

    # -- checks ---------------------------------------------------------------------------------
    def allowed_steps(self) -> str:
        """A phrase saying which communication steps this FMU takes."""
        fixed = self.fixed_internal_step()
        if fixed and self.strict_step:
            return f"positive integer multiples of its fixedInternalStepSize {fixed:g} s"
        if not getattr(self.md.coSimulation, "canHandleVariableCommunicationStepSize", True):
            de = self.md.defaultExperiment
            hint = _float(getattr(de, "stepSize", None), math.nan) if de else math.nan
            return ("one constant step (canHandleVariableCommunicationStepSize is false"
                    + (f"; its DefaultExperiment stepSize is {hint:g} s)" if math.isfinite(hint)
                       else ")"))
        return "any positive step"

    def fixed_internal_step(self) -> float | None:
        """The FMI 3 ``fixedInternalStepSize`` (or this project's ``internalStepSize`` start)."""
        cs = self.md.coSimulation
        fixed = getattr(cs, "fixedInternalStepSize", None) if self.fmi_version == 3 else None
        if fixed is not None and "internalStepSize" in self.start_values:
            fixed = float(self.start_values["internalStepSize"])
        return float(fixed) if fixed else None

    def check_step(self, step: float) -> None:
        """Raise :class:`FmuError` if the FMU cannot take communication steps of ``step`` s."""
        if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
            raise FmuError(f"FMU unit {self.name}: communication step {step!r} s is not a "
                           f"positive number; allowed: {self.allowed_steps()}")
        fixed = self.fixed_internal_step()
        if fixed and self.strict_step:
            ratio = step / fixed
            if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
                raise FmuError(
                    f"FMU unit {self.name}: communication step {step:g} s is not a multiple of "
                    f"its fixedInternalStepSize {fixed:g} s (ratio {ratio:.6g}); allowed: "
                    f"{self.allowed_steps()}")

    # -- instances ------------------------------------------------------------------------------
    def _extract(self) -> str:
        if self._unzipdir is None:
            self._unzipdir = fmpy.extract(str(self.path))
            weakref.finalize(self, shutil.rmtree, self._unzipdir, True)
        return self._unzipdir

    def _instance(self, index: int, params: Mapping[str, np.ndarray]) -> _Instance:
        inst = _Instance(self, f"{self.name}_{index}" if index else self.name)
        values: dict[str, float] = {}
        for vname, value in self.start_values.items():
            values[vname] = value
        for p, v in zip(self.params, self._param_vars, strict=True):
            arr = np.asarray(params.get(p.name, p.default), dtype=float)
            values[v.name] = float(arr if arr.ndim == 0 else arr[index])
        inst.start(values)
        return inst

    def initial_state(self, params: Mapping[str, np.ndarray], batch: int) -> FmuState:
        self._extract()
        state = FmuState(self, [])
        try:
            for b in range(batch):
                state.instances.append(self._instance(b, params))
        except Exception:
            state.close()
            raise
        state.y = np.stack([inst.outputs() for inst in state.instances])
        return state

    def update(self, state: FmuState, u: Mapping[str, np.ndarray], t: float,
               params: Mapping[str, np.ndarray],
               along: Callable[[float], Mapping[str, np.ndarray]] | None = None) -> FmuState:
        """One communication step from ``t``, inputs ``u`` at ``t``. ``along(τ)``, if given,
        returns the inputs the host knows at any τ of the step (port -> one row per batch
        member); in model exchange those of :attr:`stage_inputs` are set at every RK4 stage."""
        n = len(state.instances)
        cols = [np.asarray(u[p.name], dtype=float).reshape(n, -1) for p in self.inputs]
        y = np.empty((n, sum(p.size for p in self.outputs)))
        given = along(t) if along is not None and self.stage_inputs else {}
        known = [k for k in self.stage_inputs if self.inputs[k].name in given]
        for b, inst in enumerate(state.instances):
            stage = self._stage_setter(inst, along, known, b, n) if known else None
            inst.step(t, self.period, [c[b] for c in cols], stage)
            y[b] = inst.outputs()
        state.y = y
        state.t = t + self.period
        return state

    def _stage_setter(self, inst: _Instance, along, known: list[int], b: int, n: int
                      ) -> Callable[[float], None]:
        """``stage(τ)``: set batch member ``b``'s inputs ``known`` (port indices) to
        ``along(τ)``."""
        def stage(tau: float) -> None:
            at = along(tau)
            inst.set_stage_inputs(tau, {k: np.asarray(at[self.inputs[k].name], dtype=float)
                                        .reshape(n, -1)[b] for k in known})
        return stage

    def output(self, state: FmuState, params: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        out, k = {}, 0
        for p in self.outputs:
            out[p.name] = state.y[:, k:k + p.size]
            k += p.size
        return out


class FmuState:
    """The instances of one FmuUnit (one per batch member), their time and latest outputs."""

    def __init__(self, unit: FmuUnit, instances: list[_Instance]):
        self.unit = unit
        self.instances = instances
        self.t = 0.0
        self.y = np.zeros((0, len(unit.outputs)))
        self._finalizer = weakref.finalize(self, _free_all, instances)

    def close(self) -> None:
        """Terminate and free every instance (also done when the state is garbage-collected)."""
        self._finalizer()


def _free_all(instances: list[_Instance]) -> None:
    for inst in instances:
        inst.free()
    instances.clear()


class _Instance:
    """One fmpy slave with the unit's value references and a log buffer for error messages."""

    def __init__(self, unit: FmuUnit, instance_name: str):
        self.unit = unit
        self.instance_name = instance_name
        self.messages: list[str] = []
        self.slave: Any = None
        self.me: Any = None
        self.last_inputs: list | None = None
        self.live = False

        self.in_vrs = [v.valueReference for v in unit._in_vars]
        self.out_vrs = [v.valueReference for v in unit._out_vars]
        self._in_vr = (c_uint32 * max(1, len(self.in_vrs)))(*self.in_vrs)
        self._out_vr = (c_uint32 * max(1, len(self.out_vrs)))(*self.out_vrs)
        self._in_val = (c_double * max(1, len(self.in_vrs)))()
        self._out_val = (c_double * max(1, len(self.out_vrs)))()

    # -- logging ----------------------------------------------------------------------------------
    def _log(self, status: int, message: bytes | str) -> None:
        text = message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message)
        label = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"][status] \
            if 0 <= status <= 5 else str(status)
        self.messages.append(f"[{label}] {text}")
        del self.messages[:-20]
        log.debug("FMU %s: [%s] %s", self.instance_name, label, text)

    def _fail(self, what: str, exc: Exception) -> FmuError:
        u = self.unit
        tail = "; FMU log: " + " | ".join(self.messages[-5:]) if self.messages else ""
        return FmuError(f"FMU unit {u.name} ({u.path.name}, instance {self.instance_name}): "
                        f"{what} failed: {exc}{tail}")

    # -- life cycle -------------------------------------------------------------------------------
    def start(self, values: Mapping[str, Any]) -> None:
        u = self.unit
        md = u.md
        iface = md.modelExchange if u.model_exchange else md.coSimulation
        kw = dict(guid=md.guid, unzipDirectory=u._unzipdir,
                  modelIdentifier=iface.modelIdentifier, instanceName=self.instance_name)
        try:
            if u.fmi_version == 2:
                self.slave = (FMU2Model if u.model_exchange else FMU2Slave)(**kw)
            else:
                self.slave = (FMU3Model if u.model_exchange else FMU3Slave)(**kw)
            instantiate_logged(self.slave, u.fmi_version, self._log, u.logging_on)
            self.live = True
            if u.fmi_version == 2:
                self.slave.setupExperiment(startTime=0.0)
        except FmuError:
            raise
        except Exception as exc:
            raise self._fail("instantiation", exc) from None
        for vname, value in values.items():
            self.set_variable(vname, value)
        try:
            if u.fmi_version == 2:
                self.slave.enterInitializationMode()
            else:
                self.slave.enterInitializationMode(startTime=0.0)
            self.slave.exitInitializationMode()
            if u.model_exchange:
                self.me = ModelExchange(self.slave, u.fmi_version, md.numberOfContinuousStates,
                                        md.numberOfEventIndicators, u.name)
                self.me.start()
        except FmuError:
            raise
        except Exception as exc:
            raise self._fail("initialisation", exc) from None
        self.last_inputs: list | None = None

    def set_variable(self, vname: str, value: Any) -> None:
        v = self.unit.variables[vname]
        vr = [v.valueReference]
        try:
            if v.type in _REAL:
                set_real = self.slave.setReal if self.unit.fmi_version == 2 \
                    else self.slave.setFloat64
                set_real(vr, [float(value)])
            elif v.type == "Boolean":
                self.slave.setBoolean(vr, [bool(value)])
            else:
                number = (enumeration_value(v, value, self.unit.name)
                          if v.type == "Enumeration" else int(value))
                setter(self.slave, self.unit.fmi_version, v.type)(vr, [number])
        except FmuError:
            raise
        except Exception as exc:
            raise self._fail(f"setting {vname} = {value!r}", exc) from None

    def outputs(self) -> np.ndarray:
        u = self.unit
        if not u.plain_io:
            try:
                return np.array([x for p in u.out_ports for x in read(self.slave, u.fmi_version,
                                                                      p)], dtype=float)
            except Exception as exc:
                raise self._fail("reading the outputs", exc) from None
        n = len(self.out_vrs)
        if not n:
            return np.zeros(0)
        try:
            if u.fmi_version == 2:
                self.slave.fmi2GetReal(self.slave.component, self._out_vr, n, self._out_val)
            else:
                self.slave.fmi3GetFloat64(self.slave.component, self._out_vr, n, self._out_val,
                                          n)
        except Exception as exc:
            raise self._fail("reading the outputs", exc) from None
        return np.frombuffer(self._out_val, dtype=float, count=n).copy()

    def set_inputs(self, t: float, u: list[np.ndarray]) -> None:
        unit = self.unit
        if unit.plain_io:
            vals = [float(np.asarray(x).reshape(-1)[0]) for x in u]
            if not all(math.isfinite(x) for x in vals):
                bad = [p.name for p, x in zip(unit.inputs, vals, strict=True)
                       if not math.isfinite(x)]
                raise FmuError(f"FMU unit {unit.name}: input {', '.join(bad)} is not finite at "
                               f"t = {t:.6g} s")
            n = len(vals)
            self._in_val[:n] = vals
            try:
                if unit.fmi_version == 2:
                    self.slave.fmi2SetReal(self.slave.component, self._in_vr, n, self._in_val)
                else:
                    self.slave.fmi3SetFloat64(self.slave.component, self._in_vr, n,
                                              self._in_val, n)
            except Exception as exc:
                raise self._fail(f"setting the inputs at t = {t:.6g} s", exc) from None
            return
        converted = [to_fmu(p, np.asarray(x, dtype=float).reshape(-1), unit.name, t)
                     for p, x in zip(unit.in_ports, u, strict=True)]

        def put(which) -> None:
            try:
                for p, vals in which:
                    write(self.slave, unit.fmi_version, p, vals)
            except Exception as exc:
                raise self._fail(f"setting the inputs at t = {t:.6g} s", exc) from None

        pairs = list(zip(unit.in_ports, converted, strict=True))
        if not unit.model_exchange:
            put(pairs)
            return
        # model exchange: continuous inputs in continuous-time mode, changed discrete ones in
        # event mode (FMI 2.0 §3.2.3, FMI 3.0 §3.2.4)
        discrete = [(p, v) for p, v in pairs if p.var.variability == "discrete"
                    or p.type not in ("Real", "Float64", "Float32")]
        changed = [(p, v) for k, (p, v) in enumerate(pairs) if (p, v) in discrete and (
            self.last_inputs is None or self.last_inputs[k] != v)]
        put([(p, v) for p, v in pairs if (p, v) not in discrete])
        if changed:
            self.me.discrete_inputs(lambda: put(changed))
        self.last_inputs = converted

    def set_stage_inputs(self, t: float, given: Mapping[int, np.ndarray]) -> None:
        """Set the continuous inputs ``given`` (input port index -> values) at an RK4 stage."""
        unit = self.unit
        for k, x in given.items():
            p = unit.in_ports[k]
            vals = to_fmu(p, np.asarray(x, dtype=float).reshape(-1), unit.name, t)
            try:
                write(self.slave, unit.fmi_version, p, vals)
            except Exception as exc:
                raise self._fail(f"setting input {p.var.name} at t = {t:.6g} s", exc) from None

    def step(self, t: float, h: float, u: list[np.ndarray],
             stage: Callable[[float], None] | None = None) -> None:
        unit = self.unit
        if self.in_vrs:
            self.set_inputs(t, u)
        if unit.model_exchange:
            try:
                self.me.advance(t, h, stage)
            except FmuError:
                raise
            except Exception as exc:
                raise self._fail(f"integrating from t = {t:.9g} s by {h:g} s", exc) from None
            return
        try:
            res = self.slave.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        except Exception as exc:
            raise self._fail(
                f"doStep(t = {t:.9g} s, step = {h:g} s) (allowed steps: {unit.allowed_steps()})",
                exc) from None
        if unit.fmi_version == 3 and res and res[1]:
            raise FmuError(f"FMU unit {unit.name}: doStep at t = {t:.6g} s asked to terminate "
                           "the simulation")

    def free(self) -> None:
        if self.slave is None:
            return
        if self.live:
            with contextlib.suppress(Exception):  # free even after a failed terminate
                self.slave.terminate()
        with contextlib.suppress(Exception):
            self.slave.freeInstance()
        self.slave = None
        self.live = False

