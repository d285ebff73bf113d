"""SSP export: fmpy's SSP reader validates it and simulates it to the project's result."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest
from fmpy.ssp.ssd import read_ssd

from cpgblocks.blocks.basic import Gain
from cpgblocks.core.diagram import Diagram
from cpgblocks.cosim.master import cosimulate
from cpgblocks.cosim.per_block import fmu_system
from cpgblocks.cosim.ssp import (
    export_ssp,
    fmpy_rows,
    project_equivalent,
    simulate_with_fmpy,
    ssp_step,
)

H = 0.01
T = 2.0


@pytest.fixture(scope="module")
def ssp(loop, cosim_out, tmp_path_factory):
    diagram, fmus = loop
    path = export_ssp(diagram, tmp_path_factory.mktemp("ssp") / "cpg_loop.ssp", step=H,
                      t_end=T, out_dir=cosim_out)
    return diagram, fmus, path


def _compare(fmpy_result, project, step) -> tuple[float, int]:
    """Max |fmpy − project| over every output connector fmpy recorded, and how many."""
    _, rows = fmpy_rows(fmpy_result, step)
    n = min(len(rows), len(project.time) - 1)
    err, count = 0.0, 0
    for name in fmpy_result.dtype.names[1:]:
        if name not in project or name in project.meta.get("ext_inputs", ()):
            continue  # input connectors (copies of outputs) and system inputs
        a = fmpy_result[name][:n]
        b = np.asarray(project[name])[1:n + 1]
        err = max(err, float(np.max(np.abs(a - b))))
        count += 1
    return err, count


def test_ssp_layout_and_schema(ssp):
    diagram, fmus, path = ssp
    ssd = read_ssd(str(path), validate=True)  # raises on a schema violation
    names = [c.name for c in ssd.system.elements]
    assert len(names) == len(diagram.flatten().leaves) == 20
    assert "cpg__E" in names and "servo" in names
    with zipfile.ZipFile(path) as zf:
        resources = {n for n in zf.namelist() if n.startswith("resources/")}
    assert resources == {f"resources/{f.name}" for f in set(fmus.values())}
    assert [c.name for c in ssd.system.connectors] == ["pos", "offset"]
    assert ssp_step(path) == H
    from fmpy.validation import validate_fmu

    for f in sorted(set(fmus.values())):
        assert validate_fmu(str(f)) == [], f.name


def test_fmpy_simulates_the_ssp_to_the_projects_result(ssp):
    diagram, fmus, path = ssp
    ref = simulate_with_fmpy(path, T, H)
    assert len(ref) >= int(T / H)
    # the project's master on the same diagram, one FMU per block, fmpy's data flow
    project = cosimulate(fmu_system(diagram, H, fmus=fmus), T, H, ordering="jacobi",
                         order="diagram", initial="zero")
    err, count = _compare(ref, project, H)
    flat = diagram.flatten()
    n_out = sum(len(leaf.block.outputs) for leaf in flat.leaves.values())
    assert count == n_out + 2 == 26  # every component output and the 2 system outputs
    assert err < 1e-9
    # the same through the SSP file itself
    err2, _ = _compare(ref, project_equivalent(path, T, H), H)
    assert err2 < 1e-9
    # and it is a co-simulation of the diagram, off the monolithic run by fmpy's zero start:
    # in the first step the servo sees cmd = 0 and moves at its rate limit, 7.34 rad/s × 10 ms
    mono = diagram.compile().simulate(T, 1e-3, record=["pos"])
    idx = np.rint(project.time / 1e-3).astype(int)
    gap = np.max(np.abs(project["pos"] - mono["pos"][idx]))
    assert gap == pytest.approx(7.33998 * H, abs=1e-9)
    # started from the units' initial outputs instead, Jacobi is within 20 mrad
    proper = cosimulate(fmu_system(diagram, H, fmus=fmus), T, H, ordering="jacobi")
    assert 1e-4 < np.max(np.abs(proper["pos"] - mono["pos"][idx])) < 0.02
    # the system output moves (the test is not comparing constants)
    assert np.ptp(ref["pos"]) > 0.05


def test_system_inputs_reach_the_components_one_step_late_in_fmpy(cosim_out, tmp_path):
    d = Diagram("gains")
    d.add("g1", Gain(), k=2.0)
    d.add("g2", Gain(), k=3.0)
    d.expose_input("F", "g1.u")
    d.connect("g1.y", "g2.u")
    d.expose_output("y", "g2.y")
    path = export_ssp(d, tmp_path / "gains.ssp", step=0.1, t_end=1.0, out_dir=cosim_out)
    ref = simulate_with_fmpy(path, 1.0, 0.1, inputs={"F": lambda t: 1.0 + t})
    proj = project_equivalent(path, 1.0, 0.1, inputs={"F": lambda t: 1.0 + t})
    err, count = _compare(ref, proj, 0.1)
    assert count == 3 and err < 1e-12  # g1.y, g2.y, y
    # fmpy's row at t = 0.3 holds y(0.4) = 6·F(0.1) (system input one step, g1 → g2 another)
    assert ref["y"][3] == pytest.approx(6.0 * 1.1)
