"""Model 1 (forced RS cell pair) as a pythonfmu co-simulation slave: RK4 in Python per doStep."""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Real

PARAMS = {"tau_m": 0.35, "tau_s": 3.5, "W": 0.005, "sigma_f": 1.0,
          "sigma_s": 10.0, "A_f": 1.0, "eps": 0.5}


class RSPair(Fmi2Slave):
    author = "cpgblocks benchmarks"
    description = "forced RS cell pair, eqs. (1)-(2)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.F = 0.0
        self.VE = 0.0
        self.x = [0.0, -0.216, 0.0, -0.216]
        self.register_variable(Real("F", causality=Fmi2Causality.input))
        self.register_variable(Real("VE", causality=Fmi2Causality.output))

    def _f(self, x, F):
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

    def do_step(self, current_time, step_size):
        h, x, F = step_size, self.x, self.F
        a = self._f(x, F)
        b = self._f([x[i] + h / 2 * a[i] for i in range(4)], F)
        c = self._f([x[i] + h / 2 * b[i] for i in range(4)], F)
        d = self._f([x[i] + h * c[i] for i in range(4)], F)
        self.x = [x[i] + h / 6 * (a[i] + 2 * b[i] + 2 * c[i] + d[i]) for i in range(4)]
        self.VE = self.x[0]
        return True
