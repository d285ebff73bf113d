"""What an FMU is made of, independent of FMI version: its variables and its C model code.

An :class:`FmuSpec` is the single description from which ``config.h``, ``modelDescription.xml``
and ``buildDescription.xml`` are written. Value reference ``i`` is ``variables[i]``; reference 0
is the time and reference 1 the co-simulation internal step (the runtime relies on both).
"""

from __future__ import annotations

import hashlib
import json
import math
import uuid
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

from cpgblocks import paths
from cpgblocks.core.errors import FmuError

CAUSALITIES = ("independent", "parameter", "input", "output", "local")
VARIABILITIES = ("fixed", "tunable", "discrete", "continuous")

#: The range of the internal step an FMU declares (``internalStepSize`` min and max, s).
STEP_RANGE = (1e-9, 1e3)

#: The hand-written C runtime, headers and sampled parts (``fmus/``; see :mod:`cpgblocks.paths`).
FMUS_DIR = paths.FMUS_DIR


@dataclass(frozen=True)
class Variable:
    """One Float64 variable of an FMU."""

    name: str
    causality: str
    variability: str
    start: float | None = None
    unit: str = "1"
    description: str = ""
    min: float = -math.inf
    max: float = math.inf
    derivative_of: str | None = None  # for a derivative: the name of its state

    def __post_init__(self):
        if self.causality not in CAUSALITIES:
            raise FmuError(f"variable {self.name}: causality {self.causality!r} not in "
                           f"{CAUSALITIES}")
        if self.variability not in VARIABILITIES:
            raise FmuError(f"variable {self.name}: variability {self.variability!r} not in "
                           f"{VARIABILITIES}")

    @property
    def initial(self) -> str | None:
        """The FMI ``initial`` attribute (None: not written)."""
        if self.causality in ("independent", "input"):
            return None
        if self.causality == "parameter":
            return "exact"
        if self.start is not None:
            return "exact"
        return "calculated"


