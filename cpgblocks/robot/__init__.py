"""Pepper's left arm on the robot side: joint table, servo model, PyBullet and NAOqi backends.

Modules: :mod:`~cpgblocks.robot.joints` (URDF joint table, rest posture),
:mod:`~cpgblocks.robot.servo` (``PepperJointServo``, ``CommandHold``,
``pepper_joint_hold_servo``: the two in a diagram),
:mod:`~cpgblocks.robot.identify` (servo fit against PyBullet),
:mod:`~cpgblocks.robot.pybullet_backend`, :mod:`~cpgblocks.robot.naoqi_backend`,
:mod:`~cpgblocks.robot.safety` and :mod:`~cpgblocks.robot.backend` (``make_backend``, the entry
point for the experiment runner). Nothing is imported here, so the optional ``pybullet`` and
``qi`` packages load only when their backend is used.
"""
