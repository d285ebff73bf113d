"""One command that prints the performance table (medians of repeated runs, ratios in-run).

    python benchmarks/run.py [--json FILE] [--repeat N] [--only A,B] [--models 1,2]
                             [--markdown docs/performance.md] [--budget SECONDS]

Model 1: the forced RS cell pair, 30 s at dt = 1 ms, RK4. Model 2: the three-joint
``pepper_left_arm`` controller with its servos, the paper's frequency interaction, 30 s at
dt = 1 ms. Every contender returns its output trace; its maximum absolute difference to the
model's reference (model 1: the hand-written scalar loop; model 2: the project's Python path,
a generated scalar loop of the same equations) is reported beside its time. ``batch`` reports
seconds per simulation. Peers missing from the environment get a "not installed" row
(``pip install -r benchmarks/requirements.txt``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import floor
import peers
import rs_pair_reference as m1

from cpgblocks import extras
from cpgblocks.controllers.reference import forced_rs_pair
from cpgblocks.core.errors import SimulationError
from cpgblocks.native import native_model

ROOT = Path(__file__).resolve().parents[1]
BATCH_N = {1: 1000, 2: 100}
M2_T_END, M2_DT = 30.0, 1e-3
M2_OUT = "pos_LShoulderRoll"


def _labelled(make, note: str):
    """A contender factory: the runner ``make()`` returns, labelled with ``note``."""

    def factory():
        r = make()
        lanes = getattr(r, "lanes", None)
        r.note = note + (f", {lanes} members per SIMD lane group" if lanes else "")
        return r

    return factory


def _timed(simulate, out: str, batch: int | None, compiled=None):
    """The timed callable: one full ``simulate()``, its output ``out`` (member 0 of a batch).
    A native batch of ``compiled`` also tells its SIMD lane count (``run.lanes``)."""

    def run():
        y = simulate()[out]
        return y[:, 0] if batch else y

    if batch:
        run.per_simulation = batch
        try:  # the library the batch ran with (cached); none: the numpy path ran
            run.lanes = native_model(compiled).lib.cpg_lanes() if compiled else None
        except SimulationError:
            run.lanes = None
    return run


# -- model 1 -----------------------------------------------------------------------------------

def _m1_kw():
    return dict(inputs={"F": m1.forcing}, params=m1.diagram_params(), record=["E.V"],
                progress=False)


def m1_scalar_loop():
    return lambda: m1.scalar_loop()


def _m1_sim(backend, batch=None):
    c = forced_rs_pair().compile()
    kw = _m1_kw()
    if batch:
        kw["params"]["E.tau_m"] = np.full(batch, m1.PARAMS["tau_m"])
    c.simulate(0.01, m1.DT, backend=backend, **kw)  # generate/build once, outside the timing
    return _timed(lambda: c.simulate(m1.T_END, m1.DT, backend=backend, **kw), "E.V", batch,
                  c if backend != "python" else None)


m1_compiled = _labelled(lambda: _m1_sim("python"),
                        "Python path (generated scalar loop): the no-compiler fallback")
m1_native = _labelled(lambda: _m1_sim("auto"), "default path (backend='auto' -> native)")
m1_batch = _labelled(lambda: _m1_sim("auto", BATCH_N[1]),
                     f"default path, batch of {BATCH_N[1]}, seconds per simulation")
m1_batch_python = _labelled(lambda: _m1_sim("python", BATCH_N[1]),
                            f"numpy path, batch of {BATCH_N[1]}, seconds per simulation")


def _fmu_run(diagram, name, inputs: dict, out: str, t_end: float, step: float):
    import shutil
    import tempfile

    import fmpy

    from cpgblocks.fmi.export import export_diagram

    tmp = Path(tempfile.mkdtemp(prefix="bench-fmu-"))
    path = export_diagram(diagram, 3, tmp / f"{name}.fmu", name=name, step=step)
    unzip = fmpy.extract(str(path))
    md = fmpy.read_model_description(unzip)
    T = np.arange(int(round(t_end / step)) + 1) * step
    sig = np.zeros(len(T), dtype=[("time", float)] + [(k, float) for k in inputs])
    sig["time"] = T
    for k, f in inputs.items():
        sig[k] = f(T)

    def run():
        res = fmpy.simulate_fmu(unzip, model_description=md, fmi_type="CoSimulation",
                                stop_time=t_end, step_size=step, output_interval=step,
                                input=sig, output=[out], validate=False,
                                start_values={"internalStepSize": step})
        return np.interp(T, res["time"], res[out])

    run.cleanup = lambda: shutil.rmtree(tmp, ignore_errors=True)
    run.fmu_path = path
    return run


def m1_fmu():
    r = _fmu_run(forced_rs_pair(), "ForcedRSPair", {"F": m1.forcing}, "VE", m1.T_END, m1.DT)
    r.note = "FMI 3 CS through fmpy, h = comm step = 1 ms (input held over each step)"
    return r


def m1_floor():
    return floor.make_floor(forced_rs_pair().compile().system, int(round(m1.T_END / m1.DT)))


m1_pathsim = _labelled(peers.make_pathsim, "pathsim RK4, fixed step dt")
m1_bdsim = _labelled(peers.make_bdsim, "bdsim, solve_ivp RK45, max_step = dt")
m1_python_control = _labelled(peers.make_python_control,
                          "nlsys + input_output_response, RK45, max_step = dt")
m1_pythonfmu = _labelled(peers.make_pythonfmu,
                     "pythonfmu FMI 2 CS through fmpy, RK4 in Python, h = 1 ms (input held)")
m1_solve_ivp = _labelled(peers.make_solve_ivp, "scipy solve_ivp RK45, max_step = dt")


# -- model 2 -----------------------------------------------------------------------------------

def _m2_inputs():
    from cpgblocks.scenarios import hand_trajectory

    t = np.arange(int(round(M2_T_END / M2_DT)) + 3) * M2_DT
    fh, fv = hand_trajectory("frequency", t)
    return {"F_H": (t, fh), "F_V": (t, fv)}


def _m2_compiled():
    from cpgblocks.controllers.pepper_left_arm import pepper_left_arm

    return pepper_left_arm().compile()


def _m2_sim(backend, batch=None, sampled=None):
    from cpgblocks.native.simulate import simulate_native

    c = _m2_compiled()
    kw = dict(inputs=_m2_inputs(), record=[M2_OUT], progress=False)
    if batch:
        kw["batch"] = batch

    def sim(t_end):
        if sampled:
            return simulate_native(c, t_end, M2_DT, backend="native", sampled=sampled, **kw)
        return c.simulate(t_end, M2_DT, backend=backend, **kw)

    sim(0.1)
    return _timed(lambda: sim(M2_T_END), M2_OUT, batch, c if backend != "python" else None)


m2_compiled = _labelled(lambda: _m2_sim("python"),
                        "Python path (generated scalar loop): model 2's reference")
m2_native = _labelled(lambda: _m2_sim("auto"),
                      "default path (native; sampled blocks in C from their declarations)")
m2_native_pysampled = _labelled(lambda: _m2_sim("native", sampled="python"),
                                "native between sample hits, sampled blocks from Python")
m2_batch = _labelled(lambda: _m2_sim("auto", BATCH_N[2]),
                     f"default path, batch of {BATCH_N[2]}, seconds per simulation")


def m2_floor():
    return floor.make_floor(_m2_compiled().system, int(round(M2_T_END / M2_DT)))


def m2_fmu():
    from cpgblocks.controllers.pepper_left_arm import pepper_left_arm

    inp = _m2_inputs()
    funcs = {k: (lambda T, tv=tv: np.interp(T, tv[0], tv[1])) for k, tv in inp.items()}
    r = _fmu_run(pepper_left_arm(), "PepperLeftArmBench", funcs, M2_OUT, M2_T_END, M2_DT)
    r.note = "FMI 3 CS through fmpy, h = comm step = 1 ms (inputs held over each step)"
    return r


#: contender -> {model: factory}
CONTENDERS = {
    "scalar-loop": {1: m1_scalar_loop},
    "floor": {1: m1_floor, 2: m2_floor},
    "compiled": {1: m1_compiled, 2: m2_compiled},
    "native": {1: m1_native, 2: m2_native},
    "native-pysampled": {2: m2_native_pysampled},
    "batch": {1: m1_batch, 2: m2_batch},
    "batch-numpy": {1: m1_batch_python},
    "fmu": {1: m1_fmu, 2: m2_fmu},
    "pathsim": {1: m1_pathsim},
    "bdsim": {1: m1_bdsim},
    "python-control": {1: m1_python_control},
    "pythonfmu": {1: m1_pythonfmu},
    "solve_ivp": {1: m1_solve_ivp},
}
REFERENCE = {1: "scalar-loop", 2: "compiled"}
STEPS = {1: int(round(m1.T_END / m1.DT)), 2: int(round(M2_T_END / M2_DT))}


MIN_RUNS = 5  # a median of at least 5 runs: the time budget never cuts below it


def _time(run, repeat: int, budget: float):
    """Wall and CPU medians; fewer runs when ``repeat`` runs would blow ``budget`` seconds,
    but never fewer than ``min(repeat, MIN_RUNS)``."""
    walls, cpus, out = [], [], None
    for i in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = run()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        if i == 0 and walls[0] * repeat > budget:
            fits = int(budget // max(walls[0], 1e-9))
            repeat = min(repeat, max(MIN_RUNS, fits))
        if len(walls) >= repeat:
            break
    return statistics.median(walls), statistics.median(cpus), out, len(walls)


def measure(repeat: int, only: list[str] | None, models: list[int], budget: float,
            log=print) -> list[dict]:
    rows = []
    refs: dict[int, np.ndarray] = {}
    order = sorted(CONTENDERS, key=lambda n: n not in REFERENCE.values())  # references first
    for model in models:
        if only and not any(n in only and model in CONTENDERS[n] for n in CONTENDERS):
            continue
        for name in order:
            factory = CONTENDERS[name].get(model)
            if factory is None or (only and name not in only and name != REFERENCE[model]):
                continue
            row = {"contender": name, "model": model}
            try:
                run = factory()
            except peers.NotInstalled as exc:
                row.update(seconds_median=None, max_abs_diff=None, note=f"not installed: {exc}")
                rows.append(row)
                log(f"model {model} {name}: not installed")
                continue
            wall, cpu, out, runs = _time(run, repeat, budget)
            per = getattr(run, "per_simulation", 1)
            diff = None
            if not getattr(run, "no_trace", False):  # the floor computes no trace
                out = np.asarray(out, dtype=float)
                if name == REFERENCE[model]:
                    refs[model] = out
                ref = refs.get(model)
                if ref is not None:
                    diff = float(np.max(np.abs(out[: len(ref)] - ref[: len(out)])))
            row.update(seconds_median=wall / per, cpu_seconds_median=cpu / per,
                       ns_per_step=wall / per / STEPS[model] * 1e9,
                       max_abs_diff=diff, runs=runs, note=getattr(run, "note", ""))
            if getattr(run, "lanes", None):
                row["lanes"] = run.lanes
            if name == REFERENCE[model] and only and name not in only:
                row["reference_only"] = True
            rows.append(row)
            if hasattr(run, "cleanup"):
                run.cleanup()
            log(f"model {model} {name}: {wall / per:.4g} s (cpu {cpu / per:.4g} s), "
                f"diff {diff}, {runs} runs")
    for model in models:
        base = next((r for r in rows if r["model"] == model
                     and r["contender"] == REFERENCE[model] and r["seconds_median"]), None)
        for r in rows:
            if base and r["model"] == model and r["seconds_median"]:
                r["speedup_vs_reference"] = base["seconds_median"] / r["seconds_median"]
                r["cpu_speedup_vs_reference"] = (base["cpu_seconds_median"]
                                                 / max(r["cpu_seconds_median"], 1e-12))
        low = next((r for r in rows if r["model"] == model and r["contender"] == "floor"
                    and r["seconds_median"]), None)
        for r in rows:
            if low and r["model"] == model and r["seconds_median"]:
                r["ratio_to_floor"] = r["seconds_median"] / low["seconds_median"]
    return rows


# -- derived figures ---------------------------------------------------------------------------

def derived(rows: list[dict]) -> list[tuple[str, str, str]]:
    """(figure, measured, target) lines computed from the rows of one run."""
    by = {(r["model"], r["contender"]): r for r in rows if r.get("seconds_median")}
    out = []

    def ratio(a, b, target, label, cpu=False):
        if a in by and b in by:
            key = "cpu_seconds_median" if cpu else "seconds_median"
            x = by[b][key] / by[a][key]
            out.append((label, f"{x:.1f}×", target))

    def over_floor(model, target):
        a, f = by.get((model, "native")), by.get((model, "floor"))
        if a and f:
            out.append((f"default path ÷ floor (the step's transcendental calls), model {model}"
                        " (wall / CPU)",
                        f"{a['seconds_median'] / f['seconds_median']:.2f}× / "
                        f"{a['cpu_seconds_median'] / f['cpu_seconds_median']:.2f}×", target))

    over_floor(1, "≤ 1.3×")
    over_floor(2, "")
    ratio((1, "native"), (1, "pathsim"), "≥ 500×", "default path vs pathsim RK4, model 1")
    # machine-dependent (CPython's speed against C's): shown, not a target
    ratio((1, "native"), (1, "scalar-loop"), "", "default path vs scalar loop, model 1")
    ratio((1, "compiled"), (1, "scalar-loop"), "≥ 1×",
          "numpy/Python path vs scalar loop, model 1 (one simulation)")
    steps = int(round(m1.T_END / m1.DT))
    for key, lab in (("seconds_median", "wall"), ("cpu_seconds_median", "CPU")):
        if (1, "batch") in by:
            out.append((f"batch RS-pair steps/s on one core ({lab})",
                        f"{steps / by[(1, 'batch')][key]:.3g}", "≥ 1.2e7"))
        if (1, "batch-numpy") in by:
            out.append((f"numpy batch RS-pair steps/s ({lab})",
                        f"{steps / by[(1, 'batch-numpy')][key]:.3g}", ""))
    m2steps = int(round(M2_T_END / M2_DT))
    for name in ("native", "native-pysampled"):
        if (2, name) in by:
            r = by[(2, name)]
            # the targets are the native path's; native-pysampled is the fallback for
            # hand-written sampled blocks, shown for comparison
            fallback = name != "native"
            out.append((f"model 2 {name}: one RK4 step (wall / CPU)",
                        f"{r['seconds_median'] / m2steps * 1e6:.2f} / "
                        f"{r['cpu_seconds_median'] / m2steps * 1e6:.2f} µs",
                        "(fallback)" if fallback else "≤ 5 µs"))
            out.append((f"model 2 {name}: 30 s interaction at 1 ms (wall / CPU)",
                        f"{r['seconds_median'] * 1e3:.0f} / "
                        f"{r['cpu_seconds_median'] * 1e3:.0f} ms",
                        "(fallback)" if fallback else "≤ 150 ms"))
    return out


def fmu_step_ratio(repeat: int) -> list[tuple[str, str, str]]:
    """Per-doStep CPU cost of the project's FMUs against trivial FMUs (no state, y = k·u)
    through fmpy: one with the same number of outputs (the same per-value cost in fmpy), and
    ``Gain`` with one output, each FMU then reading one output."""
    import tempfile

    from fmu_bench import n_outputs, step_cost, trivial_bank

    from cpgblocks.controllers.pepper_left_arm import pepper_left_arm
    from cpgblocks.fmi.export import export_diagram, export_named

    tmp = Path(tempfile.mkdtemp(prefix="bench-fmustep-"))
    gain = export_named("Gain", 3, tmp)
    c_gain = step_cost(gain, 1e-3, 3000, repeat)
    lines = []
    for name, diag in (("ForcedRSPair", forced_rs_pair()), ("PepperLeftArm", pepper_left_arm())):
        path = export_diagram(diag, 3, tmp / f"{name}.fmu", name=name, step=1e-3)
        k = n_outputs(path)
        bank = export_diagram(trivial_bank(k), 3, tmp / f"Trivial{k}.fmu", name=f"Trivial{k}")
        c_all, c_bank = step_cost(path, 1e-3, 3000, repeat), step_cost(bank, 1e-3, 3000, repeat)
        c_one = step_cost(path, 1e-3, 3000, repeat, n_outputs=1)
        lines.append((f"FMU {name}: doStep(1 ms) + {k} outputs / trivial {k}-output FMU (CPU)",
                      f"{c_all * 1e6:.1f} / {c_bank * 1e6:.1f} µs = {c_all / c_bank:.2f}×",
                      "≤ 1.2×"))
        lines.append((f"FMU {name}: doStep(1 ms) + 1 output / trivial Gain FMU (CPU)",
                      f"{c_one * 1e6:.1f} / {c_gain * 1e6:.1f} µs = {c_one / c_gain:.2f}×",
                      "≤ 1.2×"))
    return lines


SWEEP_NS = (10, 100, 1000, 10000)
SWEEP_MODEL = "cpgblocks.controllers.pepper_left_arm:pepper_left_arm"
SWEEP_KW = dict(t_end=30.0, dt=0.01, record=[M2_OUT], record_every=10, progress=False)


def _process_cpu() -> float:
    """CPU seconds of this process (run on each Dask worker by ``client.run``)."""
    return time.process_time()


def _children_cpu() -> float:
    """CPU seconds of this process's finished child processes (the local sweep workers)."""
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _warm_worker() -> None:
    """Compile the sweep's model and load its native library in this (worker) process."""
    from cpgblocks.sweep import ModelSpec, run_sweep

    run_sweep(ModelSpec(SWEEP_MODEL, {}), [{"scenario": "frequency"}] * 2, workers=1,
              **SWEEP_KW)


