"""The Fig. 2 controller of Pepper's left arm (Jouaiti & Hénaff 2019, §III-C).

::

    F_H ─▶ cam_H (hold 0.1 s) ─▶ lp_H (5 Hz) ─▶ norm_H ─▶ cpg1 ─▶ cmd1 ─▶ LShoulderRoll  ─┐
    F_V ─▶ cam_V (hold 0.1 s) ─▶ lp_V (5 Hz) ─▶ norm_V ─▶ cpg2 ─▶ cmd2 ─▶ LShoulderPitch ─┤
                                     cpg2.offset ─▶ norm_3 ─▶ cpg3 ─▶ cmd3 ─▶ LElbowYaw  ─┤
    each cpg's SN reads its joint's measured position  ◀──────────────────────────────────┘

* ``F_H``/``F_V``: the hand position from the camera (or a scenario), normalised to [−1, 1]
  (``norm_H``/``norm_V`` are :class:`InputNormalizer` in fixed mode; set their ``lo``/``hi`` to
  feed pixels). The diagram samples them at the camera period and holds the sample
  (docs/model.md §2.9), then low-passes at 5 Hz (2nd-order Butterworth).
* CPG outputs are angular position offsets (rad) around the rest posture
  :data:`REST_POSTURE` (from the joint table, :mod:`cpgblocks.blocks.joint_table`); ``cmd<i>``
  adds the rest angle and clips to the joint limits (URDF).
* **CPG3's input is re-normalised** (``renormalize_cpg3="window"``, default). CPG2's offset is
  only ~0.3 rad in amplitude and ε (eq. 9) grows at λ = 0.02/s only, so fed as is it forces
  CPG3 ~3× more weakly and CPG3 does not learn the fast frequency within the 15 s half.
  ``norm_3`` (:class:`InputNormalizer`, window mode) maps CPG2's offset onto [−1, 1] with its
  max and min over the last ``cpg3_window`` = 2.5 s (``rng_3``; longer than one period of the
  slowest motion, 2.2 s at 0.45 Hz, else the map turns a sine into a square wave). The weight of
  eq. (10) of CPG3 is then the range of F_V (CPG2's ``range``): CPG3 belongs to the vertical
  direction, so its amplitude still follows the human's vertical amplitude and drops out when
  there is no vertical motion. ``renormalize_cpg3=True`` uses a fixed gain instead (offsets of
  ±``CPG3_INPUT_SPAN`` rad onto ±1), ``False`` feeds CPG2's offset unchanged (eq. 10 then
  weights CPG3 by the range of that offset; the angle in rad is read as the pure number of
  CPG3's normalised input, a connection made ``dimensionless`` on purpose).
* The joint servo: ``servo_factory(joint)`` gives a block ``cmd`` → ``pos`` (rad). The default,
  :func:`identified_servo_for`, is the robot's identified model
  (:func:`cpgblocks.robot.servo.servo_for`, first order, τ ≈ 50 ms);
  :func:`cpgblocks.blocks.servo_simple.simple_servo_for` is the dependency-free fallback.
  Pass ``arm=`` a sampled unit with ports ``cmd_<joint>``/``pos_<joint>`` (PyBullet, NAOqi;
  :func:`cpgblocks.robot.backend.make_backend`) to close the loop through it instead.

``detected`` (fast and robust modes, or the paper mode's options; 1 when left unconnected): the
tracker's detection of the frame, held by ``cam_D`` (a second :class:`SampleHold`, like the
positions) into CPG1 and CPG2, whose learning pauses on lost frames (docs/model.md §10).

Exposed inputs ``F_H``, ``F_V``; outputs ``cmd_<joint>``, ``pos_<joint>``, ``offset_<joint>``,
``input_<joint>`` (the CPG input) and ``sigma_s_<joint>`` for the three joints.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

from cpgblocks.blocks.basic import Constant, Gain
from cpgblocks.blocks.conditioning import InputNormalizer, LowPass, SampleHold, WindowRange
from cpgblocks.blocks.joint_table import REST_POSTURE, joint_spec
from cpgblocks.blocks.output import JointCommand
from cpgblocks.blocks.servo_simple import simple_servo_for
from cpgblocks.controllers.joint_cpg import close_joint_loop, joint_cpg
from cpgblocks.core.declaration import Block
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import ParameterError
from cpgblocks.robot.servo import servo_for

log = logging.getLogger(__name__)

#: Joints driven by CPG1, CPG2, CPG3 (Fig. 2) and the input channel of each.
JOINTS = ("LShoulderRoll", "LShoulderPitch", "LElbowYaw")
SHORT = {"LShoulderRoll": "SR", "LShoulderPitch": "SP", "LElbowYaw": "EY"}
#: Offset budget (rad) mapped onto [−1, 1] when CPG3's input is re-normalised.
CPG3_INPUT_SPAN = 0.5
#: Smallest CPG2 span (rad) the window normaliser divides by (below it CPG2 counts as still).
CPG3_SPAN_MIN = 0.05
#: CPG3's frequency-locked loop in the fast entrainment mode (docs/model.md, "Fast
#: entrainment"). Its input, CPG2's re-normalised output, is rich in harmonics: a narrower
#: band (k = 0.5 instead of √2) keeps them out of the loop. Its amplitude is set by the 2.5 s
#: window normaliser, whose gain moves at every change of CPG2: the start-up confidence
#: (exponent n_c) would slow the loop at each of them, so it is off (n_c = 0).
CPG3_FLL = {"k": 0.5, "n_c": 0.0}
#: CPG3's still detector and pending rate in the robust mode (docs/model.md §10, "The robust
#: mode"). Its input is CPG2's output, never a camera stop through the 5 Hz low-pass: the
#: earlier, slower still detector and a short pending lag keep its lock (the faster detector
#: and τ_p = 0.2 s made EY lock 4 s later in the movement interaction). Its loop's aid keeps
#: the error's bursts down to −1 (the phasor at rest): the input follows CPG2's σs, and with the
#: floor at 0 the acquisition trust held while ω̂ passed it (EY's PLV 0.959). Its loop keeps
#: the rate limit at 1 Hz/s: with CPG1's and CPG2's 1.3 Hz/s EY's f0 went 12.8 % above
#: 0.9 Hz (PLV 0.956).
CPG3_ROBUST = {"gate.tau_d": 0.05, "gate.k_still": 0.0, "fl_E.tau_p": 0.01, "fl_F.tau_p": 0.01,
               "fll.e_floor": -1.0, "fll.rate_max": 1.0}


def identified_servo_for(joint: str) -> Block:
    """The robot's identified servo model of ``joint``: :func:`cpgblocks.robot.servo.servo_for`.

    The identification (``models/pepper_servo_fit.json``) keeps the first-order model for every
    joint, which is stable with RK4 at the 10 ms step. Should it ever select the second-order
    model with a velocity loop too fast for that step (τ_v < 4 ms: |λ·dt| > 2.5), the first-order
    :class:`~cpgblocks.blocks.servo_simple.SimpleServo` with the identified τ is used instead
    (the fast mode changes the position by less than τ_v of lag) and a warning is logged.
    """
    servo = servo_for(joint)
    params = {p.name: p.default for p in servo.params}
    if len(getattr(servo, "states", ())) > 1 and params.get("tau_v", 1.0) < 4e-3:
        log.warning("servo of %s: tau_v = %.3g s is too fast for a 10 ms RK4 step; using the "
                    "first-order servo with tau = %.3g s", joint, params["tau_v"], params["tau"])
        return simple_servo_for(joint, tau=float(params["tau"]))
    return servo


def default_servo_factory() -> Callable[[str], Block]:
    """The default joint servo: :func:`identified_servo_for`."""
    return identified_servo_for


def pepper_left_arm(
    servo_factory: Callable[[str], Block] | str | None = None,
    *,
    arm: Block | None = None,
    camera_period: float | None = 0.1,
    lowpass: bool = True,
    renormalize_cpg3: bool | str = "window",
    cpg3_window: float = 2.5,
    period: float = 0.02,
    cpg_options: dict | None = None,
    joint_values: dict[str, dict] | None = None,
    entrainment: str = "paper",
) -> Diagram:
    """Build the Fig. 2 controller closed through the joint servos (or ``arm``).

    ``servo_factory``: callable ``joint -> block`` (ports ``cmd``, ``pos``), ``"simple"``
    (:func:`simple_servo_for`, τ = 50 ms) or ``"robot"``
    (:func:`cpgblocks.robot.servo.servo_for` as is); default :func:`identified_servo_for`.
    ``camera_period``: the hold of the inputs (None: no hold). ``lowpass``: the 5 Hz filter.
    ``period``: sample period of the 1 s windows of eq. (10) (20 ms, ALMotion's cycle: 50
    samples per window). ``cpg_options`` go to every :func:`joint_cpg` (e.g.
    ``output_sign``), ``joint_values[joint]`` to one of them (e.g. ``{"sigma_s0": 12}``).
    ``renormalize_cpg3`` and ``cpg3_window``: CPG3's input (module docstring).
    ``entrainment``: the frequency learning of every CPG, ``"paper"`` (eq. 7), ``"fast"`` or
    ``"robust"``
    (:func:`joint_cpg`; a ``cpg_options`` entry of that name wins).
    """
    servo_factory = _servo_factory(servo_factory)
    joint_values = joint_values or {}
    unknown = set(joint_values) - set(JOINTS)
    if unknown:
        raise ParameterError(
            f"pepper_left_arm: joint_values for unknown joint(s) {sorted(unknown)} "
            f"(driven: {', '.join(JOINTS)})"
        )
    d = Diagram("pepper_left_arm", "Fig. 2 controller of Pepper's left arm")
    d.expose_input("F_H", *_conditioning(d, "H", camera_period, lowpass),
                   description="horizontal hand position, normalised")
    d.expose_input("F_V", *_conditioning(d, "V", camera_period, lowpass),
                   description="vertical hand position, normalised")
    opts = {"entrainment": entrainment, **(cpg_options or {})}
    if uses_detected(opts):
        _detection(d, camera_period)
    if arm is not None:
        d.add("arm", arm)
    for i, joint in enumerate(JOINTS, start=1):
        opts = {"entrainment": entrainment, **(cpg_options or {})}
        external_range = renormalize_cpg3 == "window" and opts.get("weighted", True) is True
        if i == 3 and external_range:
            opts["weighted"] = "external"
        _add_joint(d, i, joint, joint_cpg(f"cpg{i}", period=period, **opts,
                                          **joint_values.get(joint, {})),
                   opts, None if arm is not None else servo_factory)
    d.connect("norm_H.y", "cpg1.F")
    d.connect("norm_V.y", "cpg2.F")
    _cpg3_input(d, renormalize_cpg3, cpg3_window, period, external_range)
    d.expose_output("input_LShoulderRoll", "norm_H.y")
    d.expose_output("input_LShoulderPitch", "norm_V.y")
    return d


def _servo_factory(servo_factory) -> Callable[[str], Block]:
    """The servo factory ``pepper_left_arm`` was given, by name or as a callable."""
    if servo_factory == "simple":
        return simple_servo_for
    if servo_factory == "robot":
        return servo_for
    if servo_factory is None:
        return default_servo_factory()
    if not callable(servo_factory):
        raise ParameterError(
            f"pepper_left_arm: servo_factory {servo_factory!r} must be a callable, "
            "'simple' or 'robot'"
        )
    return servo_factory


def _add_joint(d: Diagram, i: int, joint: str, cpg_block: Diagram, opts: dict,
               servo_factory: Callable[[str], Block] | None) -> None:
    """Joint ``i``'s CPG (built with ``opts``), command and servo (none: the diagram's ``arm``
    drives the joint), the loop closed and its signals exposed."""
    cpg = f"cpg{i}"
    d.add(cpg, cpg_block)
    if i == 3 and opts["entrainment"] in ("fast", "robust"):
        for name, value in CPG3_FLL.items():
            d.set(f"{cpg}.fll.{name}", value)
    if i == 3 and opts["entrainment"] == "robust":
        for name, value in CPG3_ROBUST.items():
            d.set(f"{cpg}.{name}", value)
    if uses_detected(opts):
        d.connect("cam_D.y" if i < 3 else "always.y", f"{cpg}.detected")
    spec = joint_spec(joint)
    d.add(f"cmd{i}", JointCommand(), rest=REST_POSTURE[joint], lower=spec.lower,
          upper=spec.upper)
    if servo_factory is None:
        drive, pos = f"arm.cmd_{joint}", f"arm.pos_{joint}"
    else:
        d.add(f"servo{i}", servo_factory(joint))
        drive, pos = f"servo{i}.cmd", f"servo{i}.pos"
    close_joint_loop(d, cpg, f"cmd{i}", drive, pos)
    d.expose_output(f"cmd_{joint}", f"cmd{i}.cmd")
    d.expose_output(f"pos_{joint}", pos)
    d.expose_output(f"offset_{joint}", f"{cpg}.offset")
    d.expose_output(f"sigma_s_{joint}", f"{cpg}.sigma_s")


def _cpg3_input(d: Diagram, renormalize_cpg3, cpg3_window: float, period: float,
                external_range: bool) -> None:
    """CPG3's input from CPG2's offset (module docstring), and its ``input_LElbowYaw``."""
    if renormalize_cpg3 == "window":
        # CPG2's offset is an angle: the window and the normaliser read it in rad
        d.add("rng_3", WindowRange(window=cpg3_window, period=period, unit="rad"))
        d.add("norm_3", InputNormalizer("window", unit="rad"), span_min=CPG3_SPAN_MIN)
        d.connect("cpg2.offset", "rng_3.u", "norm_3.u")
        d.connect("rng_3.max", "norm_3.max")
        d.connect("rng_3.min", "norm_3.min")
        d.connect("norm_3.y", "cpg3.F")
        if external_range:
            d.connect("cpg2.range", "cpg3.range")
        d.expose_output("input_LElbowYaw", "norm_3.y")
    elif renormalize_cpg3:
        d.add("norm_3", InputNormalizer("fixed", unit="rad"), lo=-CPG3_INPUT_SPAN,
              hi=CPG3_INPUT_SPAN)
        d.connect("cpg2.offset", "norm_3.u")
        d.connect("norm_3.y", "cpg3.F")
        d.expose_output("input_LElbowYaw", "norm_3.y")
    else:
        d.connect("cpg2.offset", "cpg3.F", dimensionless=True)  # the angle as the input
        d.expose_output("input_LElbowYaw", "cpg2.offset")


def uses_detected(cpg_options: dict) -> bool:
    """Whether a :func:`joint_cpg` built with ``cpg_options`` has the ``detected`` input."""
    return (cpg_options.get("entrainment", "paper") != "paper"
            or bool(cpg_options.get("pause_when_lost"))
            or bool(cpg_options.get("hold_when_still")))


def _detection(d: Diagram, camera_period: float | None) -> None:
    """The ``detected`` input, held like the camera's positions (a second hold block), for
    CPG1 and CPG2; CPG3's input is CPG2's output, always there (``always``, 1)."""
    d.add("always", Constant(), value=1.0)
    d.add("cam_D", SampleHold(camera_period) if camera_period is not None else Gain())
    d.expose_input("detected", "cam_D.u", default=1.0,
                   description="1: hand found on the current frame, 0: lost")


def _conditioning(d: Diagram, ch: str, camera_period: float | None, lowpass: bool) -> list[str]:
    """Add hold → low-pass → normaliser for channel ``ch``; return the entry port(s)."""
    d.add(f"norm_{ch}", InputNormalizer("fixed"))
    entry = f"norm_{ch}.u"
    if lowpass:
        d.add(f"lp_{ch}", LowPass(order=2))
        d.connect(f"lp_{ch}.y", entry)
        entry = f"lp_{ch}.u"
    if camera_period is not None:
        d.add(f"cam_{ch}", SampleHold(camera_period))
        d.connect(f"cam_{ch}.y", entry)
        entry = f"cam_{ch}.u"
    return [entry]
