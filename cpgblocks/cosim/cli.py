"""``cpgblocks cosim error-table`` and ``cpgblocks ssp export|simulate``."""

from __future__ import annotations

import logging
import sys
import zipfile
from pathlib import Path

import numpy as np

from cpgblocks.core import cli_options as opts
from cpgblocks.core.atomic import write_text
from cpgblocks.core.diagram import Diagram
from cpgblocks.core.errors import FmuError, UsageError
from cpgblocks.core.model_ref import load_model, parse_settings
from cpgblocks.cosim import ssp, ssp_version
from cpgblocks.cosim.error_study import DEFAULT_STEPS, ORDERINGS, SINGLE, error_table, markdown
from cpgblocks.cosim.master import ORDERINGS as MASTER_ORDERINGS
from cpgblocks.cosim.master import cosimulate
from cpgblocks.cosim.ssp_import import fmpy_limits, import_ssp, stop_time
from cpgblocks.fmi.catalog import catalog

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    p = subparsers.add_parser("cosim", help="co-simulation of per-block FMUs (master, error)")
    sub = p.add_subparsers(dest="cosim_command", metavar="ACTION")
    e = sub.add_parser("error-table",
                       help="co-simulation error of the three-joint controller vs the "
                            "communication step (one FMU per block vs the compiled diagram)")
    e.add_argument("--steps", type=opts.positive("s"), nargs="+", default=None, metavar="H",
                   help="communication steps in s (default: 0.02 0.01 0.005 0.002 0.001)")
    opts.add(e, "t_end", default=10.0)
    e.add_argument("--ordering", choices=("gauss-seidel", "jacobi", "single-fmu", "all"),
                   default="all", help="per-block ordering, or the whole controller as one "
                                       "FMU (single-fmu)")
    e.add_argument("--write", type=Path, metavar="MD", help="also write the table to this file")
    e.add_argument("--reuse", action="store_true",
                   help="take per-block FMUs already built as they are (no rebuild)")
    e.set_defaults(func=_error_table)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])

    s = subparsers.add_parser("ssp", help="export a diagram as an SSP (one FMI 2 FMU per block)")
    ssub = s.add_subparsers(dest="ssp_command", metavar="ACTION")
    x = ssub.add_parser("export", help="write NAME.ssp for a catalog block or composite, or "
                                       "for a model of your own (--model M --name N)")
    x.add_argument("name", metavar="NAME", nargs="?",
                   help="catalog name, e.g. JointCPG or PepperLeftArm")
    opts.add(x, "model", help="exported instead of a catalog name, with --name N")
    x.add_argument("--name", dest="model_name", metavar="N",
                   help="with --model: the SSP's name (N.ssp), an identifier")
    opts.add(x, "set", help="with --model")
    opts.add(x, "out", default=Path("build") / "ssp", folder=True)
    x.add_argument("--step", type=opts.positive("s"), default=0.01,
                   help="communication step (s)")
    opts.add(x, "t_end", default=10.0, help="the stop time written to the SSD")
    x.add_argument("--nested", action="store_true",
                   help="hierarchical form: one System per subsystem, parameter values as SSV "
                        "bindings, units declared")
    x.set_defaults(func=_ssp_export)
    i = ssub.add_parser("import", help="read an SSP (validated against the SSP 1.0 XSDs) as a "
                                       "diagram of FMU units; print its structure")
    i.set_defaults(func=_ssp_import)
    i.add_argument("path", type=Path, metavar="SSP")
    i.add_argument("--step", type=opts.positive("s"), default=None,
                   help="communication step (s; default: the one in the SSP)")
    i.add_argument("--simulate", type=opts.positive("s"), default=None,
                   metavar="T_END",
                   help="also run the diagram with the project's master (Gauss-Seidel) to T_END")
    i.add_argument("--export", type=Path, default=None, metavar="OUT_SSP",
                   help="write the imported diagram back as a (nested) SSP")
    i.add_argument("--no-validate", action="store_true",
                   help="read the SSP without checking it against the SSP 1.0 XSDs (SSP 2.0 "
                        "files are checked as 1.0 otherwise)")
    i.add_argument("--ordering", choices=MASTER_ORDERINGS, default="gauss-seidel",
                   help="the master's ordering for --simulate (jacobi-feedthrough: direct "
                        "feedthrough within a point, as OMSimulator's Jacobi)")
    r = ssub.add_parser("simulate", help="simulate an SSP with fmpy and with the project's "
                                         "master; print the largest difference")
    r.set_defaults(func=_ssp_simulate)
    r.add_argument("path", type=Path, metavar="SSP")
    opts.add(r, "t_end", default=2.0)
    r.add_argument("--step", type=opts.positive("s"), default=None,
                   help="communication step (s; default: the one in the SSP)")
    s.set_defaults(func=lambda args: (s.print_help(), 2)[1])


def _error_table(args) -> int:
    steps = tuple(args.steps) if args.steps else DEFAULT_STEPS
    if any(not h > 0 for h in steps) or not args.t_end > 0:
        raise UsageError("--steps and --t-end must be > 0")
    orderings = (*ORDERINGS, SINGLE) if args.ordering == "all" else (args.ordering,)
    rows = error_table(steps, t_end=args.t_end, orderings=orderings, reuse=args.reuse)
    text = markdown(rows)
    sys.stdout.write(text)
    if args.write:
        write_text(args.write, text)
    return 0