def sweep_scaling(ns=SWEEP_NS, log=print) -> list[dict]:
    """Model 2 sweeps (30 s interactions at dt = 10 ms): seconds vs N, on 1 and 2 local
    processes and on a Dask LocalCluster of 1 and 2 workers. Rows: contender ``sweep``, with
    the wall seconds, the CPU seconds of this process and of the workers, and the load.

    Outside the timings: the native library's first build (a warm run), the cluster's start
    and, on every Dask worker, the model's compilation (as the local workers inherit it from
    this process by fork)."""
    from cpgblocks.sweep import ModelSpec, random_points, run_sweep

    spec = ModelSpec(SWEEP_MODEL, {})
    ranges = {"cpg1.E.tau_m": (0.3, 0.4), "scenario.frequency_hz": (0.3, 0.6)}
    points = {n: random_points(n, ranges, seed=n, fixed={"scenario": "frequency"}) for n in ns}
    _warm_worker()  # the native cache (first build) and this process's compiled model
    rows = []

    def timed(where, workers, n, client=None):
        load = os.getloadavg()[0]
        w0 = client.run(_process_cpu) if client is not None else {}
        t0, c0, k0 = time.perf_counter(), time.process_time(), _children_cpu()
        run_sweep(spec, points[n], workers=workers, scheduler=client, **SWEEP_KW)
        el = time.perf_counter() - t0
        parent = time.process_time() - c0
        if client is not None:
            w1 = client.run(_process_cpu)
            busy = sum(w1[a] - w0[a] for a in w1)
        else:
            busy = _children_cpu() - k0
        rows.append({"contender": "sweep", "model": 2, "n": n, "workers": workers,
                     "scheduler": where, "seconds": el,
                     "ms_per_simulation": el / n * 1e3,
                     "parent_cpu_seconds": parent, "worker_cpu_seconds": busy,
                     "cpu_seconds": parent + busy,
                     "cpu_ms_per_simulation": (parent + busy) / n * 1e3,
                     "load_average": load})
        log(f"sweep {where} workers={workers} N={n}: {el:.2f} s wall, {parent + busy:.2f} s CPU "
            f"(load {load:.1f})")

    for workers in (1, 2):
        for n in ns:
            timed("local", workers, n)
    if not extras.available("dask"):
        log("sweep on Dask: the 'dask' extra is not installed")
        return rows
    distributed = extras.require("dask", "distributed")
    for workers in (1, 2):
        with distributed.LocalCluster(n_workers=workers, threads_per_worker=1,
                                      processes=True, dashboard_address=None) as cluster, \
                distributed.Client(cluster) as client:
            client.run(_warm_worker)
            for n in ns:
                timed("dask", workers, n, client)
    return rows


