"""Joint servo model of Pepper's position control, and ALMotion's 20 ms command hold.

:class:`PepperJointServo` (symbolic, continuous time; port ``cmd`` in, ``pos`` out, rad)::

    c     = min(max(cmd, lower), upper)              # joint limits: the command is clipped
    vlim  = fraction_max_speed * vmax                # ALMotion's rate limit
    x     = (c - q) / (tau * vlim)
    vref  = vlim * x / (1 + x**4)**(1/4)             # smooth saturation of (c - q)/tau at ±vlim
    order 1:  dq/dt = vref                           # (the order identified for every joint)
    order 2:  dq/dt = qd,  dqd/dt = (vref - qd) / tau_v
    pos   = q

A proportional position loop (time constant ``tau``) makes a velocity reference, limited
smoothly to ``fraction_max_speed × vmax``. Order 1 follows it at once: the first-order lag
``dq/dt = vlim·sat((c − q)/(tau·vlim))``. Order 2 adds an inner velocity loop with time constant
``tau_v`` (the arm's inertia under the effort limit); it does not overshoot for ``tau_v ≤
tau/4`` (critical damping). The identification fits both and keeps order 2 only if it lowers the
RMS error by more than 25 %; it never did (at most 10 %, LShoulderPitch), so :func:`servo_for`
gives order 1, which also stays stable with RK4 at the controller's 10 ms step (order 2 with the
fitted 3–7 ms ``tau_v`` would not). The saturation ``sat(x) = x/(1+x⁴)^¼`` is smooth (C∞) like
``tanh`` but closer to the hard clip: 1.5 % below it at |x| = 0.5 and at |x| = 2 (``tanh``: 7.6
% and 3.6 %), so it bends the unsaturated response less. The joint limits clip the command
(``Min``/``Max``, exact, exported as ``fmin``/``fmax``). Guards report when the rate limit (|x|
> 1) or the limit clip is engaged.

ALMotion takes a new command every 20 ms: put :class:`CommandHold` (a sample-and-hold
:class:`SampledBlock`, period 0.02 s) before the servo; :func:`pepper_joint_hold_servo` makes
that diagram (the FMU ``PepperJointHoldServo``). The FMU named ``PepperJointServo`` is the same
hold + servo diagram under its first name, kept for compatibility; the block of that name here
is the servo alone. The parameters of each joint come from the identification against PyBullet
(``models/pepper_servo_fit.json``); :func:`servo_for` builds a servo with those defaults.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import sympy as sp

from cpgblocks.core.declaration import Equations, Param, Port, State, SymbolicBlock
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.discrete import Discrete, DiscreteBlock, Step
from cpgblocks.core.errors import ParameterError
from cpgblocks.core.functions import fmax2, fmin2
from cpgblocks.robot.joints import JointSpec, joint_spec, models_dir

#: ALMotion's command cycle (s).
ALMOTION_PERIOD = 0.02
#: Defaults used when ``models/pepper_servo_fit.json`` is absent (s).
DEFAULT_TAU = 0.05
DEFAULT_TAU_V = 0.01
FIT_FILENAME = "pepper_servo_fit.json"


def _servo_params(spec: JointSpec | None, order: int, tau: float, tau_v: float,
                  fraction: float) -> tuple[Param, ...]:
    lo, hi = (spec.lower, spec.upper) if spec else (-np.pi, np.pi)
    vmax = spec.velocity if spec else 7.0
    params = (
        Param("tau", tau, "s", (1e-3, 10.0), "position-loop time constant"),
        Param("vmax", vmax, "rad/s", (1e-3, 100.0), "joint max velocity (URDF)"),
        Param("fraction_max_speed", fraction, "1", (1e-3, 1.0),
              "ALMotion fractionMaxSpeed: share of vmax allowed"),
        Param("lower", lo, "rad", (-2 * np.pi, 2 * np.pi), "lower joint limit"),
        Param("upper", hi, "rad", (-2 * np.pi, 2 * np.pi), "upper joint limit"),
    )
    if order == 2:
        params += (Param("tau_v", tau_v, "s", (1e-3, 1.0),
                         "velocity-loop time constant (inertia, effort)"),)
    return params


class PepperJointServo(SymbolicBlock):
    """Pepper joint in position control: ``cmd`` (rad) in, measured ``pos`` (rad) out; the
    servo alone. With ALMotion's 20 ms command hold before it: ``pepper_joint_hold_servo()``,
    the FMU PepperJointHoldServo (the FMU PepperJointServo is its compatibility name).
    """

    inputs = (Port("cmd", unit="rad", description="position command"),)
    outputs = (Port("pos", unit="rad", description="measured joint position"),)

    def __init__(
        self,
        joint: str | JointSpec | None = None,
        tau: float = DEFAULT_TAU,
        tau_v: float = DEFAULT_TAU_V,
        fraction_max_speed: float = 1.0,
        q0: float | None = None,
        order: int = 1,
    ):
        spec = joint_spec(joint) if isinstance(joint, str) else joint
        self.joint = spec
        if order not in (1, 2):
            raise ParameterError(f"PepperJointServo: order = {order!r} must be 1 or 2")
        self.order = order
        self.params = _servo_params(spec, order, tau, tau_v, fraction_max_speed)
        for p in self.params:
            p.check(self.type_name, p.default)
        start = q0 if q0 is not None else (spec.rest if spec else 0.0)
        if spec is not None:
            spec.check_angle(f"{self.type_name} start q0", start)
        self.states = (State("q", start, "rad", "joint position"),)
        if order == 2:
            self.states += (State("qd", 0.0, "rad/s", "joint velocity"),)

    @property
    def type_name(self) -> str:
        return f"PepperJointServo[{self.joint.name}]" if self.joint else "PepperJointServo"

    def equations(self, s):
        p, x, u = s.p, s.x, s.u
        c = fmax2(p.lower, fmin2(p.upper, u.cmd))
        vlim = p.fraction_max_speed * p.vmax
        r = (c - x.q) / (p.tau * vlim)
        vref = vlim * r / (1 + r**4) ** sp.Rational(1, 4)
        return Equations(
            der={"q": vref} if self.order == 1 else
                {"q": x.qd, "qd": (vref - x.qd) / p.tau_v},
            out={"pos": x.q},
            guards={
                "rate_limit": sp.Abs(r) > 1,
                "joint_limit_clip": sp.Or(u.cmd < p.lower, u.cmd > p.upper),
            },
        )


class CommandHold(DiscreteBlock):
    """Sample-and-hold of a command (ALMotion's 20 ms cycle): ``u`` in, ``y`` out (size ``size``).

    Parameter ``y0`` is the output before the first sample hit.
    """

    params = (Param("y0", 0.0, "rad", description="output before the first sample"),)

    def __init__(self, period: float = ALMOTION_PERIOD, size: int = 1, y0: float = 0.0):
        super().__init__(period)
        if not (isinstance(size, int) and size >= 1):
            raise ParameterError(f"block CommandHold: size {size!r} must be an integer >= 1")
        self.inputs = (Port("u", size, "rad", "command"),)
        self.outputs = (Port("y", size, "rad", "held command"),)
        self.params = (Param("y0", y0, "rad", description="output before the first sample"),)
        self.discrete = (Discrete("held", size, start="y0", description="the last command"),)

    def step(self, s):
        u, held = s.u.u, s.d.held
        n = self.outputs[0].size
        return Step(update={"held": list(u) if n > 1 else [u]},
                    out={"y": [held[k] for k in range(n)] if n > 1 else held[0]})


def load_fit(path: Path | None = None) -> dict[str, Any] | None:
    """The identified servo parameters (``models/pepper_servo_fit.json``), or None if absent."""
    path = Path(path) if path is not None else models_dir() / FIT_FILENAME
    if not path.is_file():
        return None
    return json.loads(path.read_text())


def servo_for(joint_name: str, fraction_max_speed: float = 1.0,
              fit: dict[str, Any] | None = None, q0: float | None = None) -> PepperJointServo:
    """A :class:`PepperJointServo` for one joint with its URDF limits and identified lag."""
    spec = joint_spec(joint_name)
    fit = load_fit() if fit is None else fit
    tau, tau_v, order = DEFAULT_TAU, DEFAULT_TAU_V, 1
    if fit is not None and joint_name in fit.get("joints", {}):
        chosen = fit["joints"][joint_name]["model"]
        tau, order = chosen["tau"], chosen["order"]
        tau_v = chosen.get("tau_v") or DEFAULT_TAU_V
    return PepperJointServo(spec, tau=tau, tau_v=tau_v, order=order,
                            fraction_max_speed=fraction_max_speed, q0=q0)


def pepper_joint_hold_servo(joint: str | JointSpec | None = None, *,
                            period: float = ALMOTION_PERIOD, name: str = "PepperJointHoldServo",
                            **servo_options: Any) -> Diagram:
    """ALMotion's command hold (:class:`CommandHold`, ``period``) followed by the joint servo
    (:class:`PepperJointServo` of ``joint`` with ``servo_options``): ``cmd`` in, ``pos`` out
    (rad), parameters ``hold.*`` and ``servo.*``. The FMU PepperJointHoldServo is this diagram
    with the defaults; the FMU PepperJointServo is the same diagram under its first name."""
    d = Diagram(name, "Pepper joint servo behind ALMotion's 20 ms command hold")
    d.add("hold", CommandHold(period))
    d.add("servo", PepperJointServo(joint, **servo_options))
    d.expose_input("cmd", "hold.u", unit="rad", description="position command")
    d.connect("hold.y", "servo.cmd")
    d.expose_output("pos", "servo.pos")
    return d
