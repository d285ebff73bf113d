"""PyBullet physics of Pepper's left arm as a co-simulation unit (:class:`PyBulletArm`).

Model
    qibullet's ``pepper.urdf`` with every ``<visual>`` and ``<collision>`` element removed (the
    copy is written to a cache directory, see :func:`stripped_urdf`; inertias stay). Pepper stands
    on a fixed base with gravity (−9.81 m/s² along z), DIRECT mode (no GUI).
Joints
    The three driven joints (LShoulderRoll, LShoulderPitch, LElbowYaw) are revolute and run in
    ``POSITION_CONTROL`` with the URDF's effort as ``force`` and ``fraction_max_speed × velocity``
    as ``maxVelocity``. Every other joint is frozen: turned into a fixed joint at its rest angle
    (LElbowRoll at −0.6 rad, the others at 0) and merged into its parent
    (``URDF_MERGE_FIXED_LINKS``), so the multibody has 3 degrees of freedom. The frozen links
    keep their masses and inertias (the forearm and hand load the driven joints).
Gains and step (chosen on purpose)
    PyBullet's motor asks each step for the velocity ``kp·(q* − q)/dt + kd·(q̇* − q̇)``. With the
    default ``kp`` the lag would be ``dt/kp``, i.e. it would change with the step. Here
    ``positionGain = dt/tau_pos`` and ``velocityGain = 1``, so the position loop has the time
    constant ``tau_pos`` (default 0.05 s) whatever the step; the effort limit and the arm's
    inertia add the velocity-loop lag the servo model identifies. Physics step ``dt`` = 2 ms
    (10 substeps per 20 ms command period); the solver uses 50 iterations.
Unit
    :class:`PyBulletArm` is a :class:`SampledBlock`: inputs ``cmd_<joint>`` (rad), outputs
    ``pos_<joint>`` (measured, rad). At each hit, :meth:`update` passes the commands through
    the :class:`~cpgblocks.robot.safety.SafetyLayer`, holds them and advances the physics by
    one ``period``. Each batch member owns its own physics client; ``unit.close()`` (or
    ``with unit:``, or garbage collection of the state) releases them.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import weakref
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from cpgblocks.core.atomic import atomic_path
from cpgblocks.core.declaration import Port, SampledBlock
from cpgblocks.core.errors import CpgBlocksError, ParameterError, SimulationError
from cpgblocks.extras import require
from cpgblocks.paths import cache_root
from cpgblocks.robot.joints import (
    DRIVEN_JOINTS,
    REST_POSTURE,
    JointSpec,
    load_joint_table,
    qibullet_urdf_path,
)
from cpgblocks.robot.lifecycle import LiveUnit
from cpgblocks.robot.safety import SafetyLayer, SafetyLimits

log = logging.getLogger(__name__)

_CMD_PORTS = tuple(f"cmd_{n}" for n in DRIVEN_JOINTS)
DEFAULT_PHYSICS_DT = 0.002
DEFAULT_TAU_POS = 0.05
GRAVITY = -9.81


def _rpy_after_rotation(rpy: list[float], axis: np.ndarray, angle: float) -> list[float]:
    """URDF ``rpy`` of ``R(rpy) · Rot(axis, angle)`` (freezing a revolute joint at ``angle``)."""
    rot = Rotation.from_euler("xyz", rpy) * Rotation.from_rotvec(
        axis / np.linalg.norm(axis) * angle
    )
    return [float(v) for v in rot.as_euler("xyz")]


def strip_urdf(src: Path, dst: Path, driven: tuple[str, ...],
               frozen: dict[str, float]) -> None:
    """Write ``src`` without visuals/collisions, every joint but ``driven`` fixed at ``frozen``."""
    tree = ET.parse(src)
    root = tree.getroot()
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    for joint in root.findall("joint"):
        name = joint.get("name")
        if joint.get("type") == "fixed" or name in driven:
            continue
        angle = frozen.get(name, 0.0)
        if angle:
            origin = joint.find("origin")
            if origin is None:
                origin = ET.SubElement(joint, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
            rpy = [float(v) for v in origin.get("rpy", "0 0 0").split()]
            axis = np.array([float(v) for v in joint.find("axis").get("xyz").split()])
            origin.set("rpy", " ".join(repr(v) for v in _rpy_after_rotation(rpy, axis, angle)))
        joint.set("type", "fixed")
        for tag in ("axis", "limit", "mimic", "dynamics", "safety_controller", "calibration"):
            for e in joint.findall(tag):
                joint.remove(e)
    for tag in ("transmission", "gazebo"):
        for e in root.findall(tag):
            root.remove(e)
    tree.write(dst)


def stripped_urdf(cache_dir: Path | None = None, frozen: dict[str, float] | None = None) -> Path:
    """Path of the stripped URDF in ``cache_dir`` (default: ``urdf/`` in the user's cache,
    :func:`cpgblocks.paths.cache_root`; not a shared temp folder another user could fill),
    written if missing."""
    src = qibullet_urdf_path()
    if src is None:
        raise CpgBlocksError(
            "qibullet is not installed: its robot_data/pepper.urdf is needed for PyBullet "
            "(pip install cpgblocks[pybullet])"
        )
    frozen = {k: v for k, v in REST_POSTURE.items() if k not in DRIVEN_JOINTS} \
        if frozen is None else frozen
    key = hashlib.sha256(
        src.read_bytes() + repr(sorted(frozen.items())).encode() + b"v1"
    ).hexdigest()[:16]
    cache_dir = Path(cache_dir) if cache_dir else cache_root() / "urdf"
    cache_dir.mkdir(parents=True, exist_ok=True)
    dst = cache_dir / f"pepper_stripped_{key}.urdf"
    if not dst.is_file():  # written whole or not at all: runs in parallel may share the cache
        with atomic_path(dst) as tmp:
            strip_urdf(src, tmp, DRIVEN_JOINTS, frozen)
    return dst


@contextlib.contextmanager
def _quiet_stdout():
    """Silence PyBullet's C-level prints (the link-merge report) on file descriptor 1."""
    try:
        fd = os.dup(1)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(fd, 1)
        os.close(fd)