@dataclass
class FmuSpec:
    """An FMU: identifier, variables, structure, and C sources (see module docstring).

    ``states``/``outputs``/``inputs`` list variable names; ``dependencies`` maps each output and
    derivative name to the states and inputs it depends on (None: on all). ``model_c`` is the
    text of ``model.c``; ``sources`` are further C files (sampled parts) copied next to it.
    """

    name: str
    description: str
    variables: list[Variable]
    states: list[str]
    outputs: list[str]
    model_c: str
    discrete_state: str = "double unused;"
    sample_periods: list[float] = field(default_factory=list)
    dependencies: dict[str, list[str] | None] = field(default_factory=dict)
    sources: list[Path] = field(default_factory=list)
    default_step: float = 1e-3
    version: str = "0.1.0"
    n_consts: int = 0  # size of the parameter-only subexpression cache (ModelData.c)
    guards: list[str] = field(default_factory=list)  # guard counters, flag i in ModelData.g

    def __post_init__(self):
        if not self.name.isidentifier():
            raise FmuError(f"FMU name {self.name!r} must be a C identifier")
        names = [v.name for v in self.variables]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise FmuError(f"FMU {self.name}: duplicate variable names {dup}")
        if len(self.variables) < 2 or self.variables[0].name != "time" or \
                self.variables[1].name != "internalStepSize":
            raise FmuError(f"FMU {self.name}: variables 0 and 1 must be time and "
                           "internalStepSize (use FmuSpec.make)")
        for n in self.states + self.outputs + self.guards:
            if n not in names:
                raise FmuError(f"FMU {self.name}: unknown variable {n!r}")
        for p in self.sample_periods:
            if not (math.isfinite(p) and p > 0):
                raise FmuError(f"FMU {self.name}: sample period {p!r} must be > 0")

    @classmethod
    def make(cls, name: str, description: str, variables: list[Variable], **kw) -> FmuSpec:
        """Build a spec, prepending ``time`` and ``internalStepSize`` to ``variables``."""
        step = float(kw.get("default_step", 1e-3))
        lo, hi = STEP_RANGE
        if not lo <= step <= hi:  # also NaN: the FMU would start outside its own range
            raise FmuError(f"FMU {name}: internal step {step!r} s is outside the range "
                           f"{lo:g} .. {hi:g} s its internalStepSize declares")
        head = [
            Variable("time", "independent", "continuous", unit="s",
                     description="simulation time"),
            Variable("internalStepSize", "parameter", "fixed", step, "s",
                     "fixed internal step of the co-simulation RK4 integrator", *STEP_RANGE),
        ]
        return cls(name, description, head + list(variables), **kw)

    # -- lookups ---------------------------------------------------------------------------
    def vr(self, name: str) -> int:
        for i, v in enumerate(self.variables):
            if v.name == name:
                return i
        raise FmuError(f"FMU {self.name} has no variable {name!r}")

    def var(self, name: str) -> Variable:
        return self.variables[self.vr(name)]

    @property
    def inputs(self) -> list[str]:
        return [v.name for v in self.variables if v.causality == "input"]

    @property
    def derivatives(self) -> list[str]:
        by_state = {v.derivative_of: v.name for v in self.variables if v.derivative_of}
        missing = [s for s in self.states if s not in by_state]
        if missing:
            raise FmuError(f"FMU {self.name}: states without derivative: {missing}")
        return [by_state[s] for s in self.states]

    @property
    def jac_rows(self) -> list[str]:
        """Unknowns of the directional derivatives: derivatives, then outputs."""
        return self.derivatives + self.outputs

    @property
    def jac_cols(self) -> list[str]:
        """Knowns of the directional derivatives: states, then inputs."""
        return self.states + self.inputs

    def layout(self) -> Layout:
        """What the writers of the FMU's files read beyond the fields (see :class:`Layout`),
        derived once."""
        vr = {v.name: i for i, v in enumerate(self.variables)}
        unknown = [n for name, deps in self.dependencies.items() for n in [name, *(deps or [])]
                   if n not in vr]
        if unknown:
            raise FmuError(f"FMU {self.name} has no variable {unknown[0]!r}")
        derivatives = self.derivatives
        return Layout(vr, derivatives, derivatives + self.outputs, self.states + self.inputs,
                      [v.initial for v in self.variables], self.token)

    @property
    def token(self) -> str:
        """The instantiation token (GUID): a hash of everything the binary depends on."""
        h = hashlib.sha256()
        h.update(repr((self.name, self.variables, self.states, self.outputs,
                       self.sample_periods, self.discrete_state)).encode())
        h.update(self.model_c.encode())
        for p in self.sources:
            h.update(Path(p).read_bytes())
        return "{" + str(uuid.UUID(bytes=h.digest()[:16])) + "}"


@dataclass(frozen=True)
class Layout:
    """What ``config.h`` and ``modelDescription.xml`` read of an :class:`FmuSpec` beyond its
    fields, derived once per build (:meth:`FmuSpec.layout`) and passed down to both writers as
    data: each variable's value reference by name, the states' derivatives, the rows and
    columns of the directional derivatives (:attr:`FmuSpec.jac_rows`, :attr:`FmuSpec.jac_cols`),
    each variable's FMI ``initial`` by value reference and the instantiation token."""

    vr: dict[str, int]
    derivatives: list[str]
    jac_rows: list[str]
    jac_cols: list[str]
    initial: list[str | None]
    token: str


def spec_to_json(spec: FmuSpec) -> bytes | None:
    """``spec`` as JSON (for the spec cache), or None where it does not read back exactly as it
    is (a value JSON cannot hold): such a spec is then simply not cached."""
    data = {f.name: getattr(spec, f.name) for f in fields(spec)}
    data["variables"] = [asdict(v) for v in spec.variables]
    data["sources"] = [str(p) for p in spec.sources]
    try:
        text = json.dumps(data).encode()
    except (TypeError, ValueError):
        return None
    back = spec_from_json(text)
    return text if back is not None and repr(back) == repr(spec) else None


def spec_from_json(data: bytes) -> FmuSpec | None:
    """The spec :func:`spec_to_json` wrote, or None if ``data`` is not one."""
    try:
        raw = json.loads(data)
        raw["variables"] = [Variable(**v) for v in raw["variables"]]
        raw["sources"] = [Path(p) for p in raw["sources"]]
        return FmuSpec(**raw)
    except (ValueError, TypeError, KeyError, AttributeError, FmuError):
        return None
