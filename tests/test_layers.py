"""The package's layers, declared once here and enforced on its source.

Every module of ``cpgblocks`` is parsed with ``ast`` (imports inside functions included). A
package imports only from its own layer or the layers below; packages of one layer import each
other without a cycle; no module imports an underscore name from another module; an import inside
a function is only of an optional extra, with a comment saying so. ``docs/architecture.md`` shows
this table (a test checks that it shows it unchanged).
"""

from __future__ import annotations

import ast
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Bottom to top: (layer, its packages). A package is a sub-package of ``cpgblocks`` or a module
#: directly in it; ``cpgblocks`` is the package's own ``__init__`` (the public facade).
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("base", ("paths", "core", "extras")),
    ("model library", ("blocks", "robot", "controllers", "library")),
    ("lowering", ("lowering",)),
    ("back ends", ("python_backend", "native", "fmi")),
    ("backend choice", ("simulation",)),
    ("applications", ("scenarios", "cosim", "analysis", "experiments", "vision", "sweep")),
    ("front ends", ("cli", "demo", "report", "cpgblocks")),
)

#: Top-level modules of the optional extras (pyproject's vision, pybullet, naoqi, dask): the
#: only imports allowed inside a function, where they are needed only on that path.
OPTIONAL_EXTRAS = {"cv2", "pybullet", "pybullet_data", "qibullet", "qi", "dask", "distributed"}


@dataclass(frozen=True)
class Import:
    module: str  # the importing module, "cpgblocks.core.run"
    target: str  # the imported module, "cpgblocks.core.compile" or "numpy"
    names: tuple[str, ...]  # names taken from it (from-imports)
    line: int
    in_function: bool
    commented: bool  # a comment on its line or the line above
    path: Path


def module_name(root: Path, path: Path) -> str:
    parts = path.relative_to(root).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _resolve(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    base = module.split(".")
    if not is_package:
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports(root: Path) -> list[Import]:
    """Every import statement of every module under ``root/cpgblocks``."""
    found = []
    for path in sorted((root / "cpgblocks").rglob("*.py")):
        text = path.read_text()
        lines = text.splitlines()
        tree = ast.parse(text, str(path))
        module = module_name(root, path)
        inside = {id(n) for f in ast.walk(tree)
                  if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
                  for n in ast.walk(f) if isinstance(n, (ast.Import, ast.ImportFrom))}
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            here = lines[node.lineno - 1]
            above = lines[node.lineno - 2].strip() if node.lineno > 1 else ""
            commented = "#" in here or above.startswith("#")
            common = dict(line=node.lineno, in_function=id(node) in inside, commented=commented,
                          path=path)
            if isinstance(node, ast.Import):
                found += [Import(module, a.name, (), **common) for a in node.names]
                continue
            target = _resolve(module, path.name == "__init__.py", node)
            for a in node.names:  # "from cpgblocks import vision" imports a module
                sub = f"{target}.{a.name}"
                if (root / Path(*sub.split(".")) / "__init__.py").is_file() or \
                        (root / Path(*sub.split("."))).with_suffix(".py").is_file():
                    found.append(Import(module, sub, (), **common))
                else:
                    found.append(Import(module, target, (a.name,), **common))
        found += command_table(module, tree, path)
    return found


def command_table(module: str, tree: ast.Module, path: Path) -> list[Import]:
    """The modules a module-level ``COMMANDS`` table names (the CLI imports them on demand)."""
    found = []
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "COMMANDS" for t in node.targets):
            for target in ast.literal_eval(node.value).values():
                found.append(Import(module, target, (), node.lineno, False, True, path))
    return found


