"""The diagrams the analyses study, built from the project's blocks.

* :func:`rs_cell` — one RS cell, eqs. (1)–(2), with σs, A_f, ε and the partner's y as constants;
* :func:`servo_diagram` — the joint servo (cmd → pos) alone;
* :func:`joint_cpg_diagram` — the paper's :class:`JointCPG` (F → output), plasticity optional;
* :func:`loop_diagram` — JointCPG + servo + SN position feedback, the closed loop.
"""

from __future__ import annotations

from cpgblocks.blocks.basic import Constant
from cpgblocks.blocks.joint_table import joint_spec
from cpgblocks.blocks.neurons import RSCell
from cpgblocks.blocks.output import JointCommand
from cpgblocks.controllers.joint_cpg import close_joint_loop, joint_cpg
from cpgblocks.core.diagram import Diagram
from cpgblocks.robot.servo import servo_for

#: The paper's RS parameters (§IV-A) and the sanity anchor σs = 10 (docs/model.md §2.12).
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


#: States of the plasticity rules (7)–(9) inside a :func:`joint_cpg_diagram`, per cell.
PLASTIC_STATES = tuple(f"{rule}_{c}.{state}" for c in ("E", "F")
                       for rule, state in (("fl", "sigma_s"), ("al", "A_f"), ("wl", "eps")))
RS_STATES = ("E.V", "E.y", "Fl.V", "Fl.y")


def joint_cpg_diagram(weighted: bool = False, **values) -> Diagram:
    """The paper's JointCPG (:func:`cpgblocks.controllers.joint_cpg`).

    Inputs ``F`` and ``pos_mes`` (rad), output ``offset`` (rad). ``weighted=False`` (default
    here) uses eq. (6) without the sampled 1 s range weight of eq. (10), which is a pure gain
    (≈ 2 × input amplitude) for a steady sine and would only slow the scheduler down.
    Keyword ``values`` override its DEFAULTS (``sigma_f``, ``sigma_s0``, ``eps0`` …).
    """
    return joint_cpg("cpg", weighted=weighted, **values)


def servo_diagram(joint: str = "LShoulderRoll") -> Diagram:
    """The joint servo alone, ``cmd`` → ``pos`` (rad): the robot's identified model."""
    d = Diagram("servo", f"{joint} servo")
    d.add("servo", servo_for(joint))
    d.expose_input("cmd", "servo.cmd", unit="rad")
    d.expose_output("pos", "servo.pos")
    return d


def rest_and_limits(joint: str) -> tuple[float, float, float]:
    """(rest angle, lower limit, upper limit) of ``joint`` in rad, from the joint table."""
    spec = joint_spec(joint)
    return float(spec.rest), float(spec.lower), float(spec.upper)


def loop_diagram(joint: str = "LShoulderRoll", open_at_servo: bool = False, weighted=False,
                 **values) -> Diagram:
    """CPG + joint command (rest + offset, clipped) + servo + SN position feedback.

    ``F`` → cpg → cmd → servo → pos → cpg.pos_mes. With ``open_at_servo`` the loop is cut at
    the servo input: external input ``cmd_in`` drives the servo and output ``cmd_out`` is the
    command the CPG would send, so the loop transfer is L(s) = −∂cmd_out/∂cmd_in.
    Outputs: ``offset``, ``pos``, ``cmd_out`` (and ``sigma_s``).
    """
    rest, lo, hi = rest_and_limits(joint)
    d = Diagram("loop_open" if open_at_servo else "loop", f"{joint} CPG–servo loop")
    d.add("cpg", joint_cpg_diagram(weighted=weighted, **values))
    d.add("cmd", JointCommand(), rest=rest, lower=lo, upper=hi)
    d.add("servo", servo_for(joint, q0=rest))
    d.expose_input("F", "cpg.F", description="normalised input")
    close_joint_loop(d, "cpg", "cmd", None if open_at_servo else "servo.cmd", "servo.pos")
    if open_at_servo:
        d.expose_input("cmd_in", "servo.cmd", unit="rad")
    d.expose_output("offset", "cpg.offset")
    d.expose_output("pos", "servo.pos")
    d.expose_output("cmd_out", "cmd.cmd")
    return d


def frozen_params(prefix: str = "") -> dict[str, float]:
    """Parameter overrides that freeze learning in a JointCPG: σs (sign 0), A_f (μ 0), ε (λ 0).

    ``prefix`` is the JointCPG's path inside a larger diagram (``"cpg."`` in :func:`loop_diagram`).
    """
    out = {}
    for c in ("E", "F"):
        out[f"{prefix}fl_{c}.sign"] = 0.0
        out[f"{prefix}al_{c}.mu"] = 0.0
        out[f"{prefix}wl_{c}.lam"] = 0.0
    return out
