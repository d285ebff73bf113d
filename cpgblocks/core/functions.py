"""Fast binary max/min for block equations.

``sympy.Max`` re-derives its arguments' ordering each time an expression is rebuilt, at every
substitution and simplification of the fused system. Block equations may use
``sympy.Max``/``Min``; they are converted to these non-evaluating binary functions once per
block. Each prints to Python, numpy, C and LaTeX
and differentiates with Heaviside steps (for the exact Jacobians).
"""

from __future__ import annotations

import sympy as sp
from sympy.core.logic import fuzzy_and


class _Binary(sp.Function):
    nargs = 2
    _py = _np = _c = _tex = ""

    # Real arguments give a real result: keeps Abs(...) of it free of conjugate(...).
    def _eval_is_extended_real(self):
        return fuzzy_and(a.is_extended_real for a in self.args)

    def _eval_is_real(self):
        return fuzzy_and(a.is_real for a in self.args)

    def _eval_is_finite(self):
        return fuzzy_and(a.is_finite for a in self.args)

    def _eval_conjugate(self):
        if self.is_extended_real:
            return self
        return None

    def _pythoncode(self, printer):
        a, b = (printer._print(x) for x in self.args)
        return f"{self._py}({a}, {b})"

    def _numpycode(self, printer):
        a, b = (printer._print(x) for x in self.args)
        return f"{self._np}({a}, {b})"

    def _ccode(self, printer):
        a, b = (printer._print(x) for x in self.args)
        return f"{self._c}({a}, {b})"

    def _latex(self, printer, exp=None):
        a, b = (printer._print(x) for x in self.args)
        out = rf"\{self._tex}\left({a}, {b}\right)"
        return out if exp is None else rf"{out}^{{{exp}}}"

    def _eval_evalf(self, prec):
        a, b = (x.evalf(prec) for x in self.args)
        if a.is_number and b.is_number:
            return self._numeric(a, b)
        return None


class fmax2(_Binary):  # lower case: printed like the C function
    """max(a, b)."""

    _py, _np, _c, _tex = "max", "maximum", "fmax", "max"

    @staticmethod
    def _numeric(a, b):
        return a if a >= b else b

    def fdiff(self, argindex=1):
        a, b = self.args
        return sp.Heaviside(a - b) if argindex == 1 else sp.Heaviside(b - a)


class fmin2(_Binary):  # lower case: printed like the C function
    """min(a, b)."""

    _py, _np, _c, _tex = "min", "minimum", "fmin", "min"

    @staticmethod
    def _numeric(a, b):
        return a if a <= b else b

    def fdiff(self, argindex=1):
        a, b = self.args
        return sp.Heaviside(b - a) if argindex == 1 else sp.Heaviside(a - b)


def fast_minmax(expr: sp.Basic) -> sp.Basic:
    """Replace every ``Max``/``Min`` in ``expr`` by nested :class:`fmax2`/:class:`fmin2`."""

    def nest(cls, args):
        out = args[0]
        for a in args[1:]:
            out = cls(out, a)
        return out

    if not expr.has(sp.Max, sp.Min):
        return expr
    return expr.replace(
        lambda e: isinstance(e, (sp.Max, sp.Min)),
        lambda e: nest(fmax2 if isinstance(e, sp.Max) else fmin2,
                       [fast_minmax(a) for a in e.args]),
    )
