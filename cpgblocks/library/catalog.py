"""The block library as a reader browses it: every block class, what it is, its ports,
parameters and states with units, defaults and ranges, and its equations (sympy's text and
LaTeX, from the one declaration; docs/architecture.md, "One declaration per block").

The blocks are the classes declared in :mod:`cpgblocks.blocks` and :mod:`cpgblocks.robot.servo`.
A block whose constructor needs arguments is described from its class declaration.
"""

from __future__ import annotations

import importlib
import inspect
import math
import pkgutil
from dataclasses import dataclass
from types import ModuleType

import sympy as sp

from cpgblocks import blocks
from cpgblocks.core.declaration import Block, Param, Port, SampledBlock, SymbolicBlock
from cpgblocks.core.discrete import Lowered, declared
from cpgblocks.core.errors import CpgBlocksError, UsageError
from cpgblocks.core.run import unknown_name
from cpgblocks.robot import servo

#: Modules outside :mod:`cpgblocks.blocks` that declare library blocks.
EXTRA_MODULES: tuple[ModuleType, ...] = (servo,)


@dataclass(frozen=True)
class BlockInfo:
    """One block class of the library and an instance of it (None: needs arguments)."""

    ref: str  # "cpgblocks.blocks.basic:Lag"
    cls: type
    instance: Block | None

    @property
    def name(self) -> str:
        return self.cls.__name__

    @property
    def summary(self) -> str:
        text = (inspect.getdoc(self.cls) or self.name).split("\n\n")[0].replace("\n", " ")
        return text[:-2] + "." if text.endswith("::") else text  # reST's literal-block colon


def _modules() -> list[ModuleType]:
    found = [importlib.import_module(f"{blocks.__name__}.{m.name}")
             for m in pkgutil.iter_modules(blocks.__path__)]
    return found + list(EXTRA_MODULES)


def library() -> dict[str, BlockInfo]:
    """Every block class of the library by class name, in module order."""
    out: dict[str, BlockInfo] = {}
    for mod in _modules():
        for name, cls in vars(mod).items():
            if not (inspect.isclass(cls) and issubclass(cls, (SymbolicBlock, SampledBlock))
                    and cls.__module__ == mod.__name__ and not name.startswith("_")):
                continue
            try:
                instance = cls()
            except (TypeError, CpgBlocksError, ValueError):
                instance = None
            out[name] = BlockInfo(f"{mod.__name__}:{name}", cls, instance)
    return out


#: The library's diagrams that carry a block-like name (the FMU catalog builds them under it):
#: name -> the factory that builds the diagram.
DIAGRAMS: dict[str, str] = {
    "JointCPG": "cpgblocks.controllers.joint_cpg:joint_cpg",
    "PepperLeftArm": "cpgblocks.controllers.pepper_left_arm:pepper_left_arm",
    "PepperJointHoldServo": "cpgblocks.robot.servo:pepper_joint_hold_servo",
}


def diagram_lines(name: str) -> list[str] | None:
    """``cpgblocks blocks NAME`` for a diagram of :data:`DIAGRAMS` (any case): what builds it and
    its blocks; None when ``name`` is none of them."""
    found = next((k for k in DIAGRAMS if k.lower() == name.lower()), None)
    if found is None:
        return None
    module, factory = DIAGRAMS[found].split(":")
    diagram = getattr(importlib.import_module(module), factory)()
    lines = [f"{found} is a diagram, not a block: {DIAGRAMS[found]}() builds it "
             f"(its FMU: cpgblocks fmu build {found})", f"    {diagram.description}".rstrip()]
    lines += [f"    block {b}: {type(blk).__name__}" for b, blk in diagram.blocks.items()]
    return lines + ["(each block: cpgblocks blocks CLASS)"]


def find(name: str) -> BlockInfo:
    """The block named ``name`` (``Lag``, any case, or ``module:Class``), else a usage error
    with the closest names."""
    lib = library()
    for info in lib.values():
        if name in (info.name, info.ref) or name.lower() == info.name.lower():
            return info
    raise UsageError(unknown_name("block", name, lib) + " (list them: cpgblocks blocks)")


# -- text ------------------------------------------------------------------------------------
def _range(lo: float, hi: float) -> str:
    if math.isinf(lo) and math.isinf(hi):
        return "any value"
    return f"range {lo:g} … {hi:g}"


def param_line(p: Param) -> str:
    """``tau = 0.1 s (range 1e-09 … 1e+06) — time constant``; unit 1 (dimensionless) left out."""
    desc = f" — {p.description}" if p.description else ""
    unit = "" if p.unit == "1" else f" {p.unit}"
    return f"{p.name} = {p.default:g}{unit} ({_range(*p.range)}){desc}"


def _text(expr) -> str:
    """sympy's text of ``expr``, the non-evaluating fmax2/fmin2 shown as max/min."""
    return sp.sstr(expr).replace("fmax2(", "max(").replace("fmin2(", "min(")


