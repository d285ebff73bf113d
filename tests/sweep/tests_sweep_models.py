"""A model with a vector-valued signal for the sweep tests (built by name in the workers)."""

from cpgblocks.blocks.basic import Constant, LinearSystem
from cpgblocks.core.diagram import Diagram


def three_outputs():
    """A damped oscillator driven by a constant; its output ``s.y`` has three elements."""
    d = Diagram("three_outputs")
    d.add("one", Constant(), value=1.0)
    d.add("s", LinearSystem([[0.0, 1.0], [-4.0, -0.4]], [[0.0], [1.0]],
                            [[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]], [[0.0], [0.0], [0.0]]))
    d.connect("one.y", "s.u")
    return d
