"""The first Lyapunov coefficient at a Hopf point: super- or subcritical.

Kuznetsov, *Elements of Applied Bifurcation Theory* (3rd ed., 2004), eq. (3.20): with
A q = iω q, Aᵀ p = −iω p, ⟨q, q⟩ = ⟨p, q⟩ = 1 (⟨a, b⟩ = āᵀ b),

    l1 = Re[⟨p, C(q,q,q̄)⟩ − 2⟨p, B(q, A⁻¹B(q,q̄))⟩ + ⟨p, B(q̄, (2iω − A)⁻¹B(q,q))⟩] / (2ω)

where B and C are the second and third derivatives of f at the equilibrium. l1 < 0: a stable
cycle is born on the unstable side (supercritical); l1 > 0: an unstable cycle exists on the
stable side (subcritical). B and C are central differences of the exact Jacobian A(x) with a
step h = 1e-4·max(1, |x|∞): B to O(h²) and C to O(h²) plus a rounding of ~1e-16·|A|/h².

The verdict is ``undetermined`` where these derivatives say nothing: at an equilibrium within
the stencil of a kink (``max``, ``min``, ``abs``, ``sign``, a step or a piecewise branch), or
when l1 vanishes against its own terms (a field linear near the equilibrium, as a piecewise
linear model's, or a degenerate point such as van der Pol's μ = 0), since the cycle's amplitude
is then set by what lies beyond the cubic terms.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from cpgblocks.analysis.linearize import NumericSystem
from cpgblocks.core.functions import fmax2, fmin2

STEP = 1e-4
#: |l1| below this fraction of the sum of its terms' moduli is "no cubic information".
DEGENERATE = 1e-6
_KINKS = (fmax2, fmin2, sp.Abs, sp.sign, sp.Heaviside, sp.floor, sp.ceiling)


def kink_arguments(num: NumericSystem) -> list[sp.Expr]:
    """The arguments whose sign change is a kink of f: a − b of max(a, b), x of |x|, …"""
    f, _ = num.system.expanded
    args = []
    for atom in sp.Matrix(list(f)).atoms(*_KINKS, sp.Piecewise):
        if isinstance(atom, (fmax2, fmin2)):
            args.append(atom.args[0] - atom.args[1])
        elif isinstance(atom, sp.Piecewise):
            args += [c.lhs - c.rhs for _, c in atom.args if isinstance(c, sp.Rel)]
        else:
            args.append(atom.args[0])
    return args


def _near_kink(num: NumericSystem, x, u, p, h: float) -> bool:
    args = kink_arguments(num)
    if not args:
        return False
    sysm = num.system
    syms = [sysm.t, [s.symbol for s in sysm.states],
            [s.symbol for s in sysm.inputs + sysm.held], [q.symbol for q in sysm.params]]
    fn = sp.lambdify(syms, args, modules="numpy")
    vals = np.abs(np.asarray(fn(0.0, list(x), list(u), list(p)), float))
    return bool(np.any(vals <= 10 * h))


def _directional(num, x, u, p, h):
    def dA(v):  # d/ds A(x + s v) at s = 0, v complex (by linearity)
        def real(r):
            return (num.A(0.0, x + h * r, u, p) - num.A(0.0, x - h * r, u, p)) / (2 * h)
        return real(v.real) + 1j * real(v.imag)

    def ddA(v, w):
        def real(r, s):
            return (num.A(0.0, x + h * (r + s), u, p) - num.A(0.0, x + h * (r - s), u, p)
                    - num.A(0.0, x - h * (r - s), u, p) + num.A(0.0, x - h * (r + s), u, p)
                    ) / (4 * h * h)
        return (real(v.real, w.real) - real(v.imag, w.imag)
                + 1j * (real(v.real, w.imag) + real(v.imag, w.real)))

    return (lambda a, b: dA(b) @ a), (lambda a, b, c: ddA(b, c) @ a)


def first_lyapunov(num: NumericSystem, x, u, p, omega: float) -> dict:
    """``{"l1", "criticality", "reason"}`` at the Hopf point ``x`` with crossing frequency ω."""
    x = np.asarray(x, float)
    h = STEP * max(1.0, float(np.max(np.abs(x))) if len(x) else 1.0)
    if _near_kink(num, x, u, p, h):
        return {"l1": None, "criticality": "undetermined",
                "reason": "the equilibrium sits on a kink (max/min/abs/step) of the model"}
    A = num.A(0.0, x, u, p)
    lam, vr = np.linalg.eig(A)
    q = vr[:, np.argmin(np.abs(lam - 1j * omega))]
    q = q / np.linalg.norm(q)
    lt, vl = np.linalg.eig(A.T)
    pv = vl[:, np.argmin(np.abs(lt + 1j * omega))]
    pv = pv / np.conj(np.vdot(pv, q))
    B, C = _directional(num, x, u, p, h)
    n = len(x)
    terms = (np.vdot(pv, C(q, q, q.conj())),
             -2 * np.vdot(pv, B(q, np.linalg.solve(A, B(q, q.conj())))),
             np.vdot(pv, B(q.conj(), np.linalg.solve(2j * omega * np.eye(n) - A, B(q, q)))))
    l1 = float(np.real(sum(terms))) / (2 * omega)
    size = sum(abs(t) for t in terms) / (2 * omega)
    if not abs(l1) > DEGENERATE * size + 1e-12 * max(1.0, float(np.max(np.abs(A)))):
        return {"l1": l1, "criticality": "undetermined",
                "reason": "l1 vanishes to the precision of the derivatives (the field is "
                          "linear near the equilibrium, or the point is degenerate): the "
                          "cycle's amplitude is set by terms beyond the cubic ones, e.g. a kink"}
    return {"l1": l1, "criticality": "supercritical" if l1 < 0 else "subcritical",
            "reason": "sign of the first Lyapunov coefficient (Kuznetsov 2004, eq. 3.20)"}
