"""Input builders of a sweep: the inputs of a chunk of points, ``(points, t_end, dt) -> inputs``."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from cpgblocks.scenarios import ScenarioOptions, hand_trajectories
from cpgblocks.simulation.cli import parse_input


def scenario_inputs(points: Sequence[dict], t_end: float, dt: float) -> dict:
    """``F_H``/``F_V`` of each point's scenario (default ``"frequency"``) on the step grid.

    Options come from ``"scenario.<field>"`` keys (:class:`ScenarioOptions`); the duration is
    ``t_end``. Returns ``(t, values)`` inputs with a batch axis when the points' motions differ;
    a column is :func:`~cpgblocks.scenarios.hand_trajectory` of its point, built for the whole
    chunk at once (:func:`~cpgblocks.scenarios.hand_trajectories`).
    """
    t = np.arange(int(round(t_end / dt)) + 2) * dt
    names, options = [], []
    for pt in points:
        opts = {k.split(".", 1)[1]: v for k, v in pt.items() if k.startswith("scenario.")}
        opts.setdefault("duration", float(t_end))
        names.append(pt.get("scenario", "frequency"))
        options.append(ScenarioOptions(**opts))
    if all(n == names[0] and o == options[0] for n, o in zip(names, options, strict=True)):
        # one motion for every point (a grid of model parameters): no batch axis
        fh, fv = hand_trajectories(names[:1], t, options[:1])
        return {"F_H": (t, fh[:, 0]), "F_V": (t, fv[:, 0])}
    fh, fv = hand_trajectories(names, t, options)
    h = (t, fh)
    if all(n == "frequency" for n in names):  # F_V = F_H: one input, gridded and stored once
        return {"F_H": h, "F_V": h}
    return {"F_H": h, "F_V": (t, fv)}


def forcing_inputs(points: Sequence[dict], t_end: float, dt: float) -> dict:
    """``F = amplitude·sin(2π·hz·t)`` per point (keys ``"forcing.hz"``, default 0.5 Hz, and
    ``"forcing.amplitude"``, default 1): the forced RS pair's input, e.g. for Arnold tongues."""
    t = np.arange(int(round(t_end / dt)) + 2) * dt
    cols = [pt.get("forcing.amplitude", 1.0) * np.sin(2 * np.pi * pt.get("forcing.hz", 0.5) * t)
            for pt in points]
    return {"F": (t, cols[0] if len(points) == 1 else np.stack(cols, -1))}


def expression_inputs(diagram, exprs: dict) -> dict:
    """Inputs of ``diagram`` from ``{name: EXPR}`` in the grammar of ``simulate --input``
    (numbers pass through). A sweep carries the expressions, not the functions they become,
    so its job pickles to every worker and hashes into its checkpoint key."""
    ports = {p.name: p for p in diagram.inputs}
    return dict(parse_input(f"{k}={v}", ports) if isinstance(v, str) else (k, v)
                for k, v in exprs.items())
