"""The report's architecture section: the controller drawn from the code that builds it."""

from __future__ import annotations

from pathlib import Path

from cpgblocks.controllers.joint_cpg import joint_cpg
from cpgblocks.controllers.pepper_left_arm import pepper_left_arm
from cpgblocks.report.html import Section

INTRO = (
    "The diagrams below are drawn from the code that the runs compile (`Diagram.draw`), not "
    "by hand: `pepper_left_arm()` with each JointCPG subsystem as one box, then one "
    "`joint_cpg()` in full. Dashed boxes are sampled blocks (the camera's hold, the running "
    "range windows), each with its period; ovals are the diagram's inputs and outputs."
)


def architecture(out: Path, say) -> Section:
    sec = Section("Architecture", "architecture").text(INTRO)
    fig_dir = out / "architecture"
    fig_dir.mkdir(parents=True, exist_ok=True)
    say("    drawing pepper_left_arm() and joint_cpg()")
    arm = pepper_left_arm().draw(fig_dir / "pepper_left_arm.png", depth=0)
    sec.figure(arm, "`pepper_left_arm()`, the Fig. 2 controller of the left arm: the camera's "
                    "two channels held, filtered and normalised, one plastic CPG per joint "
                    "(`cpg1`–`cpg3`), each driving its joint command and servo.")
    cpg = joint_cpg().draw(fig_dir / "joint_cpg.png")
    sec.figure(cpg, "`joint_cpg()`, one plastic CPG: the RS cell pair E/F with its plasticity "
                    "(frequency, amplitude and input-weight learning), pattern formation, "
                    "motoneurons and the sensory neuron closing the loop on the measured "
                    "position.")
    return sec
