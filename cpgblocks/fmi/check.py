"""Validate and simulate built FMUs with fmpy, and compare them with the project's simulation.

Agreement is measured for the same step and method: co-simulation (the FMU's RK4 at internal
step h, communication step h) against :meth:`CompiledDiagram.simulate` with ``method="rk4"``,
and model exchange (fmpy's fixed-step Euler at step h) against ``method="euler"``. Co-simulation
uses constant inputs, because it holds an input over a communication step while the project's
RK4 reads it at every stage; model exchange is also run with sine inputs. The project's side is
its Python/numpy path by default (:data:`REFERENCE_BACKEND`).
"""

from __future__ import annotations

import logging
import os
import shutil
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import fmpy
import numpy as np
from fmpy.model_description import ValidationError

from cpgblocks.core import archive
from cpgblocks.core.compile import CompiledDiagram
from cpgblocks.core.errors import FmuError
from cpgblocks.core.run import BACKENDS
from cpgblocks.fmi.names import name_problems

log = logging.getLogger(__name__)

#: Constant input used for the agreement runs (every external input).
INPUT_VALUE = 0.4


@dataclass
class CheckResult:
    name: str
    fmi_version: int
    problems: list[str] = field(default_factory=list)
    cs_error: float = float("nan")  # max |FMU - project| over outputs and time, CS vs RK4
    me_error: float = float("nan")  # ME (fmpy Euler) vs project Euler

    @property
    def ok(self) -> bool:
        return not self.problems


def fmu_outputs(path: Path | str, model_description=None) -> list[str]:
    md = model_description or fmpy.read_model_description(str(path))
    return [v.name for v in md.modelVariables if v.causality == "output"]


def validate(path: Path | str) -> list[str]:
    """What fmpy's ``validate_fmu`` finds (file paths, the XML schema, the model structure,
    start values, variabilities, units, variable names), the names checked by
    :mod:`cpgblocks.fmi.names` instead of fmpy's parser (the same grammar; the time it saves is
    in docs/performance.md).
    Where the schema fails, the file paths and names are reported too (fmpy stops there)."""
    path = str(path)
    problems = []
    if zipfile.is_zipfile(path):
        with zipfile.ZipFile(path) as zf:
            problems += [f'The file path "{f.orig_filename}" contains a backslash.'
                         for f in zf.filelist if "\\" in f.orig_filename]
    try:
        md = fmpy.read_model_description(path, validate=True, validate_model_structure=True)
    except ValidationError as exc:  # the schema, or the checks past it
        problems += exc.problems
        md = None
    except Exception as exc:  # not a zip, no modelDescription.xml, invalid XML
        return problems + [str(exc)]
    try:  # the names of a description that failed validation: read it as it is
        md = md or fmpy.read_model_description(path, validate=False)
    except Exception:  # a description fmpy cannot read past its schema errors
        return problems
    return problems + name_problems(md) + step_problems(md)


def step_problems(md) -> list[str]:
    """A start value of ``internalStepSize`` outside its own declared min .. max: such an FMU
    starts in a state its own setter refuses, and a run at that step need not end."""
    out = []
    for v in md.modelVariables:
        if v.name != "internalStepSize" or v.start is None:
            continue
        start = float(v.start)
        lo = float(v.min) if v.min is not None else -np.inf
        hi = float(v.max) if v.max is not None else np.inf
        if not lo <= start <= hi:
            out.append(f"internalStepSize start {start!r} is outside its declared range "
                       f"{lo:g} .. {hi:g}")
    return out


def _project_column(res, name: str) -> np.ndarray:
    if name.endswith("]") and "[" in name:
        base, idx = name[:-1].split("[")
        return np.asarray(res[base])[:, int(idx)]
    return np.asarray(res[name])


def simulate_fmu(path: Path | str, mode: str, t_end: float, h: float,
                 inputs: dict[str, float] | None = None, signals: np.ndarray | None = None,
                 model_description=None):
    """fmpy run: ``mode`` is ``"cs"`` (communication step h) or ``"me"`` (Euler step h).

    ``path`` is the FMU or the folder it was extracted to (with its ``model_description``, the
    run neither unzips nor reads it again). ``signals`` is an fmpy input table (structured array
    with a ``time`` field)."""
    kw = dict(stop_time=t_end, output_interval=h, start_values=dict(inputs or {}),
              output=fmu_outputs(path, model_description), validate=False, input=signals,
              model_description=model_description)
    if mode not in ("cs", "me"):
        raise FmuError(f"mode {mode!r} is not 'cs' or 'me'")
    if mode == "me":
        kw.update(solver="Euler", step_size=h, record_events=False)
    cwd = os.getcwd()
    try:
        return fmpy.simulate_fmu(str(path), fmi_type={"cs": "CoSimulation",
                                                      "me": "ModelExchange"}[mode], **kw)
    finally:
        os.chdir(cwd)  # fmpy stays in the binary's folder when loading it fails


def sine_input(k: int, t):
    """The k-th time-varying test input: 0.4 + 0.3 sin(2π·0.7·t + k)."""
    return INPUT_VALUE + 0.3 * np.sin(2 * np.pi * 0.7 * np.asarray(t) + k)