def sweep_table(rows: list[dict]) -> str:
    sw = [r for r in rows if r["contender"] == "sweep"]
    if not sw:
        return ""
    cols = sorted({(r["scheduler"], r["workers"]) for r in sw}, key=lambda c: (c[0] != "local",
                                                                               c[1]))
    lines = ["| N | " + " | ".join(f"{s}, {w} worker{'s' * (w > 1)}: wall s (ms/sim) · CPU s · "
                                   "load" for s, w in cols) + " |",
             "|---" * (len(cols) + 1) + "|"]
    for n in sorted({r["n"] for r in sw}):
        cells = []
        for s, w in cols:
            r = next((r for r in sw if (r["n"], r["scheduler"], r["workers"]) == (n, s, w)), None)
            if r is None:
                cells.append("–")
                continue
            cpu = r.get("cpu_seconds", r.get("parent_cpu_seconds"))
            load = r.get("load_average")
            cells.append(f"{r['seconds']:.2f} ({r['ms_per_simulation']:.2f}) · {cpu:.2f}"
                         + (f" · {load:.1f}" if load is not None else ""))
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# -- output ------------------------------------------------------------------------------------

def table(rows: list[dict]) -> str:
    rows = [r for r in rows if r["contender"] != "sweep"]
    lines = ["| model | contender | seconds (median, wall) | CPU s | ns per step | "
             "÷ floor (wall) | × reference (wall) | max abs diff | runs | note |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r.get("seconds_median") is None:
            lines.append(f"| {r['model']} | {r['contender']} | – | – | – | – | – | – | 0 | "
                         f"{r.get('note', '')} |")
            continue
        sp_ = r.get("speedup_vs_reference")
        fl = r.get("ratio_to_floor")
        diff = r["max_abs_diff"]
        lines.append(
            f"| {r['model']} | {r['contender']} | {r['seconds_median']:.4g} | "
            f"{r['cpu_seconds_median']:.4g} | {r['ns_per_step']:.4g} | "
            f"{f'{fl:.3g}' if fl else '–'} | {f'{sp_:.3g}' if sp_ else '–'} | "
            f"{f'{diff:.2e}' if diff is not None else '–'} | {r['runs']} | {r.get('note', '')} |")
    return "\n".join(lines)


def figures_table(lines) -> str:
    out = ["| figure | measured | target |", "|---|---|---|"]
    out += [f"| {a} | {b} | {c} |" for a, b, c in lines]
    return "\n".join(out)


def compile_time_30_states() -> float:
    """Seconds to compile a diagram of 15 forced RS pairs (30 states), with code generation."""
    from cpgblocks.blocks.basic import Constant, Gain
    from cpgblocks.blocks.neurons import RSCell
    from cpgblocks.core.diagram import Diagram

    d = Diagram("thirty_states")
    d.add("one", Constant(), value=1.0)
    d.add("neg", Gain(), k=-1.0)
    d.expose_input("F", "neg.u")
    for i in range(15):
        d.add(f"E{i}", RSCell())
        d.add(f"F{i}", RSCell())
        d.connect("neg.y", f"E{i}.F")
        d.connect(f"E{i}.y", f"F{i}.y_other")
        d.connect(f"F{i}.y", f"E{i}.y_other")
        d.connect("one.y", f"E{i}.sigma_s", f"E{i}.A_f", f"E{i}.eps", f"F{i}.sigma_s",
                  f"F{i}.A_f", f"F{i}.eps", f"F{i}.F")
    t0 = time.perf_counter()
    c = d.compile()
    c.simulate(0.01, 1e-3, inputs={"F": 0.0}, progress=False, backend="python")
    return time.perf_counter() - t0


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux), else what ``platform`` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


