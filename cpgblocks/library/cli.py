"""``cpgblocks blocks [NAME]``: the block library, listed or one block with its equations."""

from __future__ import annotations

from cpgblocks.library.catalog import describe, diagram_lines, find, library, show

DESCRIPTION = ("Without NAME: every block of the library as module:Class, what it is, its "
               "ports, parameters (default, unit, range) and states. With NAME (a class name, "
               "any case, or module:Class): that block in full, with its equations as declared "
               "(sympy).")


def register(subparsers) -> None:
    p = subparsers.add_parser("blocks", description=DESCRIPTION,
                              help="list the block library, or show one block with its equations")
    p.add_argument("name", nargs="?", metavar="NAME", help="a block, e.g. Lag or RSCell")
    p.add_argument("--latex", action="store_true", help="with NAME: equations as LaTeX")
    p.set_defaults(func=_run)


def _run(args) -> int:
    if args.name is None:
        for info in library().values():
            print("\n".join(describe(info)))
        return 0
    lines = diagram_lines(args.name)
    print("\n".join(lines if lines is not None else show(find(args.name), latex=args.latex)))
    return 0
