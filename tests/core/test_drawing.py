"""Diagrams that show themselves: reprs, Graphviz text, SVG/PNG pictures and Jupyter's HTML."""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from cpgblocks import Diagram, Param, Port, SampledBlock, State, SymbolicBlock
from cpgblocks.core import drawing
from cpgblocks.core.declaration import Equations
from cpgblocks.core.errors import DiagramError

SVG = "{http://www.w3.org/2000/svg}"


class Heater(SymbolicBlock):
    """Room temperature: C dT/dt = P − (T − T_out)/R."""

    params = (Param("C", 10.0, "J/K", (1e-3, 1e6), "heat capacity"),
              Param("R", 2.0, "K/W", (1e-3, 1e3), "wall resistance"))
    states = (State("T", 20.0, "degC"),)
    inputs = (Port("P", unit="W"),)
    outputs = (Port("T", unit="degC"),)

    def equations(self, s):
        return Equations(der={"T": (s.u.P - s.x.T / s.p.R) / s.p.C}, out={"T": s.x.T})


class Thermostat(SampledBlock):
    """On/off controller sampled every 50 ms."""

    params = (Param("setpoint", 21.0, "degC"),)
    inputs = (Port("T", unit="degC"),)
    outputs = (Port("P", unit="W"),)

    def initial_state(self, params, batch):
        return np.zeros((batch, 1))

    def update(self, state, u, t, params):
        return np.where(u["T"] < params["setpoint"].reshape(-1, 1), 100.0, 0.0)

    def output(self, state, params):
        return {"P": state}


def room() -> Diagram:
    """A subsystem (the room) with a sampled controller outside it, in a loop."""
    inner = Diagram("room")
    inner.add("air", Heater())
    inner.expose_input("P", "air.P", unit="W")
    inner.expose_output("T", "air.T")
    d = Diagram("house")
    d.add("room", inner)
    d.add("ctl", Thermostat(0.05))
    d.connect("room.T", "ctl.T")
    d.connect("ctl.P", "room.P")
    d.expose_output("T", "room.T")
    return d


def test_reprs_name_ports_units_and_sizes():
    d = room()
    assert repr(Heater()) == ("Heater(inputs P [W]; outputs T [degC]; params C=10 J/K, "
                              "R=2 K/W; states T)")
    assert "every 0.05 s" in repr(Thermostat(0.05))
    assert repr(d) == ("Diagram('house': 2 blocks (room: room, ctl: Thermostat); inputs none; "
                       "outputs T [degC]; 2 connections)")
    text = repr(d.compile(0.01))
    assert text.startswith("CompiledDiagram('house': 2 leaf blocks, 1 states, 3 parameters")
    assert "sampled ctl every 0.05 s" in text and "object at" not in text


def test_dot_has_clusters_the_sampled_period_and_every_edge():
    dot = room().to_dot()
    assert dot.startswith('digraph "house" {') and dot.rstrip().endswith("}")
    assert dot.count("{") == dot.count("}")
    assert 'subgraph "cluster_room"' in dot
    assert '"ctl" [label="ctl\\nThermostat\\nevery 50 ms", shape=box, style="rounded,dashed"]' \
        in dot
    edges = [line.strip() for line in dot.splitlines() if "->" in line]
    assert edges == ['"ctl" -> "room.air" [label="P → P"];',
                     '"room.air" -> "ctl" [label="T → T"];',
                     '"room.air" -> "out:T" [label="T"];']


def test_depth_collapses_subsystems_to_one_box():
    dot = room().to_dot(depth=0)
    assert '"room" [label="room\\nsubsystem, 1 blocks", shape=box3d]' in dot
    assert "cluster_room" not in dot and '"ctl" -> "room"' in dot


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz is not installed")
def test_graphviz_reads_the_text(tmp_path):
    path = room().draw(tmp_path / "g.svg", engine="graphviz")
    assert ET.parse(path).getroot().tag == f"{SVG}svg"


def test_plain_svg_boxes_cluster_and_dashed_sampled_block(tmp_path):
    path = room().draw(tmp_path / "house.svg", engine="plain")
    root = ET.parse(path).getroot()
    rects = root.findall(f"{SVG}rect")
    assert len(rects) == 1 + 3  # the room cluster, air, ctl, the output T
    dashed = [r for r in rects if r.get("stroke-dasharray")]
    assert len(dashed) == 1
    texts = [t.text for t in root.iter(f"{SVG}text")]
    assert "room" in texts and "every 50 ms" in texts and "Heater" in texts
    assert len(root.findall(f"{SVG}path")) == 3
    lay = drawing.layout(room())
    x0, y0, x1, y1 = lay.clusters["room"]
    ax, ay = lay.xy["room.air"]
    assert x0 < ax and ax + drawing.BOX_W < x1 and y0 < ay and ay + drawing.BOX_H < y1
    assert not (x0 < lay.xy["ctl"][0] < x1 and y0 < lay.xy["ctl"][1] < y1)


def test_plain_png_has_the_layout_size(tmp_path):
    path = room().draw(tmp_path / "house.png", engine="plain")
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert (width, height) == tuple(round(v) for v in drawing.layout(room()).size)


def test_bad_suffix_and_engine_are_refused(tmp_path, monkeypatch):
    with pytest.raises(DiagramError, match=r"suffix '.pdf'; allowed: .svg, .png"):
        room().draw(tmp_path / "x.pdf")
    with pytest.raises(DiagramError, match=r"engine 'neato' unknown; allowed: auto"):
        room().draw(tmp_path / "x.svg", engine="neato")
    monkeypatch.setattr(drawing.shutil, "which", lambda _name: None)
    with pytest.raises(DiagramError, match="needs Graphviz's dot on PATH"):
        room().draw(tmp_path / "x.svg", engine="graphviz")
    assert not list(tmp_path.iterdir())


def test_jupyter_shows_the_diagram_as_inline_svg(monkeypatch):
    monkeypatch.setattr(drawing.shutil, "which", lambda _name: None)
    page = room()._repr_html_()
    assert page.startswith("<div><svg") and "every 50 ms" in page
