"""The C printer of the generated model code, shared by the FMUs and the native loop.

:class:`CPrinter` prints the fused system's expressions in C99; :func:`c_lines` prints a body
of items (:mod:`cpgblocks.lowering.statements`, as the C emitter
:mod:`cpgblocks.lowering.c_emitter` builds them) for one member, and :func:`lane_lines` prints
it over the SIMD lanes of the native batch kernels (:class:`LanePrinter`).
"""

from __future__ import annotations

import math

import sympy as sp
from sympy.printing.c import C99CodePrinter

from cpgblocks.lowering.nesting import nested_call
from cpgblocks.lowering.statements import ExpArrays, ExpWave, Item, Statement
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


def c_lines(items: list[Item], printer: CPrinter, exp_call: str) -> list[str]:
    """The body for one member, each wave one ``exp_call``."""
    out = []
    for it in items:
        if isinstance(it, ExpArrays):
            out.append(f"    double ea{it.tag}[{it.n}], ex{it.tag}[{it.n}];")
        elif isinstance(it, ExpWave):
            out.append(f"    {exp_call}(ea{it.tag} + {it.first}, ex{it.tag} + {it.first}, "
                       f"{it.count});")
        elif it.temporary:
            out.append(f"    const double {it.target} = {printer.doprint(it.expr)};")
        else:
            out.append(f"    {it.target} = {printer.doprint(it.expr)};")
    return out


def _segments(items: list[Item]) -> list[list[Item]]:
    """The statements between two exp waves (a wave alone in its segment)."""
    segments: list[list[Item]] = [[]]
    for it in items:
        if isinstance(it, ExpWave):
            segments += [[it], []]
        elif isinstance(it, Statement):
            segments[-1].append(it)
    return [seg for seg in segments if seg]


def _shared(segments: list[list[Item]]) -> set[str]:
    """The temporaries read by a loop other than the one defining them."""
    defined: dict[str, int] = {}
    shared: set[str] = set()
    for i, seg in enumerate(segments):
        for st in seg:
            if isinstance(st, Statement):
                shared |= {s.name for s in st.expr.free_symbols if defined.get(s.name, i) != i}
                if st.temporary:
                    defined[st.target] = i
    return shared


def lane_lines(items: list[Item]) -> list[str]:
    """The body over ``LANES`` lanes (a body of C-named symbols, as the native loop's): every
    exp wave one ``exp_x`` call over every lane, the statements between two waves one
    ``for (l…)`` loop."""
    out = [f"    double ea{it.tag}[{it.n}][LANES], ex{it.tag}[{it.n}][LANES];"
           for it in items if isinstance(it, ExpArrays)]
    segments = _segments(items)
    printer = LanePrinter(_shared(segments))
    for seg in segments:
        if isinstance(seg[0], ExpWave):
            w = seg[0]
            out.append(f"    exp_x(&ea{w.tag}[{w.first}][0], &ex{w.tag}[{w.first}][0], "
                       f"{w.count} * LANES);")
            continue
        body = []
        for st in seg:
            expr = printer.doprint(st.expr)
            if st.temporary and st.target in printer.shared:
                out.append(f"    double {st.target}[LANES];")
                body.append(f"{st.target}[l] = {expr};")
            elif st.temporary:
                body.append(f"double {st.target} = {expr};")
            else:
                body.append(f"{printer.unnamed(sp.Symbol(st.target))} = {expr};")
        out.append("    for (int l = 0; l < LANES; l++) {")
        out += [f"        {st}" for st in body]
        out.append("    }")
    return out
