"""One figure style for every PNG the project writes: legends placed off the data.

Works on a matplotlib ``Figure`` it is given, so it imports nothing from matplotlib.
"""

from __future__ import annotations

#: Where a legend goes: to the right of its axes, top aligned, outside the plotted area.
OUTSIDE = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0,
           "frameon": False}


def legends_off_data(fig) -> None:
    """Move every legend of ``fig`` outside its axes (same entries and font size), then lay
    the figure out again so the legends fit."""
    for ax in fig.axes:
        legend = ax.get_legend()
        if legend is None:
            continue
        texts = legend.get_texts()
        size = texts[0].get_fontsize() if texts else None
        ax.legend(legend.legend_handles, [t.get_text() for t in texts], fontsize=size,
                  **OUTSIDE)
    fig.tight_layout()
