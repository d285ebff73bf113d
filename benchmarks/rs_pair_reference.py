"""Model 1 of the benchmarks: the forced RS cell pair, eqs. (1)–(2), 30 s at dt = 1 ms, RK4.

``scalar_loop`` is the hand-written baseline every contender is compared with: plain Python
floats, ``math`` functions, the same equations and input split as
:func:`cpgblocks.controllers.reference.forced_rs_pair`.
"""

from __future__ import annotations

import math

import numpy as np

T_END = 30.0
DT = 1e-3
F_HZ = 0.5
PARAMS = {"tau_m": 0.35, "tau_s": 3.5, "W": 0.005, "sigma_f": 1.0,
          "sigma_s": 10.0, "A_f": 1.0, "eps": 0.5}
X0 = (0.0, -0.216, 0.0, -0.216)  # V_E, y_E, V_F, y_F


def forcing(t):
    return np.sin(2 * np.pi * F_HZ * t)


def scalar_loop(t_end: float = T_END, dt: float = DT) -> np.ndarray:
    """Return V_E on the grid t_k = k·dt, k = 0…N (hand-written RK4)."""
    tm, ts, W, sf = PARAMS["tau_m"], PARAMS["tau_s"], PARAMS["W"], PARAMS["sigma_f"]
    ss, Af, eps = PARAMS["sigma_s"], PARAMS["A_f"], PARAMS["eps"]
    tanh, exp, sin, twopi_f = math.tanh, math.exp, math.sin, 2 * math.pi * F_HZ
    c_lin = (1 + ss) / (ts * tm)
    c_amp = Af / (ts * tm)
    c_damp = sf - tm / ts - 1

    def f(ve, ye, vf, yf, F):
        ze = tanh(sf * ve / Af)
        zf = tanh(sf * vf / Af)
        dve = ye - W * ye / (1 + exp(-4 * yf)) - eps * F
        dye = (c_damp - sf * ze * ze) * ye / tm - c_lin * ve + c_amp * ze
        dvf = yf - W * yf / (1 + exp(-4 * ye)) + eps * F
        dyf = (c_damp - sf * zf * zf) * yf / tm - c_lin * vf + c_amp * zf
        return dve, dye, dvf, dyf

    n = int(round(t_end / dt))
    ve, ye, vf, yf = X0
    out = [ve]
    h = dt / 2
    for k in range(n):
        t = k * dt
        F0, Fh, F1 = sin(twopi_f * t), sin(twopi_f * (t + h)), sin(twopi_f * (t + dt))
        a = f(ve, ye, vf, yf, F0)
        b = f(ve + h * a[0], ye + h * a[1], vf + h * a[2], yf + h * a[3], Fh)
        c = f(ve + h * b[0], ye + h * b[1], vf + h * b[2], yf + h * b[3], Fh)
        d = f(ve + dt * c[0], ye + dt * c[1], vf + dt * c[2], yf + dt * c[3], F1)
        ve += dt / 6 * (a[0] + 2 * b[0] + 2 * c[0] + d[0])
        ye += dt / 6 * (a[1] + 2 * b[1] + 2 * c[1] + d[1])
        vf += dt / 6 * (a[2] + 2 * b[2] + 2 * c[2] + d[2])
        yf += dt / 6 * (a[3] + 2 * b[3] + 2 * c[3] + d[3])
        out.append(ve)
    return np.array(out)


def derivatives(x, F) -> tuple[float, float, float, float]:
    """dx/dt of (V_E, y_E, V_F, y_F) under forcing ``F`` (the same equations as the loop), in
    plain floats: the pythonfmu FMU packs this module and steps with it."""
    tm, ts, W, sf = PARAMS["tau_m"], PARAMS["tau_s"], PARAMS["W"], PARAMS["sigma_f"]
    ss, Af, eps = PARAMS["sigma_s"], PARAMS["A_f"], PARAMS["eps"]
    ve, ye, vf, yf = x
    ze = math.tanh(sf * ve / Af)
    zf = math.tanh(sf * vf / Af)
    c_lin, c_amp, c_damp = (1 + ss) / (ts * tm), Af / (ts * tm), sf - tm / ts - 1
    return (ye - W * ye / (1 + math.exp(-4 * yf)) - eps * F,
            (c_damp - sf * ze * ze) * ye / tm - c_lin * ve + c_amp * ze,
            yf - W * yf / (1 + math.exp(-4 * ye)) + eps * F,
            (c_damp - sf * zf * zf) * yf / tm - c_lin * vf + c_amp * zf)


def rhs(x, F) -> np.ndarray:
    """:func:`derivatives` as an array (for the peers' ODE interfaces)."""
    return np.array(derivatives(x, F))


def grid() -> np.ndarray:
    return np.arange(int(round(T_END / DT)) + 1) * DT


def diagram_params() -> dict:
    return {f"{c}.{k}": PARAMS[k] for c in ("E", "Fl") for k in ("tau_m", "tau_s", "W",
                                                                   "sigma_f")}
