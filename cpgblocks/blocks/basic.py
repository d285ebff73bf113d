"""General-purpose blocks: gain, sum, lag, integrator, linear state space, time sources."""

from __future__ import annotations

import sympy as sp

from cpgblocks.core.declaration import Equations, Param, Port, State, SymbolicBlock
from cpgblocks.core.errors import ParameterError


class Gain(SymbolicBlock):
    """y = k·u."""

    params = (Param("k", 1.0, "1", description="gain"),)
    inputs = (Port("u"),)
    outputs = (Port("y"),)

    def equations(self, s):
        return Equations(der={}, out={"y": s.p.k * s.u.u})


class Sum(SymbolicBlock):
    """y = Σ sign_i · u_i for inputs ``u0 … u{n-1}``; ``signs`` like ``"+-"``."""

    outputs = (Port("y"),)

    def __init__(self, signs: str = "++"):
        if not signs or set(signs) - {"+", "-"}:
            raise ParameterError(f"Sum: signs {signs!r} must be a non-empty string of + and -")
        self.signs = signs
        self.inputs = tuple(Port(f"u{i}") for i in range(len(signs)))

    def equations(self, s):
        total = sum((1 if c == "+" else -1) * getattr(s.u, f"u{i}")
                    for i, c in enumerate(self.signs))
        return Equations(der={}, out={"y": total})


class Lag(SymbolicBlock):
    """First-order lag: τ dy/dt = k·u − y."""

    params = (
        Param("tau", 0.1, "s", (1e-9, 1e6), "time constant"),
        Param("k", 1.0, "1", description="static gain"),
    )
    states = (State("y", 0.0, description="lag output"),)
    inputs = (Port("u"),)
    outputs = (Port("y"),)

    def equations(self, s):
        return Equations(der={"y": (s.p.k * s.u.u - s.x.y) / s.p.tau}, out={"y": s.x.y})


class Integrator(SymbolicBlock):
    """dy/dt = u."""

    states = (State("y", 0.0),)
    inputs = (Port("u"),)
    outputs = (Port("y"),)

    def equations(self, s):
        return Equations(der={"y": s.u.u}, out={"y": s.x.y})


class SineSource(SymbolicBlock):
    """y = offset + amplitude · sin(2π f t + phase)."""

    params = (
        Param("amplitude", 1.0, "1", description="amplitude"),
        Param("frequency", 1.0, "Hz", (0.0, 1e6), "frequency"),
        Param("phase", 0.0, "rad", description="phase at t = 0"),
        Param("offset", 0.0, "1", description="offset"),
    )
    outputs = (Port("y"),)

    def equations(self, s):
        p = s.p
        return Equations(
            der={}, out={"y": p.offset + p.amplitude * sp.sin(2 * sp.pi * p.frequency * s.t
                                                              + p.phase)}
        )


class LinearSystem(SymbolicBlock):
    """dx/dt = A x + B u, y = C x + D u, with fixed matrices (a test and modelling aid)."""

    def __init__(self, A, B, C, D, x0=None):
        self.A, self.B, self.C, self.D = (sp.Matrix(m) for m in (A, B, C, D))
        n, m, p = self.A.shape[0], self.B.shape[1], self.C.shape[0]
        x0 = list(x0) if x0 is not None else [0.0] * n
        self.states = tuple(State(f"x{i}", float(x0[i])) for i in range(n))
        self.inputs = (Port("u", m),) if m > 1 else (Port("u"),)
        self.outputs = (Port("y", p),) if p > 1 else (Port("y"),)

    def equations(self, s):
        x = sp.Matrix([getattr(s.x, f"x{i}") for i in range(self.A.shape[0])])
        u = sp.Matrix(s.u.u if isinstance(s.u.u, tuple) else [s.u.u])
        dx = self.A * x + self.B * u
        y = self.C * x + self.D * u
        out = list(y) if y.shape[0] > 1 else y[0]
        return Equations(der={f"x{i}": dx[i] for i in range(dx.shape[0])}, out={"y": out})


class Constant(SymbolicBlock):
    """y = value (a parameter, so it can be swept or tuned), in ``unit`` (``1`` by default)."""

    def __init__(self, unit: str = "1"):
        self.unit = unit
        self.params = (Param("value", 0.0, unit, description="constant output"),)
        self.outputs = (Port("y", unit=unit),)

    def equations(self, s):
        return Equations(der={}, out={"y": s.p.value})
