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

import logging
import math
import re
import shutil
import weakref
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any
from xml.etree import ElementTree

import fmpy
import numpy as np

from cpgblocks.core import archive
from cpgblocks.core.declaration import Param, Port, SampledBlock
from cpgblocks.core.errors import FmuError
from cpgblocks.cosim.fmu_instance import FmuInstance
from cpgblocks.cosim.fmu_io import (
    NON_NUMERIC,
    TypedPort,
    check_type,
    is_plain_real,
    structural_bounds,
    variable_size,
)

log = logging.getLogger(__name__)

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

    ``start_values`` (FMU variable names; an Enumeration's value as its integer or item name; an
    FMI 3 array flat or nested, row-major; a structural parameter, set in Configuration Mode)
    are set in every instance before initialisation;
    ``name`` labels the unit in messages (default: the model name). ``interface`` picks
    ``"co-simulation"`` or ``"model-exchange"`` (default: co-simulation where the FMU has it).
    Inputs and outputs may be real, integer, Boolean or (FMI 3) Float32 and arrays; String and
    Binary ones are not diagram ports (:attr:`ignored`). An FMI 3 co-simulation
    ``fixedInternalStepSize`` must divide ``period`` unless ``strict_step=False``: the standard
    leaves open what an FMU does with other steps (this project's FMUs shorten their last
    internal step; others may refuse or drift), so the default refuses them up front.
    """

    def __init__(self, path: str | Path, period: float | None = None,
                 start_values: Mapping[str, Any] | None = None, *, name: str | None = None,
                 strict_step: bool = True, logging_on: bool = False,
                 interface: str | None = None):
        self.path = Path(path)
        self.md = md = _read_model_description(self.path)
        self.name = name or md.modelName
        self.fmi_version = int(md.fmiVersion.split(".")[0])
        if self.fmi_version not in (2, 3):
            raise FmuError(f"FMU unit {self.name}: FMI {md.fmiVersion} is not supported "
                           "(allowed: FMI 2.0 or 3.0 co-simulation)")
        #: "co-simulation" or "model-exchange" (RK4 at ``period``, see :mod:`.fmu_me`)
        self.interface = self._pick_interface(interface)
        self.model_exchange = self.interface == "model-exchange"
        self._check_clocks()
        super().__init__(self._default_period() if period is None else period)
        self.logging_on = logging_on
        self.strict_step = strict_step
        self.variables = {v.name: v for v in md.modelVariables}
        self.start_values = dict(start_values or {})
        for vname in self.start_values:
            if vname not in self.variables:
                raise FmuError(f"FMU unit {self.name}: start value for unknown variable "
                               f"{vname!r}; allowed: {_names(self.variables)}")
        by_vr = {v.valueReference: v for v in md.modelVariables}
        #: FMU variable name -> its number of scalars (structural parameters as given)
        bounds = _structural_bounds(self.path) if self.fmi_version == 3 else {}
        self.sizes = {v.name: variable_size(v, by_vr, self.name, self.start_values, bounds)
                      for v in md.modelVariables}
        #: the String and Binary inputs and outputs, which are not signals: value ports
        #: (:attr:`value_inputs`), exchanged by the master where connected, else left alone
        self.ignored = [v.name for v in md.modelVariables
                        if v.causality in ("input", "output") and v.type in NON_NUMERIC]
        if self.ignored:
            log.info("FMU unit %s: %s port(s) %s are not signals; exchanged where connected "
                     "(co-simulation master), else inputs keep their start values", self.name,
                     "/".join(NON_NUMERIC), ", ".join(self.ignored))
        #: value port name -> its String or Binary FMU variable
        self.value_variables = {port_name(v.name): v for v in md.modelVariables
                                if v.name in self.ignored}
        self.value_inputs = self._value_ports("input")
        self.value_outputs = self._value_ports("output")
        self.in_ports = self._typed_ports("input")
        self.out_ports = self._typed_ports("output")
        self.plain_io = is_plain_real(self.in_ports + self.out_ports)
        self.inputs = tuple(self._port(p) for p in self.in_ports)
        self.outputs = tuple(self._port(p) for p in self.out_ports)
        #: model exchange: the input ports (indices) set at every RK4 stage when the host gives
        #: them over the step; discrete ones change only in event mode, at the hits
        self.stage_inputs = [k for k, p in enumerate(self.in_ports) if self.model_exchange
                             and p.type in ("Real", "Float64", "Float32")
                             and p.var.variability != "discrete"]
        self.param_variables = [v for v in md.modelVariables if v.causality == "parameter"
                                and v.type in _REAL and self.sizes[v.name] == 1]
        self.params = tuple(self._param(v) for v in self.param_variables)
        #: port or parameter name -> the FMU's model variable
        self.port_variables = {item.name: v for item, v in zip(
            self.inputs + self.outputs + self.params,
            [p.var for p in self.in_ports + self.out_ports] + self.param_variables,
            strict=True)}
        self._check_names()
        #: the numbers of continuous states and event indicators (FMI 3 arrays sized by their
        #: structural parameters as set)
        self.n_states = sum(self.sizes[d.variable.name] for d in md.derivatives)
        indicators = getattr(md, "eventIndicators", None) or []
        self.n_indicators = (sum(self.sizes[z.variable.name] for z in indicators)
                             if self.fmi_version == 3 else md.numberOfEventIndicators)
        #: whether an output depends directly on an input (FMI ModelStructure; an output
        #: without a ``dependencies`` attribute depends on every input): then the master's
        #: ``settle`` sets inputs and re-reads outputs within a communication point
        self.feedthrough = self._has_feedthrough()
        self.check_step(self.period)
        self._unzipdir: str | None = None

    @property
    def type_name(self) -> str:
        return f"FmuUnit[{self.name}]"

    # -- construction ---------------------------------------------------------------------------
    def _pick_interface(self, interface: str | None) -> str:
        md = self.md
        available = [k for k, kind in (("co-simulation", md.coSimulation),
                                       ("model-exchange", md.modelExchange)) if kind is not None]
        if not available and getattr(md, "scheduledExecution", None) is not None:
            raise FmuError(f"FMU unit {self.name}: {self.path.name} has only the Scheduled "
                           "Execution interface (FMI 3.0 §5), which is not supported; allowed: "
                           "FMUs with co-simulation or model exchange")
        interface = interface or (available[0] if available else "co-simulation")
        if interface not in available:
            raise FmuError(f"FMU unit {self.name}: {self.path.name} has no {interface} interface"
                           f"; allowed: {', '.join(available) or 'none (no interface declared)'}")
        return interface

    def _check_clocks(self) -> None:
        # A co-simulation instance runs without event mode, so the FMU handles a local clock
        # inside doStep; an input or output clock (refused as a port) or, in model exchange,
        # any clock would need fmi3GetClock/SetClock in event mode, which the unit never calls
        # (docs/fmus.md, "FMI 3 clocks").
        clocks = [v for v in self.md.modelVariables if v.type == "Clock"]
        if self.model_exchange and clocks:
            raise FmuError(f"FMU unit {self.name}: clock {clocks[0].name!r} "
                           f"({clocks[0].causality}): FMI 3 clocks are not supported in model "
                           "exchange; allowed: co-simulation of an FMU whose clocks are local")

    def _default_period(self) -> float:
        de = self.md.defaultExperiment
        period = _float(getattr(de, "stepSize", None), math.nan) if de else math.nan
        if not math.isfinite(period):
            raise FmuError(f"FMU unit {self.name}: no communication step given and the "
                           "FMU declares no DefaultExperiment stepSize; pass period=…")
        return period

    def _typed_ports(self, causality: str) -> list[TypedPort]:
        out = []
        for v in self.md.modelVariables:
            if v.causality != causality or v.type in NON_NUMERIC:
                continue
            check_type(v, causality, self.name)
            out.append(TypedPort(v, self.sizes[v.name]))
        return out

    def _value_ports(self, causality: str) -> tuple[Port, ...]:
        return tuple(Port(name, self.sizes[v.name], "1", v.description or "", type=v.type)
                     for name, v in self.value_variables.items() if v.causality == causality)

    @staticmethod
    def _port(p: TypedPort) -> Port:
        v = p.var
        return Port(port_name(v.name), p.size, v.unit or "1", v.description or "")

    def _param(self, v) -> Param:
        default = _float(self.start_values.get(v.name, v.start), 0.0)
        lo, hi = _float(v.min, -math.inf), _float(v.max, math.inf)
        return Param(port_name(v.name), default, v.unit or "1",
                     (min(lo, default), max(hi, default)), v.description or "")

    def _check_names(self) -> None:
        for kind, items in (("port", self.inputs + self.outputs + self.value_inputs
                                 + self.value_outputs), ("parameter", self.params)):
            seen: set[str] = set()
            for item in items:
                if item.name in seen:
                    raise FmuError(f"FMU unit {self.name}: two {kind}s map to the name "
                                   f"{item.name!r}; rename a variable of the FMU")
                seen.add(item.name)

    def _has_feedthrough(self) -> bool:
        if not (self.inputs or self.value_inputs):
            return False
        for out in self.md.outputs:
            deps = out.dependencies
            if deps is None or any(d.causality == "input" for d in deps):
                return True
        return False

    # -- checks ---------------------------------------------------------------------------------
    def allowed_steps(self) -> str:
        """A phrase saying which communication steps this FMU takes."""
        fixed = self.fixed_internal_step()
        if fixed and self.strict_step:
            return f"positive integer multiples of its fixedInternalStepSize {fixed:g} s"
        if self.model_exchange:
            return "any positive step"
        if not getattr(self.md.coSimulation, "canHandleVariableCommunicationStepSize", True):
            de = self.md.defaultExperiment
            hint = _float(getattr(de, "stepSize", None), math.nan) if de else math.nan
            return ("one constant step (canHandleVariableCommunicationStepSize is false"
                    + (f"; its DefaultExperiment stepSize is {hint:g} s)" if math.isfinite(hint)
                       else ")"))
        return "any positive step"

    def fixed_internal_step(self) -> float | None:
        """The FMI 3 co-simulation ``fixedInternalStepSize`` (or this project's
        ``internalStepSize`` start); None in model exchange, where the unit integrates."""
        if self.model_exchange or self.fmi_version != 3:
            return None
        fixed = getattr(self.md.coSimulation, "fixedInternalStepSize", None)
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
    def unzip_dir(self) -> str:
        """The FMU extracted once per unit (removed when the unit is collected)."""
        if self._unzipdir is None:
            self._unzipdir = str(archive.extract(self.path, what=f"FMU {self.path}",
                                                 prefix="cpgblocks-fmu-"))
            weakref.finalize(self, shutil.rmtree, self._unzipdir, True)
        return self._unzipdir

    def _instance(self, index: int, params: Mapping[str, np.ndarray],
                  inputs: Mapping[int, np.ndarray]) -> FmuInstance:
        inst = FmuInstance(self, f"{self.name}_{index}" if index else self.name)
        values: dict[str, Any] = dict(self.start_values)
        for p, v in zip(self.params, self.param_variables, strict=True):
            arr = np.asarray(params.get(p.name, p.default), dtype=float)
            values[v.name] = float(arr if arr.ndim == 0 else arr[index])
        inst.start(values, inputs)
        return inst

    #: :meth:`initial_state` takes the inputs known at t = 0 (the co-simulation master and
    #: the scheduler give them), set in Initialization Mode
    inputs_at_init = True

    def initial_state(self, params: Mapping[str, np.ndarray], batch: int,
                      inputs: Mapping[str, np.ndarray] | None = None) -> FmuState:
        """Every instance initialised at t = 0; ``inputs`` (port -> one row per batch member,
        or one row for all) are the inputs known there, the others keep their start values."""
        self.unzip_dir()
        rows = {k: np.broadcast_to(np.asarray(inputs[p.name], dtype=float).reshape(-1, p.size),
                                   (batch, p.size))
                for k, p in enumerate(self.inputs) if p.name in (inputs or {})}
        state = FmuState(self, [])
        try:
            for b in range(batch):
                state.instances.append(self._instance(b, params,
                                                      {k: r[b] for k, r in rows.items()}))
        except Exception:
            state.close()
            raise
        state.y = np.stack([inst.outputs() for inst in state.instances])
        state.note_termination()
        return state

    def update(self, state: FmuState, u: Mapping[str, np.ndarray], t: float,
               params: Mapping[str, np.ndarray],
               along: Callable[[float], Mapping[str, np.ndarray]] | None = None) -> FmuState:
        """One communication step from ``t``, inputs ``u`` at ``t``. ``along(τ)``, if given,
        returns the inputs the host knows at any τ of the step (port -> one row per batch
        member); in model exchange those of :attr:`stage_inputs` are set at every RK4 stage.
        If an instance asks to end the simulation, :attr:`FmuState.terminated` says when."""
        state.check_open(f"update at t = {t:.6g} s")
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
        state.note_termination()
        return state

    def settle(self, state: FmuState, u: Mapping[str, np.ndarray], t: float,
               params: Mapping[str, np.ndarray]) -> FmuState:
        """Set the inputs ``u`` at the current point ``t`` without stepping, and re-read the
        outputs (direct feedthrough, FMI 2.0 §4.2.1 / FMI 3.0 §4.2.1: inputs may be set and
        outputs read between steps)."""
        state.check_open(f"settle at t = {t:.6g} s")
        n = len(state.instances)
        cols = [np.asarray(u[p.name], dtype=float).reshape(n, -1) for p in self.inputs]
        for b, inst in enumerate(state.instances):
            if inst.terminated is None:
                inst.set_inputs(t, [c[b] for c in cols])
                state.y[b] = inst.outputs()
        state.note_termination()
        return state

    def read_values(self, state: FmuState, ports: list[str]) -> dict[str, list[list]]:
        """The value outputs ``ports`` (String, Binary): port -> one list of values (its
        scalars) per instance."""
        state.check_open("reading " + ", ".join(ports))
        return {q: [inst.read_variable(self.value_variables[q].name) for inst in state.instances]
                for q in ports}

    def put_values(self, state: FmuState, values: Mapping[str, list[list]], t: float) -> None:
        """Set the value inputs ``values`` (port -> one list per instance) at ``t``, before
        the step or settle at ``t`` (model exchange: in event mode where one changed)."""
        state.check_open(f"setting {', '.join(values)} at t = {t:.6g} s")
        items = {self.value_variables[q].name: v for q, v in values.items()}
        for b, inst in enumerate(state.instances):
            if inst.terminated is None:
                inst.set_value_inputs(t, {k: v[b] for k, v in items.items()})
        state.note_termination()

    def _stage_setter(self, inst: FmuInstance, along, known: list[int], b: int, n: int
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

    def __init__(self, unit: FmuUnit, instances: list[FmuInstance]):
        self.unit = unit
        self.instances = instances
        self.t = 0.0
        self.y = np.zeros((0, len(unit.outputs)))
        #: the time at which an instance asked to end the simulation
        #: (``terminateSimulation``), else None
        self.terminated: float | None = None
        self._finalizer = weakref.finalize(self, _free_all, instances)

    def read(self, vname: str) -> list[list]:
        """The value(s) of FMU variable ``vname`` in every instance, in its own type (String
        and Binary included: how to read the ports that are not diagram signals)."""
        if vname not in self.unit.variables:
            raise FmuError(f"FMU unit {self.unit.name}: no variable {vname!r}; allowed: "
                           f"{_names(self.unit.variables)}")
        self.check_open(f"reading {vname}")
        return [inst.read_variable(vname) for inst in self.instances]

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` freed the instances."""
        return not self._finalizer.alive

    def check_open(self, what: str) -> None:
        """Raise :class:`FmuError` naming ``what`` if the instances were freed (no FMI call
        is allowed on a freed instance)."""
        if self.closed:
            raise FmuError(f"FMU unit {self.unit.name}: {what} after close(): the FMU "
                           "instance is closed (freed); allowed: a new state from "
                           "initial_state()")

    def note_termination(self) -> None:
        times = [i.terminated for i in self.instances if i.terminated is not None]
        if times and self.terminated is None:
            self.terminated = min(times)
            log.info("FMU unit %s asked to terminate the simulation at t = %.6g s",
                     self.unit.name, self.terminated)

    def close(self) -> None:
        """Terminate and free every instance (also done when the state is garbage-collected)."""
        self._finalizer()


def _free_all(instances: list[FmuInstance]) -> None:
    for inst in instances:
        inst.free()
    instances.clear()


def _read_model_description(path: Path):
    if not path.exists():
        raise FmuError(f"FMU unit: file {str(path)!r} does not exist")
    try:
        return fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:
        raise FmuError(f"FMU unit: cannot read the model description of {path}: "
                       f"{exc}") from None


def _structural_bounds(path: Path) -> dict[str, tuple[int | None, int | None]]:
    try:
        with zipfile.ZipFile(path) as zf:
            return structural_bounds(zf.read("modelDescription.xml"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, ElementTree.ParseError):
        return {}  # fmpy read the file already; without bounds the FMU checks the values


def _names(variables: Mapping[str, Any], limit: int = 12) -> str:
    names = list(variables)
    return ", ".join(names[:limit]) + (" …" if len(names) > limit else "")
