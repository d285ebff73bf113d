"""A Markdown description of an FMU's interface (for ``docs/fmus.md`` and ``fmu list``)."""

from __future__ import annotations

import math

from cpgblocks.fmi.spec import FmuSpec


def _range(v) -> str:
    if math.isinf(v.min) and math.isinf(v.max):
        return ""
    return f"[{v.min:g}, {v.max:g}]"


def interface_markdown(spec: FmuSpec, max_params: int = 12) -> str:
    """Inputs, outputs and (up to ``max_params``) parameters of ``spec`` as Markdown."""
    rows = [f"### {spec.name}", "", spec.description, "",
            f"{len(spec.states)} states, {len(spec.sample_periods)} sampled parts"
            + (f" (periods {', '.join(f'{p:g} s' for p in spec.sample_periods)})"
               if spec.sample_periods else "")
            + f", {sum(v.causality == 'parameter' for v in spec.variables) - 1} parameters.",
            "", "| Variable | Causality | Unit | Start | Range | Description |",
            "|---|---|---|---|---|---|"]
    params = [v for v in spec.variables[2:] if v.causality == "parameter"]
    shown = [v for v in spec.variables if v.causality in ("input", "output")]
    shown += params[:max_params]
    for v in shown:
        start = "" if v.start is None else f"{v.start:g}"
        rows.append(f"| `{v.name}` | {v.causality} | {v.unit} | {start} | {_range(v)} | "
                    f"{v.description} |")
    if len(params) > max_params:
        rows.append(f"| … | parameter | | | | {len(params) - max_params} more parameters "
                    "(see modelDescription.xml) |")
    return "\n".join(rows) + "\n"
