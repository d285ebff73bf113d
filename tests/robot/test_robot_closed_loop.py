"""Closed loop: the Fig. 2 controller through PyBullet learns what it learns through the servo."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cpgblocks.controllers.pepper_left_arm import pepper_left_arm
from cpgblocks.robot.backend import make_backend
from cpgblocks.robot.joints import DRIVEN_JOINTS
from cpgblocks.scenarios import hand_trajectory

pytest.importorskip("pybullet")  # the optional 'pybullet' extra


def _learned_hz(sigma_s: float) -> float:
    """Intrinsic frequency of the linearised cell, σf = 1, τm = 0.35, τs = 3.5."""
    return math.sqrt(max(sigma_s, 0.0) / (0.35 * 3.5)) / (2 * math.pi)


def _run(arm):
    def fh(t):
        return hand_trajectory("frequency", np.asarray(t))[0]

    d = pepper_left_arm(arm=arm)
    return d.compile().simulate(30.0, 0.01, inputs={"F_H": fh, "F_V": fh},
                                record=[f"sigma_s_{j}" for j in DRIVEN_JOINTS]
                                + [f"pos_{j}" for j in DRIVEN_JOINTS])


@pytest.mark.slow  # two 30 s interactions (~20 s on an idle core)
def test_frequency_interaction_pybullet_matches_servo_within_3_percent():
    servo = _run(None)
    arm = make_backend("pybullet")
    with arm:
        phys = _run(arm)
    i15 = int(np.searchsorted(servo.time, 15.0))
    for j in DRIVEN_JOINTS:
        for i in (i15, -1):
            f_servo = _learned_hz(servo[f"sigma_s_{j}"][i])
            f_phys = _learned_hz(phys[f"sigma_s_{j}"][i])
            assert f_phys == pytest.approx(f_servo, rel=0.03)
    # The physics is really in the loop: the measured positions differ a little.
    diff = np.max(np.abs(servo["pos_LShoulderRoll"] - phys["pos_LShoulderRoll"]))
    assert 1e-4 < diff < 0.05
    # And the frequency change of the interaction is learned (slow half vs fast half).
    assert _learned_hz(phys["sigma_s_LShoulderRoll"][-1]) > 1.5 * _learned_hz(
        phys["sigma_s_LShoulderRoll"][i15])
