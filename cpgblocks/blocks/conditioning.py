"""Signal conditioning between the camera and the CPGs (Jouaiti & Hénaff 2019, §III-C, §IV-A).

camera (10 fps) ─▶ :class:`SampleHold` ─▶ :class:`LowPass` (5 Hz) ─▶ :class:`InputNormalizer`
─▶ CPG, and :class:`WindowRange` (max − min over the last 1 s) for the output weight of eq. (10).

The 5 Hz low-pass is the Nyquist frequency of a 10 fps stream, so it only makes sense after the
camera sample is held at the controller's rate (docs/model.md §2.9): the hold makes a
staircase at the controller rate, the filter rounds its steps off.
"""

from __future__ import annotations

import math

import sympy as sp

from cpgblocks.core.declaration import Equations, Param, Port, State, SymbolicBlock
from cpgblocks.core.discrete import (
    Discrete,
    DiscreteBlock,
    Invariant,
    Step,
    Store,
    WindowMax,
    WindowMin,
)
from cpgblocks.core.errors import ParameterError, check_choice
from cpgblocks.core.functions import fmax2, fmin2

NORMALIZER_MODES = ("fixed", "window")


class InputNormalizer(SymbolicBlock):
    """Maps the input to [−1, 1] (§III-C: "the input signal is normalized so that it is always
    between −1 and 1").

    ``mode="fixed"`` (default): an affine map of the known input span [lo, hi] onto [−1, 1],
    then a clip: ``y = clip(2 (u − lo)/(hi − lo) − 1, −1, 1)``. The camera's image coordinate
    (0 … 640 px) takes lo = 0, hi = 640; the scenarios already give [−1, 1] (lo = −1, hi = 1,
    the default, makes the block a clip). Guard ``clip`` counts the steps outside [lo, hi].

    ``mode="window"``: an adaptive map of the span seen over a moving window, given on the inputs
    ``max`` and ``min`` (from a :class:`WindowRange`):
    ``y = clip((2u − max − min)/max(max − min, span_min), −1, 1)``. A signal whose span is
    below ``span_min`` is divided by ``span_min`` instead (guard ``span_floor``), so a still
    input stays near 0 instead of blowing up its noise.

    ``unit`` is the unit of the input (``lo``, ``hi``, ``span_min``, ``max`` and ``min`` too;
    ``1`` by default, ``rad`` to normalise an angle): the output is a pure number.
    """

    outputs = (Port("y", description="normalised input in [−1, 1]"),)

    def __init__(self, mode: str = "fixed", unit: str = "1"):
        self.mode = check_choice("InputNormalizer: mode", mode, NORMALIZER_MODES)
        self.unit = unit
        if mode == "fixed":
            self.params = (
                Param("lo", -1.0, unit, (-1e9, 1e9), "input value mapped to −1"),
                Param("hi", 1.0, unit, (-1e9, 1e9), "input value mapped to +1"),
            )
            self.inputs = (Port("u", unit=unit, description="raw input"),)
        else:
            self.params = (
                Param("span_min", 0.05, unit, (1e-9, 1e9), "smallest span used as divisor"),
            )
            self.inputs = (
                Port("u", unit=unit, description="raw input"),
                Port("max", unit=unit, description="max of u over the window"),
                Port("min", unit=unit, description="min of u over the window"),
            )

    def equations(self, s):
        p, u = s.p, s.u
        if self.mode == "fixed":
            z = 2 * (u.u - p.lo) / (p.hi - p.lo) - 1
            guards = {"clip": sp.Or(z < -1, z > 1)}
        else:
            span = u.max - u.min
            z = (2 * u.u - u.max - u.min) / fmax2(span, p.span_min)
            guards = {"span_floor": span < p.span_min}
        return Equations(der={}, out={"y": fmin2(fmax2(z, -1), 1)}, guards=guards)


