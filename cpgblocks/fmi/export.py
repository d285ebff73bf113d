"""Export a diagram, or a catalog entry by name, as an FMI 2 or FMI 3 FMU."""

from __future__ import annotations

from pathlib import Path

from cpgblocks.core.diagram import Diagram
from cpgblocks.fmi.build import DEFAULT_CACHE, build_fmu
from cpgblocks.fmi.catalog import entry
from cpgblocks.fmi.codegen_c import fmu_spec
from cpgblocks.fmi.spec import FmuSpec

DEFAULT_OUT = Path("build") / "fmus"


def diagram_spec(diagram: Diagram, name: str | None = None, step: float = 1e-3) -> FmuSpec:
    """The :class:`FmuSpec` of ``diagram`` (compiled here) with internal step ``step``."""
    compiled = diagram.compile(dt=step)
    return fmu_spec(compiled, name or diagram.name, diagram.description, step)


def export_diagram(diagram: Diagram, fmi_version: int, out: Path | str, *,
                   name: str | None = None, step: float = 1e-3,
                   cache_dir: Path | str | None = DEFAULT_CACHE) -> Path:
    """Build ``diagram`` as an FMU file ``out``."""
    return build_fmu(diagram_spec(diagram, name, step), fmi_version, out, cache_dir=cache_dir)


def export_named(name: str, fmi_version: int, out_dir: Path | str = DEFAULT_OUT, *,
                 step: float = 1e-3, cache_dir: Path | str | None = DEFAULT_CACHE) -> Path:
    """Build catalog entry ``name`` as ``out_dir/fmi{V}/NAME.fmu``."""
    out = Path(out_dir) / f"fmi{fmi_version}" / f"{name}.fmu"
    return export_diagram(entry(name).make(), fmi_version, out, name=name, step=step,
                          cache_dir=cache_dir)