def package_of(module: str) -> str | None:
    """The layer table's package of a ``cpgblocks`` module (None: not ours)."""
    parts = module.split(".")
    if parts[0] != "cpgblocks":
        return None
    return parts[1] if len(parts) > 1 else "cpgblocks"


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """One cycle through each strongly connected group of packages (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                on.discard(w)
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def violations(root: Path, layers=LAYERS, extras=OPTIONAL_EXTRAS) -> list[str]:
    """Every breach of the rules in the module docstring, one line each."""
    level = {pkg: i for i, (_, pkgs) in enumerate(layers) for pkg in pkgs}
    names = [name for name, _ in layers]
    found = imports(root)
    out = []
    modules = {module_name(root, p) for p in (root / "cpgblocks").rglob("*.py")}
    for pkg in sorted({package_of(m) for m in modules} - set(level)):
        out.append(f"package {pkg} is in no layer: add it to LAYERS")
    edges: dict[str, set[str]] = {}
    for imp in found:
        where = f"{imp.path.relative_to(root)}:{imp.line}"
        src, dst = package_of(imp.module), package_of(imp.target)
        if imp.in_function and not (imp.target.split(".")[0] in extras and imp.commented):
            what = "an optional extra without a comment" if imp.target.split(".")[0] in extras \
                else "not an optional extra"
            out.append(f"{where}: import of {imp.target} inside a function, {what}")
        if dst is None:
            continue
        private = [n for n in imp.names if n.startswith("_") and not n.endswith("__")]
        if private and imp.target != imp.module:
            out.append(f"{where}: underscore name(s) {', '.join(private)} imported from "
                       f"{imp.target}")
        if src == dst or src not in level or dst not in level:
            continue
        if level[dst] > level[src]:
            out.append(f"{where}: {src} ({names[level[src]]}) imports {imp.target} from a "
                       f"higher layer ({names[level[dst]]})")
        edges.setdefault(src, set()).add(dst)
    for group in _cycles(edges):
        out.append(f"import cycle between packages {' -> '.join(group)}")
    return list(dict.fromkeys(out))  # one line per statement, not per imported name


def table_markdown(layers=LAYERS) -> str:
    """The table as docs/architecture.md shows it, top layer first."""
    lines = ["| layer | packages (`cpgblocks/…`) |", "|---|---|"]
    for name, pkgs in reversed(layers):
        lines.append(f"| {name} | {', '.join(f'`{p}`' for p in pkgs)} |")
    return "\n".join(lines)


def test_layers_hold():
    assert violations(ROOT) == []


def test_docs_show_the_table():
    assert table_markdown() in (ROOT / "docs" / "architecture.md").read_text()


@pytest.fixture
def tree(tmp_path) -> Path:
    """A copy of the package to plant violations in."""
    shutil.copytree(ROOT / "cpgblocks", tmp_path / "cpgblocks",
                    ignore=shutil.ignore_patterns("__pycache__", "_fmus", "_models"))
    return tmp_path


@pytest.mark.parametrize("path, text, expected", [
    ("core/planted.py", "from cpgblocks.native import simulate_native\n",
     "core (base) imports cpgblocks.native from a higher layer (back ends)"),
    ("lowering/planted.py", "def f():\n    from cpgblocks.core.errors import FmuError\n"
     "    return FmuError\n",
     "import of cpgblocks.core.errors inside a function, not an optional extra"),
    ("lowering/planted.py", "def f():\n    import numpy\n    return numpy\n",
     "import of numpy inside a function, not an optional extra"),
    ("vision/planted.py", "def f():\n    import cv2\n    return cv2\n",
     "import of cv2 inside a function, an optional extra without a comment"),
    ("native/planted.py", "from cpgblocks.core.run import _hidden\n",
     "underscore name(s) _hidden imported from cpgblocks.core.run"),
    ("native/planted.py", "from cpgblocks.python_backend.simulate import simulate_python\n",
     "import cycle between packages native -> python_backend"),
    ("newpackage/__init__.py", "",
     "package newpackage is in no layer"),
    ("fmi/planted.py", 'COMMANDS = {"demo": "cpgblocks.demo.cli"}\n',
     "fmi (back ends) imports cpgblocks.demo.cli from a higher layer (front ends)"),
])
def test_a_planted_violation_fails(tree, path, text, expected):
    assert violations(tree) == []  # the copy holds, as the package does
    if "cycle" in expected:  # a cycle needs the way back too
        (tree / "cpgblocks" / "python_backend" / "planted.py").write_text(
            "from cpgblocks.native.build import cache_dir\n")
    target = tree / "cpgblocks" / path
    target.parent.mkdir(exist_ok=True)
    target.write_text(text)
    found = violations(tree)
    # reported first; an upward import also closes a cycle, reported after it
    assert found and expected in found[0], found
    assert all(f.startswith("import cycle") for f in found[1:]), found


def test_a_commented_optional_extra_inside_a_function_is_allowed(tree):
    (tree / "cpgblocks" / "vision" / "planted.py").write_text(
        "def f():\n    import cv2  # the vision extra\n    return cv2\n")
    assert violations(tree) == []
