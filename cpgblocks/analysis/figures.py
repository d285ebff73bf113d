"""Figures of the analyses: matplotlib's object API (``Figure`` + Agg canvas), so no pyplot
state is touched, and JSON-ready complex numbers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cpgblocks.core.atomic import atomic_path
from cpgblocks.core.figure_style import legends_off_data

#: Every analysis figure is at least this wide (in) at this resolution, so a report shows it
#: at a readable size (≥ 600 px) with room for the legend beside the axes.
MIN_WIDTH, DPI = 6.5, 100


def figure(w: float = 6.0, h: float = 4.0) -> Figure:
    """A new figure of ``w`` (at least :data:`MIN_WIDTH`) × ``h`` inches on its own Agg
    canvas."""
    fig = Figure(figsize=(max(w, MIN_WIDTH), h), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: Path) -> str:
    """Lay out (legends off the data) and write ``fig`` to ``path``; returns the file name (as
    the JSON lists it)."""
    legends_off_data(fig)
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
    return Path(path).name


def complex_pairs(values) -> list[list[float]]:
    """Complex values as ``[re, im]`` pairs."""
    return [[float(np.real(v)), float(np.imag(v))] for v in values]
