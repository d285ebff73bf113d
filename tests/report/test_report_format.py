"""The report's formatting rules: numbers, complex numbers, inline code, figure captions and
legends placed off the data."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cpgblocks.analysis.figures import figure
from cpgblocks.core.figure_style import legends_off_data
from cpgblocks.report.html import Section, complex_number, number, prose
from cpgblocks.report.sections import guards_text


@pytest.mark.parametrize("value, text", [
    (0.29381, "0.2938"), (3.1714e-07, "3.171e-07"), (12345.0, "1.234e+04"), (19.654, "19.65"),
    (-0.0, "0"), (float("nan"), "–"), (1e-3, "0.001"),
])
def test_one_rule_for_numbers(value, text):
    assert number(value) == text


@pytest.mark.parametrize("re_, im, text", [
    (-0.0, 0.0, "0"), (-0.0, -0.0, "0"), (-0.5, 2.0, "-0.5+2j"), (-0.5, -2.0, "-0.5-2j"),
    (0.0, 3.0, "3j"), (-1.23456, 1e-15, "-1.235"),
])
def test_complex_numbers_never_read_minus_zero(re_, im, text):
    assert complex_number(re_, im) == text


def test_backticks_become_code_and_the_rest_is_escaped():
    assert prose("run `cpgblocks demo` if a < b") == \
        "run <code>cpgblocks demo</code> if a &lt; b"
    assert prose("a lone ` stays") == "a lone ` stays"


def test_figure_caption_is_for_the_reader(tmp_path):
    fig = Figure(figsize=(6, 3))
    FigureCanvasAgg(fig)
    png = tmp_path / "bode_servo.png"
    fig.savefig(png)
    part = Section("s", "s").figure(png, "The `servo` response.").parts[0]
    assert "<figcaption>The <code>servo</code> response.</figcaption>" in part
    assert 'title="bode_servo.png"' in part and "(bode_servo.png)" not in part


def test_legends_go_beside_the_axes():
    fig = Figure(figsize=(6, 4))
    canvas = FigureCanvasAgg(fig)
    ax = fig.subplots()
    x = np.linspace(0, 1, 50)
    ax.plot(x, x, label="rising")
    ax.plot(x, 1 - x, label="falling")
    ax.legend(loc="best", fontsize=7)
    legends_off_data(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    legend = ax.get_legend()
    assert [t.get_text() for t in legend.get_texts()] == ["rising", "falling"]
    assert legend.get_texts()[0].get_fontsize() == 7
    box, frame = legend.get_window_extent(renderer), ax.get_window_extent(renderer)
    assert box.x0 >= frame.x1  # wholly to the right of the plotted area
    assert box.x1 <= fig.bbox.x1 + 1  # and still inside the figure


def test_analysis_figures_are_at_least_six_inches_at_100_dpi():
    fig = figure(4.5, 4.5)
    w, _ = fig.get_size_inches()
    assert w >= 6 and w * fig.dpi >= 600


def test_guards_say_their_steps_and_first_time():
    m = {"guards_engaged": {"norm_H.clip": 1607, "s.rate_limit": 3},
         "guards_first_s": {"norm_H.clip": 12.34}}  # a run of before: no first time
    assert guards_text(m) == ("norm_H.clip (1607 steps, first at t = 12.34 s), "
                              "s.rate_limit (3 steps)")
    assert guards_text({"guards_engaged": {}}) == "none" == guards_text({})
