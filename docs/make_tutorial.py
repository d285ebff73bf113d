"""Regenerate docs/tutorial.ipynb (cells only; the tests execute it)."""

from pathlib import Path

import nbformat as nbf

cells = [
    nbf.v4.new_markdown_cell(
        "# cpgblocks tutorial\n\n"
        "Assemble a small diagram by script, simulate it, export it as an FMU, import the FMU "
        "back into a diagram, linearise the loop and plot its Bode diagram.\n\n"
        "The diagram: a Rowat–Selverston cell pair (eqs. 1–2 of Jouaiti & Hénaff 2019, with the "
        "input split of MODEL_NOTES.md) forced by `F`, whose output `V_F − V_E` drives a "
        "first-order joint lag."),
    nbf.v4.new_code_cell(
        "from pathlib import Path\n"
        "\n"
        "import matplotlib.pyplot as plt\n"
        "import numpy as np\n"
        "\n"
        "from cpgblocks import Diagram\n"
        "from cpgblocks.blocks.basic import Lag, Sum\n"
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
        "compiled.state_names"),
    nbf.v4.new_markdown_cell("## Simulate (RK4, 1 ms) and look at every signal by name"),
    nbf.v4.new_code_cell(
        "def F(t):\n"
        "    return np.sin(2 * np.pi * 0.45 * t)\n"
        "\n"
        "\n"
        "res = compiled.simulate(20.0, 1e-3, inputs={'F': F})\n"
        "fig, ax = plt.subplots(figsize=(8, 3))\n"
        "ax.plot(res.time, res['F'], label='F')\n"
        "ax.plot(res.time, res['pos'], label='joint position')\n"
        "ax.legend()\n"
        "ax.set_xlabel('time (s)')\n"
        "print(res.names[:6], res.guards_engaged)\n"
        "assert np.all(np.isfinite(res['pos']))"),
    nbf.v4.new_markdown_cell("## Export an FMU (FMI 2.0, co-simulation and model exchange)"),
    nbf.v4.new_code_cell(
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
    nbf.v4.new_markdown_cell(
        "## Import it back: the FMU as a unit of a new diagram, stepped every 10 ms"),
    nbf.v4.new_code_cell(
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
    nbf.v4.new_markdown_cell(
        "## Linearise at rest and plot the Bode diagram (python-control)\n\n"
        "The exact symbolic Jacobians of the fused diagram give a `control.StateSpace`."),
    nbf.v4.new_code_cell(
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
]
nb = nbf.v4.new_notebook(cells=cells, metadata={
    "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}})
Path(__file__).with_name("tutorial.ipynb").write_text(nbf.writes(nb))
