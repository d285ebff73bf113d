"""Diagrams: blocks added under names, ports connected by ``"block.port"`` strings.

A :class:`Diagram` is itself usable as a block inside another diagram (a subsystem) through the
ports it exposes with :meth:`Diagram.expose_input` and :meth:`Diagram.expose_output`. The
exposed inputs of the top-level diagram are its external inputs, fed at simulation time.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

from cpgblocks.core import drawing
from cpgblocks.core.compile import compile_diagram
from cpgblocks.core.declaration import Block, Port, SampledBlock, SymbolicBlock
from cpgblocks.core.errors import DiagramError, ParameterError
from cpgblocks.core.units import same_unit


def split_ref(ref: str) -> tuple[str, str]:
    """Split ``"a.b.port"`` into ``("a.b", "port")``."""
    if not isinstance(ref, str) or "." not in ref:
        raise DiagramError(f"port reference {ref!r} must look like 'block.port'")
    path, port = ref.rsplit(".", 1)
    return path, port


@dataclass
class Leaf:
    """A flattened leaf block with its full path and parameter values."""

    path: str
    block: SymbolicBlock | SampledBlock
    values: dict[str, Any]
    starts: dict[str, float]


@dataclass
class Flat:
    """A diagram flattened to leaves and resolved connections."""

    leaves: dict[str, Leaf]
    #: (leaf path, input port) -> ("leaf", path, port) or ("ext", name)
    drivers: dict[tuple[str, str], tuple[str, ...]]
    ext_inputs: dict[str, Port]
    #: exposed output name -> (leaf path, port)
    ext_outputs: dict[str, tuple[str, str]] = field(default_factory=dict)
    #: every exposed output, of this diagram and of nested subsystems ("sub.out") -> "leaf.port"
    aliases: dict[str, str] = field(default_factory=dict)
    #: the drivers of connected value inputs (String, Binary; :attr:`Block.value_inputs`), as
    #: in ``drivers``
    value_drivers: dict[tuple[str, str], tuple[str, ...]] = field(default_factory=dict)

    def crosses_units(self, key: tuple[str, str]) -> bool:
        """True when input ``key`` (leaf path, port) is driven by a port of another unit: a
        connection made with ``dimensionless=True`` on the way (the others are checked)."""
        drv = self.drivers[key]
        if drv[0] == "ext":
            unit = self.ext_inputs[drv[1]].unit
        else:
            unit = self.leaves[drv[1]].block.output_port(drv[2]).unit
        return not same_unit(unit, self.leaves[key[0]].block.input_port(key[1]).unit)


class Diagram:
    """A block diagram assembled by script.

    >>> d = Diagram("demo")
    >>> d.add("lag", Lag(), tau=0.2)            # doctest: +SKIP
    >>> d.expose_input("u", "lag.u")           # doctest: +SKIP
    >>> d.compile().simulate(1.0, 1e-3, inputs={"u": 1.0})  # doctest: +SKIP
    """

    def __init__(self, name: str = "diagram", description: str = ""):
        self.name = name
        self.description = description
        self.blocks: dict[str, Block | Diagram] = {}
        self.values: dict[str, dict[str, Any]] = {}
        self.starts: dict[str, dict[str, float]] = {}
        self.connections: dict[tuple[str, str], tuple[str, str]] = {}  # dst -> src
        self.inputs_exposed: dict[str, tuple[Port, list[tuple[str, str]]]] = {}
        self.outputs_exposed: dict[str, tuple[str, str]] = {}

    # -- assembly ------------------------------------------------------------------------------
    def add(self, name: str, block: Block | Diagram, start: dict | None = None, **params):
        """Add ``block`` under ``name``; keyword arguments set its parameters."""
        if not name.isidentifier():
            raise DiagramError(f"diagram {self.name}: block name {name!r} is not an identifier")
        if name in self.blocks:
            raise DiagramError(f"diagram {self.name}: a block named {name!r} already exists")
        if not isinstance(block, (SymbolicBlock, SampledBlock, Diagram)):
            raise DiagramError(
                f"diagram {self.name}: {name!r} is a {type(block).__name__}, "
                "not a SymbolicBlock, SampledBlock or Diagram"
            )
        self.blocks[name] = block
        self.values[name] = {}
        self.starts[name] = {}
        for key, value in params.items():
            self.set(f"{name}.{key}", value)
        for key, value in (start or {}).items():
            self.set_start(f"{name}.{key}", value)
        return block

    def _block(self, path: str) -> Block | Diagram:
        if path not in self.blocks:
            known = ", ".join(self.blocks) or "none"
            raise DiagramError(f"diagram {self.name}: no block named {path!r} (blocks: {known})")
        return self.blocks[path]

    def set(self, ref: str, value: Any) -> None:
        """Set a parameter: ``"block.param"`` (nested paths like ``"cpg.E.tau_m"`` allowed)."""
        path, pname = split_ref(ref)
        head, _, rest = path.partition(".")
        blk = self._block(head)
        if isinstance(blk, Diagram):
            if not rest:
                raise ParameterError(
                    f"diagram {self.name}: {ref!r} names subsystem {head!r}, not a parameter; "
                    f"use '{head}.<block>.{pname}'"
                )
            blk.set(f"{rest}.{pname}", value)
            return
        if rest:
            raise ParameterError(f"diagram {self.name}: {head!r} is a block, not a subsystem")
        blk.param(pname).check(f"{self.name}.{head}", value)
        self.values[head][pname] = value

    def set_start(self, ref: str, value: float) -> None:
        """Set a state's start value: ``"block.state"``."""
        path, sname = split_ref(ref)
        head, _, rest = path.partition(".")
        blk = self._block(head)
        if isinstance(blk, Diagram):
            blk.set_start(f"{rest}.{sname}", value)
            return
        names = [s.name for s in getattr(blk, "states", ())]
        if sname not in names:
            raise ParameterError(
                f"block {self.name}.{head} has no state {sname!r} (states: {', '.join(names)})"
            )
        self.starts[head][sname] = float(value)

    def _port(self, ref: str, kind: str) -> tuple[str, str, Port]:
        path, port = split_ref(ref)
        blk = self._block(path) if "." not in path else None
        if blk is None:
            raise DiagramError(
                f"diagram {self.name}: {ref!r} reaches inside a subsystem; connect to the "
                "ports it exposes"
            )
        if isinstance(blk, Diagram):
            p = blk.exposed_port(port, kind)
        else:
            p = blk.input_port(port) if kind == "input" else blk.output_port(port)
        return path, port, p

    def connect(self, src: str, *dsts: str, dimensionless: bool = False) -> None:
        """Connect output ``src`` (``"a.y"``) to one or more inputs (``"b.u"``).

        The ports must carry the same unit (:func:`cpgblocks.core.units.same_unit`: ``Hz``
        joins ``1/s``, ``rad`` does not join ``1``); a block between them converts.
        ``dimensionless=True`` joins ports of different units on purpose: each input reads
        the output's number as it is (an SSP export marks the connection
        ``suppressUnitConversion``)."""
        if not dsts:
            raise DiagramError(f"diagram {self.name}: connect({src!r}) needs a destination")
        spath, sport, sp_ = self._port(src, "output")
        for dst in dsts:
            key = self._undriven_input(dst, sp_, f"connecting {src}", dimensionless)
            self.connections[key] = (spath, sport)

    def _undriven_input(self, ref: str, src: Port, what: str,
                        dimensionless: bool = False) -> tuple[str, str]:
        """The (path, port) of input ``ref``, checked to have the size and unit of ``src``
        and no driver yet."""
        path, port, p = self._port(ref, "input")
        if p.type != src.type:
            raise DiagramError(
                f"diagram {self.name}: type mismatch {what} (type {src.type}) to {ref} "
                f"(type {p.type}); allowed: ports of the same type (String to String, Binary "
                "to Binary, numbers to numbers)"
            )
        if p.size != src.size:
            raise DiagramError(
                f"diagram {self.name}: size mismatch {what} (size {src.size}) to {ref} "
                f"(size {p.size})"
            )
        if not dimensionless and not same_unit(src.unit, p.unit):
            raise DiagramError(
                f"diagram {self.name}: unit mismatch {what} (unit {src.unit!r}) to {ref} "
                f"(unit {p.unit!r}); allowed: the same unit, a block between them that "
                "converts, or dimensionless=True to join them as pure numbers on purpose"
            )
        key = (path, port)
        if key in self.connections or any(key in targets
                                           for _, targets in self.inputs_exposed.values()):
            raise DiagramError(
                f"diagram {self.name}: input {ref} already has a driver; "
                f"two drivers on one input are not allowed"
            )
        return key

    def expose_input(self, name: str, *targets: str, size: int = 1, unit: str | None = None,
                     description: str = "", dimensionless: bool = False,
                     default: float | None = None) -> None:
        """Expose an input port ``name`` that drives the given internal inputs.

        ``unit`` defaults to the targets' unit (``1`` without targets); the targets must
        agree with it, unless ``dimensionless=True`` (as in :meth:`connect`). With a
        ``default``, the input may be left undriven: in a parent diagram it then becomes an
        external input of the whole diagram named ``"<subsystem>.<name>"``, and an external
        input that is not given (a simulation's ``inputs``, an FMU's start value) takes the
        default."""
        if name in self.inputs_exposed:
            raise DiagramError(f"diagram {self.name}: input {name!r} is already exposed")
        first = self._port(targets[0], "input")[2] if targets else Port(name)
        port = Port(name, size, first.unit if unit is None else unit, description,
                    None if default is None else float(default), type=first.type)
        resolved = [self._undriven_input(ref, port, f"exposing input {name}", dimensionless)
                    for ref in targets]
        self.inputs_exposed[name] = (port, resolved)

    def expose_output(self, name: str, src: str) -> None:
        """Expose internal output ``src`` as this diagram's output ``name``."""
        if name in self.outputs_exposed:
            raise DiagramError(f"diagram {self.name}: output {name!r} is already exposed")
        path, port, _ = self._port(src, "output")
        self.outputs_exposed[name] = (path, port)

    def exposed_port(self, name: str, kind: str) -> Port:
        if kind == "input":
            if name in self.inputs_exposed:
                return self.inputs_exposed[name][0]
            known = ", ".join(self.inputs_exposed) or "none"
        else:
            if name in self.outputs_exposed:
                path, port = self.outputs_exposed[name]
                _, _, p = self._port(f"{path}.{port}", "output")
                return Port(name, p.size, p.unit, p.description, type=p.type)
            known = ", ".join(self.outputs_exposed) or "none"
        raise DiagramError(f"subsystem {self.name} has no {kind} port {name!r} ({kind}s: {known})")

    @property
    def inputs(self) -> tuple[Port, ...]:
        return tuple(p for p, _ in self.inputs_exposed.values())

    @property
    def outputs(self) -> tuple[Port, ...]:
        return tuple(self.exposed_port(n, "output") for n in self.outputs_exposed)

    # -- flattening ----------------------------------------------------------------------------
    def flatten(self) -> Flat:
        """Resolve subsystems into leaves with full paths and leaf-to-leaf connections."""
        leaves: dict[str, Leaf] = {}
        drivers: dict[tuple[str, str], tuple[str, ...]] = {}
        promoted: dict[str, Port] = {}
        self._flatten_into("", leaves, drivers, {}, promoted)
        ext = {n: p for n, (p, _) in self.inputs_exposed.items()}
        ext.update(promoted)
        outs = {n: self._resolve_output("", n) for n in self.outputs_exposed}
        values = {k: drivers.pop(k) for k in list(drivers)
                  if leaves[k[0]].block.input_port(k[1]).type != "Real"}
        return Flat(leaves, drivers, ext, outs, self._aliases(""), values)

    def _aliases(self, prefix: str) -> dict[str, str]:
        out = {}
        for n in self.outputs_exposed:
            path, port = self._resolve_output(prefix, n)
            out[f"{prefix}{n}"] = f"{path}.{port}"
        for name, blk in self.blocks.items():
            if isinstance(blk, Diagram):
                out.update(blk._aliases(f"{prefix}{name}."))
        return out

    def _resolve_output(self, prefix: str, name: str) -> tuple[str, str]:
        path, port = self.outputs_exposed[name]
        blk = self.blocks[path]
        if isinstance(blk, Diagram):
            return blk._resolve_output(f"{prefix}{path}.", port)
        return (f"{prefix}{path}", port)

    def _resolve_input_targets(self, prefix: str, name: str) -> list[tuple[str, str]]:
        out = []
        for path, port in self.inputs_exposed[name][1]:
            blk = self.blocks[path]
            if isinstance(blk, Diagram):
                out.extend(blk._resolve_input_targets(f"{prefix}{path}.", port))
            else:
                out.append((f"{prefix}{path}", port))
        return out

    def _flatten_into(self, prefix, leaves, drivers, ext_map, promoted=None):
        """``ext_map`` maps this diagram's exposed input name -> the driver tuple outside;
        undriven subsystem inputs with a default are added to ``promoted`` (full name -> Port)
        and driven as external inputs of that name."""
        promoted = {} if promoted is None else promoted
        for name, blk in self.blocks.items():
            full = f"{prefix}{name}"
            if isinstance(blk, Diagram):
                inner_map = {}
                for iname in blk.inputs_exposed:
                    key = (name, iname)
                    if key in self.connections:
                        spath, sport = self.connections[key]
                        inner_map[iname] = self._driver(prefix, spath, sport)
                    else:
                        inner_map[iname] = self._exposed_driver(key, ext_map, prefix)
                    port = blk.inputs_exposed[iname][0]
                    if inner_map[iname] is None and port.default is not None:
                        promoted[f"{full}.{iname}"] = replace(port, name=f"{full}.{iname}")
                        inner_map[iname] = ("ext", f"{full}.{iname}")
                blk._flatten_into(f"{full}.", leaves, drivers, inner_map, promoted)
            else:
                leaves[full] = Leaf(full, blk, dict(self.values[name]), dict(self.starts[name]))
                for port in blk.inputs + blk.value_inputs:
                    key = (name, port.name)
                    if key in self.connections:
                        spath, sport = self.connections[key]
                        drivers[(full, port.name)] = self._driver(prefix, spath, sport)
                    else:
                        drv = self._exposed_driver(key, ext_map, prefix)
                        if drv is not None:
                            drivers[(full, port.name)] = drv
        return leaves

    def _exposed_driver(self, key, ext_map, prefix):
        for iname, (_, targets) in self.inputs_exposed.items():
            if key in targets:
                if prefix == "":
                    return ("ext", iname)
                return ext_map.get(iname)
        return None

    def _driver(self, prefix: str, spath: str, sport: str) -> tuple[str, ...]:
        blk = self.blocks[spath]
        if isinstance(blk, Diagram):
            lp, lport = blk._resolve_output(f"{prefix}{spath}.", sport)
            return ("leaf", lp, lport)
        return ("leaf", f"{prefix}{spath}", sport)

    def compile(self, dt: float | None = None, **options):
        """Check, order and fuse the diagram; see :func:`cpgblocks.core.compile.compile_diagram`."""
        return compile_diagram(self, dt=dt, flat=self.flatten(), **options)

    # -- showing -------------------------------------------------------------------------------
    def __repr__(self) -> str:
        blocks = ", ".join(f"{n}: {b.name if isinstance(b, Diagram) else b.type_name}"
                           for n, b in list(self.blocks.items())[:8])
        more = " …" if len(self.blocks) > 8 else ""
        ins = ", ".join(ports_text(self.inputs)) or "none"
        outs = ", ".join(ports_text(self.outputs)) or "none"
        return (f"Diagram({self.name!r}: {len(self.blocks)} blocks ({blocks}{more}); "
                f"inputs {ins}; outputs {outs}; {len(self.connections)} connections)")

    def to_dot(self, depth: int | None = None) -> str:
        """The diagram as Graphviz text: subsystems as clusters, sampled blocks dashed with
        their period; with ``depth``, subsystems below that many levels are one box each
        (:mod:`cpgblocks.core.drawing`)."""
        return drawing.to_dot(self, depth)

    def draw(self, path, engine: str = "auto", depth: int | None = None):
        """Write the diagram's picture to ``path`` (``.svg`` or ``.png``): Graphviz where
        ``dot`` is installed (``engine="auto"``), else (or ``engine="plain"``) a plain
        layout; ``depth`` as in :meth:`to_dot`. Returns the path."""
        return drawing.draw(self, path, engine, depth)

    def _repr_html_(self) -> str:
        return f"<div>{drawing.svg(self)}</div>"


def ports_text(ports) -> list[str]:
    """``["u [rad]", "x(3) [1]"]``: each port's name, size where > 1, and unit."""
    return [f"{p.name}{f'({p.size})' if p.size > 1 else ''} [{p.unit}]" for p in ports]
