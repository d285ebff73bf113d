"""Pixel <-> normalised hand coordinates.

Pixels follow the image convention: origin at the centre of the top-left pixel, ``px_x`` to the
right, ``px_y`` downwards. Normalised coordinates follow the controller's convention (the
paper's F_H, F_V in [-1, 1]): ``x`` to the right, ``y`` upwards, (0, 0) at the image centre.
A margin ``edge_margin`` (fraction of each half-size) is kept on every side, so that a hand at
x = ±1 still lies wholly inside the frame:

    x = (px_x - (W - 1)/2) / ((1 - m) (W - 1)/2),   y = -(px_y - (H - 1)/2) / ((1 - m) (H - 1)/2)

then clipped to [-1, 1].
"""

from __future__ import annotations

import numpy as np

__all__ = ["to_normalised", "to_pixels"]


def _half(size: tuple[int, int], edge_margin: float) -> tuple[float, float, float, float]:
    width, height = size
    cx, cy = (width - 1) / 2.0, (height - 1) / 2.0
    return cx, cy, (1.0 - edge_margin) * cx, (1.0 - edge_margin) * cy


def to_pixels(x, y, size: tuple[int, int], edge_margin: float = 0.2):
    """Normalised (x right, y up) -> pixel (px_x right, px_y down) for a ``size = (W, H)`` image."""
    cx, cy, hx, hy = _half(size, edge_margin)
    return cx + np.asarray(x, dtype=float) * hx, cy - np.asarray(y, dtype=float) * hy


def to_normalised(px_x, px_y, size: tuple[int, int], edge_margin: float = 0.2):
    """Pixel -> normalised, clipped to [-1, 1] (inverse of :func:`to_pixels` inside the range)."""
    cx, cy, hx, hy = _half(size, edge_margin)
    x = np.clip((np.asarray(px_x, dtype=float) - cx) / hx, -1.0, 1.0)
    y = np.clip(-(np.asarray(px_y, dtype=float) - cy) / hy, -1.0, 1.0)
    return x, y
