"""``cpgblocks fmu build`` and ``cpgblocks fmu check``."""

from __future__ import annotations

import logging
import sys
from pathlib import Path

from cpgblocks.core import cli_options as opts
from cpgblocks.core.errors import UsageError
from cpgblocks.core.model_ref import load_model, parse_settings, split_model_ref
from cpgblocks.fmi import user_models
from cpgblocks.fmi.build import build_fmu
from cpgblocks.fmi.catalog import DEFAULT_STEP, catalog, entry, find
from cpgblocks.fmi.check import check_fmu
from cpgblocks.fmi.describe import interface_markdown
from cpgblocks.fmi.export import DEFAULT_OUT, diagram_spec, export_catalog
from cpgblocks.fmi.spec import STEP_RANGE

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    p = subparsers.add_parser("fmu", help="build and check FMI 2.0 / 3.0 FMUs")
    sub = p.add_subparsers(dest="fmu_command", metavar="ACTION")
    b = sub.add_parser("build", help="write DIR/fmi2/NAME.fmu and DIR/fmi3/NAME.fmu")
    b.add_argument("names", nargs="*", metavar="NAME",
                   help="blocks or composites to export (default: all; see 'fmu list')")
    b.add_argument("--fmi", choices=("2", "3"), help="only this FMI version (default: both)")
    opts.add(b, "out", default=DEFAULT_OUT, folder=True)
    b.add_argument("--step", type=opts.Number(*STEP_RANGE, unit="s"), default=None,
                   help="co-simulation internal step (s), also the FMU's default, within the "
                        "range its internalStepSize declares (default: each catalog entry's "
                        "own, 1 ms or less; 1 ms for --model)")
    b.add_argument("--jobs", type=opts.COUNT, default=None, metavar="N",
                   help="models built at a time (default: the CPU count)")
    opts.add(b, "model", help="exported instead of catalog entries")
    b.add_argument("--name", metavar="NAME",
                   help="--model only: the FMU's model identifier (default: the factory's name)")
    opts.add(b, "set", help="--model only")
    b.add_argument("--platform", action="append", choices=("native", "win64"), default=[],
                   help="also add this platform's binary (win64: Windows x86-64, cross-compiled "
                        "with mingw-w64); repeatable (the native binary is always built)")
    b.set_defaults(func=_build)
    c = sub.add_parser("check", help="validate and simulate every FMU in DIR (CS and ME), "
                                     "comparing with the project's own simulation")
    c.add_argument("--dir", "--out", dest="out", metavar="DIR", default=DEFAULT_OUT,
                   type=opts.in_folder,
                   help="the folder fmu build --out wrote, read and not written; --out is the "
                        "former spelling, still accepted")
    opts.add(c, "t_end", default=1.0)
    c.add_argument("--tol", type=opts.positive(), default=1e-9,
                   help="allowed max abs error")
    c.add_argument("--model", action="append", default=[], metavar="MODEL",
                   help="rebuild the FMUs DIR/models.json records as built from MODEL (as "
                        "given to fmu build --model) and compare with them; repeatable. "
                        "Without it a recorded model is not imported: its FMU is validated "
                        "and simulated only")
    c.add_argument("--rebuild-recorded", action="store_true",
                   help="import and rebuild every model DIR/models.json names (only for a "
                        "folder you trust: a record names code to run)")
    c.set_defaults(func=_check)
    ls = sub.add_parser("list", help="list the exportable blocks and composites")
    ls.add_argument("--markdown", action="store_true",
                    help="print each FMU's inputs, outputs and parameters as Markdown")
    ls.add_argument("names", nargs="*", metavar="NAME", help="only these (default: all)")
    ls.set_defaults(func=_list)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def _names(args) -> list[str]:
    if not args.names:
        return list(catalog())
    unknown = [n for n in args.names if find(n) is None]  # builds the named entries only
    if unknown:
        raise UsageError(f"unknown FMU name(s) {', '.join(unknown)}; "
                         f"known: {', '.join(catalog())}")
    return list(args.names)


