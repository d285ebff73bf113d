"""The diagrams the analyses study, built from the project's blocks.

* :func:`rs_cell` — one RS cell, eqs. (1)–(2), with σs, A_f, ε and the partner's y as constants;
* :func:`servo_diagram` — the joint servo (cmd → pos) alone;
* :func:`joint_cpg_diagram` — the paper's :class:`JointCPG` (F → output), plasticity optional;
* :func:`loop_diagram` — JointCPG + servo + SN position feedback, the closed loop.
"""

from __future__ import annotations

import importlib

from cpgblocks.blocks.basic import Constant
from cpgblocks.blocks.neurons import RSCell
from cpgblocks.core.diagram import Diagram

#: The paper's RS parameters (§IV-A) and the sanity anchor σs = 10 (MODEL_NOTES.md point 12).
PAPER = {"tau_m": 0.35, "tau_s": 3.5, "W": 0.005, "sigma_f": 1.0}
SIGMA_S0 = 10.0


def rs_cell(sigma_s: float = SIGMA_S0, A_f: float = 1.0, eps: float = 1.0,
            y_other: float = 0.0, inhibition: str = "authors", **params) -> Diagram:
    """One RS cell forced by the external input ``F``; outputs ``V`` and ``y``.

    Keyword ``params`` set the cell's parameters (default: the paper's).
    """
    d = Diagram("rs_cell", "one RS cell, eqs. (1)-(2)")
    d.add("cell", RSCell(inhibition), **{**PAPER, **params})
    d.expose_input("F", "cell.F", description="forcing input")
    for name, value in (("y_other", y_other), ("sigma_s", sigma_s), ("A_f", A_f), ("eps", eps)):
        d.add(name, Constant(), value=value)
        d.connect(f"{name}.y", f"cell.{name}")
    d.expose_output("V", "cell.V")
    d.expose_output("y", "cell.y")
    return d


def have(module: str) -> bool:
    """Whether an optional project module is importable (another engineer's package)."""
    try:
        importlib.import_module(module)
    except ImportError:
        return False
    return True
