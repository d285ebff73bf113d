"""Export a diagram, or a catalog entry by name, as an FMI 2 or FMI 3 FMU."""

from __future__ import annotations

import hashlib
import multiprocessing as mp
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from cpgblocks import lowering
from cpgblocks.core import functions
from cpgblocks.core.compile import CompiledDiagram
from cpgblocks.core.diagram import Diagram
from cpgblocks.fmi import codegen_c, config_h
from cpgblocks.fmi import spec as fmi_spec
from cpgblocks.fmi.build import (
    DEFAULT_CACHE,
    build_fmu,
    keep_prebuilt,
    keep_spec,
    kept_spec,
    prebuilt_copy,
    shared_objects,
)
from cpgblocks.fmi.catalog import Entry, entry
from cpgblocks.fmi.codegen_c import fmu_spec
from cpgblocks.fmi.spec import FmuSpec
from cpgblocks.lowering.c_compiler import publish
from cpgblocks.lowering.digest import generator_digest, structure_lines

#: The modules that write an FmuSpec (the lowering layer whole): their code is part of a cached
#: spec's key.
_GENERATOR = (codegen_c, config_h, fmi_spec, lowering, functions)

DEFAULT_OUT = Path("build") / "fmus"


def _fingerprint(compiled, name: str, step: float) -> str:
    """A cheap hash of everything :func:`fmu_spec` reads (and of the generator's code)."""
    sysm = compiled.system
    h = hashlib.sha256(generator_digest(*_GENERATOR).encode())
    parts = [name, repr(step), compiled.diagram.description, *structure_lines(sysm)]
    parts += [repr((p.name, p.symbol.name, p.value.tolist(), p.spec)) for p in sysm.params]
    parts += [repr((x.name, x.symbol.name, x.start, x.unit, x.description))
              for x in sysm.states]
    parts += [repr((q.name, q.symbol.name, q.port, q.index, q.unit, q.description))
              for q in sysm.inputs + sysm.held + sysm.signals]
    parts += [repr(sorted(sysm.aliases.items()))]
    parts += [repr((q.path, q.block.period, vars(q.block))) for q in sysm.sampled]
    h.update("\n".join(parts).encode())
    return h.hexdigest()[:24]


def diagram_spec(diagram: Diagram, name: str | None = None, step: float = 1e-3,
                 cache_dir: Path | str | None = DEFAULT_CACHE,
                 compiled: CompiledDiagram | None = None) -> FmuSpec:
    """The :class:`FmuSpec` of ``diagram`` (compiled here unless ``compiled`` is given) with
    internal step ``step``. Generated specs are cached in ``cache_dir`` under a hash of the
    fused system, as JSON (data only: a cache entry cannot run code when it is read).
    """
    if compiled is None:
        compiled = diagram.compile(dt=step)
    else:
        compiled.check_step(step)
    name = name or diagram.name
    key = _fingerprint(compiled, name, step) if cache_dir is not None else None
    spec = kept_spec(cache_dir, name, key) if key is not None else None
    if spec is None:
        spec = fmu_spec(compiled, name, diagram.description, step)
        if key is not None:
            keep_spec(cache_dir, name, key, spec)
    return spec


def export_diagram(diagram: Diagram, fmi_version: int, out: Path | str, *,
                   name: str | None = None, step: float = 1e-3,
                   cache_dir: Path | str | None = DEFAULT_CACHE, windows: bool = False) -> Path:
    """Build ``diagram`` as an FMU file ``out`` (``windows``: with the Windows binary too)."""
    spec = diagram_spec(diagram, name, step, cache_dir=cache_dir)
    return build_fmu(spec, fmi_version, out, cache_dir=cache_dir, windows=windows)


def export_named(name: str, fmi_version: int, out_dir: Path | str = DEFAULT_OUT, *,
                 step: float | None = None, cache_dir: Path | str | None = DEFAULT_CACHE,
                 windows: bool = False) -> Path:
    """Build catalog entry ``name`` as ``out_dir/fmi{V}/NAME.fmu`` (``step``: the internal
    step, default the entry's own)."""
    out = Path(out_dir) / f"fmi{fmi_version}" / f"{name}.fmu"
    e = entry(name)
    return export_diagram(e.make(), fmi_version, out, name=name, step=step or e.step,
                          cache_dir=cache_dir, windows=windows)


