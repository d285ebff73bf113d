"""One instance of an imported FMU: its life cycle, its inputs and outputs as floats, and the
communication step (``doStep``, or RK4 with events in model exchange, :mod:`.fmu_me`). Every FMI
call goes through the version's adapter (:mod:`.fmi_ops`), which turns a failure into the
error quoting the FMU's log."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from ctypes import c_double, c_uint32
from typing import TYPE_CHECKING, Any

import numpy as np

from cpgblocks.core.errors import FmuError
from cpgblocks.cosim.fmi_ops import FmiOps, FmuLog, ops_class
from cpgblocks.cosim.fmu_io import TypedPort, start_items, to_fmu
from cpgblocks.cosim.fmu_me import ModelExchange

if TYPE_CHECKING:
    from cpgblocks.cosim.fmu_unit import FmuUnit

CONTINUOUS = ("Real", "Float64", "Float32")


class FmuInstance:
    """One fmpy instance of ``unit`` behind its version's adapter (``ops``)."""

    def __init__(self, unit: FmuUnit, instance_name: str):
        self.unit = unit
        self.instance_name = instance_name
        self.log = FmuLog(f"FMU unit {unit.name} ({unit.path.name}, instance {instance_name})")
        self.ops: FmiOps | None = None
        self.me: ModelExchange | None = None
        self.last_inputs: list | None = None
        #: the String and Binary inputs last set by :meth:`set_value_inputs`
        self.last_values: dict[str, list] = {}
        #: the time at which the FMU asked to end the simulation, else None
        self.terminated: float | None = None
        self.in_vrs = [p.var.valueReference for p in unit.in_ports]
        self.out_vrs = [p.var.valueReference for p in unit.out_ports]
        self._in_vr = (c_uint32 * max(1, len(self.in_vrs)))(*self.in_vrs)
        self._out_vr = (c_uint32 * max(1, len(self.out_vrs)))(*self.out_vrs)
        self._in_val = (c_double * max(1, len(self.in_vrs)))()
        self._out_val = (c_double * max(1, len(self.out_vrs)))()

    @property
    def messages(self) -> list[str]:
        """The instance's last log lines."""
        return self.log.messages

    # -- life cycle -------------------------------------------------------------------------------
    def start(self, values: Mapping[str, Any],
              inputs: Mapping[int, np.ndarray] | None = None) -> None:
        """Instantiate, set ``values`` (structural parameters in Configuration Mode), initialise
        at t = 0 with the inputs known there (``inputs``: input port index -> its values), then
        (model exchange) the first event iteration."""
        u = self.unit
        self.ops = ops_class(u.fmi_version).create(u.md, u.unzip_dir(), u.model_exchange,
                                                   self.instance_name, self.log)
        self.ops.instantiate(u.logging_on)
        structural = [k for k in values if u.variables[k].causality == "structuralParameter"]
        if structural:
            self.ops.configure(lambda: self.set_values({k: values[k] for k in structural}),
                               structural)
        self.ops.setup(0.0)
        self.set_values({k: v for k, v in values.items() if k not in structural})
        self.ops.enter_initialization(0.0)
        # inputs may be set in Initialization Mode (FMI 2.0 §4.2.4, FMI 3.0 §3.2.2): what the
        # FMU computes there (its t = 0 sample hits, initial equations) sees u(0), not the start
        for k, x in (inputs or {}).items():
            p = u.in_ports[k]
            self.write(p, to_fmu(p, np.asarray(x, dtype=float).reshape(-1), u.name, 0.0),
                       f"setting input {p.var.name} at t = 0 s")
        self.ops.exit_initialization()
        if u.model_exchange:
            self.me = ModelExchange(self.ops, u.fmi_version, u.n_states, u.n_indicators, u.name)
            self.me.start()
            self.terminated = self.me.terminated
        self.last_inputs = None

    def set_values(self, values: Mapping[str, Any]) -> None:
        for vname, value in values.items():
            self.set_variable(vname, value)

    def set_variable(self, vname: str, value: Any) -> None:
        """Set FMU variable ``vname`` (a scalar, or an array given flat or nested)."""
        v = self.unit.variables[vname]
        items = start_items(v, value, self.unit.sizes[vname], self.unit.name)
        self.ops.set_values(v.type, [v.valueReference], items, f"setting {vname} = {value!r}")

    def free(self) -> None:
        if self.ops is not None:
            self.ops.free()

    # -- inputs and outputs -----------------------------------------------------------------------
    def outputs(self) -> np.ndarray:
        u = self.unit
        if not u.plain_io:
            return np.array([x for p in u.out_ports for x in self.read(p)], dtype=float)
        n = len(self.out_vrs)
        if not n:
            return np.zeros(0)
        self.ops.get_reals(self._out_vr, n, self._out_val)
        return np.frombuffer(self._out_val, dtype=float, count=n).copy()

    def read(self, port: TypedPort) -> list[float]:
        raw = self.ops.get_values(port.type, [port.var.valueReference], port.size,
                                  "reading the outputs")
        return [float(x) for x in raw]

    def read_variable(self, vname: str) -> list:
        """The current value(s) of any FMU variable, in its own type (String and Binary
        included)."""
        v = self.unit.variables[vname]
        return list(self.ops.get_values(v.type, [v.valueReference], self.unit.sizes[vname],
                                        f"reading {vname}"))

    def write(self, port: TypedPort, values: list, what: str) -> None:
        self.ops.set_values(port.type, [port.var.valueReference], values, what)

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
            self.ops.set_reals(self._in_vr, n, self._in_val)
            return
        converted = [to_fmu(p, np.asarray(x, dtype=float).reshape(-1), unit.name, t)
                     for p, x in zip(unit.in_ports, u, strict=True)]
        what = f"setting the inputs at t = {t:.6g} s"

        def put(which) -> None:
            for p, vals in which:
                self.write(p, vals, what)

        pairs = list(zip(unit.in_ports, converted, strict=True))
        if not unit.model_exchange:
            put(pairs)
            return
        # model exchange: continuous inputs in continuous-time mode, changed discrete ones in
        # event mode (FMI 2.0 §3.2.3, FMI 3.0 §3.2.4)
        discrete = [(p, v) for p, v in pairs if p.var.variability == "discrete"
                    or p.type not in CONTINUOUS]
        changed = [(p, v) for k, (p, v) in enumerate(pairs) if (p, v) in discrete and (
            self.last_inputs is None or self.last_inputs[k] != v)]
        put([(p, v) for p, v in pairs if (p, v) not in discrete])
        if changed:
            self.me.discrete_inputs(lambda: put(changed))
            self.terminated = self.me.terminated
        self.last_inputs = converted

    def set_value_inputs(self, t: float, values: Mapping[str, list]) -> None:
        """Set String/Binary inputs (FMU variable -> its values) at ``t``; in model exchange
        the changed ones in event mode, as discrete inputs (FMI 2.0 §3.2.3, FMI 3.0 §3.2.4)."""
        changed = {k: v for k, v in values.items() if self.last_values.get(k) != v}
        if not changed:
            return

        def put() -> None:
            for vname, vals in changed.items():
                v = self.unit.variables[vname]
                self.ops.set_values(v.type, [v.valueReference], list(vals),
                                    f"setting {vname} at t = {t:.6g} s")

        if self.unit.model_exchange and self.me is not None:
            self.me.discrete_inputs(put)
            self.terminated = self.me.terminated
        else:
            put()
        self.last_values.update(changed)

    def set_stage_inputs(self, t: float, given: Mapping[int, np.ndarray]) -> None:
        """Set the continuous inputs ``given`` (input port index -> values) at an RK4 stage."""
        unit = self.unit
        for k, x in given.items():
            p = unit.in_ports[k]
            vals = to_fmu(p, np.asarray(x, dtype=float).reshape(-1), unit.name, t)
            self.write(p, vals, f"setting input {p.var.name} at t = {t:.6g} s")

    # -- the communication step -------------------------------------------------------------------
    def step(self, t: float, h: float, u: list[np.ndarray],
             stage: Callable[[float], None] | None = None) -> None:
        """Inputs ``u`` at ``t``, then the step to ``t + h``; :attr:`terminated` is set if the
        FMU asks to end the simulation."""
        unit = self.unit
        if self.terminated is not None:
            raise FmuError(f"FMU unit {unit.name}: stepped at t = {t:.6g} s after it asked to "
                           f"terminate the simulation at t = {self.terminated:.6g} s")
        if self.in_vrs:
            self.set_inputs(t, u)
        if self.terminated is not None:
            return
        if unit.model_exchange:
            self.me.advance(t, h, stage)
            self.terminated = self.me.terminated
            return
        res = self.ops.do_step(t, h, f"doStep(t = {t:.9g} s, step = {h:g} s) (allowed steps: "
                                     f"{unit.allowed_steps()})")
        if res.terminate:
            self.terminated = res.time