@dataclass
class ArmPhysics:
    """One PyBullet client holding Pepper with its three driven joints."""

    client: int
    robot: int
    joint_index: list[int]
    specs: list[JointSpec]
    dt: float
    kp: float
    kd: float
    fraction_max_speed: float
    _pb: object = field(repr=False, default=None)

    def command(self, targets: np.ndarray) -> None:
        """Set the position targets (held until the next call)."""
        pb = self._pb
        for i, spec, q in zip(self.joint_index, self.specs, targets, strict=True):
            pb.setJointMotorControl2(
                self.robot, i, pb.POSITION_CONTROL, targetPosition=float(q), targetVelocity=0.0,
                positionGain=self.kp, velocityGain=self.kd,
                maxVelocity=self.fraction_max_speed * spec.velocity, force=spec.effort,
                physicsClientId=self.client,
            )

    def step(self, n: int) -> None:
        for _ in range(n):
            self._pb.stepSimulation(physicsClientId=self.client)

    def positions(self) -> np.ndarray:
        states = self._pb.getJointStates(self.robot, self.joint_index,
                                         physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def velocities(self) -> np.ndarray:
        states = self._pb.getJointStates(self.robot, self.joint_index,
                                         physicsClientId=self.client)
        return np.array([s[1] for s in states])

    def reset(self, q: np.ndarray) -> None:
        for i, qi in zip(self.joint_index, q, strict=True):
            self._pb.resetJointState(self.robot, i, float(qi), 0.0, physicsClientId=self.client)
        self.command(q)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._pb.disconnect(physicsClientId=self.client)


def _check_physics_options(dt: float, tau_pos: float, fraction_max_speed: float) -> None:
    if not (isinstance(dt, (int, float)) and 1e-4 <= dt <= 0.01):
        raise ParameterError(f"PyBullet physics step dt = {dt!r} s outside [0.0001, 0.01] s")
    if not (isinstance(tau_pos, (int, float)) and dt <= tau_pos <= 10.0):
        raise ParameterError(f"PyBullet tau_pos = {tau_pos!r} s outside [dt={dt}, 10] s")
    if not (isinstance(fraction_max_speed, (int, float)) and 0 < fraction_max_speed <= 1):
        raise ParameterError(
            f"PyBullet fraction_max_speed = {fraction_max_speed!r} outside (0, 1]"
        )


def open_arm_physics(
    dt: float = DEFAULT_PHYSICS_DT,
    tau_pos: float = DEFAULT_TAU_POS,
    fraction_max_speed: float = 1.0,
    q0: np.ndarray | None = None,
    cache_dir: Path | None = None,
    solver_iterations: int = 50,
) -> ArmPhysics:
    """Start a DIRECT PyBullet client with Pepper, the driven joints at ``q0`` (default rest)."""
    pb = require("pybullet")
    _check_physics_options(dt, tau_pos, fraction_max_speed)
    urdf = stripped_urdf(cache_dir)
    table = load_joint_table()
    specs = [table[n] for n in DRIVEN_JOINTS]
    client = pb.connect(pb.DIRECT)
    if client < 0:
        raise SimulationError("PyBullet: could not start a DIRECT physics client")
    try:
        pb.setTimeStep(dt, physicsClientId=client)
        pb.setGravity(0, 0, GRAVITY, physicsClientId=client)
        pb.setPhysicsEngineParameter(numSolverIterations=solver_iterations,
                                     physicsClientId=client)
        with _quiet_stdout():
            robot = pb.loadURDF(
                str(urdf), useFixedBase=True,
                flags=pb.URDF_USE_INERTIA_FROM_FILE | pb.URDF_MERGE_FIXED_LINKS,
                physicsClientId=client,
            )
        names = {
            pb.getJointInfo(robot, i, physicsClientId=client)[1].decode(): i
            for i in range(pb.getNumJoints(robot, physicsClientId=client))
        }
        missing = [n for n in DRIVEN_JOINTS if n not in names]
        if missing:
            raise SimulationError(f"PyBullet: joints {missing} missing from {urdf}")
        arm = ArmPhysics(client, robot, [names[n] for n in DRIVEN_JOINTS], specs, dt,
                         kp=dt / tau_pos, kd=1.0, fraction_max_speed=fraction_max_speed, _pb=pb)
        q0 = np.array([s.rest for s in specs]) if q0 is None else np.asarray(q0, float)
        for spec, q in zip(specs, q0, strict=True):
            spec.check_angle("PyBullet start position", float(q))
        arm.reset(q0)
        return arm
    except BaseException:
        pb.disconnect(physicsClientId=client)
        raise


class ArmState:
    """Discrete state of :class:`PyBulletArm`: one physics client per batch member."""

    def __init__(self, arms: list[ArmPhysics], safety: list[SafetyLayer | None]):
        self.arms = arms
        self.safety = safety
        self.pos = np.array([a.positions() for a in arms])
        self._finalizer = weakref.finalize(self, _close_all, list(arms))

    def close(self) -> None:
        self._finalizer()


def _close_all(arms: list[ArmPhysics]) -> None:
    for a in arms:
        a.close()


class PyBulletArm(LiveUnit, SampledBlock):
    """Pepper's left arm in PyBullet: ``cmd_<joint>`` (rad) in, ``pos_<joint>`` (rad) out."""

    inputs = tuple(Port(f"cmd_{n}", 1, "rad", f"{n} position command") for n in DRIVEN_JOINTS)
    outputs = tuple(Port(f"pos_{n}", 1, "rad", f"{n} measured position") for n in DRIVEN_JOINTS)

    def __init__(
        self,
        period: float = 0.02,
        physics_dt: float = DEFAULT_PHYSICS_DT,
        tau_pos: float = DEFAULT_TAU_POS,
        fraction_max_speed: float = 1.0,
        safety: bool = True,
        safety_limits: SafetyLimits | None = None,
        cache_dir: Path | None = None,
    ):
        super().__init__(period)
        _check_physics_options(physics_dt, tau_pos, fraction_max_speed)
        n = round(self.period / physics_dt)
        if n < 1 or abs(n * physics_dt - self.period) > 1e-9:
            raise ParameterError(
                f"PyBulletArm: period {self.period} s must be a whole number of physics steps "
                f"(physics_dt = {physics_dt} s)"
            )
        self.substeps = n
        self.physics_dt = physics_dt
        self.tau_pos = tau_pos
        self.fraction_max_speed = fraction_max_speed
        self.use_safety = safety
        self.safety_limits = safety_limits
        self.cache_dir = cache_dir

    def initial_state(self, params: dict[str, np.ndarray], batch: int) -> ArmState:
        arms, layers = [], []
        try:
            for _ in range(batch):
                arms.append(open_arm_physics(self.physics_dt, self.tau_pos,
                                             self.fraction_max_speed, cache_dir=self.cache_dir))
                layers.append(
                    SafetyLayer(self.safety_limits or SafetyLimits.default(),
                                initial=arms[-1].positions())
                    if self.use_safety else None
                )
        except BaseException:
            _close_all(arms)
            raise
        return self._track(ArmState(arms, layers))

    def update(self, state: ArmState, u: dict[str, np.ndarray], t: float,
               params: dict[str, np.ndarray]) -> ArmState:
        try:
            cols = [np.asarray(u[p], float).reshape(-1) for p in _CMD_PORTS]
        except KeyError as exc:
            raise SimulationError(f"PyBulletArm: input {exc.args[0]} not given") from None
        for b, (arm, layer) in enumerate(zip(state.arms, state.safety, strict=True)):
            raw = [col[b] for col in cols]
            c = layer.filter(raw, self.period, t) if layer is not None else raw
            arm.command(c)
            arm.step(self.substeps)
            state.pos[b] = arm.positions()
        if not np.all(np.isfinite(state.pos)):
            raise SimulationError(f"PyBulletArm: non-finite joint positions at t = {t} s")
        return state

    def output(self, state: ArmState, params: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {f"pos_{n}": state.pos[:, i:i + 1].copy() for i, n in enumerate(DRIVEN_JOINTS)}
