"""docs/tutorial.ipynb runs clean, top to bottom (its cells assert their own numbers), and the
committed notebook is the one docs/make_tutorial.py makes, with its outputs."""

import base64
import runpy
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOK = Path(__file__).resolve().parents[1] / "docs" / "tutorial.ipynb"
GENERATOR = NOTEBOOK.with_name("make_tutorial.py")


def test_committed_notebook_has_the_generators_cells():
    made = runpy.run_path(str(GENERATOR))["notebook"]()
    committed = nbformat.read(NOTEBOOK, as_version=4)
    assert [(c.cell_type, c.source) for c in committed.cells] == \
        [(c.cell_type, c.source) for c in made.cells], \
        "docs/tutorial.ipynb is stale: run python docs/make_tutorial.py"


def test_committed_notebook_shows_its_outputs():
    """A reader who does not run it sees every code cell's output and the figures."""
    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1))
    assert all(c.outputs for c in code), "a code cell without output: regenerate the notebook"
    outputs = [o for c in code for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    pngs = [base64.b64decode(o.data["image/png"]) for o in outputs if "image/png" in o.get(
        "data", {})]
    assert len(pngs) >= 3 and all(p[:8] == b"\x89PNG\r\n\x1a\n" and len(p) > 5000 for p in pngs)
    html = [o.data["text/html"] for o in outputs if "text/html" in o.get("data", {})]
    assert any("<svg" in h for h in html)  # the diagram, drawn
    assert any("<table>" in h and "joint.y" in h for h in html)  # the result's signals


@pytest.mark.slow
def test_tutorial_notebook_runs_clean(tmp_path):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "problems: []" in text and "resonance at" in text
    assert "pendulum resonance at" in text
    assert (tmp_path / "tutorial_out" / "Tutorial.fmu").is_file()
    assert (tmp_path / "tutorial_out" / "Pendulum.fmu").is_file()
