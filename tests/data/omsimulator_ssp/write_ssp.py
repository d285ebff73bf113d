"""Write ``Dahlquist2.ssp`` with OMSimulator's Python API: two components of the Reference FMU
Dahlquist (FMI 2, der(x) = -k x), the second with k bound to 2, their states as the system's
outputs ``x1`` and ``x2``.

    PYTHONPATH=<OMSimulator install>/lib/x86_64-linux-gnu python write_ssp.py \\
        ../reference_fmus/fmi2/Dahlquist.fmu Dahlquist2.ssp
"""

import sys
from pathlib import Path

from OMSimulator import SSP, Causality, Connector, CRef, SignalType

fmu, out = Path(sys.argv[1]).resolve(), Path(sys.argv[2]).resolve()
model = SSP()
model.addResource(str(fmu), new_name="resources/Dahlquist.fmu")
model.addComponent(CRef("default", "d1"), "resources/Dahlquist.fmu")
model.addComponent(CRef("default", "d2"), "resources/Dahlquist.fmu")
model.setValue(CRef("default", "d2", "k"), 2.0)
system = model.activeVariant.system
for name, comp in (("x1", "d1"), ("x2", "d2")):
    system.addConnector(Connector(name, Causality.output, SignalType.Real))
    model.addConnection(CRef("default", comp, "x"), CRef("default", name))
model.activeVariant.stopTime = 2.0
model.export(str(out))