def _export_target(args):
    """``(diagram, name)`` from a catalog name or from ``--model M --name N``."""
    if args.model is None:
        if args.model_name is not None or args.set:
            raise UsageError("--name and --set go with --model MODEL (a model of your own); "
                             "a catalog block is named without them: ssp export NAME")
        cat = catalog()
        if args.name not in cat:
            raise UsageError(f"unknown name {args.name!r}; known: {', '.join(cat)} (or "
                             "--model MODEL --name N for a model of your own)")
        return cat[args.name].make(), args.name
    if args.name is not None:
        raise UsageError(f"give either a catalog name ({args.name!r}) or --model, not both")
    if args.model_name is None:
        raise UsageError("ssp export --model needs --name N (the SSP's name, an identifier)")
    if not args.model_name.isidentifier():
        raise UsageError(f"--name {args.model_name!r} must be an identifier (letters, digits, "
                         "underscores, not starting with a digit)")
    return load_model(args.model, parse_settings(args.set)), args.model_name


def _ssp_export(args) -> int:
    diagram, name = _export_target(args)
    path = ssp.export_ssp(diagram, args.out / f"{name}.ssp", step=args.step,
                          t_end=args.t_end, nested=args.nested)
    sys.stdout.write(f"{path}\n")
    return 0


def _ssp_simulate(args) -> int:
    try:
        d = import_ssp(args.path, step=args.step)
    except FmuError as exc:
        # an FMU without a DefaultExperiment step asks for period=…: here that is --step
        raise UsageError(str(exc).replace("pass period=…", "pass --step H")) from None
    # without --step the units step as ssp import reads them: at the step this project's export
    # recorded, else at each FMU's DefaultExperiment step (an SSP from another tool)
    step = args.step or min(leaf.block.period for leaf in d.flatten().leaves.values())
    limits = _fmpy_cannot(args.path)
    if limits:  # fmpy cannot: the project's master alone (Gauss-Seidel, initial outputs)
        res = cosimulate(d, args.t_end, step, inputs={n: 0.0 for n in d.inputs_exposed})
        sys.stdout.write(f"{args.path}: fmpy cannot simulate it ({'; '.join(limits[:3])}); "
                         f"the project's master ran {len(res.time) - 1} steps of {step:g} s\n")
        for name in d.outputs_exposed:
            sys.stdout.write(f"{name}(t = {res.time[-1]:g} s) = {float(res[name][-1]):.9g}\n")
        return 0
    ref = ssp.simulate_with_fmpy(args.path, args.t_end, step)
    proj = ssp.project_equivalent(args.path, args.t_end, step)
    _, rows = ssp.fmpy_rows(ref, step)
    n = min(len(rows), len(proj.time) - 1)
    err, count = 0.0, 0
    for name in ref.dtype.names[1:]:
        if name in proj and name not in proj.meta.get("ext_inputs", ()):
            err = max(err, float(np.max(np.abs(ref[name][:n] - np.asarray(proj[name])[1:n + 1]))))
            count += 1
    sys.stdout.write(f"{args.path}: {n} steps of {step:g} s, {count} outputs, "
                     f"max |fmpy - cpgblocks| = {err:.3g}\n")
    return 0


def _fmpy_cannot(path: Path) -> list[str]:
    """Why fmpy 0.3's SSP simulator cannot run ``path``: its FMUs (:func:`fmpy_limits`), or an
    SSD of another version than 1.x, which fmpy's schema check refuses (SSP 2.0 from
    OMSimulator)."""
    with zipfile.ZipFile(path) as zf:
        found = ssp_version.version(zf.read("SystemStructure.ssd"))
    limits = fmpy_limits(path)
    if found is not None and found.split(".")[0] != "1":
        limits.insert(0, f"SSD version {found}; fmpy reads SSP 1.x")
    return limits


def _ssp_import(args) -> int:
    if args.step is not None and not args.step > 0:
        raise UsageError(f"--step {args.step} must be > 0")
    try:
        d = import_ssp(args.path, step=args.step, validate=not args.no_validate)
    except FmuError as exc:
        raise UsageError(str(exc)) from None

    def show(diagram: Diagram, indent: str) -> None:
        for name, blk in diagram.blocks.items():
            if isinstance(blk, Diagram):
                sys.stdout.write(f"{indent}{name}/ (system: {len(blk.blocks)} elements)\n")
                show(blk, indent + "  ")
            else:
                sys.stdout.write(f"{indent}{name}: {blk.path.name}, {len(blk.inputs)} in, "
                                 f"{len(blk.outputs)} out, {len(blk.start_values)} bound, "
                                 f"step {blk.period:g} s\n")

    flat = d.flatten()
    sys.stdout.write(f"{d.name}: {len(flat.leaves)} FMU units, {len(flat.drivers)} wired "
                     f"inputs, inputs {', '.join(d.inputs_exposed) or '-'}, outputs "
                     f"{', '.join(d.outputs_exposed) or '-'}\n")
    show(d, "  ")
    if args.simulate:
        step = min(leaf.block.period for leaf in flat.leaves.values())
        res = cosimulate(d, args.simulate, step, inputs={n: 0.0 for n in d.inputs_exposed},
                         ordering=args.ordering)
        for name in d.outputs_exposed:
            sys.stdout.write(f"{name}(t = {res.time[-1]:g} s) = {float(res[name][-1]):.9g}\n")
    if args.export:
        step = args.step or min(leaf.block.period for leaf in flat.leaves.values())
        path = ssp.export_ssp(d, args.export, step=step, t_end=stop_time(args.path) or 10.0,
                              nested=True)
        sys.stdout.write(f"{path}\n")
    return 0
