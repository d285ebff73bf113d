"""Python printers of the fused system's expressions, and the namespaces their code runs in.

``scalar``: ``math`` functions on floats (one simulation); ``numpy``: ufuncs over a leading
batch axis (a batch of parameter sets).
"""

from __future__ import annotations

import math

import numpy as np
from sympy.printing.numpy import NumPyPrinter
from sympy.printing.pycode import PythonCodePrinter

from cpgblocks.lowering.nesting import nested_call

FLAVOURS = ("scalar", "numpy")


class _NestedMaxMin:
    """Max/Min of many arguments as nested calls of the binary ``MAX``/``MIN`` functions."""

    MAX = MIN = ""

    def _print_Max(self, expr):
        return nested_call(self.MAX, [self._print(a) for a in expr.args])

    def _print_Min(self, expr):
        return nested_call(self.MIN, [self._print(a) for a in expr.args])


class ScalarPrinter(_NestedMaxMin, PythonCodePrinter):
    """Python on floats: ``math`` functions, Max/Min as nested built-in ``max``/``min``."""

    MAX, MIN = "max", "min"

    def __init__(self):
        super().__init__({"fully_qualified_modules": False})


class VectorPrinter(_NestedMaxMin, NumPyPrinter):
    """numpy ufuncs over a batch axis: ``maximum``/``minimum``, ``where`` for Piecewise."""

    MAX, MIN = "maximum", "minimum"

    def __init__(self):
        super().__init__({"fully_qualified_modules": False})

    def _print_Piecewise(self, expr):
        *pairs, (last, cond) = expr.args
        out = self._print(last)
        for e, c in reversed(pairs):
            out = f"where({self._print(c)}, {self._print(e)}, {out})"
        return out

    def _print_Pow(self, expr, rational=False):
        if expr.exp == -1:
            return f"(1.0/({self._print(expr.base)}))"
        return super()._print_Pow(expr, rational)


def python_printer(flavour: str) -> PythonCodePrinter:
    """The printer of ``flavour`` (``"scalar"`` or ``"numpy"``)."""
    return ScalarPrinter() if flavour == "scalar" else VectorPrinter()


_NUMPY_NAMES = ["tanh", "exp", "log", "sqrt", "sin", "cos", "tan", "arctan", "arctan2", "arcsin",
                "arccos", "sinh", "cosh", "maximum", "minimum", "where", "less", "greater",
                "less_equal", "greater_equal", "equal", "not_equal", "logical_and", "logical_or",
                "logical_not", "select", "abs", "absolute", "sign", "heaviside", "pi", "nan",
                "count_nonzero", "floor", "ceil", "mod", "hypot", "amax", "amin"]


def python_namespace(flavour: str) -> dict:
    """The globals the generated code of ``flavour`` runs with."""
    if flavour == "scalar":
        ns = {n: getattr(math, n) for n in dir(math) if not n.startswith("_")}
        ns.update(abs=abs, max=max, min=min)
        return ns
    ns = {n: getattr(np, n) for n in _NUMPY_NAMES}
    ns["abs"] = np.abs
    ns["np"] = np
    ns["count_engaged"] = count_engaged
    return ns


def count_engaged(flags, members: int) -> int:
    """How many of a batch's ``members`` a guard engages: ``flags`` is one flag per member, or
    one flag for all of them where the guard reads nothing batched (unbatched parameters,
    shared inputs)."""
    return int(np.count_nonzero(flags)) if np.ndim(flags) else members * bool(flags)
