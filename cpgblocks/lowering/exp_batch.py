"""Batch a function body's ``exp`` calls into waves, for a vector ``exp`` (``cpg_exp_n``).

The CPG's derivative function is mostly exponentials: the sigmoids of eqs. (3)-(5), the
inhibition terms and every ``tanh`` (computed from one exp, ``cpg_tanh_e``). Each call through
libm costs a call, spilled registers and a scalar exp. Here every ``exp(a)`` becomes a symbol
whose value comes from an array filled in waves: wave L holds the exps whose arguments need only
values of waves < L, computed by one ``cpg_exp_n`` call (libmvec's two-lane exp where the build
allows it, else a loop of scalar ``exp``; the native path prints the same waves as ``cpg_exp_v``
calls, one vector width for every value). The statements are then emitted level by level, in
their original order within a level.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import sympy as sp


class TanhE(sp.Function):
    """tanh(x) given e = exp(2|x|): printed ``cpg_tanh_e(x, e)`` (``fmus/runtime/cpg_math.h``)."""

    nargs = 2


class FAbs(sp.Function):
    """|x| as C's ``fabs``, kept unevaluated (sympy's Abs rewrites powers of complex symbols
    into conjugates, which C cannot print)."""

    nargs = 1


@dataclass
class ExpBatch:
    """The exps of one function body: arguments, wave levels, and their symbols."""

    args: list[sp.Expr] = field(default_factory=list)
    levels: list[int] = field(default_factory=list)
    symbols: list[sp.Symbol] = field(default_factory=list)
    index: dict[sp.Expr, int] = field(default_factory=dict)
    level_of: dict[sp.Symbol, int] = field(default_factory=dict)

    def extract(self, expr: sp.Expr) -> tuple[sp.Expr, int]:
        """``expr`` with its exps replaced by symbols, and the wave it can run in."""
        expr = expr.replace(sp.tanh, lambda a: TanhE(a, sp.exp(2 * FAbs(a))))
        out = self._replace(expr)
        return out, self.level(out)

    def level(self, expr: sp.Expr) -> int:
        return max((self.level_of.get(s, 0) for s in expr.free_symbols), default=0)

    def assign(self, sym: sp.Symbol, level: int) -> None:
        """Record that ``sym`` (an assignment's target) is available from wave ``level``."""
        if level:
            self.level_of[sym] = level

    def _replace(self, e: sp.Expr) -> sp.Expr:
        if e.is_Atom:
            return e
        args = [self._replace(a) for a in e.args]
        if isinstance(e, sp.exp):
            arg = args[0]
            k = self.index.get(arg)
            if k is None:
                k = self.index[arg] = len(self.args)
                sym = sp.Symbol(f"_ex{k}")
                self.args.append(arg)
                self.levels.append(self.level(arg) + 1)
                self.symbols.append(sym)
                self.level_of[sym] = self.levels[k]
            return self.symbols[k]
        return e.func(*args) if args != list(e.args) else e

    def waves(self) -> tuple[list[list[int]], dict[int, int]]:
        """Exp indices by wave (wave 1 first), and each exp's position in the C arrays
        (``ea``/``ex``), where every wave is one contiguous run."""
        top = max(self.levels, default=0)
        waves = [[k for k, lv in enumerate(self.levels) if lv == L] for L in range(1, top + 1)]
        return waves, {k: j for j, k in enumerate(k for wave in waves for k in wave)}
