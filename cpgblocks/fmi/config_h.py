"""Write a model's ``config.h`` (sizes, value references, variable table) from its spec."""

from __future__ import annotations

import math
import re

from cpgblocks.fmi.spec import FmuSpec, Layout

_CAUS = {
    "independent": "CAUSALITY_INDEPENDENT",
    "parameter": "CAUSALITY_PARAMETER",
    "input": "CAUSALITY_INPUT",
    "output": "CAUSALITY_OUTPUT",
    "local": "CAUSALITY_LOCAL",
}
_VARI = {
    "fixed": "VARIABILITY_FIXED",
    "tunable": "VARIABILITY_TUNABLE",
    "discrete": "VARIABILITY_DISCRETE",
    "continuous": "VARIABILITY_CONTINUOUS",
}


def c_double(x: float | None) -> str:
    """A C literal that reads back as exactly ``x`` (``INFINITY`` for infinities)."""
    if x is None:
        return "0.0"
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return repr(float(x))


def c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def macro_name(name: str) -> str:
    """``VR_`` macro for a variable name: non-identifier characters become ``_``."""
    return "VR_" + re.sub(r"\W", "_", name)


def _list(values: list[str]) -> str:
    return "{" + ", ".join(values or ["0"]) + "}"


def config_h(spec: FmuSpec, layout: Layout) -> str:
    """The text of ``config.h`` for ``spec`` (``layout``: its :meth:`FmuSpec.layout`)."""
    states = spec.states
    derivs = layout.derivatives
    vr = layout.vr
    rows = [str(vr[n]) for n in layout.jac_rows]
    cols = [str(vr[n]) for n in layout.jac_cols]
    lines = [
        f"/* config.h of {spec.name}: written by cpgblocks from the model's declaration. */",
        f"#ifndef CONFIG_{spec.name.upper()}_H",
        f"#define CONFIG_{spec.name.upper()}_H",
        "",
        "#include <math.h>",
        "",
        f"#define MODEL_IDENTIFIER {spec.name}",
        f"#define INSTANTIATION_TOKEN {c_string(layout.token)}",
        f"#define NV {len(spec.variables)}",
        f"#define NX {len(states)}",
        f"#define NJ_ROWS {len(rows)}",
        f"#define NJ_COLS {len(cols)}",
        f"#define N_SAMPLERS {len(spec.sample_periods)}",
        f"#define NC {spec.n_consts}",
        f"#define NG {len(spec.guards)}",
        "",
        "/* Value references. */",
    ]
    seen = set()
    for i, v in enumerate(spec.variables):
        m = macro_name(v.name)
        if m in seen:  # names differing only in punctuation keep the first macro
            continue
        seen.add(m)
        lines.append(f"#define {m} {i}")
    lines += [
        "",
        "/* The discrete state of the sampled parts. */",
        "typedef struct {",
        *("    " + ln.strip() for ln in spec.discrete_state.strip().splitlines()),
        "} DiscreteState;",
        "",
        "/* name, causality, variability, settable start, start, min, max */",
        "#define MODEL_VARIABLES { \\",
    ]
    for v in spec.variables:
        settable = int(v.causality == "local" and v.variability == "continuous"
                       and v.start is not None)
        lines.append(
            f"    {{{c_string(v.name)}, {_CAUS[v.causality]}, {_VARI[v.variability]}, "
            f"{settable}, {c_double(v.start)}, {c_double(v.min)}, {c_double(v.max)}}}, \\"
        )
    lines += [
        "}",
        f"#define STATE_VRS {_list([str(vr[n]) for n in states])}",
        f"#define DERIVATIVE_VRS {_list([str(vr[n]) for n in derivs])}",
        f"#define JAC_ROW_VRS {_list(rows)}",
        f"#define JAC_COL_VRS {_list(cols)}",
        f"#define SAMPLE_PERIODS {_list([c_double(p) for p in spec.sample_periods])}",
        f"#define GUARD_VRS {_list([str(vr[n]) for n in spec.guards])}",
        "",
        "#endif",
        "",
    ]
    return "\n".join(lines)
