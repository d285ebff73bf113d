"""One FMU per leaf block of a diagram, and the diagram rebuilt as a system of FMU units.

Each leaf is exported through :func:`cpgblocks.fmi.export.export_diagram`
with its own parameter values and start values built in, its ports exposed under their own
names. Leaves with the same block type, configuration, values and starts share one FMU file
(named ``<Type>_<hash>``); the export caches make rebuilding cheap.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import re
from collections.abc import Iterable
from pathlib import Path

from cpgblocks.core.declaration import Block, SampledBlock
from cpgblocks.core.diagram import Diagram, Leaf
from cpgblocks.core.errors import DiagramError
from cpgblocks.cosim.block_unit import BlockUnit
from cpgblocks.cosim.fmu_unit import FmuUnit
from cpgblocks.fmi.catalog import wrap_block
from cpgblocks.fmi.export import export_diagram
from cpgblocks.paths import build_dir

log = logging.getLogger(__name__)

#: Where the per-leaf FMUs go by default (ignored by git, like the rest of ``build/``).
DEFAULT_DIR = build_dir("build/cosim", "cosim")


def unit_name(path: str) -> str:
    """The unit (or SSP component) name of leaf ``path``: dots become ``__``."""
    return path.replace(".", "__")


def _config(block: Block) -> str:
    items = []
    for k, v in sorted(vars(block).items()):
        if k.startswith("_") or k in ("symbols", "eqs"):
            continue
        if isinstance(v, (int, float, str, bool, tuple, type(None))):
            items.append((k, v))
    return repr((type(block).__module__, type(block).__qualname__, items))


def leaf_key(leaf: Leaf) -> str:
    """A key equal for leaves that make the same FMU."""
    return _config(leaf.block) + repr(sorted(leaf.values.items())) + repr(
        sorted(leaf.starts.items()))


def fmu_name(leaf: Leaf) -> str:
    base = re.sub(r"\W", "_", leaf.block.type_name).strip("_") or "Block"
    return f"{base}_{hashlib.sha1(leaf_key(leaf).encode()).hexdigest()[:8]}"


def leaf_diagram(leaf: Leaf, name: str) -> Diagram:
    """A diagram holding the leaf as ``name`` with its values and starts, every port exposed."""
    return wrap_block(name, leaf.block, f"{leaf.block.type_name} (leaf {leaf.path})",
                      start=dict(leaf.starts), **leaf.values)


def leaf_fmus(diagram: Diagram, fmi_version: int = 2, out_dir: Path | str | None = None, *,
              internal_step: float = 1e-3, only: Iterable[str] | None = None,
              reuse: bool = False, values_in_fmu: bool = True) -> dict[str, Path]:
    """Build one FMU per leaf of ``diagram`` (shared between identical leaves).

    Returns leaf path -> FMU file in ``out_dir/fmi{V}/`` (default :data:`DEFAULT_DIR`).
    ``internal_step`` is the FMUs' fixed RK4 step. ``reuse`` takes an FMU file already in
    ``out_dir`` as it is (no rebuild, even if the code generator changed since).
    ``values_in_fmu=False`` builds the FMUs with the blocks' default parameter values (leaves
    that differ only in their values share one file), for a caller that sets the values as
    start values, as an SSP's parameter bindings do.
    """
    out = Path(out_dir or DEFAULT_DIR) / f"fmi{fmi_version}"
    flat = diagram.flatten()
    wanted = set(only) if only is not None else None
    built: dict[str, Path] = {}
    result: dict[str, Path] = {}
    for path, leaf in flat.leaves.items():
        if wanted is not None and path not in wanted:
            continue
        if not values_in_fmu:
            leaf = dataclasses.replace(leaf, values={})
        name = fmu_name(leaf)
        if name not in built:
            target = out / f"{name}.fmu"
            if reuse and target.exists():
                built[name] = target
                result[path] = target
                continue
            built[name] = export_diagram(leaf_diagram(leaf, name), fmi_version, target,
                                         name=name, step=internal_step)
            log.info("leaf %s -> %s", path, target)
        result[path] = built[name]
    return result


def fmu_system(diagram: Diagram, step: float, *, fmi_version: int = 2,
               out_dir: Path | str | None = None, internal_step: float = 1e-3,
               fmus: dict[str, Path] | None = None) -> Diagram:
    """``diagram`` flattened into a diagram of :class:`FmuUnit` s, one per leaf, stepped at
    ``step``: the same connections, exposed inputs and outputs. Unit names are the leaf paths
    with ``.`` replaced by ``__`` (``"cpg1.E"`` → ``"cpg1__E"``)."""
    fmus = fmus or leaf_fmus(diagram, fmi_version, out_dir, internal_step=internal_step)
    return _unit_system(diagram, "fmus", lambda path, leaf, name: FmuUnit(
        fmus[path], period=step, name=name))


def python_system(diagram: Diagram, step: float, *, internal_step: float = 1e-3) -> Diagram:
    """``diagram`` flattened into one Python unit per leaf, no FMU: a
    :class:`~cpgblocks.cosim.block_unit.BlockUnit` per symbolic leaf (RK4 at ``internal_step``
    between communication points, as the FMUs), the sampled leaves as they are."""
    def make(path: str, leaf: Leaf, name: str):
        if isinstance(leaf.block, SampledBlock):
            return leaf.block
        return BlockUnit(leaf_diagram(leaf, name), step, internal_step=internal_step, name=name)

    return _unit_system(diagram, "python", make)


def _unit_system(diagram: Diagram, suffix: str, make) -> Diagram:
    flat = diagram.flatten()
    names = {p: unit_name(p) for p in flat.leaves}
    if len(set(names.values())) != len(names):
        raise DiagramError(f"diagram {diagram.name}: two leaves map to one unit name "
                           f"(leaf paths with '__')")
    sysd = Diagram(f"{diagram.name}_{suffix}", f"{diagram.name} as one unit per block")
    for p, leaf in flat.leaves.items():
        unit = make(p, leaf, names[p])
        # a sampled leaf kept as it is brings its parameter values along
        sysd.add(names[p], unit, **(leaf.values if unit is leaf.block else {}))
    ext_targets: dict[str, list[str]] = {n: [] for n in flat.ext_inputs}
    casts = {n: False for n in flat.ext_inputs}
    for (dst, port), drv in flat.drivers.items():
        cast = flat.crosses_units((dst, port))  # joined on purpose in the diagram
        if drv[0] == "ext":
            ext_targets[drv[1]].append(f"{names[dst]}.{port}")
            casts[drv[1]] |= cast
        else:
            sysd.connect(f"{names[drv[1]]}.{drv[2]}", f"{names[dst]}.{port}",
                         dimensionless=cast)
    for n, port in flat.ext_inputs.items():
        sysd.expose_input(n, *ext_targets[n], size=port.size, unit=port.unit,
                          description=port.description, dimensionless=casts[n])
    for n, (p, q) in flat.ext_outputs.items():
        sysd.expose_output(n, f"{names[p]}.{q}")
    return sysd
