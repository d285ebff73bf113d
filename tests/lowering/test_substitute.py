"""``substitute``: sympy's ``xreplace`` without evaluating the inequalities it rebuilds."""

from __future__ import annotations

import sympy as sp

from cpgblocks.lowering.hoisting import substitute

x, y, z, a = sp.symbols("x y z a")
u = sp.Symbol("u", real=True)


def test_it_builds_what_xreplace_builds():
    mapping = {x: u + 1, y: sp.exp(z) * a}
    for e in (x + y, sp.tanh(x * y) - z, sp.Piecewise((x, y < 1), (y, True)),
              sp.Max(x, y, 0) + sp.Min(z, x), (x**2 < y**2) | sp.Eq(z, 3), sp.Ge(x, a)):
        assert substitute(e, mapping) == e.xreplace(mapping)
    assert substitute(x + z, {}) == x + z


def test_an_inequality_is_rebuilt_unevaluated():
    # evaluated, a comparison of two numbers would become a boolean; unevaluated it keeps its
    # sides (the generated code evaluates it), and nothing asks whether a side is real
    out = substitute(sp.StrictLessThan(x, y), {x: sp.Integer(2), y: sp.Integer(1)})
    assert isinstance(out, sp.StrictLessThan) and (out.lhs, out.rhs) == (2, 1)