class LowPass(SymbolicBlock):
    """Low-pass filter, cut-off ``fc`` = 5 Hz (§IV-A), Butterworth of order 1 or 2.

    Order 2 (default): ÿ = ωc² (u − y) − √2 ωc ẏ, ωc = 2π fc (−3 dB at fc, −40 dB/decade).
    Order 1: ẏ = ωc (u − y). Unit gain at DC. At dt = 10 ms, ωc·dt = 0.31: well inside RK4's
    stability region.
    """

    params = (Param("fc", 5.0, "Hz", (1e-3, 1e4), "cut-off frequency"),)
    inputs = (Port("u", description="input"),)
    outputs = (Port("y", description="filtered output"),)

    def __init__(self, order: int = 2):
        if order not in (1, 2):
            raise ParameterError(f"LowPass: order {order!r} must be 1 or 2")
        self.order = order
        if order == 2:
            self.states = (State("y", 0.0, description="output"),
                           State("yd", 0.0, description="output rate"))
        else:
            self.states = (State("y", 0.0, description="output"),)

    def equations(self, s):
        p, x, u = s.p, s.x, s.u
        w = 2 * sp.pi * p.fc
        if self.order == 2:
            der = {"y": x.yd, "yd": w**2 * (u.u - x.y) - sp.sqrt(2) * w * x.yd}
        else:
            der = {"y": w * (u.u - x.y)}
        return Equations(der=der, out={"y": x.y})


class Saturation(SymbolicBlock):
    """Clip: y = min(max(u, lower), upper); guard ``clip`` while u is outside the limits."""

    params = (
        Param("lower", -1.0, "1", description="lower limit"),
        Param("upper", 1.0, "1", description="upper limit"),
    )
    inputs = (Port("u"),)
    outputs = (Port("y"),)

    def equations(self, s):
        p, u = s.p, s.u
        return Equations(der={}, out={"y": fmin2(fmax2(u.u, p.lower), p.upper)},
                         guards={"clip": sp.Or(u.u < p.lower, u.u > p.upper)})


def _check_period(owner: str, name: str, value) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ParameterError(f"block {owner}: {name} = {value!r} must be a positive number of s")
    return float(value)


class SampleHold(DiscreteBlock):
    """Zero-order hold of ``u`` every ``period`` s (the camera's frame period, 0.1 s at 10 fps).

    Output ``y`` is the last sample, ``y0`` before the first hit (at t = 0).
    """

    params = (Param("y0", 0.0, "1", description="output before the first sample"),)
    inputs = (Port("u", description="sampled input"),)
    outputs = (Port("y", description="held sample"),)
    discrete = (Discrete("held", 1, start="y0", description="the last sample"),)

    def __init__(self, period: float = 0.1):
        super().__init__(_check_period("SampleHold", "period", period))

    def step(self, s):
        return Step(update={"held": [s.u.u]}, out={"y": s.d.held[0]})


class WindowRange(DiscreteBlock):
    """max − min of ``u`` over the last ``window`` s (eq. 10), sampled every ``period`` s.

    A ring buffer holds the last n = round(window/period) samples (100 at 1 s / 10 ms). Before
    the buffer is full the extremes are those of the samples seen so far; before the first hit
    every output is 0. Outputs: ``range`` (max − min), ``max``, ``min``, all in the ``unit`` of
    the input (``1`` by default).
    """

    def __init__(self, window: float = 1.0, period: float = 0.01, unit: str = "1"):
        self.unit = unit
        self.inputs = (Port("u", unit=unit, description="signal whose range is measured"),)
        self.outputs = (
            Port("range", unit=unit, description="max − min over the window"),
            Port("max", unit=unit, description="max over the window"),
            Port("min", unit=unit, description="min over the window"),
        )
        period = _check_period("WindowRange", "period", period)
        window = _check_period("WindowRange", "window", window)
        n = int(round(window / period))
        if n < 1 or abs(n * period - window) > 1e-9 * max(1.0, window):
            raise ParameterError(
                f"block WindowRange: window {window!r} s must be a positive multiple of the "
                f"period {period!r} s"
            )
        super().__init__(period)
        self.window = window
        self.n = n
        self.discrete = (
            Discrete("buf", n, description="the last n samples, a ring buffer"),
            Discrete("count", integer=True, range=(0, n), description="samples so far, up to n"),
            Discrete("head", integer=True, range=(0, n - 1), description="next write position"),
        )

    def step(self, s):
        d, n = s.d, self.n
        hi, lo = WindowMax(d.buf, d.count, d.head), WindowMin(d.buf, d.count, d.head)
        return Step(
            update={"buf": Store(d.head, s.u.u), "head": sp.Mod(d.head + 1, n),
                    "count": sp.Min(d.count + 1, n)},
            out={"range": hi - lo, "max": hi, "min": lo},
            # the buffer fills from 0, so its head is the count until it is full
            invariants=[Invariant(sp.Or(d.count >= n, sp.Eq(d.head, d.count)),
                                  f"until the buffer of {n} is full the head equals the count")],
        )