def _export_versions(name: str, versions: tuple[int, ...], out_dir: str, step: float | None,
                     cache_dir, windows: bool = False) -> list[Path]:
    # one task per model: one spec for every version, whose builds share the runtime objects
    e = entry(name)
    spec = diagram_spec(e.make(), name, step or e.step, cache_dir=cache_dir)
    return [build_fmu(spec, v, Path(out_dir) / f"fmi{v}" / f"{name}.fmu", cache_dir=cache_dir,
                      windows=windows)
            for v in versions]


def _leaf_blocks(diagram: Diagram) -> int:
    """The blocks of ``diagram``, those of its subsystems counted one by one."""
    return sum(_leaf_blocks(b) if isinstance(b, Diagram) else 1
               for b in diagram.blocks.values())


def _largest_first(entries: dict[str, Entry]) -> list[str]:
    """The entries' names by the size of their diagrams, largest first: on a pool of workers
    the longest builds start first and the short ones fill in behind them (one entry: nothing
    to order, and its diagram is not made twice)."""
    if len(entries) < 2:
        return list(entries)
    return sorted(entries, key=lambda n: -_leaf_blocks(entries[n].make()))


def _build_catalog(names: list[str], versions: tuple[int, ...], out_dir: Path | str,
                   step: float | None, cache_dir, jobs: int, windows: bool
                   ) -> dict[tuple[str, int], Path]:
    out: dict[tuple[str, int], Path] = {}
    if not names:
        return out
    # the objects every FMU links, and the generator's digest: once here, before any worker
    shared_objects(versions, cache_dir=cache_dir)
    generator_digest(*_GENERATOR)
    if jobs == 1 or len(names) == 1 or "fork" not in mp.get_all_start_methods():
        for name in names:
            out.update(zip([(name, v) for v in versions],
                           _export_versions(name, versions, str(out_dir), step, cache_dir,
                                            windows),
                           strict=True))
        return out
    with ProcessPoolExecutor(max_workers=min(jobs, len(names)),
                             mp_context=mp.get_context("fork")) as pool:
        futures = {name: pool.submit(_export_versions, name, versions, str(out_dir), step,
                                     cache_dir, windows) for name in names}
        for name, fut in futures.items():
            out.update(zip([(name, v) for v in versions], fut.result(), strict=True))
    return out


def export_catalog(names: list[str], versions=(2, 3), out_dir: Path | str = DEFAULT_OUT, *,
                   step: float | None = None, cache_dir: Path | str | None = DEFAULT_CACHE,
                   jobs: int | None = None, windows: bool = False
                   ) -> dict[tuple[str, int], Path]:
    """Build catalog entries ``names`` for each FMI version, ``jobs`` models at a time in
    worker processes (default: the CPU count), with the Windows binary too if ``windows``, at
    internal step ``step`` (default: each entry's own); ``{(name, version): path}``.

    An entry built before from the same files is copied without compiling its diagram
    (:func:`cpgblocks.fmi.build.prebuilt_copy`); the others are built largest first."""
    versions = tuple(versions)
    jobs = jobs or os.cpu_count() or 1
    entries = {n: entry(n) for n in names}  # each builds its own block only
    targets = {(n, v): Path(out_dir) / f"fmi{v}" / f"{n}.fmu" for n in names for v in versions}
    steps = {n: step or entries[n].step for n in names}
    keep = cache_dir is not None
    out: dict[tuple[str, int], Path] = {}
    todo = {}
    for name in names:
        found = [prebuilt_copy(cache_dir, name, v, steps[name], windows)
                 for v in versions] if keep else [None]
        if None in found:
            todo[name] = entries[name]
            continue
        for v, path in zip(versions, found, strict=True):
            publish(path, targets[(name, v)])  # whole or not at all
            out[(name, v)] = targets[(name, v)]
    built = _build_catalog(_largest_first(todo), versions, out_dir, step, cache_dir, jobs,
                           windows)
    for (name, v), path in built.items():
        if keep:
            keep_prebuilt(path, cache_dir, name, v, steps[name], windows)
    out.update(built)
    return {key: out[key] for key in targets}
