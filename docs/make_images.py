"""Regenerate the pictures of docs/ and the README (docs/img/) and the block catalog table of
docs/blocks.md, from the code: ``python docs/make_images.py``. tests/blocks/test_block_library.py
checks that the table is current and the pictures are there."""

import re
from pathlib import Path

import matplotlib
import numpy as np

from cpgblocks import Diagram
from cpgblocks.blocks import Gain, Lag
from cpgblocks.controllers.joint_cpg import joint_cpg
from cpgblocks.controllers.pepper_left_arm import pepper_left_arm
from cpgblocks.library.catalog import catalog_markdown

DOCS = Path(__file__).resolve().parent
IMG = DOCS / "img"
#: The catalog table's place in docs/blocks.md.
START, END = "<!-- catalog: docs/make_images.py -->\n", "<!-- end of catalog -->\n"


def readme_example() -> Diagram:
    """The README's diagram by script."""
    d = Diagram("demo")
    d.add("lag", Lag(), tau=0.2)
    d.add("k", Gain(), k=2.0)
    d.connect("lag.y", "k.u")
    d.expose_input("u", "lag.u")
    return d


def main() -> None:
    matplotlib.use("Agg")
    IMG.mkdir(exist_ok=True)
    d = readme_example()
    res = d.compile().simulate(2.0, 1e-3, inputs={"u": np.sin}, backend="python")
    ax = res.plot("u", "lag.y", "k.y")
    ax.set_title("the README's diagram: SimResult.plot('u', 'lag.y', 'k.y')")
    ax.figure.savefig(IMG / "readme_plot.png", dpi=100)
    pepper_left_arm().draw(IMG / "pepper_left_arm.svg", depth=0)
    joint_cpg().draw(IMG / "joint_cpg.svg")
    page = DOCS / "blocks.md"
    text = page.read_text()
    table = START + catalog_markdown() + END
    if START in text:
        text = re.sub(re.escape(START) + ".*?" + re.escape(END), lambda _m: table, text,
                      flags=re.S)
    else:
        text = text.rstrip("\n") + "\n\n" + table
    page.write_text(text)


if __name__ == "__main__":
    main()
