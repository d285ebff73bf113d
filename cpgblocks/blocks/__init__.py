"""The block library: every block declared in this package, importable from here.

``from cpgblocks.blocks import Lag, JointCommand``. The Pepper joint servo and the command hold
sit in :mod:`cpgblocks.robot.servo` (``PepperJointServo``, ``CommandHold``: the robot package
builds on this one). ``cpgblocks blocks`` lists every block with its ports, parameters and
units; ``cpgblocks blocks NAME`` shows one with its equations.
"""

from cpgblocks.blocks.basic import Constant, Gain, Integrator, Lag, LinearSystem, SineSource, Sum
from cpgblocks.blocks.conditioning import (
    InputNormalizer,
    LowPass,
    SampleHold,
    Saturation,
    WindowRange,
)
from cpgblocks.blocks.frequency_estimation import (
    FrequencyLockedLoop,
    GatedFrequencyLockedLoop,
    HarmonicFrequencyLockedLoop,
    LearningGate,
)
from cpgblocks.blocks.neurons import Motoneuron, PatternFormation, RSCell, SensoryNeuron
from cpgblocks.blocks.output import JointCommand, MotorOutput
from cpgblocks.blocks.plasticity import (
    AmplitudeLearning,
    BlendedFrequencyLearning,
    FrequencyLearning,
    GatedAmplitudeLearning,
    GatedFrequencyLearning,
    GatedInputWeightLearning,
    GatedTrackedFrequencyLearning,
    HeldFrequencyLearning,
    InputWeightLearning,
    TrackedFrequencyLearning,
)
from cpgblocks.blocks.servo_simple import SimpleServo

__all__ = [
    "AmplitudeLearning",
    "BlendedFrequencyLearning",
    "Constant",
    "FrequencyLearning",
    "FrequencyLockedLoop",
    "Gain",
    "GatedAmplitudeLearning",
    "GatedFrequencyLearning",
    "GatedFrequencyLockedLoop",
    "GatedInputWeightLearning",
    "GatedTrackedFrequencyLearning",
    "HarmonicFrequencyLockedLoop",
    "HeldFrequencyLearning",
    "InputNormalizer",
    "InputWeightLearning",
    "Integrator",
    "JointCommand",
    "Lag",
    "LearningGate",
    "LinearSystem",
    "LowPass",
    "Motoneuron",
    "MotorOutput",
    "PatternFormation",
    "RSCell",
    "SampleHold",
    "Saturation",
    "SensoryNeuron",
    "SimpleServo",
    "SineSource",
    "Sum",
    "TrackedFrequencyLearning",
    "WindowRange",
]
