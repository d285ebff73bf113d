"""Test helper: instantiate an FMU through fmpy with a logger that records the messages."""

from __future__ import annotations

import fmpy
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave

from cpgblocks.cosim.fmi_ops import instantiate_logged

__all__ = ["open_fmu", "FMICallException", "initialise"]


class Opened:
    def __init__(self, fmu, vrs, messages, version):
        self.fmu, self.vr, self.messages, self.version = fmu, vrs, messages, version

    def get(self, names):
        f = self.fmu.getReal if self.version == 2 else self.fmu.getFloat64
        return f([self.vr[n] for n in names])

    def set(self, names, values):
        f = self.fmu.setReal if self.version == 2 else self.fmu.setFloat64
        return f([self.vr[n] for n in names], values)

    def last(self) -> str:
        return self.messages[-1] if self.messages else ""


def open_fmu(path, version: int, kind: str = "cs", name: str = "inst",
             logging_on: bool = False) -> Opened:
    md = fmpy.read_model_description(str(path))
    unzip = fmpy.extract(str(path))
    cls = {(2, "cs"): FMU2Slave, (2, "me"): FMU2Model, (3, "cs"): FMU3Slave,
           (3, "me"): FMU3Model}[(version, kind)]
    ident = (md.coSimulation if kind == "cs" else md.modelExchange).modelIdentifier
    f = cls(guid=md.guid, unzipDirectory=unzip, modelIdentifier=ident, instanceName=name)
    messages: list[str] = []
    instantiate_logged(f, version, lambda _status, text: messages.append(text), logging_on)
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    return Opened(f, vrs, messages, version)


def initialise(o: Opened, start: float = 0.0) -> None:
    if o.version == 2:
        o.fmu.setupExperiment(startTime=start)
        o.fmu.enterInitializationMode()
    else:
        o.fmu.enterInitializationMode(startTime=start)
    o.fmu.exitInitializationMode()
