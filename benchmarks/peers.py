"""Model 1 in the peers: pathsim, bdsim, python-control, scipy's solve_ivp and a pythonfmu FMU.

Each ``make_*`` returns ``run()`` giving V_E on the grid t_k = k·dt, k = 0…N, or raises
:class:`NotInstalled` when the peer is missing (the table then says so).
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np
import rs_pair_reference as m1

HERE = Path(__file__).resolve().parent
W = 2 * math.pi * m1.F_HZ


class NotInstalled(Exception):
    """The peer's package is not installed in the benchmark environment."""


def _need(module: str):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise NotInstalled(f"{module} not installed (pip install -r benchmarks/"
                           "requirements.txt)") from exc


def make_pathsim():
    """pathsim: Source -> ODE block, fixed-step RK4 at dt."""
    _need("pathsim")
    from pathsim import Connection, Simulation
    from pathsim.blocks import ODE, Scope, Source
    from pathsim.solvers import RK4

    def run():
        src = Source(func=lambda t: math.sin(W * t))
        ode = ODE(func=lambda x, u, t: m1.rhs(x, u[0]), initial_value=np.array(m1.X0))
        sco = Scope()
        sim = Simulation([src, ode, sco], [Connection(src, ode), Connection(ode, sco)],
                         dt=m1.DT, Solver=RK4, log=False)
        sim.run(m1.T_END)
        t, data = sco.read()
        return np.interp(m1.grid(), np.asarray(t), np.asarray(data[0]))

    return run


@contextlib.contextmanager
def _argv_sandbox():
    """bdsim reads and rewrites ``sys.argv`` (its own ``--json``, ``-m``…) and reads ``$BDSIM``:
    it sees an empty command line and environment option, and the benchmark's are restored."""
    saved_argv, saved_env = list(sys.argv), os.environ.pop("BDSIM", None)
    sys.argv = [saved_argv[0] if saved_argv else "bdsim"]
    try:
        yield
    finally:
        sys.argv = saved_argv
        if saved_env is not None:
            os.environ["BDSIM"] = saved_env


def make_bdsim():
    """bdsim: WAVEFORM + FUNCTION + INTEGRATOR, solve_ivp RK45 with max_step = dt."""
    with _argv_sandbox():
        _need("bdsim")
        import bdsim

    def run():
        with _argv_sandbox():
            return _run_bdsim(bdsim)

    return run


def _run_bdsim(bdsim):
    """One bdsim run of model 1 (inside :func:`_argv_sandbox`)."""
    # sysargs=False: bdsim's options come from here only, never from the command line
    sim = bdsim.BDSim(sysargs=False, animation=False, graphics=False, banner=False,
                      toolboxes=False)
    bd = sim.blockdiagram()
    clock = bd.TIME()
    force = bd.FUNCTION(lambda t: math.sin(W * t), nin=1)
    f = bd.FUNCTION(lambda x, F: m1.rhs(x, F), nin=2)
    integ = bd.INTEGRATOR(x0=np.array(m1.X0))
    bd.connect(clock, force)
    bd.connect(integ, f[0])
    bd.connect(force, f[1])
    bd.connect(f, integ)
    bd.compile(report=False, verbose=False)
    out = sim.run(bd, T=m1.T_END, dt=m1.DT, max_step=m1.DT)
    return np.interp(m1.grid(), np.asarray(out.t), np.asarray(out.x)[:, 0])


def make_python_control():
    """python-control: nlsys + input_output_response (RK45, max_step = dt)."""
    ct = _need("control")

    sys_ = ct.nlsys(lambda t, x, u, p: m1.rhs(x, u[0]), lambda t, x, u, p: x[0:1],
                    states=4, inputs=1, outputs=1, name="rs_pair")
    T = m1.grid()
    U = np.sin(W * T)

    def run():
        resp = ct.input_output_response(sys_, T, U, np.array(m1.X0),
                                        solve_ivp_method="RK45",
                                        solve_ivp_kwargs={"max_step": m1.DT})
        return np.asarray(resp.outputs).reshape(-1)

    return run


def make_solve_ivp():
    """scipy.integrate.solve_ivp: RK45 with max_step = dt, dense output on the grid."""
    from scipy.integrate import solve_ivp

    T = m1.grid()

    def run():
        sol = solve_ivp(lambda t, x: m1.rhs(x, math.sin(W * t)), (0.0, m1.T_END),
                        np.array(m1.X0), method="RK45", t_eval=T, max_step=m1.DT)
        return sol.y[0]

    return run


_PYTHONFMU_SLAVE = HERE / "pythonfmu_rs_pair.py"


def build_pythonfmu(dest: Path) -> Path:
    _need("pythonfmu")
    from pythonfmu.builder import FmuBuilder

    dest.mkdir(parents=True, exist_ok=True)
    return Path(FmuBuilder.build_FMU(_PYTHONFMU_SLAVE, dest=dest,
                                     project_files=[HERE / "rs_pair_reference.py"]))


def make_pythonfmu():
    """A pythonfmu FMU (RK4 in Python inside the FMU) of model 1, through fmpy (CS, h = dt)."""
    _need("pythonfmu")
    import fmpy

    tmp = Path(tempfile.mkdtemp(prefix="bench-pythonfmu-"))
    fmu = build_pythonfmu(tmp)
    unzip = fmpy.extract(str(fmu))
    md = fmpy.read_model_description(unzip)
    T = m1.grid()
    sig = np.zeros(len(T), dtype=[("time", float), ("F", float)])
    sig["time"], sig["F"] = T, np.sin(W * T)

    def run():
        res = fmpy.simulate_fmu(unzip, model_description=md, stop_time=m1.T_END,
                                step_size=m1.DT, output_interval=m1.DT, input=sig,
                                output=["VE"], validate=False)
        return np.interp(T, res["time"], res["VE"])

    run.cleanup = lambda: shutil.rmtree(tmp, ignore_errors=True)
    return run
