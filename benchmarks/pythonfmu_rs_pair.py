"""Model 1 (forced RS cell pair) as a pythonfmu co-simulation slave: RK4 in Python per doStep."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Real
from rs_pair_reference import X0, derivatives  # packed into the FMU next to this script


class RSPair(Fmi2Slave):
    author = "cpgblocks benchmarks"
    description = "forced RS cell pair, eqs. (1)-(2)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.F = 0.0
        self.VE = 0.0
        self.x = list(X0)
        self.register_variable(Real("F", causality=Fmi2Causality.input))
        self.register_variable(Real("VE", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        h, x, F = step_size, self.x, self.F
        a = derivatives(x, F)
        b = derivatives([x[i] + h / 2 * a[i] for i in range(4)], F)
        c = derivatives([x[i] + h / 2 * b[i] for i in range(4)], F)
        d = derivatives([x[i] + h * c[i] for i in range(4)], F)
        self.x = [x[i] + h / 6 * (a[i] + 2 * b[i] + 2 * c[i] + d[i]) for i in range(4)]
        self.VE = self.x[0]
        return True