def _build(args) -> int:
    versions = [int(args.fmi)] if args.fmi else [2, 3]
    if args.model or args.name or args.set:
        return _build_user_model(args, versions)
    paths = export_catalog(_names(args), versions, args.out, step=args.step, jobs=args.jobs,
                           windows="win64" in args.platform)
    for path in paths.values():
        print(path)
    return 0


def _build_user_model(args, versions: list[int]) -> int:
    if not args.model:
        raise UsageError("--name and --set go with --model MODEL (a diagram of your own); "
                         "catalog entries are built by name: cpgblocks fmu build NAME")
    if args.names:
        raise UsageError(f"give either --model or catalog names, not both "
                         f"(got --model {args.model} and {' '.join(args.names)})")
    name = args.name or split_model_ref(args.model)[1]
    if not name.isidentifier():
        raise UsageError(f"--name {name!r}: an FMU's model identifier must be a C identifier "
                         "(letters, digits, '_', not starting with a digit)")
    settings = parse_settings(args.set)
    step = args.step or DEFAULT_STEP
    spec = diagram_spec(load_model(args.model, settings), name, step)
    for v in versions:
        print(build_fmu(spec, v, Path(args.out) / f"fmi{v}" / f"{name}.fmu",
                        windows="win64" in args.platform))
    user_models.record(Path(args.out), name, args.model, args.set, step)
    return 0


def _check(args) -> int:
    cat = catalog()
    paths = sorted(Path(args.out).glob("fmi[23]/*.fmu"))
    if not paths:
        print(f"no FMUs under {args.out}; run 'cpgblocks fmu build --out {args.out}' first",
              file=sys.stderr)
        return 1
    compiled = {}
    own = user_models.read(Path(args.out))
    trusted = _trusted_records(own, args)
    rows, failed = [], 0
    for path in paths:
        name = path.stem
        if name in own and name not in trusted:
            if name not in compiled:
                compiled[name] = None
                print(f"{name}: recorded as built from {own[name].model}, not imported; "
                      f"validated and simulated only (compare with --model "
                      f"{own[name].model})", file=sys.stderr)
        elif name in own and name not in compiled:
            compiled[name] = own[name].diagram().compile(dt=own[name].step)
        elif name in cat and name not in compiled:
            compiled[name] = cat[name].make().compile(dt=1e-3)
        step = own[name].step if name in own else 1e-3
        res = check_fmu(path, compiled.get(name), t_end=args.t_end, h=step, tol=args.tol)
        failed += not res.ok
        # "-": nothing to compare with (a recorded model not imported)
        cells = [f"{e:.2e}" if compiled.get(name) is not None else "-"
                 for e in (res.cs_error, res.me_error)]
        rows.append((name, f"FMI {res.fmi_version}", "ok" if res.ok else "FAIL", *cells,
                     "; ".join(res.problems)[:120]))
    head = ("FMU", "version", "status", "CS err", "ME err", "problems")
    widths = [max(len(str(r[i])) for r in [head, *rows]) for i in range(len(head))]
    for r in [head, *rows]:
        print("  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)).rstrip())
    print(f"{len(rows) - failed}/{len(rows)} FMUs passed")
    return 1 if failed else 0


def _trusted_records(own: dict, args) -> set[str]:
    """The recorded FMU names whose model the user allowed to be imported."""
    if args.rebuild_recorded:
        return set(own)
    trusted = set()
    for ref in args.model:
        names = {n for n, m in own.items() if m.named_by(ref)}
        if not names:
            known = ", ".join(sorted({m.model for m in own.values()})) or "none"
            raise UsageError(f"--model {ref}: no FMU in {args.out} is recorded as built from "
                             f"it (recorded models: {known})")
        trusted |= names
    return trusted


def _list(args) -> int:
    if args.markdown:
        for name in _names(args):
            print(interface_markdown(diagram_spec(entry(name).make(), name, entry(name).step)))
        return 0
    for name, e in catalog().items():
        if not args.names or name in args.names:
            desc = e.make().description if e.kind == "composite" else e.description
            print(f"{name:22s} {e.kind:9s} {desc}")
    return 0
