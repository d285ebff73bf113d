"""SimResult shown to a user: repr, the Jupyter table, plot, DataFrame and the CSV's units."""

from __future__ import annotations

import sys

import matplotlib
import numpy as np
import pytest

from cpgblocks import Diagram, Param, Port, State, SymbolicBlock
from cpgblocks.core.declaration import Equations
from cpgblocks.core.errors import MissingExtraError
from cpgblocks.core.result_views import header_cell, split_header
from cpgblocks.simulation.cli import parse_input

matplotlib.use("Agg")


class Tank(SymbolicBlock):
    """A tank filled at q (m³/s) through a valve: A dh/dt = q − h/R."""

    params = (Param("A", 2.0, "m^2", (1e-3, 1e3), "cross-section"),
              Param("R", 0.5, "s/m^2", (1e-3, 1e3), "valve resistance"))
    states = (State("h", 0.0, "m", "level"),)
    inputs = (Port("q", unit="m^3/s"),)
    outputs = (Port("h", unit="m"), Port("out", unit="m^3/s"))

    def equations(self, s):
        return Equations(der={"h": (s.u.q - s.x.h / s.p.R) / s.p.A},
                         out={"h": s.x.h, "out": s.x.h / s.p.R})


@pytest.fixture(scope="module")
def result():
    d = Diagram("plant")
    d.add("tank", Tank())
    d.expose_input("q", "tank.q", unit="m^3/s")
    return d.compile().simulate(2.0, 0.01, inputs={"q": 1.0}, backend="python")


def test_units_come_from_the_declaration(result):
    assert result.unit("tank.h") == "m" and result.unit("tank.out") == "m^3/s"
    assert result.unit("q") == "m^3/s" and result.unit("time") == "s"


def test_repr_names_samples_span_and_signals(result):
    text = repr(result)
    assert text.startswith("SimResult(201 samples, t = 0…2 s, 3 signals: ")
    assert "tank.h [m]" in text and "object at" not in text


def test_html_is_a_table_of_every_signal(result):
    page = result._repr_html_()
    assert page.count("<tr>") == 1 + len(result.names)  # header + one row per signal
    # the closed form at t = 2 s: h = qR(1 − exp(−t/(RA)))
    final = 0.5 * (1 - np.exp(-2.0 / 1.0))
    assert f"<td>tank.h</td><td>m</td><td>{final:.4g}</td>" in page


def test_plot_returns_the_axes_with_units(result):
    ax = result.plot("tank.h", "tank.out")
    assert ax.get_xlabel() == "time [s]"
    assert ax.get_ylabel() == "value [m, m^3/s]"
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == ["tank.h [m]", "tank.out [m^3/s]"]
    np.testing.assert_array_equal(ax.lines[0].get_ydata(), result["tank.h"])
    same = result.plot("tank.h", ax=ax)
    assert same is ax and len(ax.lines) == 3


def test_plot_of_an_unknown_signal_names_the_recorded_ones(result):
    with pytest.raises(KeyError, match="no signal 'tank.x'.*recorded: tank.h"):
        result.plot("tank.x")


def test_to_pandas_indexes_by_time_with_units(result):
    pytest.importorskip("pandas")
    frame = result.to_pandas()
    assert list(frame.columns) == result.names and frame.index.name == "time"
    np.testing.assert_array_equal(frame["tank.h"].to_numpy(), result["tank.h"])
    assert frame.attrs["units"]["tank.out"] == "m^3/s"


def test_to_pandas_without_pandas_names_the_extra(result, monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(MissingExtraError, match=r"pip install 'cpgblocks\[pandas\]'"):
        result.to_pandas()


def test_header_cells_split_back_and_elements_are_not_units():
    assert split_header(header_cell("b.p[0]", "rad")) == ("b.p[0]", "rad")
    assert split_header("b.p[0]") == ("b.p[0]", None)
    assert split_header(" time ") == ("time", None)


def test_csv_with_units_reads_back_as_a_simulate_input(result, tmp_path):
    path = result.to_csv(tmp_path / "run.csv")
    assert path.read_text().splitlines()[0] == "time [s],tank.h [m],tank.out [m^3/s],q [m^3/s]"
    name, (t, v) = parse_input(f"q=csv:{path}:tank.h", {"q": Port("q")})
    assert name == "q"
    np.testing.assert_array_equal(t, result.time)
    np.testing.assert_array_equal(v, result["tank.h"])
    plain = result.to_csv(tmp_path / "plain.csv", units=False)
    assert plain.read_text().splitlines()[0] == "time,tank.h,tank.out,q"