#: The project's simulation the FMUs are compared with: the Python/numpy path, whose printer is
#: not the C printer the FMUs share with the native path, and which needs no C build per model
#: (a whole catalog checked cold would otherwise compile every model's native library too).
REFERENCE_BACKEND = "python"


def check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        raise FmuError(f"backend = {backend!r} is not one of {', '.join(BACKENDS)}")


def agreement(path: Path | str, compiled: CompiledDiagram, mode: str, t_end: float = 1.0,
              h: float = 1e-3, input_value: float = INPUT_VALUE,
              params: dict[str, float] | None = None, varying: bool = False,
              backend: str = REFERENCE_BACKEND, model_description=None) -> float:
    """Max absolute difference over every output and recorded instant.

    ``params`` override parameters (``"block.param"``) in both runs. ``varying`` (model
    exchange only) drives input element k with :func:`sine_input` instead of a constant: fmpy
    sets it at each Euler step from a table on the step grid, the project's Euler reads it at the
    same instants. ``backend``: the project's back end the FMU is compared with. ``path`` and
    ``model_description`` as :func:`simulate_fmu`.
    """
    if varying and mode != "me":
        raise FmuError("time-varying inputs agree exactly in model exchange only")
    check_backend(backend)
    names = [s.name for s in compiled.system.inputs]
    signals = None
    if varying and names:
        grid = np.arange(int(round(t_end / h)) + 2) * h
        signals = np.zeros(len(grid), dtype=[("time", float)] + [(n, float) for n in names])
        signals["time"] = grid
        for k, n in enumerate(names):
            signals[n] = sine_input(k, grid)
        inputs = {}
        for port_name, port in compiled.flat.ext_inputs.items():
            base = [k for k, s in enumerate(compiled.system.inputs) if s.port == port_name]
            if port.size == 1:
                inputs[port_name] = lambda t, k=base[0]: sine_input(k, t)
            else:
                inputs[port_name] = lambda t, ks=base: np.stack([sine_input(k, t) for k in ks],
                                                                -1)
        fmu_inputs = {}
    else:
        inputs = {n: input_value for n in compiled.flat.ext_inputs}
        fmu_inputs = {n: input_value for n in names}
    start = {**fmu_inputs, **(params or {})}
    if mode == "cs":  # the same step as the project's, whatever the FMU's default
        start["internalStepSize"] = h
    fres = simulate_fmu(path, mode, t_end, h, start, signals, model_description)
    pres = compiled.simulate(t_end, h, inputs=inputs, params=params,
                             method="rk4" if mode == "cs" else "euler", backend=backend)
    n = min(len(fres), len(pres.time))
    if n < 2 or not np.allclose(fres["time"][:n], pres.time[:n], atol=1e-9):
        raise FmuError(f"FMU {path}: time grids differ ({len(fres)} vs {len(pres.time)} rows)")
    err = 0.0
    for name in fres.dtype.names[1:]:
        diff = np.abs(fres[name][:n] - _project_column(pres, name)[:n])
        err = max(err, float(np.max(diff)))
    return err


def check_fmu(path: Path | str, compiled: CompiledDiagram | None = None, t_end: float = 1.0,
              h: float = 1e-3, tol: float = 1e-9,
              backend: str = REFERENCE_BACKEND) -> CheckResult:
    """Validate ``path``, simulate it in CS and ME, and (given ``compiled``) compare."""
    check_backend(backend)  # a usage error, not a problem of the FMU
    path = Path(path)
    try:
        md = fmpy.read_model_description(str(path), validate=False)
    except Exception as exc:  # not a zip, no modelDescription.xml, invalid XML
        version = int(path.parent.name[-1]) if path.parent.name in ("fmi2", "fmi3") else 0
        return CheckResult(path.stem, version, [f"unreadable: {exc}"])
    res = CheckResult(md.modelName, int(md.fmiVersion[0]))
    res.problems += [f"validation: {p}" for p in validate(path)]
    if step_problems(md):  # a run at a step outside the FMU's own range need not end
        return res
    try:
        unzipped = str(archive.extract(path, what=f"FMU {path}", prefix="cpgblocks-fmu-"))
    except archive.ArchiveError as exc:  # a hostile or broken archive: one problem, no run
        res.problems.append(str(exc))
        return res
    try:
        for mode in ("cs", "me"):
            run_mode(res, unzipped, md, mode, compiled, t_end, h, tol, backend)
    finally:
        shutil.rmtree(unzipped, ignore_errors=True)
    return res


def run_mode(res: CheckResult, unzipped: str, md, mode: str, compiled: CompiledDiagram | None,
             t_end: float, h: float, tol: float, backend: str) -> None:
    """Simulate the extracted FMU in ``mode`` (and compare); the outcome goes into ``res``."""
    try:
        if compiled is None:
            simulate_fmu(unzipped, mode, t_end, h, model_description=md)
            return
        err = agreement(unzipped, compiled, mode, t_end, h, backend=backend,
                        model_description=md)
        if mode == "me" and compiled.system.inputs:
            err = max(err, agreement(unzipped, compiled, mode, t_end, h, varying=True,
                                     backend=backend, model_description=md))
    except Exception as exc:  # fmpy raises plain Exceptions on FMU errors
        res.problems.append(f"{mode}: {exc}")
        return
    setattr(res, f"{mode}_error", err)
    if not err <= tol:
        res.problems.append(f"{mode}: max error {err:.3g} > {tol:g}")