MODELS_TEXT = (
    "Model 1: forced RS cell pair, eqs. (1)-(2), 30 s at dt = 1 ms, RK4; reference: the "
    "hand-written scalar loop (`benchmarks/rs_pair_reference.py`). Model 2: "
    "`pepper_left_arm()` (three joints, servos, camera hold, 5 Hz low-pass, 1 s "
    "windows), the frequency interaction, 30 s at dt = 1 ms, output "
    f"`{M2_OUT}`; reference: the project's Python path (a generated scalar loop of "
    "the same equations; a hand-written loop of 37 states and 5 sampled blocks was not "
    "written). `batch` is seconds per simulation of a batch "
    f"({BATCH_N[1]} for model 1, {BATCH_N[2]} for model 2). Peers come from "
    "`benchmarks/requirements.txt`.\n\n")

SWEEP_TEXT = (
    "Model 2, the frequency interaction with random `cpg1.E.tau_m` and hand frequency, 30 s "
    "at dt = 10 ms, `pos_LShoulderRoll` recorded every 10 steps (`sweep_scaling` in "
    "`benchmarks/run.py`). Each cell: wall seconds of the whole `run_sweep` call (ms per "
    "simulation), the CPU seconds of this process and its workers together, and the 1-minute "
    "load average when the row started (the machine's other work shows in the wall time, "
    "not in the CPU time). Local: 1 worker runs in this process, 2 are forked processes; "
    "Dask: a `LocalCluster` of 1 or 2 single-threaded worker processes with its default "
    "configuration, started, and each worker's model compiled, before the timings.")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="write the rows as JSON to this file")
    ap.add_argument("--markdown", help="write the tables and the command to this Markdown file")
    ap.add_argument("--repeat", type=int, default=5, help="runs per contender (median)")
    ap.add_argument("--only", help="comma-separated contenders (default: all); the model's "
                    "reference always runs")
    ap.add_argument("--models", default="1,2", help="comma-separated models")
    ap.add_argument("--budget", type=float, default=150.0,
                    help="seconds per contender; slower peers get fewer runs (noted), "
                         f"never fewer than {MIN_RUNS}")
    ap.add_argument("--no-extras", action="store_true",
                    help="skip the FMU per-step ratio and the sweep scaling")
    args = ap.parse_args(argv)
    only = args.only.split(",") if args.only else None
    if only:
        unknown = set(only) - set(CONTENDERS) - {"sweep", "fmu-step"}
        if unknown:
            ap.error(f"unknown contender(s) {sorted(unknown)}; known: {', '.join(CONTENDERS)}")
    try:
        models = [int(m) for m in args.models.split(",")]
    except ValueError:
        ap.error(f"--models {args.models!r}: expected comma-separated 1 and/or 2")
    if set(models) - {1, 2}:
        ap.error(f"--models {args.models!r}: the models are 1 and 2")

    def log(msg):
        print(msg, file=sys.stderr, flush=True)

    load0 = os.getloadavg()
    rows = measure(args.repeat, only, models, args.budget, log)
    figures = derived(rows)
    if not args.no_extras and (not only or "fmu-step" in only):
        figures += fmu_step_ratio(args.repeat)
    if not args.no_extras and (not only or "sweep" in only) and 2 in models:
        rows += sweep_scaling(log=log)
        sw = [r for r in rows if r["contender"] == "sweep" and r["n"] == max(SWEEP_NS)
              and r["workers"] == 2]
        for r in sw:
            figures.append((f"sweep: {r['n']} model-2 interactions, 2 {r['scheduler']} workers",
                            f"{r['seconds']:.2f} s wall ({r['cpu_seconds']:.2f} s CPU, load "
                            f"{r['load_average']:.1f})", "≤ 10 s"))
    load1 = os.getloadavg()
    text = table(rows)
    ftext = figures_table(figures)
    stext = sweep_table(rows)
    ct = compile_time_30_states()
    print(text)
    print()
    print(ftext)
    if stext:
        print()
        print(stext)
    print(f"\ncompile + code generation of a 30-state diagram: {ct:.3f} s")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2))
    if args.markdown:
        cmd = "python benchmarks/run.py " + " ".join(argv if argv is not None else sys.argv[1:])
        Path(args.markdown).write_text(
            "# Performance\n\n"
            f"Made by `{cmd.strip()}` on {platform.node()} ({os.cpu_count()} cores, "
            f"{cpu_name()}, {platform.machine()}), CPython "
            f"{platform.python_version()}, {time.strftime('%Y-%m-%d %H:%M')}. Load average "
            f"{load0[0]:.1f} at the start and {load1[0]:.1f} at the end"
            + (": the machine was shared, so wall times are inflated" if max(load0[0], load1[0])
               > 1.9 else "") + "; ratios are taken within the run and CPU times are given "
            "beside them.\n\n"
            + (MODELS_TEXT + f"{text}\n\n" if any(r["contender"] != "sweep" for r in rows)
               else "")
            + f"## Figures against the targets\n\n{ftext}\n\n"
            + (f"## Sweep scaling\n\n{SWEEP_TEXT}\n\n{stext}\n\n" if stext else "")
            + f"Compile + code generation of a 30-state diagram: {ct:.3f} s.\n\n"
            + (Path(__file__).with_name("performance_notes.md").read_text()
               if Path(__file__).with_name("performance_notes.md").exists() else "")
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
