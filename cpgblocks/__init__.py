"""cpgblocks: the plastic CPG controller of Jouaiti & Hénaff (2019) as composable blocks.

Blocks declare their equations once (sympy); diagrams assemble them by script, compile to one
fused system and run on a fixed-step multi-rate scheduler. See ``docs/architecture.md``.
"""

# extras, imported for its effect too, installs the extras' check behind SimResult.to_pandas
from cpgblocks import extras
from cpgblocks.core.declaration import Param, Port, SampledBlock, State, SymbolicBlock
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import (
    CpgBlocksError,
    DiagramError,
    FmuError,
    ParameterError,
    SimulationError,
)
from cpgblocks.simulation import simulate

__all__ = [
    "CpgBlocksError",
    "Diagram",
    "DiagramError",
    "FmuError",
    "Param",
    "ParameterError",
    "Port",
    "SampledBlock",
    "SimulationError",
    "State",
    "SymbolicBlock",
    "extras",
    "simulate",
]
__version__ = "0.1.0"
