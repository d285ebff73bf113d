"""Regenerate docs/tutorial.ipynb with its outputs (figures included), so a reader on the web
sees them without running it: ``python docs/make_tutorial.py`` builds the cells, executes them
in a scratch folder and writes the notebook. tests/test_tutorial.py checks that the committed
notebook has these cells and clean outputs; ``--no-execute`` writes the cells alone.
"""

import sys
import tempfile
from pathlib import Path

import nbformat as nbf

NOTEBOOK = Path(__file__).with_name("tutorial.ipynb")

CELLS = [
    ("markdown",
        "# cpgblocks tutorial\n\n"
        "Assemble a small diagram by script, simulate it, export it as an FMU, import the FMU "
        "back into a diagram, linearise the loop and plot its Bode diagram.\n\n"
        "The diagram: a Rowat–Selverston cell pair (eqs. 1–2 of Jouaiti & Hénaff 2019, with the "
        "input split of docs/model.md §2.2) forced by `F`, whose output `V_F − V_E` drives a "
        "first-order joint lag."),
    ("code",
        "from pathlib import Path\n"
        "\n"
        "import matplotlib.pyplot as plt\n"
        "import numpy as np\n"
        "\n"
        "from cpgblocks import Diagram\n"
        "from cpgblocks.blocks import Lag, Sum\n"
        "from cpgblocks.controllers.reference import forced_rs_pair\n"
        "\n"
        "d = Diagram('tutorial')\n"
        "d.add('pair', forced_rs_pair(eps=0.5))          # a subsystem: two RS cells\n"
        "d.add('diff', Sum('+-'))                         # V_F - V_E\n"
        "d.add('joint', Lag(), tau=0.05)                  # joint position lag, 50 ms\n"
        "d.connect('pair.VF', 'diff.u0')\n"
        "d.connect('pair.VE', 'diff.u1')\n"
        "d.connect('diff.y', 'joint.u')\n"
        "d.expose_input('F', 'pair.F')\n"
        "d.expose_output('pos', 'joint.y')\n"
        "compiled = d.compile()\n"
        "print(compiled)\n"
        "d  # a diagram shows itself: drawn from the code (Diagram.draw writes it to a file)"),
    ("markdown", "## Simulate (RK4, 1 ms) and look at every signal by name"),
    ("code",
        "def F(t):\n"
        "    return np.sin(2 * np.pi * 0.45 * t)\n"
        "\n"
        "\n"
        "res = compiled.simulate(20.0, 1e-3, inputs={'F': F})\n"
        "ax = res.plot('F', 'pos')  # matplotlib axes, units on the axes\n"
        "ax.figure.set_size_inches(8, 3)\n"
        "print(res.names[:6], res.guards_engaged)\n"
        "assert np.all(np.isfinite(res['pos']))\n"
        "res  # a result shows itself as a table of its signals"),
    ("markdown", "## Export an FMU (FMI 2.0, co-simulation and model exchange)"),
    ("code",
        "from fmpy.validation import validate_fmu\n"
        "\n"
        "from cpgblocks.fmi.export import export_diagram\n"
        "\n"
        "out = Path('tutorial_out')\n"
        "out.mkdir(exist_ok=True)\n"
        "fmu = export_diagram(d, 2, out / 'Tutorial.fmu', name='Tutorial', step=1e-3)\n"
        "problems = validate_fmu(str(fmu))\n"
        "print(fmu, 'problems:', problems)\n"
        "assert not problems"),
    ("markdown",
        "## Import it back: the FMU as a unit of a new diagram, stepped every 10 ms"),
    ("code",
        "from cpgblocks.blocks.basic import SineSource\n"
        "from cpgblocks.blocks.conditioning import SampleHold\n"
        "from cpgblocks.cosim.fmu_unit import FmuUnit\n"
        "\n"
        "host = Diagram('host')\n"
        "host.add('src', SineSource(), frequency=0.45)\n"
        "host.add('fmu', FmuUnit(fmu, period=0.01))\n"
        "host.connect('src.y', 'fmu.F')\n"
        "back = host.compile().simulate(20.0, 1e-2)\n"
        "# The same diagram with the input held over each 10 ms communication step, RK4 at the\n"
        "# FMU's internal 1 ms step: the FMU must agree to rounding. A unit's output after its\n"
        "# step at t is its value at t + 10 ms, held over [t, t + 10 ms).\n"
        "twin = Diagram('twin')\n"
        "twin.add('src', SineSource(), frequency=0.45)\n"
        "twin.add('hold', SampleHold(period=0.01))\n"
        "twin.add('plant', d)\n"
        "twin.connect('src.y', 'hold.u')\n"
        "twin.connect('hold.y', 'plant.F')\n"
        "ref = twin.compile().simulate(20.0, 1e-3, record=['plant.pos'])\n"
        "err = np.max(np.abs(back['fmu.pos'][:-1] - ref['plant.pos'][::10][1:]))\n"
        "print(f'max |FMU − diagram| = {err:.2e} rad')\n"
        "assert err < 1e-9"),
    ("markdown",
        "## Linearise at rest and plot the Bode diagram (python-control)\n\n"
        "The exact symbolic Jacobians of the fused diagram give a `control.StateSpace`."),
    ("code",
        "import control\n"
        "\n"
        "from cpgblocks.analysis.linearize import linearize\n"
        "\n"
        "x0 = {name: 0.0 for name in compiled.state_names}\n"
        "ss = linearize(compiled, x0, {'F': 0.0}, inputs=['F'], outputs=['pos'])\n"
        "print(ss.poles())\n"
        "mag, phase, omega = control.frequency_response(ss, np.logspace(-1, 2, 200))\n"
        "control.bode_plot(ss, omega=np.logspace(-1, 2, 200))\n"
        "peak = omega[np.argmax(np.abs(mag))] / (2 * np.pi)\n"
        "print(f'resonance at {peak:.3f} Hz (f0(σs = 10) ≈ 0.455 Hz)')\n"
        "assert abs(peak - 0.455) < 0.05"),
    ("markdown",
        "## A block of your own: declare it, simulate it, export it, analyse it\n\n"
        "A damped pendulum driven by a torque that saturates at `u_max` (a guard counts the "
        "steps where it does). Parameters carry a unit and a range that every value is "
        "checked against; the equations are sympy expressions, from which the Python and C "
        "code, the exact Jacobians and the FMU are derived (docs/blocks.md). From the command "
        "line the same module serves `cpgblocks simulate`, `cpgblocks fmu build --model` and "
        "`cpgblocks analyze KIND --model`."),
    ("code",
        "import sympy as sp\n"
        "\n"
        "from cpgblocks.core.declaration import Equations, Param, Port, State, SymbolicBlock\n"
        "from cpgblocks.core.functions import fmax2, fmin2\n"
        "\n"
        "\n"
        "class Pendulum(SymbolicBlock):\n"
        "    \"\"\"Damped pendulum: θ̈ = −(g/l) sin θ − c θ̇ + sat(u) / (m l²).\"\"\"\n"
        "\n"
        "    params = (Param('l', 0.5, 'm', (1e-3, 10.0), 'length'),\n"
        "              Param('m', 1.0, 'kg', (1e-3, 100.0), 'mass'),\n"
        "              Param('c', 0.5, '1/s', (0.0, 100.0), 'damping rate'),\n"
        "              Param('u_max', 2.0, 'N m', (0.0, 1e3), 'torque limit'))\n"
        "    states = (State('theta', 0.0, 'rad'), State('omega', 0.0, 'rad/s'))\n"
        "    inputs = (Port('u', unit='N m', description='torque'),)\n"
        "    outputs = (Port('theta', unit='rad'),)\n"
        "\n"
        "    def equations(self, s):\n"
        "        p, x, u = s.p, s.x, s.u.u\n"
        "        torque = fmin2(fmax2(u, -p.u_max), p.u_max)\n"
        "        return Equations(\n"
        "            der={'theta': x.omega,\n"
        "                 'omega': -9.81 / p.l * sp.sin(x.theta) - p.c * x.omega\n"
        "                 + torque / (p.m * p.l ** 2)},\n"
        "            out={'theta': x.theta},\n"
        "            guards={'torque_limit': sp.Or(u > p.u_max, u < -p.u_max)})\n"
        "\n"
        "\n"
        "pd = Diagram('pendulum')\n"
        "pd.add('p', Pendulum(), c=0.8)\n"
        "pd.expose_input('u', 'p.u')\n"
        "pd.expose_output('theta', 'p.theta')\n"
        "pres = pd.compile().simulate(10.0, 1e-3, inputs={'u': lambda t: 3 * np.sin(2 * t)})\n"
        "print('guards engaged:', pres.guards_engaged)\n"
        "assert pres.guards_engaged['p.torque_limit'] > 0"),
    ("code",
        "from cpgblocks.analysis.equilibria import find_equilibria\n"
        "from cpgblocks.analysis.frequency_response import response_at\n"
        "from cpgblocks.analysis.linearize import NumericSystem\n"
        "\n"
        "pfmu = export_diagram(pd, 3, out / 'Pendulum.fmu', name='Pendulum', step=1e-3)\n"
        "assert not validate_fmu(str(pfmu))\n"
        "num = NumericSystem(pd)\n"
        "rest = find_equilibria(num, {'u': 0.0})[0]\n"
        "closed_form = np.roots([1.0, 0.8, 9.81 / 0.5])  # λ² + cλ + g/l at θ = 0\n"
        "print('eigenvalues:', rest.eigenvalues, 'closed form:', closed_form)\n"
        "assert np.allclose(np.sort_complex(rest.eigenvalues), np.sort_complex(closed_form))\n"
        "G = linearize(pd, rest.state, {'u': 0.0}, inputs=['u'], outputs=['theta'])\n"
        "f = np.geomspace(0.1, 3.0, 200)\n"
        "H = response_at(G, f)\n"
        "fig, ax = plt.subplots(figsize=(6, 3))\n"
        "ax.loglog(f, np.abs(H))\n"
        "ax.set_xlabel('frequency (Hz)')\n"
        "ax.set_ylabel('|θ/u| (rad/N m)')\n"
        "print(f'pendulum resonance at {f[np.argmax(np.abs(H))]:.3f} Hz')"),
]
KERNEL = {"name": "python3", "display_name": "Python 3", "language": "python"}


def notebook() -> nbf.NotebookNode:
    """The tutorial's cells, unexecuted."""
    cells = [nbf.v4.new_markdown_cell(c) if kind == "markdown" else nbf.v4.new_code_cell(c)
             for kind, c in CELLS]
    return nbf.v4.new_notebook(cells=cells, metadata={"kernelspec": KERNEL})


def execute(nb: nbf.NotebookNode) -> nbf.NotebookNode:
    """Run every cell in a scratch folder (the FMUs it writes are not kept)."""
    import nbclient  # dev dependency: only the regeneration needs it

    with tempfile.TemporaryDirectory() as scratch:
        nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                resources={"metadata": {"path": scratch}}).execute()
    for cell in nb.cells:  # keep the file free of run-specific metadata
        cell.get("metadata", {}).pop("execution", None)
    return nb


if __name__ == "__main__":
    nb = notebook()
    if "--no-execute" not in sys.argv[1:]:
        nb = execute(nb)
    NOTEBOOK.write_text(nbf.writes(nb))
