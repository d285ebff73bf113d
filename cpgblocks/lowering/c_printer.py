"""The C99 printers of the fused system's expressions: one member's, shared by the FMUs and the
native loop, and its form over the SIMD lanes of the native batch kernels."""

from __future__ import annotations

import math

import sympy as sp
from sympy.printing.c import C99CodePrinter

from cpgblocks.lowering.nesting import nested_call
from cpgblocks.paths import FMUS_DIR

#: The hand-written header of inline math (max/min, tanh from one exp, the vector exp of the
#: exp waves) that every generated C file includes: FMUs' model.c and the native loop.
C_HELPERS_H = FMUS_DIR / "runtime" / "cpg_math.h"

_MAX_MIN = {"fmax2": "cpg_max", "Max": "cpg_max", "fmin2": "cpg_min", "Min": "cpg_min"}


class CPrinter(C99CodePrinter):
    """C99 with small integer powers as products and constants as double literals.

    ``names`` maps symbols to their C locations; a symbol not in it prints as
    :meth:`unnamed` decides (here: its own name)."""

    def __init__(self):
        super().__init__({"math_macros": {}})
        self.names: dict[sp.Symbol, str] = {}

    def unnamed(self, expr: sp.Symbol) -> str:
        return expr.name

    def _print_Symbol(self, expr):
        name = self.names.get(expr)
        return self.unnamed(expr) if name is None else name

    def _print(self, expr, **kwargs):
        # max/min as Python's (b > a ? b : a), inlined: faster than libm's fmax and the same
        # values as the project's generated Python (max(a, b)) even for NaN
        fn = _MAX_MIN.get(type(expr).__name__)
        if fn is not None:
            return nested_call(fn, [self._print(a) for a in expr.args])
        return super()._print(expr, **kwargs)

    def _print_Pi(self, expr):
        return repr(math.pi)

    def _print_Exp1(self, expr):
        return repr(math.e)

    def _print_Pow(self, expr, *args, **kwargs):
        if expr.exp.is_Integer and 2 <= int(expr.exp) <= 4:
            base = self.parenthesize(expr.base, 100)
            return "(" + "*".join([base] * int(expr.exp)) + ")"
        if expr.exp.is_Integer and int(expr.exp) == -2:
            base = self.parenthesize(expr.base, 100)
            return f"(1.0/({base}*{base}))"
        # y**(±1/4) (the servo's smooth saturation): two sqrt instructions instead of pow()
        if expr.exp in (sp.Rational(1, 4), sp.Rational(-1, 4)):
            root = f"sqrt(sqrt({self._print(expr.base)}))"
            return root if expr.exp > 0 else f"(1.0/{root})"
        return super()._print_Pow(expr, *args, **kwargs)

    def _print_tanh(self, expr):
        return f"cpg_tanh({self._print(expr.args[0])})"

    def _print_FAbs(self, expr):
        return f"fabs({self._print(expr.args[0])})"

    def _print_TanhE(self, expr):
        return f"cpg_tanh_e({self._print(expr.args[0])}, {self._print(expr.args[1])})"


class LanePrinter(CPrinter):
    """The shared C printer over a lane index ``l``: an array element (``x[3]``, ``ex0[2]``, a
    symbol whose name indexes) and a temporary in ``shared`` (read by a later loop) are rows of
    ``LANES`` values (``x[3][l]``); time and the loop's own temporaries are scalars. Max/min and
    ``tanh`` from its exp are the bit-mask selections of ``fmus/native/lanes.h``, ``||``/``&&``
    of comparisons are ``|``/``&`` (the same 0/1, both sides pure): no branch keeps the loop
    from vectorising."""

    _LANE_CALLS = {"fmax2": "max_x", "Max": "max_x", "fmin2": "min_x", "Min": "min_x"}

    def __init__(self, shared: set[str]):
        super().__init__()
        self.shared = shared
        self._operators = {**self._operators, "or": "|", "and": "&"}

    def unnamed(self, expr: sp.Symbol) -> str:
        name = expr.name
        return f"{name}[l]" if "[" in name or name in self.shared else name

    def _print(self, expr, **kwargs):
        fn = self._LANE_CALLS.get(type(expr).__name__)
        if fn is not None:
            return nested_call(fn, [self._print(a) for a in expr.args])
        return super()._print(expr, **kwargs)

    def _print_TanhE(self, expr):
        return f"tanh_e_x({self._print(expr.args[0])}, {self._print(expr.args[1])})"
