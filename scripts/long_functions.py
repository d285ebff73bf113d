"""List the functions of ``cpgblocks/`` longer than a limit (default 80 lines), longest first.

    python scripts/long_functions.py [--limit 80] [--root cpgblocks]

A function's length is its source lines from the ``def`` (decorators excluded) to its last
line, nested functions included in their parent's; the last output line is the count.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def long_functions(root: Path, limit: int) -> list[tuple[int, str, str]]:
    """(lines, "path:line", qualified name) of every function of ``root`` over ``limit`` lines."""
    found = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        stack = [(tree, "")]
        while stack:
            node, prefix = stack.pop()
            for child in ast.iter_child_nodes(node):
                if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                    name = f"{prefix}{child.name}"
                    if not isinstance(child, ast.ClassDef):
                        n = child.end_lineno - child.lineno + 1
                        if n > limit:
                            where = f"{path.relative_to(root.parent)}:{child.lineno}"
                            found.append((n, where, name))
                    stack.append((child, f"{name}."))
    return sorted(found, reverse=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n", 1)[0])
    ap.add_argument("--limit", type=int, default=80, help="longest allowed function (lines)")
    ap.add_argument("--root", type=Path, default=ROOT / "cpgblocks", help="package folder")
    args = ap.parse_args(argv)
    found = long_functions(args.root, args.limit)
    for n, where, name in found:
        print(f"{n:5d}  {where}  {name}")
    print(f"{len(found)} functions over {args.limit} lines")
    return 0


if __name__ == "__main__":
    sys.exit(main())