def port_line(p: Port) -> str:
    size = f", size {p.size}" if p.size > 1 else ""
    desc = f" — {p.description}" if p.description else ""
    return f"{p.name} [{p.unit}{size}]{desc}"


def describe(info: BlockInfo) -> list[str]:
    """The block's entry of the list: reference, summary, ports, parameters, states, period."""
    b = info.instance or info.cls
    lines = [f"{info.ref} — {info.summary}"]
    if info.instance is None:
        lines.append(f"    needs arguments: {info.name}{inspect.signature(info.cls)}")
    if isinstance(b, SampledBlock) or (inspect.isclass(b) and issubclass(b, SampledBlock)):
        lines.append(f"    sampled every {b.period:g} s (default)")
    for kind, items, fmt in (("in", b.inputs, port_line), ("out", b.outputs, port_line),
                             ("param", b.params, param_line),
                             ("state", getattr(b, "states", ()), _state_line)):
        lines += [f"    {kind:<6}{fmt(x)}" for x in items]
    return lines


def _state_line(x) -> str:
    desc = f" — {x.description}" if x.description else ""
    return f"{x.name} [{x.unit}], starts at {x.start:g}{desc}"


def equations(block: Block, latex: bool = False) -> list[str]:
    """The block's equations, one line each: ``d(x)/dt = …``, ``y = …``, guards ``g: cond``."""
    if declared(block):
        return discrete_equations(block.lowered, latex)
    if not isinstance(block, SymbolicBlock):
        return ["(a sampled block with a hand-written Python update: no declared equations)"]
    if latex:
        return block.latex() + [rf"\mathrm{{guard}}_{{{k}}}: {sp.latex(v)}"
                                for k, v in block.eqs.guards.items()]
    e = block.eqs
    lines = [f"d{x.name}/dt = {_text(e.der[x.name])}" for x in block.states]
    for port in block.outputs:
        rhs = e.out[port.name]
        text = "[" + ", ".join(map(_text, rhs)) + "]" if isinstance(rhs, list) else _text(rhs)
        lines.append(f"{port.name} = {text}")
    lines += [f"guard {k}: engaged while {_text(v)}" for k, v in e.guards.items()]
    return lines


def discrete_equations(low: Lowered, latex: bool = False) -> list[str]:
    """A declared sampled block's hit, one line each: ``field ← …`` (``field[i] ← …`` for a
    store), ``y = …`` of the new state, and its invariants (docs/blocks.md, "A sampled block")."""
    text = sp.latex if latex else _text
    arrow = r" \leftarrow " if latex else " ← "
    lines = ["at each hit, from the state before it:"]
    for name, (index, exprs) in low.update.items():
        target = f"{name}[{text(index)}]" if index is not None else name
        rhs = "[" + ", ".join(map(text, exprs)) + "]" if len(exprs) > 1 else text(exprs[0])
        lines.append(f"  {target}{arrow}{rhs}")
    lines.append("then, from the new state:")
    for port, exprs in low.out.items():
        rhs = "[" + ", ".join(map(text, exprs)) + "]" if len(exprs) > 1 else text(exprs[0])
        lines.append(f"  {port} = {rhs}")
    lines += [f"invariant: {text(i.holds)} ({i.meaning})" for i in low.invariants]
    return lines


def show(info: BlockInfo, latex: bool = False) -> list[str]:
    """``cpgblocks blocks NAME``: the entry, the whole docstring and the equations."""
    lines = describe(info)
    doc = inspect.getdoc(info.cls) or ""
    if "\n\n" in doc:
        lines += [""] + ["    " + line for line in doc.split("\n\n", 1)[1].splitlines()]
    lines += ["", "equations:" if not latex else "equations (LaTeX):"]
    if info.instance is None:
        lines.append(f"    (build it with arguments to see them: {info.name}(…))")
    else:
        lines += ["    " + line for line in equations(info.instance, latex)]
    return lines


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("``", "`")


def catalog_markdown() -> str:
    """The library as a Markdown table (docs/blocks.md shows it; docs/make_images.py writes
    it there): block, what it is, ports, parameters."""
    rows = ["| block | what it is | ports | parameters (default, range) |", "|---|---|---|---|"]
    for info in library().values():
        b = info.instance or info.cls
        ports = "; ".join(
            [f"in {port_line(p).split(' — ')[0]}" for p in b.inputs]
            + [f"out {port_line(p).split(' — ')[0]}" for p in b.outputs]) or "–"
        params = "; ".join(param_line(p).split(" — ")[0] for p in b.params) or "–"
        if info.instance is None:
            ports = params = f"needs arguments: `{info.name}{inspect.signature(info.cls)}`"
        rows.append(f"| `{info.ref}` | {_cell(info.summary)} | {_cell(ports)} | "
                    f"{_cell(params)} |")
    return "\n".join(rows) + "\n"
