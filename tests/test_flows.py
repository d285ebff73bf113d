"""``scripts/trace_flow.py`` counts what it says: distinct edges between files, climbs from a
lower layer into a higher one and re-entries into a file already entered (docs/architecture.md
draws the two flows it follows)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tracer():
    spec = importlib.util.spec_from_file_location("trace_flow", ROOT / "scripts" / "trace_flow.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("trace_flow", module)  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_the_counts_see_a_climb_and_a_re_entry():
    tf = _tracer()
    found = tf.Trace()
    for edge in [("cpgblocks/simulation/__init__.py", "cpgblocks/native/simulate.py"),
                 ("cpgblocks/native/simulate.py", "cpgblocks/core/run.py"),
                 ("cpgblocks/native/simulate.py", "cpgblocks/core/run.py"),  # counted once
                 ("cpgblocks/core/run.py", "cpgblocks/cli.py"),
                 ("cpgblocks/cli.py", "cpgblocks/native/simulate.py")]:
        found.add(*edge)
    assert len(found.edges) == 4 and len(found.files()) == 4
    assert found.climbs() == [("cpgblocks/core/run.py", "cpgblocks/cli.py")]
    assert found.reentries() == [("cpgblocks/cli.py", "cpgblocks/native/simulate.py")]
    # native/simulate.py had called into core/run.py before cli.py called back into it
    assert found.returns() == found.reentries()


def test_a_second_call_into_a_file_that_only_answers_is_a_re_entry_not_a_return():
    tf = _tracer()
    found = tf.Trace()
    for edge in [("cpgblocks/native/simulate.py", "cpgblocks/core/run.py"),
                 ("cpgblocks/native/simulate.py", "cpgblocks/core/functions.py"),
                 ("cpgblocks/core/run.py", "cpgblocks/core/functions.py"),
                 ("cpgblocks/core/functions.py", "cpgblocks/core/errors.py"),
                 ("cpgblocks/native/build.py", "cpgblocks/core/functions.py")]:
        found.add(*edge)
    assert found.reentries() == [("cpgblocks/core/run.py", "cpgblocks/core/functions.py"),
                                 ("cpgblocks/native/build.py", "cpgblocks/core/functions.py")]
    # only the last came back into functions.py after it had called out (into errors.py)
    assert found.returns() == [("cpgblocks/native/build.py", "cpgblocks/core/functions.py")]


def test_the_tracer_follows_calls_between_files():
    from cpgblocks.blocks.basic import Gain
    from cpgblocks.core.diagram import Diagram

    d = Diagram("d")
    d.add("g", Gain())
    d.expose_input("u", "g.u")
    d.expose_output("y", "g.y")
    found = _tracer().trace(lambda: d.compile(dt=0.1))
    assert ("cpgblocks/core/diagram.py", "cpgblocks/core/compile.py") in found.edges
    assert all(f.startswith("cpgblocks/") for f in found.files())
    # the one climb: the base class calling the block's own equations
    assert found.climbs() == [("cpgblocks/core/declaration.py", "cpgblocks/blocks/basic.py")]


#: The re-entries each flow may make (docs/architecture.md, "Two flows, file by file"): eight for
#: the simulation; the FMU build's ten are second callers in core (compile, declarations,
#: fmax2), of the option table, the catalog, the spec and the units.
REENTRIES = {"simulate": 8, "fmu-build": 10}


@pytest.mark.parametrize("flow", ["simulate", "fmu-build"])
def test_each_flow_climbs_at_most_three_times_and_re_enters_within_its_bound(flow):
    # the bounds of docs/architecture.md ("Two flows, file by file"), measured in a fresh
    # interpreter with an empty build cache
    found = _tracer().measure(flow)
    assert found["climbs"] <= 3, found["climb_edges"]
    assert found["reentries"] <= REENTRIES[flow], found["reentry_edges"]
